//! x86-64 variants of the hot int8 kernels (AVX2; AVX-512 VNNI for the dot product).
//!
//! Selected at run time through [`crate::kernels::simd`]; each public-in-crate function is
//! `unsafe` with the contract "the CPU supports the named features". Everything is
//! bit-exact with the portable kernels because
//! - the accumulation is i32 with wrapping adds (any order gives the same value mod 2³²),
//!   and no partial sum saturates: `vpmaddwd` adds two products of at most 128·255 each,
//!   `vpdpbusd` four of at most 255·128 each, far from i32 overflow;
//! - the zero point is folded out of the dot product: `Σ w(x − zp) = Σ w·x − zp·Σ w`
//!   (VNNI multiplies unsigned bytes, so its columns hold `x + 128` and the correction is
//!   `(zp + 128)·Σ w`), the correction is merged into the bias once per output channel;
//! - [`requant8`] is the lane-wise transcription of `quant::multiply_by_quantized_multiplier`
//!   (saturating left shift, `SaturatingRoundingDoublingHighMul` as `⌊(a·b + 2³⁰)/2³¹⌋`
//!   with the `i32::MIN²` saturation, `RoundingDivideByPOT`), then the zero point and clamp.

use core::arch::x86_64::*;

use super::conv::{Conv2d, ConvQuant};
use super::conv2d_im2col::{fill, COLS};
use crate::quant::QuantMultiplier;

/// Per-lane requantisation parameters (8 lanes).
#[derive(Clone, Copy)]
struct Rq8 {
    bias: __m256i,
    mult: __m256i,
    left: __m256i,
    right: __m256i,
    /// `i32::MAX >> left`, `i32::MIN >> left`: the saturation limits of the left shift.
    hi_lim: __m256i,
    lo_lim: __m256i,
    /// `2^right − 1` and its half (the rounding threshold for non-negative values).
    rmask: __m256i,
    rthr: __m256i,
    zp: __m256i,
    lo: __m256i,
    hi: __m256i,
}

/// `(left, right)` shifts of `multiply_by_quantized_multiplier`.
#[inline(always)]
fn shifts(m: QuantMultiplier) -> (i32, i32) {
    if m.shift > 0 {
        (m.shift.min(31), 0)
    } else {
        (0, -(m.shift.max(-31)))
    }
}

impl Rq8 {
    /// Lanes 0–3 from channel `a`, lanes 4–7 from channel `b` (`bias` already includes the
    /// zero-point correction where the caller needs one).
    #[target_feature(enable = "avx2")]
    fn pair(a: (i32, QuantMultiplier), b: (i32, QuantMultiplier), zp: i32, lo: i8, hi: i8) -> Rq8 {
        let (la, ra) = shifts(a.1);
        let (lb, rb) = shifts(b.1);
        let two = |x: i32, y: i32| _mm256_setr_epi32(x, x, x, x, y, y, y, y);
        let left = two(la, lb);
        let right = two(ra, rb);
        let rmask = _mm256_sub_epi32(_mm256_sllv_epi32(_mm256_set1_epi32(1), right), _mm256_set1_epi32(1));
        Rq8 {
            bias: two(a.0, b.0),
            mult: two(a.1.multiplier, b.1.multiplier),
            left,
            right,
            hi_lim: _mm256_srav_epi32(_mm256_set1_epi32(i32::MAX), left),
            lo_lim: _mm256_srav_epi32(_mm256_set1_epi32(i32::MIN), left),
            rmask,
            rthr: _mm256_srli_epi32(rmask, 1),
            zp: _mm256_set1_epi32(zp),
            lo: _mm256_set1_epi32(lo as i32),
            hi: _mm256_set1_epi32(hi as i32),
        }
    }

    #[target_feature(enable = "avx2")]
    fn uniform(bias: i32, m: QuantMultiplier, zp: i32, lo: i8, hi: i8) -> Rq8 {
        Rq8::pair((bias, m), (bias, m), zp, lo, hi)
    }
}

/// `clamp(MBQM(acc + bias, m) + zp, lo, hi)` on 8 lanes (results in i32 lanes).
#[target_feature(enable = "avx2")]
#[inline]
fn requant8(acc: __m256i, p: &Rq8) -> __m256i {
    let max = _mm256_set1_epi32(i32::MAX);
    let min = _mm256_set1_epi32(i32::MIN);
    let x = _mm256_add_epi32(acc, p.bias);
    // Saturating `x << left`.
    let mut s = _mm256_sllv_epi32(x, p.left);
    s = _mm256_blendv_epi8(s, max, _mm256_cmpgt_epi32(x, p.hi_lim));
    s = _mm256_blendv_epi8(s, min, _mm256_cmpgt_epi32(p.lo_lim, x));
    // ⌊(s·m + 2³⁰) / 2³¹⌋: even lanes in the low, odd lanes in the high dword of 64-bit products.
    let nudge = _mm256_set1_epi64x(1 << 30);
    let even = _mm256_add_epi64(_mm256_mul_epi32(s, p.mult), nudge);
    let odd = _mm256_add_epi64(_mm256_mul_epi32(_mm256_srli_epi64(s, 32), _mm256_srli_epi64(p.mult, 32)), nudge);
    let mut r = _mm256_blend_epi32(_mm256_srli_epi64(even, 31), _mm256_slli_epi64(odd, 1), 0b1010_1010);
    let both_min = _mm256_and_si256(_mm256_cmpeq_epi32(s, min), _mm256_cmpeq_epi32(p.mult, min));
    r = _mm256_blendv_epi8(r, max, both_min);
    // RoundingDivideByPOT: (r >> e) + (rem > mask/2 + (r < 0)).
    let rem = _mm256_and_si256(r, p.rmask);
    let thr = _mm256_sub_epi32(p.rthr, _mm256_cmpgt_epi32(_mm256_setzero_si256(), r));
    let q = _mm256_sub_epi32(_mm256_srav_epi32(r, p.right), _mm256_cmpgt_epi32(rem, thr));
    // `saturating_add(zp)` then clamp: pre-clamping to ±1024 keeps the add exact.
    let q = _mm256_min_epi32(_mm256_max_epi32(q, _mm256_set1_epi32(-1024)), _mm256_set1_epi32(1024));
    let v = _mm256_add_epi32(q, p.zp);
    _mm256_min_epi32(_mm256_max_epi32(v, p.lo), p.hi)
}

/// The low bytes of the 8 i32 lanes (each already in `[-128, 127]`): lanes 0–3, 4–7.
#[target_feature(enable = "avx2")]
#[inline]
fn pack8(v: __m256i) -> [[u8; 4]; 2] {
    let p16 = _mm256_packs_epi32(v, v);
    let p8 = _mm256_packs_epi16(p16, p16);
    let lo = _mm_cvtsi128_si32(_mm256_castsi256_si128(p8)) as u32;
    let hi = _mm_cvtsi128_si32(_mm256_extracti128_si256(p8, 1)) as u32;
    [lo.to_le_bytes(), hi.to_le_bytes()]
}

/// Requantises a row of accumulators of one output channel into `out`.
#[target_feature(enable = "avx2")]
#[inline]
fn requant_row(acc: &[i32], out: &mut [i8], p: &Rq8) {
    let n = acc.len().min(out.len());
    let mut i = 0;
    while i + 8 <= n {
        // SAFETY: `i + 8 <= n <= acc.len()`; unaligned load.
        let a = unsafe { _mm256_loadu_si256(acc.as_ptr().add(i).cast()) };
        let [lo, hi] = pack8(requant8(a, p));
        for (d, s) in out[i..i + 8].iter_mut().zip(lo.iter().chain(&hi)) {
            *d = *s as i8;
        }
        i += 8;
    }
    if i < n {
        let mut tail = [0i32; 8];
        tail[..n - i].copy_from_slice(&acc[i..n]);
        // SAFETY: `tail` has 8 lanes.
        let a = unsafe { _mm256_loadu_si256(tail.as_ptr().cast()) };
        let [lo, hi] = pack8(requant8(a, p));
        for (d, s) in out[i..n].iter_mut().zip(lo.iter().chain(&hi)) {
            *d = *s as i8;
        }
    }
}

// ------------------------------------------------------------------------ im2col dot products

/// The four dot products `Σ w[i]·col_j[i]` of one weight row with the [`COLS`] columns
/// stored back to back in `cols` (`fan` bytes each), raw (no zero point).
trait Dot4 {
    /// Added to every column byte by [`Dot4::prepare`] (VNNI needs unsigned bytes).
    const BIAS: i32;
    /// Turns gathered columns into the operand format of [`Dot4::dot4`].
    fn prepare(cols: &mut [i8]);
    /// # Safety
    /// The CPU supports the variant's features; `w.len() == fan`, `cols.len() == COLS·fan`.
    unsafe fn dot4(w: &[i8], cols: &[i8], fan: usize) -> [i32; COLS];
}

struct Avx2Dot;

impl Dot4 for Avx2Dot {
    const BIAS: i32 = 0;
    #[inline(always)]
    fn prepare(_: &mut [i8]) {}
    #[inline(always)]
    unsafe fn dot4(w: &[i8], cols: &[i8], fan: usize) -> [i32; COLS] {
        // SAFETY: forwarded contract.
        unsafe { dot4_avx2(w, cols, fan) }
    }
}

/// `vpmovsxbw` both operands to 16 × i16, `vpmaddwd` into 8 × i32, per 16 bytes.
#[target_feature(enable = "avx2")]
#[inline]
fn dot4_avx2(w: &[i8], cols: &[i8], fan: usize) -> [i32; COLS] {
    let (w, cols) = (&w[..fan], &cols[..COLS * fan]);
    let c = [&cols[..fan], &cols[fan..2 * fan], &cols[2 * fan..3 * fan], &cols[3 * fan..]];
    let mut a = [_mm256_setzero_si256(); COLS];
    let mut i = 0;
    // SAFETY (all loads): `i + 16 <= fan` (resp. `i + 8`) and every slice has `fan` bytes.
    while i + 16 <= fan {
        let wv = _mm256_cvtepi8_epi16(unsafe { _mm_loadu_si128(w.as_ptr().add(i).cast()) });
        for j in 0..COLS {
            let xv = _mm256_cvtepi8_epi16(unsafe { _mm_loadu_si128(c[j].as_ptr().add(i).cast()) });
            a[j] = _mm256_add_epi32(a[j], _mm256_madd_epi16(wv, xv));
        }
        i += 16;
    }
    let s01 = _mm256_hadd_epi32(a[0], a[1]);
    let s23 = _mm256_hadd_epi32(a[2], a[3]);
    let s = _mm256_hadd_epi32(s01, s23);
    let mut r = _mm_add_epi32(_mm256_castsi256_si128(s), _mm256_extracti128_si256(s, 1));
    if i + 8 <= fan {
        let wv = _mm_cvtepi8_epi16(unsafe { _mm_loadl_epi64(w.as_ptr().add(i).cast()) });
        let mut b = [_mm_setzero_si128(); COLS];
        for j in 0..COLS {
            let xv = _mm_cvtepi8_epi16(unsafe { _mm_loadl_epi64(c[j].as_ptr().add(i).cast()) });
            b[j] = _mm_madd_epi16(wv, xv);
        }
        let t = _mm_hadd_epi32(_mm_hadd_epi32(b[0], b[1]), _mm_hadd_epi32(b[2], b[3]));
        r = _mm_add_epi32(r, t);
        i += 8;
    }
    let mut out = [0i32; COLS];
    // SAFETY: `out` holds 4 lanes.
    unsafe { _mm_storeu_si128(out.as_mut_ptr().cast(), r) };
    for k in i..fan {
        let wk = w[k] as i32;
        for j in 0..COLS {
            out[j] = out[j].wrapping_add(wk * c[j][k] as i32);
        }
    }
    out
}

struct VnniDot;

impl Dot4 for VnniDot {
    const BIAS: i32 = 128;
    #[inline(always)]
    fn prepare(cols: &mut [i8]) {
        for b in cols {
            *b ^= i8::MIN;
        }
    }
    #[inline(always)]
    unsafe fn dot4(w: &[i8], cols: &[i8], fan: usize) -> [i32; COLS] {
        // SAFETY: forwarded contract.
        unsafe { dot4_vnni(w, cols, fan) }
    }
}

/// `vpdpbusd` (unsigned column bytes × signed weights, 4 products per i32 lane), 64 bytes
/// per step; the tail is a masked load (masked-off bytes read as 0 and never fault).
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
#[inline]
fn dot4_vnni(w: &[i8], cols: &[i8], fan: usize) -> [i32; COLS] {
    let (w, cols) = (&w[..fan], &cols[..COLS * fan]);
    let c = [&cols[..fan], &cols[fan..2 * fan], &cols[2 * fan..3 * fan], &cols[3 * fan..]];
    let mut a = [_mm512_setzero_si512(); COLS];
    let mut i = 0;
    // SAFETY (all loads): full loads have `i + 64 <= fan`; the masked load touches only
    // the `fan − i` bytes that exist.
    while i + 64 <= fan {
        let wv = unsafe { _mm512_loadu_si512(w.as_ptr().add(i).cast()) };
        for j in 0..COLS {
            let xv = unsafe { _mm512_loadu_si512(c[j].as_ptr().add(i).cast()) };
            a[j] = _mm512_dpbusd_epi32(a[j], xv, wv);
        }
        i += 64;
    }
    if i < fan {
        let k: __mmask64 = (1u64 << (fan - i)) - 1;
        let wv = unsafe { _mm512_maskz_loadu_epi8(k, w.as_ptr().add(i)) };
        for j in 0..COLS {
            let xv = unsafe { _mm512_maskz_loadu_epi8(k, c[j].as_ptr().add(i)) };
            a[j] = _mm512_dpbusd_epi32(a[j], xv, wv);
        }
    }
    [_mm512_reduce_add_epi32(a[0]), _mm512_reduce_add_epi32(a[1]), _mm512_reduce_add_epi32(a[2]), _mm512_reduce_add_epi32(a[3])]
}

/// Output channels whose corrected bias and multiplier are prepared at once.
const CHUNK: usize = 256;

/// im2col + dot product with a vector dot and 8-lane requantisation (two channels × four
/// pixels per [`requant8`]). `cols` holds `COLS · fan_in` bytes.
///
/// # Safety
/// The CPU supports AVX2 and the features of `D`.
#[inline(always)]
unsafe fn im2col<D: Dot4>(c: &Conv2d<'_>, weights: &[i8], cols: &mut [i8], output: &mut [i8]) {
    let (shape, plan, q) = (c.shape, c.plan, c.q);
    let fan = plan.fan_in;
    let cols = &mut cols[..COLS * fan];
    let npix = plan.h_out * plan.w_out;
    let offset = q.input_zp + D::BIAS;
    let mut bias = [0i32; CHUNK];
    let mut mult = [QuantMultiplier::default(); CHUNK];
    for g in 0..shape.groups {
        let mut o0 = g * plan.cout_g;
        let o_end = (g + 1) * plan.cout_g;
        while o0 < o_end {
            let nch = (o_end - o0).min(CHUNK);
            // Per channel once: bias − offset·Σw (the zero point folded out of the dot).
            for (j, (b, m)) in bias[..nch].iter_mut().zip(&mut mult[..nch]).enumerate() {
                let o = o0 + j;
                let wsum = weights[o * fan..][..fan].iter().fold(0i32, |s, &v| s.wrapping_add(v as i32));
                *b = q.bias[o].wrapping_sub(offset.wrapping_mul(wsum));
                *m = q.multipliers.get(o);
            }
            let mut p0 = 0;
            while p0 < npix {
                let n = (npix - p0).min(COLS);
                for (j, col) in cols.chunks_exact_mut(fan).take(n).enumerate() {
                    let p = p0 + j;
                    fill(col, c, g, p / plan.w_out, p % plan.w_out);
                }
                D::prepare(&mut cols[..n * fan]);
                let mut j = 0;
                while j < nch {
                    let j1 = (j + 1).min(nch - 1);
                    let (oa, ob) = (o0 + j, o0 + j1);
                    // SAFETY: the caller's contract; slices of `fan` and `COLS·fan` bytes.
                    let da = unsafe { D::dot4(&weights[oa * fan..][..fan], cols, fan) };
                    let db = unsafe { D::dot4(&weights[ob * fan..][..fan], cols, fan) };
                    // SAFETY: AVX2 is part of the caller's contract.
                    let [ra, rb] = unsafe {
                        let p = Rq8::pair((bias[j], mult[j]), (bias[j1], mult[j1]), q.output_zp, q.act_min, q.act_max);
                        let acc = _mm256_setr_epi32(da[0], da[1], da[2], da[3], db[0], db[1], db[2], db[3]);
                        pack8(requant8(acc, &p))
                    };
                    for (d, &s) in output[oa * npix + p0..][..n].iter_mut().zip(&ra) {
                        *d = s as i8;
                    }
                    if j1 != j {
                        for (d, &s) in output[ob * npix + p0..][..n].iter_mut().zip(&rb) {
                            *d = s as i8;
                        }
                    }
                    j += 2;
                }
                p0 += n;
            }
            o0 += nch;
        }
    }
}

/// # Safety
/// The CPU supports AVX2.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn conv2d_im2col_avx2(c: &Conv2d<'_>, weights: &[i8], cols: &mut [i8], output: &mut [i8]) {
    // SAFETY: AVX2 is this function's contract.
    unsafe { im2col::<Avx2Dot>(c, weights, cols, output) }
}

/// # Safety
/// The CPU supports AVX2, AVX-512 F/BW and AVX-512 VNNI.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn conv2d_im2col_vnni(c: &Conv2d<'_>, weights: &[i8], cols: &mut [i8], output: &mut [i8]) {
    // SAFETY: the features are this function's contract.
    unsafe { im2col::<VnniDot>(c, weights, cols, output) }
}

// ------------------------------------------------------------------------ row requantisation

/// The portable row-vectorised kernels (`conv2d_direct`, `conv3d_direct`) compiled with
/// AVX2 (their axpy loops vectorise to 256-bit `vpmullw` / `vpmovsxwd` / `vpaddd`) and the
/// 8-lane requantisation.
pub(super) struct Avx2Rows;

impl super::conv2d_direct::RowRequant for Avx2Rows {
    #[inline(always)]
    fn row(acc: &[i32], out: &mut [i8], bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>) {
        // SAFETY: `Avx2Rows` is only instantiated inside the `#[target_feature(enable =
        // "avx2")]` functions below, whose contract is that the CPU supports AVX2.
        unsafe {
            let p = Rq8::uniform(bias, m, q.output_zp, q.act_min, q.act_max);
            requant_row(acc, out, &p)
        }
    }
}

/// # Safety
/// The CPU supports AVX2.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn conv2d_direct_avx2(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) {
    super::conv2d_direct::direct::<Avx2Rows>(c, weights, output)
}

/// # Safety
/// The CPU supports AVX2.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn conv3d_direct_avx2(shape: &crate::kernels::Conv3dShape, q: &ConvQuant<'_>, input: &[i8], weights: &[i8], output: &mut [i8]) {
    super::conv3d::direct::<Avx2Rows>(shape, q, input, weights, output)
}
