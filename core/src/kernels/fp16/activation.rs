//! Element-wise activations on f16 storage and the core-only `exp`.

use super::f16;
use crate::kernels::{check_len, KernelError};

/// `e^x` without libm: `x = k·ln2 + r`, `|r| ≤ ln2/2` (Cody–Waite two-part ln2), a degree-6
/// Taylor polynomial for `e^r`, and `2^k` assembled from exponent bits (two steps so
/// subnormal results are right). Relative error ≤ 2e-7 on `[-87, 88]`.
pub fn exp_f32(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    if x > 88.72284 {
        return f32::INFINITY;
    }
    if x < -103.97 {
        return 0.0;
    }
    const LOG2E: f32 = core::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75; // 0x3f317200: few mantissa bits, k·LN2_HI exact
    const LN2_LO: f32 = 1.428_606_8e-6;
    let kf = x * LOG2E;
    let k = if kf >= 0.0 { (kf + 0.5) as i32 } else { (kf - 0.5) as i32 };
    let r = (x - k as f32 * LN2_HI) - k as f32 * LN2_LO;
    let p = 1.0
        + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    // 2^k with k ∈ [-150, 128]: split so each factor is a normal number.
    let k1 = k / 2;
    let k2 = k - k1;
    let pow2 = |e: i32| f32::from_bits(((e + 127) as u32) << 23);
    p * pow2(k1) * pow2(k2)
}

/// `1 / (1 + e^−x)`.
#[inline]
pub fn sigmoid_f32(x: f32) -> f32 {
    1.0 / (1.0 + exp_f32(-x))
}

/// `tanh x = 1 − 2 / (e^{2x} + 1)` (saturates cleanly at ±1).
#[inline]
pub fn tanh_f32(x: f32) -> f32 {
    if x > 20.0 {
        return 1.0;
    }
    if x < -20.0 {
        return -1.0;
    }
    if x.abs() < 1e-3 {
        return x - x * x * x / 3.0;
    }
    1.0 - 2.0 / (exp_f32(2.0 * x) + 1.0)
}

/// `dst[i] = f16(f(src[i]))`; lengths must match.
pub fn map(src: &[f16], dst: &mut [f16], f: impl Fn(f32) -> f32) -> Result<(), KernelError> {
    check_len("dst", dst.len(), src.len())?;
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = f16::from_f32(f(s.to_f32()));
    }
    Ok(())
}

/// Sigmoid on f16 storage.
pub fn sigmoid(src: &[f16], dst: &mut [f16]) -> Result<(), KernelError> {
    map(src, dst, sigmoid_f32)
}

/// tanh on f16 storage.
pub fn tanh(src: &[f16], dst: &mut [f16]) -> Result<(), KernelError> {
    map(src, dst, tanh_f32)
}
