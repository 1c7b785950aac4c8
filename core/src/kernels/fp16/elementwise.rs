//! Element-wise ops on f16 storage (f32 math, one rounding).

use super::f16;
use crate::kernels::{check_len, KernelError};

fn zip3(a: &[f16], b: &[f16], out: &mut [f16], f: impl Fn(f32, f32) -> f32) -> Result<(), KernelError> {
    check_len("b", b.len(), a.len())?;
    check_len("out", out.len(), a.len())?;
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = f16::from_f32(f(x.to_f32(), y.to_f32()));
    }
    Ok(())
}

pub fn add(a: &[f16], b: &[f16], out: &mut [f16]) -> Result<(), KernelError> {
    zip3(a, b, out, |x, y| x + y)
}
pub fn sub(a: &[f16], b: &[f16], out: &mut [f16]) -> Result<(), KernelError> {
    zip3(a, b, out, |x, y| x - y)
}
pub fn mul(a: &[f16], b: &[f16], out: &mut [f16]) -> Result<(), KernelError> {
    zip3(a, b, out, |x, y| x * y)
}

/// GRU update in place, `h = (1 − z)·h + z·q` (one rounding per element).
pub fn gru_update(z: &[f16], q: &[f16], h: &mut [f16]) -> Result<(), KernelError> {
    check_len("q", q.len(), z.len())?;
    check_len("h", h.len(), z.len())?;
    for ((hv, &zv), &qv) in h.iter_mut().zip(z).zip(q) {
        let (zf, hf) = (zv.to_f32(), hv.to_f32());
        *hv = f16::from_f32(hf + zf * (qv.to_f32() - hf));
    }
    Ok(())
}
