//! Softmax over the disparity axis fused with `D = Σ d·P(d)` (f16 logits, f32 output).

use super::{exp_f32, f16};
use crate::kernels::{check_len, dims, KernelError};

/// `logits` `[dn, h, w]` → `out` `[h, w]`.
pub fn softmax_regression(dn: usize, h: usize, w: usize, logits: &[f16], out: &mut [f32]) -> Result<(), KernelError> {
    check_len("logits", logits.len(), dims(&[dn, h, w])?)?;
    check_len("out", out.len(), h * w)?;
    let hw = h * w;
    for (p, o) in out.iter_mut().enumerate() {
        let mut m = f32::NEG_INFINITY;
        for d in 0..dn {
            m = m.max(logits[d * hw + p].to_f32());
        }
        let (mut se, mut sde) = (0.0f32, 0.0f32);
        for d in 0..dn {
            let e = exp_f32(logits[d * hw + p].to_f32() - m);
            se += e;
            sde += d as f32 * e;
        }
        *o = if se > 0.0 { sde / se } else { 0.0 };
    }
    Ok(())
}
