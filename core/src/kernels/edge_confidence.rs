//! Depth-edge confidence: an optional post-pass over the engine's full-resolution disparity
//! that ranks its errors better than the network's uncertainty `U⁽⁴⁾` does
//! (`docs/results/uncertainty_signals.md`: AUSE 0.451 against 0.644 of random on the shared
//! scenes for the int8 default; chosen on procedural pairs). It is an extra output beside the
//! spec's `U⁽⁴⁾`, not a replacement: the engine's outputs are unchanged.
//!
//! Per pixel: `g = |d(x+1, y) − d(x, y)| + |d(x, y+1) − d(x, y)|` (forward differences, 0 past
//! the last column / row), then the maximum of `g` over the 5×5 window around the pixel
//! (clipped at the frame), then a monotone log-scale code in `u8`: `code = v` for `v < 16` and
//! `16·(⌊log₂ v⌋ − 3) + (the 4 bits below v's leading one)` above, with `v` the window maximum
//! in 1/16 px (saturating at 255, a gradient of 2¹⁴ px). Higher means less reliable.
//! Integer-only and caller-owned memory: no scratch (each pixel recomputes the 25 gradients
//! of its window rather than keeping a row buffer).

use super::{Disp, KernelError};

/// Half-width of the max window (5×5).
pub const EDGE_RADIUS: usize = 2;

/// The `u8` code of a gradient of `v` sixteenths of a pixel (monotone non-decreasing).
#[inline]
pub fn edge_code(v: u32) -> u8 {
    if v < 16 {
        return v as u8;
    }
    let e = 31 - v.leading_zeros(); // ≥ 4
    let m = (v >> (e - 4)) & 15;
    let code = 16 * (e - 3) + m;
    code.min(255) as u8
}

/// `|a − b|` of two disparities in 1/16 px, truncated (saturating at 2¹⁵ px).
#[inline(always)]
fn diff16(a: Disp, b: Disp) -> u32 {
    (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs().min(u32::MAX as u64 >> 1) as u32 >> 12
}

/// Forward-difference gradient at `(x, y)` in 1/16 px.
#[inline(always)]
fn gradient(d: &[Disp], w: usize, h: usize, x: usize, y: usize) -> u32 {
    let v = d[y * w + x];
    let dx = if x + 1 < w { diff16(d[y * w + x + 1], v) } else { 0 };
    let dy = if y + 1 < h { diff16(d[(y + 1) * w + x], v) } else { 0 };
    dx.saturating_add(dy)
}

/// Writes the depth-edge confidence code of every pixel of the `width × height` disparity
/// map `disparity` (row-major) into `out` (same length).
pub fn edge_confidence(disparity: &[Disp], width: usize, height: usize, out: &mut [u8]) -> Result<(), KernelError> {
    let n = width.checked_mul(height).ok_or(KernelError::Shape)?;
    if n == 0 {
        return Err(KernelError::Shape);
    }
    if disparity.len() != n {
        return Err(KernelError::Length { arg: "disparity", expected: n, actual: disparity.len() });
    }
    if out.len() != n {
        return Err(KernelError::Length { arg: "out", expected: n, actual: out.len() });
    }
    let (w, h, r) = (width, height, EDGE_RADIUS);
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(r), (x + r).min(w - 1));
            let mut best = 0u32;
            for yy in y0..=y1 {
                for xx in x0..=x1 {
                    best = best.max(gradient(disparity, w, h, xx, yy));
                }
            }
            out[y * w + x] = edge_code(best);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn code_is_continuous_below_32_and_monotone() {
        for v in 0..32u32 {
            assert_eq!(edge_code(v) as u32, v);
        }
        let mut last = 0u8;
        for v in 0..1u32 << 20 {
            let c = edge_code(v);
            assert!(c >= last, "{v}");
            last = c;
        }
        assert_eq!(edge_code(u32::MAX), 255);
    }
}
