//! Horizontal warp `W(F, D)[c, y, x] = samp(F[c, y, ·], x − D[y, x])` in int8: linear
//! interpolation with the Q16 fraction of the `I16F16` position, taps outside the row are
//! real 0 (`zp`); output has the quantisation of the input.

use super::sample::taps;
use crate::kernels::{check_len, check_zp, dims, Disp, KernelError};
use crate::quant::round_shr_i64;

/// `src` `[c, h, w]`, `disp` `[h, w]` → `dst` `[c, h, w]`.
///
/// The blend in i32 (`|v − zp| ≤ 255`: `v0·2^16 + w·(v1 − v0)` is below `2^25`), rounded
/// half away from zero as the floor shift of `v + 2^15 − [v < 0]`: the value of
/// [`warp_horizontal_reference`].
pub fn warp_horizontal(zp: i32, c: usize, h: usize, w: usize, src: &[i8], disp: &[Disp], dst: &mut [i8]) -> Result<(), KernelError> {
    check_zp("zp", zp)?;
    let n = dims(&[c, h, w])?;
    check_len("src", src.len(), n)?;
    check_len("dst", dst.len(), n)?;
    check_len("disp", disp.len(), h * w)?;
    for y in 0..h {
        for x in 0..w {
            let t = taps(((x as i64) << 16) - disp[y * w + x].to_bits() as i64, w);
            let w1 = t.w1 as i32;
            for ch in 0..c {
                let row = &src[(ch * h + y) * w..][..w];
                let v0 = t.i0.map_or(0, |i| row[i] as i32 - zp);
                let v1 = t.i1.map_or(0, |i| row[i] as i32 - zp);
                let v = (v0 << 16) + w1 * (v1 - v0);
                let r = (v + (1 << 15) + (v >> 31)) >> 16;
                dst[(ch * h + y) * w + x] = (r + zp).clamp(-128, 127) as i8;
            }
        }
    }
    Ok(())
}

/// The readable reference of [`warp_horizontal`] (the blend in i64, one rounding).
pub fn warp_horizontal_reference(zp: i32, c: usize, h: usize, w: usize, src: &[i8], disp: &[Disp], dst: &mut [i8]) -> Result<(), KernelError> {
    check_zp("zp", zp)?;
    let n = dims(&[c, h, w])?;
    check_len("src", src.len(), n)?;
    check_len("dst", dst.len(), n)?;
    check_len("disp", disp.len(), h * w)?;
    let zp64 = zp as i64;
    for y in 0..h {
        for x in 0..w {
            let t = taps(((x as i64) << 16) - disp[y * w + x].to_bits() as i64, w);
            for ch in 0..c {
                let row = &src[(ch * h + y) * w..][..w];
                let v0 = t.i0.map_or(0, |i| row[i] as i64 - zp64);
                let v1 = t.i1.map_or(0, |i| row[i] as i64 - zp64);
                let v = round_shr_i64((65536 - t.w1) * v0 + t.w1 * v1, 16) + zp64;
                dst[(ch * h + y) * w + x] = v.clamp(-128, 127) as i8;
            }
        }
    }
    Ok(())
}
