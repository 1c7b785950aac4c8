//! Bilinear up-sampling (align_corners = False) and the horizontal warp on f16 maps; the
//! disparity variants work on f32 maps.

use super::{f16, taps_f32};
use crate::kernels::{check_len, dims, KernelError};

#[inline(always)]
fn axis(dst: usize, f: usize, n: usize) -> (usize, usize, f32) {
    let src = ((dst as f32 + 0.5) / f as f32 - 0.5).max(0.0);
    let i0 = (src as usize).min(n - 1);
    let i1 = (i0 + 1).min(n - 1);
    (i0, i1, src - i0 as f32)
}

#[allow(clippy::too_many_arguments)]
fn run<T: Copy, U>(c: usize, h: usize, w: usize, f: usize, src: &[T], dst: &mut [U], get: impl Fn(T) -> f32, put: impl Fn(f32) -> U) -> Result<(), KernelError> {
    if f == 0 || f > 8 {
        return Err(KernelError::Factor);
    }
    check_len("src", src.len(), dims(&[c, h, w])?)?;
    check_len("dst", dst.len(), dims(&[c, h, w, f, f])?)?;
    let (ho, wo) = (h * f, w * f);
    for ch in 0..c {
        let pl = &src[ch * h * w..][..h * w];
        for oy in 0..ho {
            let (y0, y1, ly) = axis(oy, f, h);
            for ox in 0..wo {
                let (x0, x1, lx) = axis(ox, f, w);
                let top = get(pl[y0 * w + x0]) * (1.0 - lx) + get(pl[y0 * w + x1]) * lx;
                let bot = get(pl[y1 * w + x0]) * (1.0 - lx) + get(pl[y1 * w + x1]) * lx;
                dst[(ch * ho + oy) * wo + ox] = put(top * (1.0 - ly) + bot * ly);
            }
        }
    }
    Ok(())
}

/// f16 map `[c, h, w]` → `[c, f·h, f·w]`.
pub fn upsample_bilinear(c: usize, h: usize, w: usize, factor: usize, src: &[f16], dst: &mut [f16]) -> Result<(), KernelError> {
    run(c, h, w, factor, src, dst, |v| v.to_f32(), f16::from_f32)
}

/// f32 disparity `[h, w]` → `gain · up_f` `[f·h, f·w]`.
pub fn upsample_bilinear_disp(h: usize, w: usize, factor: usize, gain: f32, src: &[f32], dst: &mut [f32]) -> Result<(), KernelError> {
    run(1, h, w, factor, src, dst, |v| v, |v| v * gain)
}

/// `dst[c,y,x] = samp(src[c,y,·], x − disp[y,x])`, taps outside the row are 0.
pub fn warp_horizontal(c: usize, h: usize, w: usize, src: &[f16], disp: &[f32], dst: &mut [f16]) -> Result<(), KernelError> {
    let n = dims(&[c, h, w])?;
    check_len("src", src.len(), n)?;
    check_len("dst", dst.len(), n)?;
    check_len("disp", disp.len(), h * w)?;
    for y in 0..h {
        for x in 0..w {
            let (i0, i1, w1) = taps_f32(x as f32 - disp[y * w + x], w);
            for ch in 0..c {
                let row = &src[(ch * h + y) * w..][..w];
                let v0 = i0.map_or(0.0, |i| row[i].to_f32());
                let v1 = i1.map_or(0.0, |i| row[i].to_f32());
                dst[(ch * h + y) * w + x] = f16::from_f32((1.0 - w1) * v0 + w1 * v1);
            }
        }
    }
    Ok(())
}
