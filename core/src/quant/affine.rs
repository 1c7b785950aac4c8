//! Per-tensor affine quantisation `real = scale · (q − zero_point)`.

use super::round::round_f64;
use super::QuantError;

/// Per-tensor affine parameters of an int8 tensor.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct QParams {
    pub scale: f32,
    pub zero_point: i32,
}

impl QParams {
    pub const fn new(scale: f32, zero_point: i32) -> QParams {
        QParams { scale, zero_point }
    }

    /// `scale` finite and `> 0`, `zero_point ∈ [−128, 127]`.
    pub fn validate(&self) -> Result<(), QuantError> {
        // On the bits (no floating point on the device): exponent all ones is inf / NaN;
        // a sign bit or +0 is not positive (-0.0 included).
        let b = self.scale.to_bits();
        if b & 0x7f80_0000 == 0x7f80_0000 {
            return Err(QuantError::NotFinite);
        }
        if b >> 31 != 0 || b == 0 {
            return Err(QuantError::NotPositive);
        }
        if !(-128..=127).contains(&self.zero_point) {
            return Err(QuantError::ZeroPoint(self.zero_point));
        }
        Ok(())
    }

    /// Parameters covering `[min, max]` (the range is widened to contain 0 so that zero is
    /// exactly representable, as TFLite does). Host-side calibration helper.
    pub fn from_range(min: f32, max: f32) -> Result<QParams, QuantError> {
        if !min.is_finite() || !max.is_finite() {
            return Err(QuantError::NotFinite);
        }
        let lo = if min < 0.0 { min as f64 } else { 0.0 };
        let hi = if max > 0.0 { max as f64 } else { 0.0 };
        let span = hi - lo;
        if span <= 0.0 {
            return Ok(QParams { scale: 1.0, zero_point: 0 });
        }
        let scale = span / 255.0;
        let zp = round_f64(-128.0 - lo / scale).clamp(-128, 127) as i32;
        Ok(QParams { scale: scale as f32, zero_point: zp })
    }

    /// `clamp(round(x / scale) + zp, −128, 127)`, ties away from zero; NaN maps to `zp`.
    #[inline]
    pub fn quantize(&self, x: f32) -> i8 {
        let q = round_f64(x as f64 / self.scale as f64);
        (q.saturating_add(self.zero_point as i64)).clamp(-128, 127) as i8
    }

    /// `scale · (q − zp)`.
    #[inline]
    pub fn dequantize(&self, q: i8) -> f32 {
        self.scale * (q as i32 - self.zero_point) as f32
    }

    /// Quantises a slice; `src` and `dst` must have equal lengths (else nothing is written
    /// and `false` is returned).
    pub fn quantize_slice(&self, src: &[f32], dst: &mut [i8]) -> bool {
        if src.len() != dst.len() {
            return false;
        }
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = self.quantize(s);
        }
        true
    }

    /// Dequantises a slice; lengths must match (else `false`).
    pub fn dequantize_slice(&self, src: &[i8], dst: &mut [f32]) -> bool {
        if src.len() != dst.len() {
            return false;
        }
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = self.dequantize(s);
        }
        true
    }
}
