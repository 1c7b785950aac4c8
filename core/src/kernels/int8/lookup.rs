//! Geometry-feature lookup of the ConvGRU (NETWORK.md §4): for every group `g` and offset
//! `j ∈ [−L, L]`, `G[g·(2L+1) + j + L, y, x] = interp(Vol[g, :, y, x], p[y, x] + j)` with
//! linear interpolation along the volume's candidate axis and zero outside `[0, K−1]`.
//! Positions are [`Disp`] in candidate units (`I16F16`), the weight is their Q16 fraction,
//! one rounding (ties away from zero); the output has the volume's quantisation.

use super::sample::taps;
use crate::kernels::{check_len, check_zp, dims, Disp, KernelError};
use crate::quant::round_shr_i64;

/// `vol` `[groups, k, h, w]`, `pos` `[h, w]` → `out` `[groups·(2·radius+1), h, w]`.
///
/// The blend in i32: `|vol − zp| ≤ 255`, so `(2^16 − w)·v0 + w·v1 = v0·2^16 + w·(v1 − v0)`
/// stays below `2^25`, and rounding half away from zero is the floor shift of
/// `v + 2^15 − [v < 0]` — the same value as [`volume_lookup_reference`]'s i64 form.
/// A pixel's taps are one position moved by whole candidates, so they share its fraction
/// and their neighbours: the `2·radius + 2` volume values a group's taps read are loaded
/// once (not twice per tap) and blended pairwise.
#[allow(clippy::too_many_arguments)]
pub fn volume_lookup(zp: i32, groups: usize, k: usize, h: usize, w: usize, radius: usize, vol: &[i8], pos: &[Disp], out: &mut [i8]) -> Result<(), KernelError> {
    let taps_n = validate(zp, groups, k, h, w, radius, vol, pos, out)?;
    let hw = h * w;
    // `v[m]` = the volume at candidate `x0 + m` minus the zero point (0 outside `[0, k)`).
    let mut v = [0i32; 2 * 64 + 2];
    let v = &mut v[..taps_n + 1];
    for (p, &q) in pos.iter().enumerate() {
        let bits = q.to_bits() as i64;
        // Tap j's left candidate is `(bits >> 16) + j − radius` (a whole shift keeps the fraction).
        let x0 = (bits >> 16) - radius as i64;
        let w1 = (bits & 0xffff) as i32;
        let inside = x0 >= 0 && x0 + (taps_n as i64) < k as i64;
        for g in 0..groups {
            let plane = |i: usize| vol[(g * k + i) * hw + p] as i32 - zp;
            if inside {
                for (m, vm) in v.iter_mut().enumerate() {
                    *vm = plane(x0 as usize + m);
                }
            } else {
                for (m, vm) in v.iter_mut().enumerate() {
                    let i = x0 + m as i64;
                    *vm = if i >= 0 && (i as u64) < k as u64 { plane(i as usize) } else { 0 };
                }
            }
            for (j, pair) in v.windows(2).enumerate() {
                let (v0, v1) = (pair[0], pair[1]);
                let b = (v0 << 16) + w1 * (v1 - v0);
                let r = (b + (1 << 15) + (b >> 31)) >> 16;
                out[(g * taps_n + j) * hw + p] = (r + zp).clamp(-128, 127) as i8;
            }
        }
    }
    Ok(())
}

/// The readable reference of [`volume_lookup`] (the blend in i64, one rounding by
/// [`round_shr_i64`]); every variant is tested against it.
#[allow(clippy::too_many_arguments)]
pub fn volume_lookup_reference(zp: i32, groups: usize, k: usize, h: usize, w: usize, radius: usize, vol: &[i8], pos: &[Disp], out: &mut [i8]) -> Result<(), KernelError> {
    let taps_n = validate(zp, groups, k, h, w, radius, vol, pos, out)?;
    let hw = h * w;
    let zp64 = zp as i64;
    for (p, &q) in pos.iter().enumerate() {
        for j in 0..taps_n {
            let t = taps(q.to_bits() as i64 + ((j as i64 - radius as i64) << 16), k);
            for g in 0..groups {
                let at = |i: usize| vol[(g * k + i) * hw + p] as i64 - zp64;
                let v0 = t.i0.map_or(0, at);
                let v1 = t.i1.map_or(0, at);
                let v = round_shr_i64((65536 - t.w1) * v0 + t.w1 * v1, 16) + zp64;
                out[(g * taps_n + j) * hw + p] = v.clamp(-128, 127) as i8;
            }
        }
    }
    Ok(())
}

/// Shared validation; returns the taps per group `2·radius + 1`.
#[allow(clippy::too_many_arguments)]
fn validate(zp: i32, groups: usize, k: usize, h: usize, w: usize, radius: usize, vol: &[i8], pos: &[Disp], out: &[i8]) -> Result<usize, KernelError> {
    check_zp("zp", zp)?;
    if radius > 64 {
        return Err(KernelError::Param("radius"));
    }
    let taps_n = 2 * radius + 1;
    check_len("vol", vol.len(), dims(&[groups, k, h, w])?)?;
    check_len("pos", pos.len(), h * w)?;
    check_len("out", out.len(), dims(&[groups, taps_n, h, w])?)?;
    Ok(taps_n)
}
