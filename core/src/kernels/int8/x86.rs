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

mod conv3d_vnni;
mod correlation_vnni;
mod depthwise_vnni;
mod requant16;
mod stride1_vnni;
pub(super) use conv3d_vnni::conv3d_vnni;
pub(super) use correlation_vnni::local_unit_step_vnni;
pub(super) use stride1_vnni::conv2d_stride1_vnni;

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
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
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
    // One joint reduction: halves to 256 bits, then the `hadd` tree of the AVX2 dot.
    let h = a.map(|v| _mm256_add_epi32(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64(v, 1)));
    let s = _mm256_hadd_epi32(_mm256_hadd_epi32(h[0], h[1]), _mm256_hadd_epi32(h[2], h[3]));
    let r = _mm_add_epi32(_mm256_castsi256_si128(s), _mm256_extracti128_si256(s, 1));
    let mut out = [0i32; COLS];
    // SAFETY: `out` holds 4 lanes.
    unsafe { _mm_storeu_si128(out.as_mut_ptr().cast(), r) };
    out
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
    fn row(acc: &[i32], out: &mut [i8], bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>, _bound: u64) {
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
    // The row passes for depthwise 3×3 stride 1 too: they vectorise here. At stride 2 the
    // row passes' axpy is strided and scalar; the nine-tap pass is shorter.
    if super::conv2d_direct::depthwise3x3_stride(c) == Some(2) {
        return super::conv2d_direct::depthwise3x3::<Avx2Rows, 2>(c, weights, output);
    }
    super::conv2d_direct::direct_rows::<Avx2Rows>(c, weights, output)
}

/// # Safety
/// The CPU supports AVX2.
#[target_feature(enable = "avx2")]
pub(super) unsafe fn conv3d_direct_avx2(shape: &crate::kernels::Conv3dShape, q: &ConvQuant<'_>, input: &[i8], weights: &[i8], output: &mut [i8]) {
    super::conv3d::direct::<Avx2Rows>(shape, q, input, weights, output)
}

// ------------------------------------------------------------------------ pointwise (VNNI)

/// Input channels (in quads) the pointwise panel holds; wider convs use the AVX2 kernel.
const PW_MAX_QUADS: usize = 64;
/// Pixels per panel: one 512-bit register of 16 i32 lanes.
const PW_PIX: usize = 16;

/// Pointwise (1×1, stride 1) convolution as a GEMM with `vpdpbusd`: for each block of 16
/// pixels the input channels are interleaved once into a panel of quads (lane `t` of quad
/// `q` holds the bytes of channels `4q … 4q+3` at pixel `t`, biased to unsigned), then every
/// output channel is `⌈c_in/4⌉` `vpdpbusd` with its broadcast weight quad (64 MACs each).
/// Missing channels of the last quad have weight 0. Falls back to
/// [`conv2d_direct_avx2`] for non-pointwise shapes and above `4·PW_MAX_QUADS` channels per group.
///
/// # Safety
/// The CPU supports AVX2, AVX-512 F/BW and AVX-512 VNNI.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn conv2d_direct_vnni(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) {
    let (shape, plan, q) = (c.shape, c.plan, c.q);
    let cin = plan.cin_g;
    // SAFETY (depthwise): the features are this function's contract.
    if cin == 1 && unsafe { depthwise_vnni::depthwise_vnni(c, weights, output) } {
        return;
    }
    let quads = cin.div_ceil(4);
    if shape.kernel != 1 || shape.stride != 1 || quads > PW_MAX_QUADS {
        // SAFETY: AVX2 is part of this function's contract.
        return unsafe { conv2d_direct_avx2(c, weights, output) };
    }
    let npix = plan.h_out * plan.w_out;
    if plan.cout_g > PW_MAX_CHANNELS {
        // SAFETY: AVX2 is part of this function's contract.
        return unsafe { conv2d_direct_avx2(c, weights, output) };
    }
    let offset = q.input_zp + VnniDot::BIAS;
    let mut panel = [_mm512_setzero_si512(); PW_MAX_QUADS];
    for g in 0..shape.groups {
        let input = &c.input[g * cin * npix..][..cin * npix];
        let (o_lo, o_hi) = (g * plan.cout_g, (g + 1) * plan.cout_g);
        let mut p0 = 0;
        let pre = PwChannels::new(weights, cin, o_lo, o_hi, offset, q);
        while p0 < npix {
            let n = (npix - p0).min(PW_PIX);
            // The panel: 4 rows of 16 bytes → 16 lanes of 4 bytes.
            for (qd, slot) in panel[..quads].iter_mut().enumerate() {
                // The four channel rows of the quad at pixels p0 … p0 + 15: loaded in place for
                // a full block, else through a zeroed copy (missing channels: weight 0).
                let row = |r: usize| {
                    let ch = 4 * qd + r;
                    if ch >= cin {
                        return _mm_setzero_si128();
                    }
                    let src = &input[ch * npix + p0..][..n];
                    if n == PW_PIX {
                        // SAFETY: 16 bytes inside `src`.
                        unsafe { _mm_loadu_si128(src.as_ptr().cast()) }
                    } else {
                        let mut b = [0i8; PW_PIX];
                        b[..n].copy_from_slice(src);
                        // SAFETY: a 16-byte array.
                        unsafe { _mm_loadu_si128(b.as_ptr().cast()) }
                    }
                };
                let [r0, r1, r2, r3] = [row(0), row(1), row(2), row(3)];
                let flip = _mm_set1_epi8(i8::MIN);
                let (r0, r1, r2, r3) = (_mm_xor_si128(r0, flip), _mm_xor_si128(r1, flip), _mm_xor_si128(r2, flip), _mm_xor_si128(r3, flip));
                let [l0, l1, l2, l3] = interleave_quads([r0, r1, r2, r3]);
                let lo = _mm256_inserti128_si256(_mm256_castsi128_si256(l0), l1, 1);
                let hi = _mm256_inserti128_si256(_mm256_castsi128_si256(l2), l3, 1);
                *slot = _mm512_inserti64x4(_mm512_castsi256_si512(lo), hi, 1);
            }
            let mut o = o_lo;
            while o < o_hi {
                let j0 = o - o_lo;
                if o + 4 <= o_hi {
                    // SAFETY: the features are this function's contract.
                    unsafe { pw_block::<4>(&panel[..quads], weights, cin, o, &pre, j0, q, output, npix, p0, n) };
                    o += 4;
                } else {
                    // SAFETY: as above.
                    unsafe { pw_block::<1>(&panel[..quads], weights, cin, o, &pre, j0, q, output, npix, p0, n) };
                    o += 1;
                }
            }
            p0 += n;
        }
    }
}

/// Four rows of 16 bytes (channels `4q … 4q + 3` at 16 pixels) as 16 lanes of 4 bytes
/// (pixel `t`'s four channels together), in four 16-byte parts of 4 pixels each: the operand
/// layout of `vpdpbusd` with pixels in the lanes.
#[target_feature(enable = "avx2")]
#[inline]
fn interleave_quads(rows: [__m128i; 4]) -> [__m128i; 4] {
    let [r0, r1, r2, r3] = rows;
    let (a_lo, a_hi) = (_mm_unpacklo_epi8(r0, r1), _mm_unpackhi_epi8(r0, r1));
    let (b_lo, b_hi) = (_mm_unpacklo_epi8(r2, r3), _mm_unpackhi_epi8(r2, r3));
    [_mm_unpacklo_epi16(a_lo, b_lo), _mm_unpackhi_epi16(a_lo, b_lo), _mm_unpacklo_epi16(a_hi, b_hi), _mm_unpackhi_epi16(a_hi, b_hi)]
}

/// Output channels per group the pointwise kernel prepares at once.
const PW_MAX_CHANNELS: usize = 256;

/// Per output channel of a group, once: bias with the zero-point correction, multiplier,
/// and the weight quad of the last (partial) input-channel quad, zero-padded.
struct PwChannels {
    bias: [i32; PW_MAX_CHANNELS],
    mult: [QuantMultiplier; PW_MAX_CHANNELS],
    tail: [i32; PW_MAX_CHANNELS],
}

impl PwChannels {
    fn new(weights: &[i8], cin: usize, o_lo: usize, o_hi: usize, offset: i32, q: &ConvQuant<'_>) -> PwChannels {
        let mut p = PwChannels { bias: [0; PW_MAX_CHANNELS], mult: [QuantMultiplier::default(); PW_MAX_CHANNELS], tail: [0; PW_MAX_CHANNELS] };
        let full = cin / 4 * 4;
        for (j, o) in (o_lo..o_hi).enumerate() {
            let w_o = &weights[o * cin..][..cin];
            let wsum = w_o.iter().fold(0i32, |s, &v| s.wrapping_add(v as i32));
            p.bias[j] = q.bias[o].wrapping_sub(offset.wrapping_mul(wsum));
            p.mult[j] = q.multipliers.get(o);
            let mut t = [0u8; 4];
            for (d, &v) in t.iter_mut().zip(&w_o[full..]) {
                *d = v as u8;
            }
            p.tail[j] = i32::from_le_bytes(t);
        }
        p
    }
}

/// `NB` output channels (from `o`, index `j0` in `pre`) × 16 pixels of the pointwise GEMM.
///
/// # Safety
/// The CPU supports AVX2, AVX-512 F/BW and AVX-512 VNNI.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[inline]
#[allow(clippy::too_many_arguments)]
unsafe fn pw_block<const NB: usize>(panel: &[__m512i], weights: &[i8], cin: usize, o: usize, pre: &PwChannels, j0: usize, q: &ConvQuant<'_>, output: &mut [i8], npix: usize, p0: usize, n: usize) {
    let full = cin / 4;
    let mut acc = [_mm512_setzero_si512(); NB];
    for (qd, &xq) in panel[..full].iter().enumerate() {
        for (b, a) in acc.iter_mut().enumerate() {
            let w = &weights[(o + b) * cin + 4 * qd..][..4];
            let wq = i32::from_le_bytes([w[0] as u8, w[1] as u8, w[2] as u8, w[3] as u8]);
            *a = _mm512_dpbusd_epi32(*a, xq, _mm512_set1_epi32(wq));
        }
    }
    if full < panel.len() {
        for (b, a) in acc.iter_mut().enumerate() {
            *a = _mm512_dpbusd_epi32(*a, panel[full], _mm512_set1_epi32(pre.tail[j0 + b]));
        }
    }
    for (b, a) in acc.into_iter().enumerate() {
        let j = j0 + b;
        let p = requant16::Rq16::new(pre.bias[j], pre.mult[j], q.output_zp, q.act_min, q.act_max);
        requant16::store16(requant16::requant16(a, &p), &mut output[(o + b) * npix + p0..][..n], n);
    }
}
