//! Least-squares scale/shift alignment of the mono disparity (NETWORK.md §6) in integers.
//!
//! The mono head output `M` is int8 (`M = s_M (q − zp)`); the fit runs on the integer
//! `m = q − zp` against the stereo disparity `D` (`I16F16` bits, Q16), so the result is
//! `D ≈ scale·m + shift` with `scale` in px per int8 step (absorbing `s_M`) and `shift` in
//! px, both `I32F32`. Sums are exact in i64 (`|m| ≤ 255`, at most 2^22 pixels), the 2×2
//! normal equations are solved by Cramer's rule in i128 with one rounding per result
//! (ties away from zero):
//! `det = n·Smm − Sm²`, `scale = (n·Smd − Sm·Sd)/det`, `shift = (Smm·Sd − Sm·Smd)/det`.
//! Confident pixels are those with `u < u_threshold` (int8 uncertainty). Degenerate cases as
//! the float definition: fewer than `min_pixels` or `det ≤ min_var·n²` → refit on every
//! pixel; still degenerate → `scale = 0`, `shift = mean(D)`.

use crate::kernels::{check_len, Disp, KernelError};
use crate::quant::{round_div_i128, round_shr_i64, sat_i32};
use fixed::types::I32F32;

/// Fit thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitParams {
    /// Minimum number of confident pixels (16 in the float definition).
    pub min_pixels: usize,
    /// Variance threshold of `m` in int8 steps² (float `1e-6 / s_M²`, computed offline).
    pub min_var: I32F32,
}

/// `D ≈ scale·m + shift`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScaleShift {
    pub scale: I32F32,
    pub shift: I32F32,
}

#[derive(Default)]
struct Sums {
    n: i64,
    sm: i64,
    smm: i64,
    sd: i64,
    smd: i64,
}

fn sums(m: &[i8], zp: i32, d: &[Disp], mut keep: impl FnMut(usize) -> bool) -> Sums {
    let mut s = Sums::default();
    for (i, (&q, &dd)) in m.iter().zip(d).enumerate() {
        if !keep(i) {
            continue;
        }
        let mi = q as i64 - zp as i64;
        let di = dd.to_bits() as i64;
        s.n += 1;
        s.sm += mi;
        s.smm += mi * mi;
        s.sd += di;
        s.smd += mi * di;
    }
    s
}

/// Solves the system or returns `None` when degenerate.
fn solve(s: &Sums, p: &FitParams) -> Option<ScaleShift> {
    if s.n < p.min_pixels.max(1) as i64 {
        return None;
    }
    let n = s.n as i128;
    let det = n * s.smm as i128 - (s.sm as i128) * (s.sm as i128);
    let min_var = (p.min_var.to_bits() as i128).max(0);
    // det ≤ min_var·n²  ⇔  det·2^32 ≤ min_var_bits·n²  (both sides < 2^120).
    if det <= 0 || det * (1i128 << 32) <= min_var * n * n {
        return None;
    }
    let num_s = n * s.smd as i128 - s.sm as i128 * s.sd as i128;
    let num_t = s.smm as i128 * s.sd as i128 - s.sm as i128 * s.smd as i128;
    // Q16 numerators → Q32 results.
    let to_i64 = |v: i128| v.clamp(i64::MIN as i128, i64::MAX as i128) as i64;
    Some(ScaleShift {
        scale: I32F32::from_bits(to_i64(round_div_i128(num_s * 65536, det))),
        shift: I32F32::from_bits(to_i64(round_div_i128(num_t * 65536, det))),
    })
}

/// Fits `scale`, `shift` over the pixels with `u < u_threshold`; `m`, `d`, `u` of equal
/// non-zero length (≤ 2^22).
pub fn fit_scale_shift(m: &[i8], m_zp: i32, d: &[Disp], u: &[i8], u_threshold: i8, p: &FitParams) -> Result<ScaleShift, KernelError> {
    crate::kernels::check_zp("m_zp", m_zp)?;
    if m.is_empty() || m.len() > (1 << 22) {
        return Err(KernelError::Shape);
    }
    check_len("d", d.len(), m.len())?;
    check_len("u", u.len(), m.len())?;
    let conf = sums(m, m_zp, d, |i| u[i] < u_threshold);
    if let Some(r) = solve(&conf, p) {
        return Ok(r);
    }
    let all = sums(m, m_zp, d, |_| true);
    if let Some(r) = solve(&all, p) {
        return Ok(r);
    }
    let mean = round_div_i128((all.sd as i128) * 65536, all.n as i128);
    Ok(ScaleShift { scale: I32F32::ZERO, shift: I32F32::from_bits(mean.clamp(i64::MIN as i128, i64::MAX as i128) as i64) })
}

/// `out[i] = scale·(m[i] − zp) + shift` as `I16F16` (one rounding, saturating).
pub fn apply_scale_shift(m: &[i8], m_zp: i32, ss: ScaleShift, out: &mut [Disp]) -> Result<(), KernelError> {
    crate::kernels::check_zp("m_zp", m_zp)?;
    check_len("out", out.len(), m.len())?;
    for (o, &q) in out.iter_mut().zip(m) {
        let v = ss.scale.to_bits() as i128 * (q as i128 - m_zp as i128) + ss.shift.to_bits() as i128;
        let v = v.clamp(i64::MIN as i128 / 2, i64::MAX as i128 / 2) as i64;
        *o = Disp::from_bits(sat_i32(round_shr_i64(v, 16)));
    }
    Ok(())
}
