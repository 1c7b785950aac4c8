//! Least-squares scale/shift alignment (NETWORK.md §6) with f64 sums, as the float
//! definition: mask `u < threshold`, fall back to every pixel, then to `(0, mean D)`.

use crate::kernels::{check_len, KernelError};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleShiftF32 {
    pub scale: f32,
    pub shift: f32,
}

fn solve(m: &[f32], d: &[f32], keep: impl Fn(usize) -> bool) -> (Option<ScaleShiftF32>, f64, f64) {
    let (mut n, mut sm, mut smm, mut sd, mut smd) = (0f64, 0f64, 0f64, 0f64, 0f64);
    for (i, (&a, &b)) in m.iter().zip(d).enumerate() {
        if keep(i) {
            let (a, b) = (a as f64, b as f64);
            n += 1.0;
            sm += a;
            smm += a * a;
            sd += b;
            smd += a * b;
        }
    }
    let det = n * smm - sm * sm;
    if n < 16.0 || det <= 1e-6 * n * n {
        return (None, n, sd);
    }
    let s = (n * smd - sm * sd) / det;
    let t = (sd - s * sm) / n;
    (Some(ScaleShiftF32 { scale: s as f32, shift: t as f32 }), n, sd)
}

/// `m`, `d`, `u` of equal non-zero length.
pub fn fit_scale_shift(m: &[f32], d: &[f32], u: &[f32], threshold: f32) -> Result<ScaleShiftF32, KernelError> {
    if m.is_empty() {
        return Err(KernelError::Shape);
    }
    check_len("d", d.len(), m.len())?;
    check_len("u", u.len(), m.len())?;
    if let (Some(r), _, _) = solve(m, d, |i| u[i] < threshold) {
        return Ok(r);
    }
    match solve(m, d, |_| true) {
        (Some(r), _, _) => Ok(r),
        (None, n, sd) => Ok(ScaleShiftF32 { scale: 0.0, shift: (sd / n) as f32 }),
    }
}

/// `out[i] = scale·m[i] + shift`.
pub fn apply_scale_shift(m: &[f32], ss: ScaleShiftF32, out: &mut [f32]) -> Result<(), KernelError> {
    check_len("out", out.len(), m.len())?;
    for (o, &v) in out.iter_mut().zip(m) {
        *o = ss.scale * v + ss.shift;
    }
    Ok(())
}
