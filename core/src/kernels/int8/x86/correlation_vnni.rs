//! The local cost volume (`correlation_local`, one-pixel candidate step, narrow sums with a
//! simple multiplier: the default config's 1/8 and 1/4 UGRSM volumes) with 16 pixels in the
//! lanes of a register.
//!
//! Each row of both feature maps is first turned pixel-major (`[x][channel]`, the right one
//! biased to unsigned). Then for 16 neighbouring pixels at once, per group: the left channel
//! quads are gathered once; for each of the `2r + 2` shared columns (slot `m` is column
//! `top − m`, `top` per lane from its centre) the right quads are gathered (masked: a column
//! outside the row gives 0, as in the portable kernel) and multiplied with `vpdpbusd`;
//! `Σ (l − zp_L)(r − zp_R) = Σ l·(r + 128) − (128 + zp_R)·Σ l − zp_L·(Σ (r + 128) − 128·cg) +
//! cg·zp_L·zp_R`, the sums of `l` and of `r + 128` taken by `vpdpbusd` with ones. The Q16 blend
//! of neighbouring columns (64-bit products in even/odd lanes) and the narrow requantisation
//! are the portable kernel's formulas lane by lane, so every output byte is the same.

use core::arch::x86_64::*;
use core::mem::MaybeUninit;

use super::requant16::store16;
use crate::kernels::int8::correlation::CorrQuant;
use crate::kernels::Disp;
use crate::quant::PreparedMultiplier;

const LANES: usize = 16;
/// Bytes of one pixel-major row of one feature map.
const ROW_BYTES: usize = 64 * 1024;
/// Shared columns per pixel (`2r + 2`, radius ≤ 15).
const MAX_COLS: usize = 32;

/// Runs the unit-step local volume when `cg` is 4 or 8, `c ≤ 64`, the radius ≤ 15, the
/// dot products are narrow with a simple multiplier and the rows fit; `false` (nothing
/// written) otherwise.
///
/// # Safety
/// The CPU supports AVX2, AVX-512 F/BW and AVX-512 VNNI; the call was validated
/// (`correlation_local`: lengths and zero points).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[allow(clippy::too_many_arguments)]
pub(in crate::kernels::int8) unsafe fn local_unit_step_vnni(
    q: &CorrQuant,
    groups: usize,
    cg: usize,
    h: usize,
    w: usize,
    radius: usize,
    left: &[i8],
    right: &[i8],
    center: &[Disp],
    out: &mut [i8],
) -> bool {
    let c = groups * cg;
    let (kn, hw) = (2 * radius + 1, h * w);
    let cols = kn + 1;
    if !(cg == 4 || cg == 8) || c > 64 || cols > MAX_COLS || w * c > ROW_BYTES || w >= 1 << 20 {
        return false;
    }
    if !crate::kernels::int8::correlation::narrow_dots(cg) {
        return false;
    }
    let Some(nm) = PreparedMultiplier::new(q.m).narrow_form() else {
        return false;
    };
    let (mult, round, neg, right_sh) = nm.parts();
    let mut rrow = [MaybeUninit::<u8>::uninit(); ROW_BYTES];
    let mut lrow = [MaybeUninit::<u8>::uninit(); ROW_BYTES];
    let (rrow, lrow) = (rrow.as_mut_ptr().cast::<u8>(), lrow.as_mut_ptr().cast::<u8>());
    let gq = cg / 4;
    let ones = _mm512_set1_epi32(0x0101_0101);
    let c_v = _mm512_set1_epi32(c as i32);
    let w_v = _mm512_set1_epi32(w as i32);
    let k_l = _mm512_set1_epi32(128 + q.zp_r);
    let zl_v = _mm512_set1_epi32(q.zp_l);
    let fold = _mm512_set1_epi32((128 * cg as i32).wrapping_mul(q.zp_l).wrapping_add((cg as i32).wrapping_mul(q.zp_l).wrapping_mul(q.zp_r)));
    let lane_idx = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    let rq = Narrow16 {
        mult: _mm512_set1_epi32(mult),
        round: _mm512_set1_epi32(round),
        neg: _mm512_set1_epi32(neg),
        right: _mm512_set1_epi32(right_sh as i32),
        zp: _mm512_set1_epi32(q.zp_out),
    };
    for y in 0..h {
        for x in 0..w {
            for ch in 0..c {
                // SAFETY: x·c + ch < w·c ≤ ROW_BYTES.
                unsafe {
                    *rrow.add(x * c + ch) = (right[ch * hw + y * w + x] as u8) ^ 0x80;
                    *lrow.add(x * c + ch) = left[ch * hw + y * w + x] as u8;
                }
            }
        }
        for x0 in (0..w).step_by(LANES) {
            let n = (w - x0).min(LANES);
            let live: __mmask16 = if n == LANES { 0xffff } else { (1u16 << n) - 1 };
            let (mut top, mut wt) = ([0i32; LANES], [0i32; LANES]);
            for j in 0..n {
                let dc = center[y * w + x0 + j].to_bits() as i64;
                let pos = (((x0 + j) as i64) << 16) - dc + ((radius as i64) << 16);
                // Slot m is column top − m; clamped far outside the row keeps every slot's
                // validity and the index arithmetic in i32.
                top[j] = ((pos >> 16) + 1).clamp(-(1 << 24), 1 << 24) as i32;
                wt[j] = (pos & 0xffff) as i32;
            }
            // SAFETY: 16-lane loads of two 16-element arrays.
            let (top, wt) = unsafe { (_mm512_loadu_si512(top.as_ptr().cast()), _mm512_loadu_si512(wt.as_ptr().cast())) };
            let lidx = _mm512_mullo_epi32(_mm512_add_epi32(lane_idx, _mm512_set1_epi32(x0 as i32)), c_v);
            for g in 0..groups {
                let mut lq = [_mm512_setzero_si512(); 2];
                let mut sl = _mm512_setzero_si512();
                for (qq, l) in lq.iter_mut().enumerate().take(gq) {
                    let off = _mm512_add_epi32(lidx, _mm512_set1_epi32((g * cg + 4 * qq) as i32));
                    // SAFETY: live lanes read (x0 + j)·c + g·cg + 4qq … + 3 < w·c of the left row.
                    *l = unsafe { _mm512_mask_i32gather_epi32::<1>(_mm512_setzero_si512(), live, off, lrow.cast_const().cast()) };
                    sl = _mm512_dpbusd_epi32(sl, ones, *l);
                }
                let mut d = [_mm512_setzero_si512(); MAX_COLS];
                for (m, dm) in d.iter_mut().enumerate().take(cols) {
                    let col = _mm512_sub_epi32(top, _mm512_set1_epi32(m as i32));
                    let valid = live & _mm512_cmpge_epi32_mask(col, _mm512_setzero_si512()) & _mm512_cmplt_epi32_mask(col, w_v);
                    let base = _mm512_add_epi32(_mm512_mullo_epi32(col, c_v), _mm512_set1_epi32((g * cg) as i32));
                    let (mut raw, mut srb) = (_mm512_setzero_si512(), _mm512_setzero_si512());
                    for (qq, &l) in lq.iter().enumerate().take(gq) {
                        let off = _mm512_add_epi32(base, _mm512_set1_epi32(4 * qq as i32));
                        // SAFETY: valid lanes have 0 ≤ col < w: bytes inside the right row.
                        let r = unsafe { _mm512_mask_i32gather_epi32::<1>(_mm512_setzero_si512(), valid, off, rrow.cast_const().cast()) };
                        raw = _mm512_dpbusd_epi32(raw, r, l);
                        srb = _mm512_dpbusd_epi32(srb, r, ones);
                    }
                    let t = _mm512_sub_epi32(_mm512_sub_epi32(raw, _mm512_mullo_epi32(k_l, sl)), _mm512_mullo_epi32(zl_v, srb));
                    *dm = _mm512_maskz_mov_epi32(valid, _mm512_add_epi32(t, fold));
                }
                for k in 0..kn {
                    let acc = blend_q16(d[k + 1], d[k], wt);
                    let o = &mut out[(g * kn + k) * hw + y * w + x0..][..n];
                    store16(narrow_requant(acc, &rq), o, n);
                }
            }
        }
    }
    true
}

/// The narrow requantisation's constants ([`crate::quant::NarrowMultiplier`]) and the output
/// zero point, broadcast.
struct Narrow16 {
    mult: __m512i,
    round: __m512i,
    neg: __m512i,
    right: __m512i,
    zp: __m512i,
}

/// Lane-wise `blend_q16::<true>(a0, a1, w)`: `v = a0·2^16 + w·(a1 − a0)` in 64 bits (even and
/// odd lanes apart), `(v + 2^15 + [v < 0]·(−1)) >> 16`.
#[target_feature(enable = "avx512f")]
#[inline]
fn blend_q16(a0: __m512i, a1: __m512i, w: __m512i) -> __m512i {
    let diff = _mm512_sub_epi32(a1, a0);
    let half = _mm512_set1_epi64(1 << 15);
    let round = |v: __m512i| _mm512_srai_epi64::<16>(_mm512_add_epi64(_mm512_add_epi64(v, half), _mm512_srai_epi64::<63>(v)));
    // Even lanes: the low dwords, sign-extended.
    let a0e = _mm512_slli_epi64::<16>(_mm512_srai_epi64::<32>(_mm512_slli_epi64::<32>(a0)));
    let even = round(_mm512_add_epi64(a0e, _mm512_mul_epi32(w, diff)));
    // Odd lanes: the high dwords.
    let a0o = _mm512_slli_epi64::<16>(_mm512_srai_epi64::<32>(a0));
    let odd = round(_mm512_add_epi64(a0o, _mm512_mul_epi32(_mm512_srli_epi64::<32>(w), _mm512_srli_epi64::<32>(diff))));
    _mm512_mask_blend_epi32(0xaaaa, even, _mm512_slli_epi64::<32>(odd))
}

/// Lane-wise `(NarrowMultiplier::apply(acc) + zp).clamp(-128, 127)`, narrowed to bytes.
#[target_feature(enable = "avx512f")]
#[inline]
fn narrow_requant(acc: __m512i, p: &Narrow16) -> __m128i {
    let x2 = _mm512_slli_epi32::<1>(acc);
    let nudge = _mm512_set1_epi64(1 << 31);
    // rounded_high_mul(x2, m) = (x2·m + 2^31) >> 32, even and odd lanes apart.
    let even = _mm512_srai_epi64::<32>(_mm512_add_epi64(_mm512_mul_epi32(x2, p.mult), nudge));
    let odd = _mm512_srai_epi64::<32>(_mm512_add_epi64(_mm512_mul_epi32(_mm512_srli_epi64::<32>(x2), p.mult), nudge));
    let hm = _mm512_mask_blend_epi32(0xaaaa, even, _mm512_slli_epi64::<32>(odd));
    let v = _mm512_add_epi32(_mm512_add_epi32(hm, p.round), _mm512_and_si512(_mm512_srai_epi32::<31>(hm), p.neg));
    let r = _mm512_add_epi32(_mm512_srav_epi32(v, p.right), p.zp);
    _mm512_cvtepi32_epi8(_mm512_min_epi32(_mm512_max_epi32(r, _mm512_set1_epi32(-128)), _mm512_set1_epi32(127)))
}
