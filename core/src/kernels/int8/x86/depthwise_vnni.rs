//! Depthwise (one input channel per group, any channel multiplier) stride-1 `k × k` conv,
//! `k ≤ 7`, with 16 output pixels per register.
//!
//! The row kernel ([`super::conv2d_direct_avx2`]) accumulates each tap's row into an i32 row
//! buffer and requantises it in a second pass; at 9 MACs per output that traffic is most of
//! its time. Here each input row of a channel is stored once, padded and biased to unsigned
//! (`x + 128`, the zero point at the borders), in a ring of `k` rows; a tap is one
//! zero-extending load of 16 pixels (`vpmovzxbd`: bytes `[x, 0, 0, 0]` per lane) and one
//! `vpdpbusd` with the broadcast weight byte (the three zero bytes contribute nothing), and
//! the 16 sums are requantised in registers ([`super::requant16`]). Bit-exact for the
//! reasons in [`super`]: exact products, i32 wrapping sums, the zero point folded into the
//! bias as `bias − (zp + 128) · Σ w`.

use core::arch::x86_64::*;
use core::mem::MaybeUninit;

use super::requant16::{requant16, store16, Rq16};
use super::{Dot4, VnniDot};
use crate::kernels::int8::conv::Conv2d;

const LANES: usize = 16;
const MAX_K: usize = 7;
/// Bytes of the ring of `k` padded rows of one channel.
const RING_BYTES: usize = 32 * 1024;

/// Runs the conv when it is depthwise, stride 1, `k ≤ 7` and its rows fit the ring; `false`
/// (nothing written) otherwise.
///
/// # Safety
/// The CPU supports AVX2, AVX-512 F/BW and AVX-512 VNNI; `c` was validated with `weights`
/// and `output`.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(in crate::kernels::int8) unsafe fn depthwise_stride1_vnni(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) -> bool {
    let (shape, plan, q) = (c.shape, c.plan, c.q);
    let k = shape.kernel;
    if plan.cin_g != 1 || shape.stride != 1 || k == 0 || k > MAX_K {
        return false;
    }
    let (h, w, h_out, w_out, pad) = (shape.h, shape.w, plan.h_out, plan.w_out, plan.pad);
    // Padded positions per row: every 16-lane load at x0 + kx stays inside.
    let wps = w_out.next_multiple_of(LANES) + k - 1;
    if k * wps > RING_BYTES {
        return false;
    }
    if h_out == 0 || w_out == 0 {
        return true;
    }
    let mut ring = [MaybeUninit::<u8>::uninit(); RING_BYTES];
    let ring = ring.as_mut_ptr().cast::<u8>();
    let offset = q.input_zp + VnniDot::BIAS;
    let taps = k * k;
    let (in_plane, out_plane) = (h * w, h_out * w_out);
    let pad_byte = (q.input_zp as i8 as u8) ^ 0x80;
    for g in 0..shape.groups {
        let src = &c.input[g * in_plane..][..in_plane];
        // Padded row r (input row r − pad) into its ring slot.
        let build = |r: usize| {
            // SAFETY: slot r mod k of the ring, `wps` bytes.
            let dst = unsafe { core::slice::from_raw_parts_mut(ring.add((r % k) * wps), wps) };
            let iy = r.wrapping_sub(pad);
            if r < pad || iy >= h {
                dst.fill(pad_byte);
                return;
            }
            let row = &src[iy * w..][..w];
            let (left, rest) = dst.split_at_mut(pad);
            left.fill(pad_byte);
            let (mid, right) = rest.split_at_mut(w.min(rest.len()));
            for (d, &s) in mid.iter_mut().zip(row) {
                *d = (s as u8) ^ 0x80;
            }
            right.fill(pad_byte);
        };
        // Per output channel of the group (the multiplier is 1 in this network): its
        // parameters once, then the rows top to bottom through the ring.
        for j in 0..plan.cout_g {
            let o = g * plan.cout_g + j;
            let w_o = &weights[o * taps..][..taps];
            let wsum = w_o.iter().fold(0i32, |s, &v| s.wrapping_add(v as i32));
            let p = Rq16::new(q.bias[o].wrapping_sub(offset.wrapping_mul(wsum)), q.multipliers.get(o), q.output_zp, q.act_min, q.act_max);
            let mut wv = [_mm512_setzero_si512(); MAX_K * MAX_K];
            for (v, &t) in wv.iter_mut().zip(w_o) {
                *v = _mm512_set1_epi32(t as u8 as i32);
            }
            for r in 0..k - 1 {
                build(r);
            }
            for y in 0..h_out {
                build(y + k - 1);
                let out = &mut output[o * out_plane + y * w_out..][..w_out];
                let slots: [*const u8; MAX_K] = core::array::from_fn(|ky| {
                    // SAFETY: slot (y + ky) mod k of the ring (only ky < k is read).
                    unsafe { ring.add(((y + ky) % k) * wps) }.cast_const()
                });
                for x0 in (0..w_out).step_by(LANES) {
                    // SAFETY: the slots hold padded rows y … y + k − 1; every load ends
                    // inside the slot (x0 + kx + 16 ≤ wps).
                    let acc = unsafe {
                        if k == 3 {
                            sum_taps::<3>(&slots, x0, 3, &wv)
                        } else {
                            sum_taps::<0>(&slots, x0, k, &wv)
                        }
                    };
                    store16(requant16(acc, &p), &mut out[x0..], (w_out - x0).min(LANES));
                }
            }
        }
    }
    true
}

/// The `k²` taps of 16 pixels from `x0`: one zero-extending load and one `vpdpbusd` each.
/// `K`: the kernel size when known at compile time (the loops unroll), 0: `k`.
///
/// # Safety
/// The features; `slots[ky]` is valid for `x0 + k + 15` bytes for `ky < k`.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn sum_taps<const K: usize>(slots: &[*const u8; MAX_K], x0: usize, k: usize, wv: &[__m512i; MAX_K * MAX_K]) -> __m512i {
    let k = if K == 0 { k } else { K };
    let mut acc = _mm512_setzero_si512();
    for ky in 0..k {
        for kx in 0..k {
            // SAFETY: the caller's contract.
            let x = _mm512_cvtepu8_epi32(unsafe { _mm_loadu_si128(slots[ky].add(x0 + kx).cast()) });
            acc = _mm512_dpbusd_epi32(acc, x, wv[ky * k + kx]);
        }
    }
    acc
}
