//! Softmax over the disparity axis fused with the regression `D = Σ_d d·P(d)`, in fixed
//! point: int8 logits in, [`Disp`] (`I16F16`) out.
//!
//! Per pixel, with `m = max_d l[d]` and the logit scale `s`:
//! `e[d] = exp(s·(l[d] − m))` is read from a 256-entry Q16 table indexed by `m − l[d] ∈
//! [0, 255]` (`e = 65536` at the maximum, so the sum is never 0), sums in u64, and
//! `D = round(2^16 · Σ d·e[d] / Σ e[d])` (ties away from zero) as `I16F16` bits. The input
//! zero point cancels in `l[d] − m`, so only the scale enters (through the table).

use crate::kernels::{check_len, dims, Disp, KernelError};
use crate::quant::round_f64;

/// `exp(−s·i)` in Q16 for `i = 0 … 255`; built offline from the logit scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExpLut {
    pub q16: [u32; 256],
}

/// Host-side: the table for logit scale `scale`; `exp` is passed in (no libm in core).
pub fn build_exp_lut(scale: f32, exp: fn(f32) -> f32) -> ExpLut {
    let mut q16 = [0u32; 256];
    for (i, e) in q16.iter_mut().enumerate() {
        let v = exp(-scale * i as f32) as f64 * 65536.0;
        *e = round_f64(v).clamp(0, 65536) as u32;
    }
    q16[0] = 65536;
    ExpLut { q16 }
}

/// `logits` `[dn, h, w]` → `out` `[h, w]`: soft-argmax disparity in candidate units
/// (`d = 0 … dn − 1`).
pub fn softmax_regression(lut: &ExpLut, dn: usize, h: usize, w: usize, logits: &[i8], out: &mut [Disp]) -> Result<(), KernelError> {
    if dn > 4096 {
        return Err(KernelError::Param("dn"));
    }
    check_len("logits", logits.len(), dims(&[dn, h, w])?)?;
    check_len("out", out.len(), h * w)?;
    if lut.q16[0] == 0 {
        return Err(KernelError::Param("exp lut"));
    }
    let hw = h * w;
    for (p, o) in out.iter_mut().enumerate() {
        let mut m = i8::MIN;
        for d in 0..dn {
            m = m.max(logits[d * hw + p]);
        }
        let (mut se, mut sde) = (0u64, 0u64);
        for d in 0..dn {
            let e = lut.q16[(m as i32 - logits[d * hw + p] as i32) as usize] as u64;
            se += e;
            sde += d as u64 * e;
        }
        // se ≥ q16[0] > 0; sde < dn²·2^16 ≤ 2^40, shifted by 16 fits in u64.
        let v = ((sde << 16) + se / 2) / se;
        *o = Disp::from_bits(v.min(i32::MAX as u64) as i32);
    }
    Ok(())
}
