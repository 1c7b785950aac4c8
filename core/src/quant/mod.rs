//! Quantisation arithmetic of the int8 path (spec §3): Q31 multipliers computed offline,
//! TFLite-Micro's double-rounding requantisation, per-tensor affine parameters, the
//! accumulator headroom proof done at model load, and the integer rounding helpers every
//! int8 kernel shares.
//!
//! # Rounding policy (one name, used everywhere)
//!
//! * **Requantisation** (`acc → int8`): TFLite-Micro's default *double rounding*, see
//!   [`multiply_by_quantized_multiplier`]: `SaturatingRoundingDoublingHighMul` (round to
//!   nearest, ties towards +∞, `INT32_MIN·INT32_MIN` saturates to `INT32_MAX`) followed by
//!   `RoundingDivideByPOT` (round to nearest, ties away from zero). Results are therefore
//!   bit-comparable with TFLM / CMSIS-NN reference kernels.
//! * **Every other integer division by a power of two or by an exact rational weight**
//!   (interpolation, bilinear resampling, softmax regression, least squares, DEM):
//!   round to nearest, **ties away from zero** ([`round_shr_i64`], [`round_div_i64`]),
//!   then saturate to the destination type.
//! * **Host-side float → integer** (offline quantisation, LUT building):
//!   round to nearest, ties away from zero ([`round_f64`]), then saturate.

mod affine;
pub mod exact;
mod headroom;
mod multiplier;
mod round;

pub use affine::QParams;
pub use headroom::{accumulator_bound, accumulator_headroom_ok, check_accumulator_headroom};
pub use multiplier::{
    multiply_by_quantized_multiplier, quantize_multiplier, rounding_divide_by_pot,
    rounded_high_mul, saturating_rounding_doubling_high_mul, NarrowMultiplier, PreparedMultiplier, QuantMultiplier, NARROW_MAX,
};
pub use round::{round_div_i128, round_div_i64, round_f64, round_shr_i64, sat_i32, sat_i8};

/// Errors of offline quantisation and of the load-time checks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum QuantError {
    /// A real multiplier or scale is NaN or infinite.
    NotFinite,
    /// A real multiplier or scale is negative (or zero where zero is meaningless).
    NotPositive,
    /// The multiplier needs a left shift above 30 (real value ≥ 2^31).
    TooLarge,
    /// A zero point outside `[-128, 127]`.
    ZeroPoint(i32),
    /// The worst-case accumulator of an output channel does not fit in i32.
    Headroom { channel: usize },
    /// Weight / bias slices that do not match the stated shape.
    Shape,
}

impl core::fmt::Display for QuantError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            QuantError::NotFinite => write!(f, "scale or multiplier is not finite"),
            QuantError::NotPositive => write!(f, "scale or multiplier must be positive"),
            QuantError::TooLarge => write!(f, "multiplier too large for a Q31 mantissa and shift <= 30"),
            QuantError::ZeroPoint(z) => write!(f, "zero point {z} outside [-128, 127]"),
            QuantError::Headroom { channel } => {
                write!(f, "output channel {channel}: worst-case accumulator overflows i32")
            }
            QuantError::Shape => write!(f, "weight/bias lengths do not match the shape"),
        }
    }
}
