//! The 3D convolution (the 1/16 cost-volume regularisation: `[C, D, H, W]`, stride 1,
//! padding `k/2`, groups 1) as a pixel-lane GEMM with `vpdpbusd`.
//!
//! The 1/16 maps are a few dozen pixels wide (20 at 320×240), too narrow for 16 lanes per
//! row, so the lanes run along a padded plane flattened row by row: the input is stored once,
//! padded by `k/2` on every axis, biased to unsigned and interleaved by channel quads
//! (`[quad][padded z][padded y · (w + 2p) + padded x][4 bytes]`); output `(y, x)` of plane `z`
//! is flat position `p = y · (w + 2p) + x`, and its tap `(kd, ky, kx)` is the same 16-lane
//! load at `p + ky · (w + 2p) + kx` of padded plane `z + kd`. Lanes that fall on the padding
//! columns (`x ≥ w`) are computed and not written: `w / (w + 2p)` of the work is useful.
//! Bit-exact for the reasons in [`super`].

use core::arch::x86_64::*;
use core::mem::MaybeUninit;

use super::requant16::{requant16, Rq16};
use super::{Dot4, VnniDot};
use crate::kernels::int8::conv::{Conv3dShape, ConvQuant};
use crate::quant::QuantMultiplier;

const LANES: usize = 16;
const MAX_K: usize = 5;
/// Bytes of the padded, interleaved input volume.
const VOLUME_BYTES: usize = 256 * 1024;
/// Reordered weight quads (`k³ · ⌈c_in/4⌉ · c_out` i32).
const WEIGHT_QUADS: usize = 8 * 1024;
const MAX_CHANNELS: usize = 64;

/// Runs the conv when it fits the stack buffers (`k ≤ 5`, at most 64 output channels);
/// `false` (nothing written) otherwise.
///
/// # Safety
/// The CPU supports AVX2, AVX-512 F/BW and AVX-512 VNNI; the call was validated.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(in crate::kernels::int8) unsafe fn conv3d_vnni(shape: &Conv3dShape, q: &ConvQuant<'_>, input: &[i8], weights: &[i8], output: &mut [i8]) -> bool {
    let k = shape.kernel;
    if k == 0 || k > MAX_K || shape.c_out > MAX_CHANNELS {
        return false;
    }
    let (d, h, w, pad) = (shape.d, shape.h, shape.w, k / 2);
    let (dp, hp, wp) = (d + 2 * pad, h + 2 * pad, w + 2 * pad);
    let quads = shape.c_in.div_ceil(4);
    // Flat positions per padded plane, with room for the last block's loads.
    let plane = (hp * wp + k + LANES).next_multiple_of(LANES);
    let positions = h * wp;
    if quads * dp * plane * 4 > VOLUME_BYTES || k * k * k * quads * shape.c_out > WEIGHT_QUADS {
        return false;
    }
    if d == 0 || h == 0 || w == 0 || shape.c_out == 0 {
        return true;
    }
    let (cin, cout, k3) = (shape.c_in, shape.c_out, k * k * k);
    let offset = q.input_zp + VnniDot::BIAS;
    let mut wq = [MaybeUninit::<i32>::uninit(); WEIGHT_QUADS];
    let mut rq = [Rq16::new(0, QuantMultiplier::default(), 0, -128, 127); MAX_CHANNELS];
    for o in 0..cout {
        let w_o = &weights[o * cin * k3..][..cin * k3];
        let wsum = w_o.iter().fold(0i32, |a, &v| a.wrapping_add(v as i32));
        rq[o] = Rq16::new(q.bias[o].wrapping_sub(offset.wrapping_mul(wsum)), q.multipliers.get(o), q.output_zp, q.act_min, q.act_max);
        for t in 0..k3 {
            for qd in 0..quads {
                let mut b = [0u8; 4];
                for (r, v) in b.iter_mut().enumerate() {
                    if 4 * qd + r < cin {
                        *v = w_o[(4 * qd + r) * k3 + t] as u8;
                    }
                }
                wq[(t * quads + qd) * cout + o] = MaybeUninit::new(i32::from_le_bytes(b));
            }
        }
    }
    let mut vol = [MaybeUninit::<u8>::uninit(); VOLUME_BYTES];
    let vol = vol.as_mut_ptr().cast::<u8>();
    let pad_byte = (q.input_zp as i8 as u8) ^ 0x80;
    let (in_plane, in_vol) = (h * w, d * h * w);
    for qd in 0..quads {
        for zp_ in 0..dp {
            // SAFETY: plane (qd, zp_) of the volume, `plane · 4` bytes (checked above).
            let dst = unsafe { core::slice::from_raw_parts_mut(vol.add((qd * dp + zp_) * plane * 4), plane * 4) };
            let z_ok = zp_ >= pad && zp_ - pad < d;
            for (pos, px) in dst.chunks_exact_mut(4).enumerate() {
                let (yp, xp) = (pos / wp, pos % wp);
                let inside = z_ok && pos < hp * wp && yp >= pad && yp - pad < h && xp >= pad && xp - pad < w;
                for (r, v) in px.iter_mut().enumerate() {
                    let ch = 4 * qd + r;
                    *v = if ch >= cin {
                        0
                    } else if inside {
                        (input[ch * in_vol + (zp_ - pad) * in_plane + (yp - pad) * w + xp - pad] as u8) ^ 0x80
                    } else {
                        pad_byte
                    };
                }
            }
        }
    }
    let geo = Geo { k, wp, plane, dp, quads, cout };
    let wq = wq.as_ptr().cast::<i32>();
    for z in 0..d {
        for p0 in (0..positions).step_by(LANES) {
            let mut o = 0;
            while o < cout {
                let left = cout - o;
                let mut sums = [_mm512_setzero_si512(); 8];
                // SAFETY: every load is inside plane z + kd (p0 + 15 + (k−1)(wp + 1) < plane);
                // `wq` holds the quads of channels o … o + NB − 1.
                let nb = unsafe {
                    if left >= 8 {
                        block::<8>(&geo, vol, wq, z, p0, o, &mut sums)
                    } else if left >= 4 {
                        block::<4>(&geo, vol, wq, z, p0, o, &mut sums)
                    } else {
                        block::<1>(&geo, vol, wq, z, p0, o, &mut sums)
                    }
                };
                for (b, acc) in sums[..nb].iter().enumerate() {
                    let mut bytes = [0i8; LANES];
                    // SAFETY: a 16-byte array.
                    unsafe { _mm_storeu_si128(bytes.as_mut_ptr().cast(), requant16(*acc, &rq[o + b])) };
                    let out = &mut output[(o + b) * d * in_plane + z * in_plane..][..in_plane];
                    let (mut y, mut x) = (p0 / wp, p0 % wp);
                    for &v in &bytes {
                        if y >= h {
                            break;
                        }
                        if x < w {
                            out[y * w + x] = v;
                        }
                        x += 1;
                        if x == wp {
                            x = 0;
                            y += 1;
                        }
                    }
                }
                o += nb;
            }
        }
    }
    true
}

/// The sizes the inner loop reads.
struct Geo {
    k: usize,
    wp: usize,
    plane: usize,
    dp: usize,
    quads: usize,
    cout: usize,
}

/// The raw sums of `NB` channels from `o` at flat positions `p0 … p0 + 15` of plane `z`,
/// into `sums[..NB]`; returns `NB`.
///
/// # Safety
/// As in [`conv3d_vnni`].
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn block<const NB: usize>(g: &Geo, vol: *const u8, wq: *const i32, z: usize, p0: usize, o: usize, sums: &mut [__m512i; 8]) -> usize {
    let mut acc = [_mm512_setzero_si512(); NB];
    let k = g.k;
    for kd in 0..k {
        for ky in 0..k {
            for kx in 0..k {
                let t = (kd * k + ky) * k + kx;
                for qd in 0..g.quads {
                    // SAFETY: the caller's contract.
                    let a = unsafe { _mm512_loadu_si512(vol.add(((qd * g.dp + z + kd) * g.plane + p0 + ky * g.wp + kx) * 4).cast()) };
                    // SAFETY: quad row (t, qd) holds `cout` channels; o + NB ≤ cout.
                    let wrow = unsafe { wq.add((t * g.quads + qd) * g.cout + o) };
                    for (b, s) in acc.iter_mut().enumerate() {
                        // SAFETY: as above.
                        *s = _mm512_dpbusd_epi32(*s, a, _mm512_set1_epi32(unsafe { *wrow.add(b) }));
                    }
                }
            }
        }
    }
    sums[..NB].copy_from_slice(&acc);
    NB
}
