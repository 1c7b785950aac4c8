//! One input channel per group (depthwise convs with any channel multiplier, and the
//! one-channel stem), stride 1 or 2, `k × k` with `k ≤ 7`: 16 output pixels per register.
//!
//! The row kernel ([`super::conv2d_direct_avx2`]) accumulates each tap's row into an i32 row
//! buffer and requantises it in a second pass (at stride 2 with a scalar strided axpy); at
//! 9 MACs per output that traffic is most of its time. Here each input row of a channel is
//! stored once, padded and biased to unsigned (`x + 128`, the zero point at the borders), in a
//! ring of `k` rows, and the 16 sums stay in a register until [`super::requant16`]:
//! - stride 1: a tap is one zero-extending load of 16 pixels (`vpmovzxbd`: bytes
//!   `[x, 0, 0, 0]` per lane) and one `vpdpbusd` with the weight as bytes `[w, 0, 0, 0]`;
//! - stride 2: `vpmovzxbw` of 32 bytes puts the two neighbouring inputs `[x₂ⱼ, 0, x₂ⱼ₊₁, 0]`
//!   of output `j` in one lane, so one `vpdpbusd` with `[w_kx, 0, w_kx+1, 0]` takes two taps.
//!
//! Bit-exact for the reasons in [`super`]: exact products, i32 wrapping sums, the zero point
//! folded into the bias as `bias − (zp + 128) · Σ w`.

use core::arch::x86_64::*;
use core::mem::MaybeUninit;

use super::requant16::{requant16, store16, Rq16};
use super::{Dot4, VnniDot};
use crate::kernels::int8::conv::Conv2d;

const LANES: usize = 16;
const MAX_K: usize = 7;
/// Output channels per group (the stem's 16; depthwise convs have 1).
const MAX_MULT: usize = 16;
/// Bytes of the ring of `k` padded rows of one channel.
const RING_BYTES: usize = 32 * 1024;

/// Runs the conv when it has one input channel per group, stride 1 or 2, `k ≤ 7`, at most
/// [`MAX_MULT`] outputs per group and rows that fit the ring; `false` (nothing written)
/// otherwise.
///
/// # Safety
/// The CPU supports AVX2, AVX-512 F/BW and AVX-512 VNNI; `c` was validated with `weights`
/// and `output`.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(in crate::kernels::int8) unsafe fn depthwise_vnni(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) -> bool {
    let (shape, plan, q) = (c.shape, c.plan, c.q);
    let (k, s) = (shape.kernel, shape.stride);
    if plan.cin_g != 1 || !(s == 1 || s == 2) || k == 0 || k > MAX_K || plan.cout_g > MAX_MULT {
        return false;
    }
    let (h, w, h_out, w_out, pad) = (shape.h, shape.w, plan.h_out, plan.w_out, plan.pad);
    // Padded positions per row: every load (16 bytes at x0 + kx, or 32 at 2·x0 + kx) stays
    // inside, and so does the copy of the row (pad + w).
    let wps = if s == 1 { w_out.next_multiple_of(LANES) + k - 1 } else { 2 * w_out.next_multiple_of(LANES) + k + 16 }.max(pad + w);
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
    // Weight registers per row of taps: k (stride 1) or ⌈k/2⌉ pairs (stride 2).
    let per_row = if s == 1 { k } else { k.div_ceil(2) };
    let (in_plane, out_plane) = (h * w, h_out * w_out);
    let pad_byte = (q.input_zp as i8 as u8) ^ 0x80;
    let mut wv = [[_mm512_setzero_si512(); MAX_K * MAX_K]; MAX_MULT];
    let mut rq = [Rq16::new(0, Default::default(), 0, -128, 127); MAX_MULT];
    for g in 0..shape.groups {
        let src = &c.input[g * in_plane..][..in_plane];
        // Per output channel of the group, once: the folded bias and the weight registers.
        for j in 0..plan.cout_g {
            let o = g * plan.cout_g + j;
            let w_o = &weights[o * taps..][..taps];
            let wsum = w_o.iter().fold(0i32, |a, &v| a.wrapping_add(v as i32));
            rq[j] = Rq16::new(q.bias[o].wrapping_sub(offset.wrapping_mul(wsum)), q.multipliers.get(o), q.output_zp, q.act_min, q.act_max);
            for ky in 0..k {
                for i in 0..per_row {
                    let bytes = if s == 1 {
                        [w_o[ky * k + i] as u8, 0, 0, 0]
                    } else {
                        let kx = 2 * i;
                        let second = if kx + 1 < k { w_o[ky * k + kx + 1] as u8 } else { 0 };
                        [w_o[ky * k + kx] as u8, 0, second, 0]
                    };
                    wv[j][ky * per_row + i] = _mm512_set1_epi32(i32::from_le_bytes(bytes));
                }
            }
        }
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
            let (mid, right) = rest.split_at_mut(w);
            for (d, &v) in mid.iter_mut().zip(row) {
                *d = (v as u8) ^ 0x80;
            }
            right.fill(pad_byte);
        };
        let mut built = 0;
        for y in 0..h_out {
            // Output row y reads padded rows s·y … s·y + k − 1.
            while built < s * y + k {
                build(built);
                built += 1;
            }
            let slots: [*const u8; MAX_K] = core::array::from_fn(|ky| {
                // SAFETY: slot (s·y + ky) mod k of the ring (only ky < k is read).
                unsafe { ring.add(((s * y + ky) % k) * wps) }.cast_const()
            });
            for j in 0..plan.cout_g {
                let out = &mut output[(g * plan.cout_g + j) * out_plane + y * w_out..][..w_out];
                for x0 in (0..w_out).step_by(LANES) {
                    // SAFETY: the slots hold the window's padded rows; every load ends inside
                    // a slot (the bounds of `wps` above).
                    let acc = unsafe {
                        match (s, k) {
                            (1, 3) => stride1::<3>(&slots, x0, 3, &wv[j]),
                            (1, _) => stride1::<0>(&slots, x0, k, &wv[j]),
                            (_, 3) => stride2::<3>(&slots, x0, 3, &wv[j]),
                            _ => stride2::<0>(&slots, x0, k, &wv[j]),
                        }
                    };
                    store16(requant16(acc, &rq[j]), &mut out[x0..], (w_out - x0).min(LANES));
                }
            }
        }
    }
    true
}

/// Stride 1: the `k²` taps of outputs `x0 … x0 + 15`, one zero-extending load and one
/// `vpdpbusd` each. `K`: the kernel size when known at compile time (the loops unroll), 0: `k`.
///
/// # Safety
/// The features; `slots[ky]` is valid for `x0 + k + 15` bytes for `ky < k`.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn stride1<const K: usize>(slots: &[*const u8; MAX_K], x0: usize, k: usize, wv: &[__m512i; MAX_K * MAX_K]) -> __m512i {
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

/// Stride 2: per row of taps, pairs `(kx, kx + 1)` from one zero-extending load of the 32
/// bytes at `2·x0 + kx`.
///
/// # Safety
/// The features; `slots[ky]` is valid for `2·x0 + k + 31` bytes for `ky < k`.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn stride2<const K: usize>(slots: &[*const u8; MAX_K], x0: usize, k: usize, wv: &[__m512i; MAX_K * MAX_K]) -> __m512i {
    let k = if K == 0 { k } else { K };
    let per_row = k.div_ceil(2);
    let mut acc = _mm512_setzero_si512();
    for ky in 0..k {
        for i in 0..per_row {
            // SAFETY: the caller's contract.
            let x = _mm512_cvtepu8_epi16(unsafe { _mm256_loadu_si256(slots[ky].add(2 * x0 + 2 * i).cast()) });
            acc = _mm512_dpbusd_epi32(acc, x, wv[ky * per_row + i]);
        }
    }
    acc
}
