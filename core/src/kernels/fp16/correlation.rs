//! Group-wise correlation volumes on f16 features (f32 sums, one rounding).

use super::{f16, taps_f32};
use crate::kernels::{check_len, dims, KernelError};

fn validate(groups: usize, c: usize, h: usize, w: usize, left: &[f16], right: &[f16]) -> Result<usize, KernelError> {
    if groups == 0 || !c.is_multiple_of(groups) {
        return Err(KernelError::Groups);
    }
    let n = dims(&[c, h, w])?;
    check_len("left", left.len(), n)?;
    check_len("right", right.len(), n)?;
    Ok(c / groups)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn dot(left: &[f16], right: &[f16], g: usize, cg: usize, hw: usize, p: usize, row: usize, xr: usize) -> f32 {
    let mut acc = 0.0f32;
    for c in g * cg..(g + 1) * cg {
        acc += left[c * hw + p].to_f32() * right[c * hw + row + xr].to_f32();
    }
    acc
}

/// `out[g, d, y, x] = mean_{c∈g} L[c,y,x]·R[c,y,x−d]`, 0 where `x < d`; `[groups, dmax, h, w]`.
#[allow(clippy::too_many_arguments)]
pub fn correlation_full(groups: usize, c: usize, h: usize, w: usize, dmax: usize, left: &[f16], right: &[f16], out: &mut [f16]) -> Result<(), KernelError> {
    let cg = validate(groups, c, h, w, left, right)?;
    check_len("out", out.len(), dims(&[groups, dmax, h, w])?)?;
    let (hw, inv) = (h * w, 1.0 / cg as f32);
    for g in 0..groups {
        for d in 0..dmax {
            for y in 0..h {
                for x in 0..w {
                    let v = if x < d { 0.0 } else { dot(left, right, g, cg, hw, y * w + x, y * w, x - d) * inv };
                    out[((g * dmax + d) * h + y) * w + x] = f16::from_f32(v);
                }
            }
        }
    }
    Ok(())
}

/// Local volume `[groups, 2r+1, h, w]`: right features sampled at
/// `x − (center + (k − r)·delta)` by linear interpolation (taps outside are 0).
#[allow(clippy::too_many_arguments)]
pub fn correlation_local(
    groups: usize,
    c: usize,
    h: usize,
    w: usize,
    radius: usize,
    delta: f32,
    left: &[f16],
    right: &[f16],
    center: &[f32],
    out: &mut [f16],
) -> Result<(), KernelError> {
    let cg = validate(groups, c, h, w, left, right)?;
    if radius > 64 {
        return Err(KernelError::Param("radius"));
    }
    let kn = 2 * radius + 1;
    check_len("center", center.len(), h * w)?;
    check_len("out", out.len(), dims(&[groups, kn, h, w])?)?;
    let (hw, inv) = (h * w, 1.0 / cg as f32);
    for y in 0..h {
        for x in 0..w {
            for k in 0..kn {
                let q = x as f32 - (center[y * w + x] + (k as f32 - radius as f32) * delta);
                let (i0, i1, w1) = taps_f32(q, w);
                for g in 0..groups {
                    let a0 = i0.map_or(0.0, |xr| dot(left, right, g, cg, hw, y * w + x, y * w, xr));
                    let a1 = i1.map_or(0.0, |xr| dot(left, right, g, cg, hw, y * w + x, y * w, xr));
                    out[((g * kn + k) * h + y) * w + x] = f16::from_f32(((1.0 - w1) * a0 + w1 * a1) * inv);
                }
            }
        }
    }
    Ok(())
}

/// Geometry lookup on an f16 volume `[groups, k, h, w]` at f32 positions `[h, w]` (candidate
/// units): `out[g·(2r+1) + j + r] = interp(vol[g, :, y, x], pos + j)`, 0 outside.
#[allow(clippy::too_many_arguments)]
pub fn volume_lookup(groups: usize, k: usize, h: usize, w: usize, radius: usize, vol: &[f16], pos: &[f32], out: &mut [f16]) -> Result<(), KernelError> {
    if radius > 64 {
        return Err(KernelError::Param("radius"));
    }
    let tn = 2 * radius + 1;
    check_len("vol", vol.len(), dims(&[groups, k, h, w])?)?;
    check_len("pos", pos.len(), h * w)?;
    check_len("out", out.len(), dims(&[groups, tn, h, w])?)?;
    let hw = h * w;
    for (p, &q) in pos.iter().enumerate() {
        for j in 0..tn {
            let (i0, i1, w1) = taps_f32(q + j as f32 - radius as f32, k);
            for g in 0..groups {
                let at = |i: usize| vol[(g * k + i) * hw + p].to_f32();
                let v = (1.0 - w1) * i0.map_or(0.0, at) + w1 * i1.map_or(0.0, at);
                out[(g * tn + j) * hw + p] = f16::from_f32(v);
            }
        }
    }
    Ok(())
}
