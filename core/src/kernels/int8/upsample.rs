//! Bilinear up-sampling by an integer factor `f`, PyTorch `align_corners = False`:
//! `src = (dst + 0.5)/f − 0.5`, clamped at 0, `i1 = min(i0 + 1, n − 1)`.
//!
//! In integers: `num = 2·dst + 1 − f` (clamped at 0), `i0 = num / 2f`, weight of `i1` =
//! `(num mod 2f) / 2f` — exact rationals, so the only rounding is the final division by
//! `(2f)²` (round to nearest, ties away from zero).

use crate::kernels::{check_len, check_zp, dims, Disp, KernelError};
use crate::quant::{round_div_i64, sat_i32};

/// `(i0, i1, w1)` with weights in units of `1/(2f)`.
#[inline(always)]
fn axis(dst: usize, f: usize, n: usize) -> (usize, usize, i64) {
    let num = (2 * dst + 1).saturating_sub(f);
    let i0 = (num / (2 * f)).min(n - 1);
    let i1 = (i0 + 1).min(n - 1);
    (i0, i1, (num % (2 * f)) as i64)
}

/// [`axis`] along a row of `w` source pixels, output columns `0, 1, …`: `(i0, i1, w1)`
/// without a division per pixel — `num = (2·ox + 1) − f`, clamped at 0, rises by 2 per
/// output once positive (from 1 or 2 at the first), so `(i0, rem) = (num / 2f, num mod 2f)`
/// follow it by carry. Endless: the caller zips it with its `f·w` outputs.
#[inline(always)]
fn row_taps(f: usize, w: usize) -> impl Iterator<Item = (usize, usize, i32)> {
    let (mut i0, mut rem) = (0usize, 0usize);
    (0usize..).map(move |ox| {
        rem += (2 * ox + 1).saturating_sub(f).min(2);
        if rem >= 2 * f {
            rem -= 2 * f;
            i0 += 1;
        }
        (i0.min(w - 1), (i0 + 1).min(w - 1), rem as i32)
    })
}

fn validate(c: usize, h: usize, w: usize, factor: usize, src: usize, dst: usize) -> Result<(), KernelError> {
    if factor == 0 || factor > 8 {
        return Err(KernelError::Factor);
    }
    check_len("src", src, dims(&[c, h, w])?)?;
    check_len("dst", dst, dims(&[c, h, w, factor, factor])?)
}

/// Generic body: `blend(v00, v01, v10, v11, wy, wx)` with weights in units of 1/2f.
#[inline(always)]
fn run<T: Copy, U>(c: usize, h: usize, w: usize, f: usize, src: &[T], dst: &mut [U], mut blend: impl FnMut([T; 4], i64, i64) -> U) {
    let (ho, wo) = (h * f, w * f);
    for ch in 0..c {
        let plane = &src[ch * h * w..][..h * w];
        for oy in 0..ho {
            let (y0, y1, wy) = axis(oy, f, h);
            let (r0, r1) = (&plane[y0 * w..][..w], &plane[y1 * w..][..w]);
            let out = &mut dst[(ch * ho + oy) * wo..][..wo];
            for (o, (x0, x1, wx)) in out.iter_mut().zip(row_taps(f, w)) {
                *o = blend([r0[x0], r0[x1], r1[x0], r1[x1]], wy, wx as i64);
            }
        }
    }
}

/// `round(n / d)`, ties away from zero, for `d = 2^sh` or any `d > 0` (`pow2` says which):
/// the magnitude rounded up at the half, the sign put back — [`round_div_i64`]'s value,
/// without its 128-bit division.
#[inline(always)]
fn round_div_u64(n: i64, d: u64, sh: u32, pow2: bool) -> i64 {
    let mag = n.unsigned_abs() + d / 2;
    let q = (if pow2 { mag >> sh } else { mag / d }) as i64;
    if n < 0 {
        -q
    } else {
        q
    }
}

/// The same in 32 bits (`|n| + d/2 < 2^32`).
#[inline(always)]
fn round_div_u32(n: i32, d: u32, sh: u32, pow2: bool) -> i32 {
    let mag = n.unsigned_abs() + d / 2;
    let q = (if pow2 { mag >> sh } else { mag / d }) as i32;
    if n < 0 {
        -q
    } else {
        q
    }
}

/// [`run`] with `axis` evaluated per output pixel: the references' loop.
#[inline(always)]
fn run_reference<T: Copy, U>(c: usize, h: usize, w: usize, f: usize, src: &[T], dst: &mut [U], mut blend: impl FnMut([T; 4], i64, i64) -> U) {
    let (ho, wo) = (h * f, w * f);
    for ch in 0..c {
        let plane = &src[ch * h * w..][..h * w];
        for oy in 0..ho {
            let (y0, y1, wy) = axis(oy, f, h);
            let out = &mut dst[(ch * ho + oy) * wo..][..wo];
            for (ox, o) in out.iter_mut().enumerate() {
                let (x0, x1, wx) = axis(ox, f, w);
                *o = blend([plane[y0 * w + x0], plane[y0 * w + x1], plane[y1 * w + x0], plane[y1 * w + x1]], wy, wx);
            }
        }
    }
}

/// int8 map `[c, h, w]` → `[c, f·h, f·w]`, same quantisation in and out.
///
/// In i32: `|v − zp| ≤ 255` and the weights sum to `(2f)² ≤ 256`, so the blend is below
/// `2^16`; the division by `(2f)²` is a shift for the power-of-two factors.
#[allow(clippy::too_many_arguments)]
pub fn upsample_bilinear(zp: i32, c: usize, h: usize, w: usize, factor: usize, src: &[i8], dst: &mut [i8]) -> Result<(), KernelError> {
    check_zp("zp", zp)?;
    validate(c, h, w, factor, src.len(), dst.len())?;
    let f2 = 2 * factor as i32;
    let d = (f2 * f2) as u32;
    let (sh, pow2) = (d.trailing_zeros(), d.is_power_of_two());
    if separable_int8(zp, c, h, w, factor, src, dst) {
        return Ok(());
    }
    run(c, h, w, factor, src, dst, |v, wy, wx| {
        let (wy, wx) = (wy as i32, wx as i32);
        let [a, b, cc, dd] = v.map(|x| x as i32 - zp);
        let top = a * (f2 - wx) + b * wx;
        let bot = cc * (f2 - wx) + dd * wx;
        let s = top * (f2 - wy) + bot * wy;
        (round_div_u32(s, d, sh, pow2) + zp).clamp(-128, 127) as i8
    });
    Ok(())
}

/// Output columns [`separable_int8`] keeps per cached row (two i32 rows on the stack: 32 KiB
/// on the host, 4 KiB on the MCUs, where a wider map takes the one-pass form).
#[cfg(target_arch = "x86_64")]
const SEPARABLE_MAX_W: usize = 4096;
#[cfg(not(target_arch = "x86_64"))]
const SEPARABLE_MAX_W: usize = 512;

/// [`upsample_bilinear`] in two passes: each source row is blended horizontally once,
/// `a·(2f − wx) + b·wx` into an i32 row ([`row_taps`]), and each
/// output row is the vertical blend of two such rows — the same integer `s` as the one-pass
/// form, rounded the same way (on x86-64 the vertical pass vectorises; on the MCUs the
/// horizontal blend is done once per source row instead of twice per output pixel). `false`
/// (nothing written) for rows wider than the cache.
fn separable_int8(zp: i32, c: usize, h: usize, w: usize, f: usize, src: &[i8], dst: &mut [i8]) -> bool {
    let (ho, wo) = (h * f, w * f);
    if wo > SEPARABLE_MAX_W || h == 0 || w == 0 {
        return false;
    }
    let f2 = 2 * f as i32;
    let d = (f2 * f2) as u32;
    let (sh, pow2) = (d.trailing_zeros(), d.is_power_of_two());
    let mut rows = [[0i32; SEPARABLE_MAX_W]; 2];
    for ch in 0..c {
        let plane = &src[ch * h * w..][..h * w];
        // The source row each slot holds (source row y lives in slot y mod 2).
        let mut cached = [usize::MAX; 2];
        for oy in 0..ho {
            let (y0, y1, wy) = axis(oy, f, h);
            for (slot, y) in [(y0 % 2, y0), (y1 % 2, y1)] {
                if cached[slot] != y {
                    let r = &plane[y * w..][..w];
                    for (v, (x0, x1, wx)) in rows[slot][..wo].iter_mut().zip(row_taps(f, w)) {
                        *v = (r[x0] as i32 - zp) * (f2 - wx) + (r[x1] as i32 - zp) * wx;
                    }
                    cached[slot] = y;
                }
            }
            let (wy, wt) = (wy as i32, f2 - wy as i32);
            let (top, bot) = (&rows[y0 % 2][..wo], &rows[y1 % 2][..wo]);
            let out = &mut dst[(ch * ho + oy) * wo..][..wo];
            for ((o, &t), &b) in out.iter_mut().zip(top).zip(bot) {
                *o = (round_div_u32(t * wt + b * wy, d, sh, pow2) + zp).clamp(-128, 127) as i8;
            }
        }
    }
    true
}

/// Fixed-point disparity map `[h, w]` → `[f·h, f·w]`, multiplied by `gain` before the
/// single rounding (`D_pred = 2·up2(D)` is `gain = 2`; `|gain| ≤ 256`), saturating.
/// The blend is below `2^31·256·256` in magnitude: i64, the division a shift where `(2f)²`
/// is a power of two.
pub fn upsample_bilinear_disp(h: usize, w: usize, factor: usize, gain: i32, src: &[Disp], dst: &mut [Disp]) -> Result<(), KernelError> {
    if !(-256..=256).contains(&gain) {
        return Err(KernelError::Param("gain"));
    }
    validate(1, h, w, factor, src.len(), dst.len())?;
    let f2 = 2 * factor as i64;
    let d = (f2 * f2) as u64;
    let (sh, pow2) = (d.trailing_zeros(), d.is_power_of_two());
    run(1, h, w, factor, src, dst, |v, wy, wx| {
        let [a, b, cc, dd] = v.map(|x| x.to_bits() as i64);
        let top = a * (f2 - wx) + b * wx;
        let bot = cc * (f2 - wx) + dd * wx;
        let s = (top * (f2 - wy) + bot * wy) * gain as i64;
        Disp::from_bits(sat_i32(round_div_u64(s, d, sh, pow2)))
    });
    Ok(())
}

/// The readable reference of [`upsample_bilinear`] (i64 blend, one exact rounded division).
#[allow(clippy::too_many_arguments)]
pub fn upsample_bilinear_reference(zp: i32, c: usize, h: usize, w: usize, factor: usize, src: &[i8], dst: &mut [i8]) -> Result<(), KernelError> {
    check_zp("zp", zp)?;
    validate(c, h, w, factor, src.len(), dst.len())?;
    let f2 = 2 * factor as i64;
    run_reference(c, h, w, factor, src, dst, |v, wy, wx| {
        let [a, b, cc, d] = v.map(|x| x as i64 - zp as i64);
        let top = a * (f2 - wx) + b * wx;
        let bot = cc * (f2 - wx) + d * wx;
        let s = top * (f2 - wy) + bot * wy;
        (round_div_i64(s, f2 * f2) + zp as i64).clamp(-128, 127) as i8
    });
    Ok(())
}

/// The readable reference of [`upsample_bilinear_disp`].
pub fn upsample_bilinear_disp_reference(h: usize, w: usize, factor: usize, gain: i32, src: &[Disp], dst: &mut [Disp]) -> Result<(), KernelError> {
    if !(-256..=256).contains(&gain) {
        return Err(KernelError::Param("gain"));
    }
    validate(1, h, w, factor, src.len(), dst.len())?;
    let f2 = 2 * factor as i64;
    run_reference(1, h, w, factor, src, dst, |v, wy, wx| {
        let [a, b, cc, d] = v.map(|x| x.to_bits() as i64);
        let top = a * (f2 - wx) + b * wx;
        let bot = cc * (f2 - wx) + d * wx;
        let s = (top * (f2 - wy) + bot * wy) * gain as i64;
        Disp::from_bits(sat_i32(round_div_i64(s, f2 * f2)))
    });
    Ok(())
}
