//! DEM expansion on f32 disparity and f32 slants.

use crate::kernels::{check_len, dims, KernelError};

/// `out(4X+i, 4Y+j) = 4·D + (i − 1.5)·sx + (j − 1.5)·sy`; `[h, w]` → `[4h, 4w]`.
pub fn dem_expand(h: usize, w: usize, disp: &[f32], sx: &[f32], sy: &[f32], out: &mut [f32]) -> Result<(), KernelError> {
    let n = dims(&[h, w])?;
    check_len("disp", disp.len(), n)?;
    check_len("sx", sx.len(), n)?;
    check_len("sy", sy.len(), n)?;
    check_len("out", out.len(), dims(&[h, w, 16])?)?;
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            for j in 0..4 {
                for i in 0..4 {
                    out[(4 * y + j) * 4 * w + 4 * x + i] =
                        4.0 * disp[p] + (i as f32 - 1.5) * sx[p] + (j as f32 - 1.5) * sy[p];
                }
            }
        }
    }
    Ok(())
}
