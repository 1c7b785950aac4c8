//! [`super::requant8`] on the 16 lanes of a 512-bit register (AVX-512 F), for one channel's
//! parameters: the same steps, with mask registers in place of the AVX2 blends.

use core::arch::x86_64::*;

use crate::quant::QuantMultiplier;

/// One output channel's requantisation, broadcast to 16 lanes.
#[derive(Clone, Copy)]
pub(in crate::kernels::int8) struct Rq16 {
    bias: __m512i,
    mult: __m512i,
    left: __m512i,
    right: __m512i,
    hi_lim: __m512i,
    lo_lim: __m512i,
    rmask: __m512i,
    rthr: __m512i,
    zp: __m512i,
    lo: __m512i,
    hi: __m512i,
    /// No left shift and a multiplier other than `i32::MIN`: the shift cannot saturate and
    /// the doubling high multiply cannot overflow, so those steps are skipped (same values).
    simple: bool,
}

impl Rq16 {
    /// `bias` already holds the zero-point correction where the caller needs one.
    #[target_feature(enable = "avx512f")]
    pub(in crate::kernels::int8) fn new(bias: i32, m: QuantMultiplier, zp: i32, lo: i8, hi: i8) -> Rq16 {
        let (left, right) = super::shifts(m);
        let rmask = ((1i64 << right) - 1) as i32;
        Rq16 {
            bias: _mm512_set1_epi32(bias),
            mult: _mm512_set1_epi32(m.multiplier),
            left: _mm512_set1_epi32(left),
            right: _mm512_set1_epi32(right),
            hi_lim: _mm512_set1_epi32(i32::MAX >> left),
            lo_lim: _mm512_set1_epi32(i32::MIN >> left),
            rmask: _mm512_set1_epi32(rmask),
            rthr: _mm512_set1_epi32(rmask >> 1),
            zp: _mm512_set1_epi32(zp),
            lo: _mm512_set1_epi32(lo as i32),
            hi: _mm512_set1_epi32(hi as i32),
            simple: left == 0 && m.multiplier != i32::MIN,
        }
    }
}

/// `clamp(MBQM(acc + bias, m) + zp, lo, hi)` on 16 lanes, narrowed to 16 bytes.
#[target_feature(enable = "avx512f")]
#[inline]
pub(in crate::kernels::int8) fn requant16(acc: __m512i, p: &Rq16) -> __m128i {
    let max = _mm512_set1_epi32(i32::MAX);
    let min = _mm512_set1_epi32(i32::MIN);
    let x = _mm512_add_epi32(acc, p.bias);
    // Saturating `x << left`.
    let s = if p.simple {
        x
    } else {
        let s = _mm512_sllv_epi32(x, p.left);
        let s = _mm512_mask_mov_epi32(s, _mm512_cmpgt_epi32_mask(x, p.hi_lim), max);
        _mm512_mask_mov_epi32(s, _mm512_cmpgt_epi32_mask(p.lo_lim, x), min)
    };
    // ⌊(s·m + 2³⁰) / 2³¹⌋: even lanes in the low, odd lanes in the high dword of 64-bit products.
    let nudge = _mm512_set1_epi64(1 << 30);
    let even = _mm512_add_epi64(_mm512_mul_epi32(s, p.mult), nudge);
    let odd = _mm512_add_epi64(_mm512_mul_epi32(_mm512_srli_epi64(s, 32), _mm512_srli_epi64(p.mult, 32)), nudge);
    let mut r = _mm512_mask_blend_epi32(0xaaaa, _mm512_srli_epi64(even, 31), _mm512_slli_epi64(odd, 1));
    if !p.simple {
        // i32::MIN² is the one product that overflows: SaturatingRoundingDoublingHighMul gives MAX.
        let both_min = _mm512_cmpeq_epi32_mask(s, min) & _mm512_cmpeq_epi32_mask(p.mult, min);
        r = _mm512_mask_mov_epi32(r, both_min, max);
    }
    // RoundingDivideByPOT: (r >> e) + (rem > mask/2 + (r < 0)).
    let one = _mm512_set1_epi32(1);
    let rem = _mm512_and_si512(r, p.rmask);
    let thr = _mm512_mask_add_epi32(p.rthr, _mm512_cmplt_epi32_mask(r, _mm512_setzero_si512()), p.rthr, one);
    let sh = _mm512_srav_epi32(r, p.right);
    let q = _mm512_mask_add_epi32(sh, _mm512_cmpgt_epi32_mask(rem, thr), sh, one);
    // `saturating_add(zp)` then clamp: pre-clamping to ±1024 keeps the add exact.
    let q = _mm512_min_epi32(_mm512_max_epi32(q, _mm512_set1_epi32(-1024)), _mm512_set1_epi32(1024));
    let v = _mm512_add_epi32(q, p.zp);
    _mm512_cvtepi32_epi8(_mm512_min_epi32(_mm512_max_epi32(v, p.lo), p.hi))
}

/// Writes the first `n` of the 16 bytes `v` to `out`.
#[target_feature(enable = "avx512f")]
#[inline]
pub(in crate::kernels::int8) fn store16(v: __m128i, out: &mut [i8], n: usize) {
    if n >= 16 && out.len() >= 16 {
        // SAFETY: 16 bytes inside `out`.
        unsafe { _mm_storeu_si128(out.as_mut_ptr().cast(), v) };
    } else {
        let mut b = [0i8; 16];
        // SAFETY: a 16-byte array.
        unsafe { _mm_storeu_si128(b.as_mut_ptr().cast(), v) };
        let n = n.min(out.len());
        out[..n].copy_from_slice(&b[..n]);
    }
}
