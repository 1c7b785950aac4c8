//! Q31 fixed-point multipliers and TFLite-Micro's requantisation arithmetic.
//!
//! A positive real multiplier `M` is stored as `multiplier · 2^(shift − 31)` with
//! `multiplier ∈ [2^30, 2^31)` (Q31 mantissa in `[0.5, 1)`) and `shift ∈ [−31, 30]`
//! (positive = left shift). `M = 0` is `(0, 0)`. This is TFLite's `QuantizeMultiplier`.

use super::round::round_f64;
use super::QuantError;

/// A real multiplier as a Q31 mantissa and a power-of-two exponent (TFLite convention).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct QuantMultiplier {
    /// Q31 mantissa in `[2^30, 2^31)`, or 0.
    pub multiplier: i32,
    /// Exponent: `> 0` left shift before the high-mul, `≤ 0` rounding right shift after.
    pub shift: i32,
}

impl QuantMultiplier {
    /// The multiplier 1.0.
    pub const ONE: QuantMultiplier = QuantMultiplier { multiplier: 1 << 30, shift: 1 };

    /// The real value represented (host-side diagnostics).
    pub fn to_f64(self) -> f64 {
        let mut v = self.multiplier as f64 / 2147483648.0;
        let mut s = self.shift.clamp(-1100, 1100);
        while s > 0 {
            v *= 2.0;
            s -= 1;
        }
        while s < 0 {
            v *= 0.5;
            s += 1;
        }
        v
    }

    /// Checks the invariants (used when a model blob is parsed).
    pub fn is_valid(self) -> bool {
        (self.multiplier == 0 && self.shift == 0)
            || (self.multiplier >= (1 << 30) && (-31..=30).contains(&self.shift))
    }
}

/// `frexp` for finite positive `x` without libm: returns `(m, e)` with `x = m · 2^e`,
/// `m ∈ [0.5, 1)`. Exact (bit manipulation; subnormals are normalised first).
fn frexp_pos(x: f64) -> (f64, i32) {
    let mut bits = x.to_bits();
    let mut bias = 0;
    if (bits >> 52) & 0x7ff == 0 {
        // Subnormal: scale by 2^64 (exact) and remember it.
        bits = (x * 18446744073709551616.0).to_bits();
        bias = -64;
    }
    let exp = ((bits >> 52) & 0x7ff) as i32;
    // Replace the exponent by 1022 (so the value is in [0.5, 1)).
    let m = f64::from_bits((bits & !(0x7ffu64 << 52)) | (1022u64 << 52));
    (m, exp - 1022 + bias)
}

/// Offline (host or device): decomposes a real multiplier into a [`QuantMultiplier`].
///
/// `real` must be finite and `≥ 0`. Values below `2^−32` (which would need a right shift
/// beyond 31) become 0, as in TFLite. Values `≥ 2^31` are rejected.
pub fn quantize_multiplier(real: f64) -> Result<QuantMultiplier, QuantError> {
    if !real.is_finite() {
        return Err(QuantError::NotFinite);
    }
    if real < 0.0 {
        return Err(QuantError::NotPositive);
    }
    if real == 0.0 {
        return Ok(QuantMultiplier { multiplier: 0, shift: 0 });
    }
    let (m, mut e) = frexp_pos(real);
    // m · 2^31 is exact (power-of-two scaling); round ties away from zero.
    let mut q = round_f64(m * 2147483648.0);
    if q == 1i64 << 31 {
        q /= 2;
        e += 1;
    }
    if e < -31 {
        return Ok(QuantMultiplier { multiplier: 0, shift: 0 });
    }
    if e > 30 {
        return Err(QuantError::TooLarge);
    }
    Ok(QuantMultiplier { multiplier: q as i32, shift: e })
}

/// gemmlowp / TFLite `SaturatingRoundingDoublingHighMul`: `round(a·b / 2^31)` with the
/// nudge `2^30` for non-negative products and `1 − 2^30` for negative ones followed by a
/// division truncating towards zero — i.e. round to nearest, **ties towards +∞**
/// (`+0.5 → 1`, `−0.5 → 0`). The only overflowing case, `a = b = i32::MIN`, saturates to
/// `i32::MAX`.
///
/// Computed as `(a·b + 2^30) >> 31` (arithmetic): for a negative product `p = −v`,
/// gemmlowp's `trunc((p + 1 − 2^30) / 2^31) = −⌊(v + 2^30 − 1) / 2^31⌋ = −⌈(v − 2^30) / 2^31⌉
/// = ⌊(p + 2^30) / 2^31⌋`, the same value without the sign-dependent nudge and the
/// truncating division (a multiply-long, an add and a shift on Arm). The gemmlowp form is
/// kept in `core/tests/quant_multiplier.rs`, which compares the two.
#[inline(always)]
pub fn saturating_rounding_doubling_high_mul(a: i32, b: i32) -> i32 {
    if a == i32::MIN && b == i32::MIN {
        return i32::MAX;
    }
    ((a as i64 * b as i64 + (1 << 30)) >> 31) as i32
}

/// gemmlowp / TFLite `RoundingDivideByPOT`: `round(x / 2^exponent)`, ties away from zero.
/// `exponent` is clamped to `[0, 31]`.
#[inline(always)]
pub fn rounding_divide_by_pot(x: i32, exponent: i32) -> i32 {
    let e = exponent.clamp(0, 31) as u32;
    // 2^e − 1 in 32 bits (e ≤ 31): no 64-bit shift on 32-bit cores
    let mask: i32 = (1u32 << e).wrapping_sub(1) as i32;
    let remainder = x & mask;
    let threshold = (mask >> 1) + (x < 0) as i32;
    (x >> e) + (remainder > threshold) as i32
}

/// The largest `|x|` the narrow forms ([`PreparedMultiplier::apply_narrow`]) accept: `2x`
/// still fits in an `i32`. Element-wise inputs (`|a − zp| ≤ 255`, shifted by ≤ 20 bits),
/// products of two such values, correlations and conv accumulators with a small fan-in stay
/// far below it.
pub const NARROW_MAX: i32 = (1 << 30) - 1;

/// `round(a·b / 2^32)` with ties towards +∞, i.e. `(a·b + 2^31) >> 32`, for every input (Arm's
/// `SMMULR`; one instruction with the DSP extension). For `|x| ≤ NARROW_MAX`,
/// `rounded_high_mul(2x, m)` equals `saturating_rounding_doubling_high_mul(x, m)`:
/// `(2x·m + 2^31) >> 32 = (x·m + 2^30) >> 31`, and `MIN·MIN` cannot occur.
#[inline(always)]
pub fn rounded_high_mul(a: i32, b: i32) -> i32 {
    #[cfg(all(target_arch = "arm", target_feature = "dsp"))]
    {
        let r: i32;
        // SAFETY: a register-only instruction of the DSP extension this cfg requires.
        unsafe { core::arch::asm!("smmulr {r}, {a}, {b}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, options(pure, nomem, nostack, preserves_flags)) };
        r
    }
    #[cfg(not(all(target_arch = "arm", target_feature = "dsp")))]
    {
        // High word plus the carry of adding 2^31 to the low word (its top bit):
        // |a·b| ≤ 2^62, so the high word is at most 2^30 and the sum cannot wrap.
        let p = a as i64 * b as i64;
        ((p >> 32) as i32).wrapping_add((p as u32 >> 31) as i32)
    }
}

/// [`multiply_by_quantized_multiplier`] with the multiplier's shifts decoded once, for
/// loops over many values with one multiplier (TFLite-Micro's Prepare/Eval split): the
/// same value for every input. A multiplier without a left shift and with a mantissa other
/// than `i32::MIN` (every multiplier `quantize_multiplier` gives for a real below 1/2) takes
/// the high multiply without the `MIN·MIN` check and `RoundingDivideByPOT` with its mask
/// and threshold precomputed; any other multiplier takes the general function.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PreparedMultiplier {
    m: QuantMultiplier,
    simple: bool,
    right: u32,
    mask: i32,
    half: i32,
    /// [`Self::apply_narrow`]'s rounding: `2^(right − 1)` and a sign mask, both 0 when
    /// `right = 0` (no rounding then).
    round: i32,
    neg: i32,
}

impl PreparedMultiplier {
    pub const fn new(m: QuantMultiplier) -> PreparedMultiplier {
        let simple = m.shift <= 0 && m.multiplier != i32::MIN;
        // `rounding_divide_by_pot`'s clamp of the exponent to [0, 31].
        let right = if m.shift > 0 { 0 } else if m.shift < -31 { 31 } else { (-m.shift) as u32 };
        let mask = (1u32 << right).wrapping_sub(1) as i32;
        let (round, neg) = if right > 0 { (1i32 << (right - 1), -1) } else { (0, 0) };
        PreparedMultiplier { m, simple, right, mask, half: mask >> 1, round, neg }
    }

    /// The multiplier it was prepared from.
    pub const fn multiplier(&self) -> QuantMultiplier {
        self.m
    }

    /// The form of [`Self::apply_narrow`] without its per-call check, for a multiplier
    /// that takes the simple path (decided once, by whoever prepares a loop).
    pub const fn narrow_form(&self) -> Option<NarrowMultiplier> {
        if self.simple {
            Some(NarrowMultiplier { multiplier: self.m.multiplier, round: self.round, neg: self.neg, right: self.right })
        } else {
            None
        }
    }

    /// `multiply_by_quantized_multiplier(x, m)`.
    #[inline(always)]
    pub fn apply(&self, x: i32) -> i32 {
        if !self.simple {
            return multiply_by_quantized_multiplier(x, self.m);
        }
        // SRDHM: `MIN·MIN`, its only saturating case, cannot occur with this mantissa.
        let p = ((x as i64 * self.m.multiplier as i64 + (1 << 30)) >> 31) as i32;
        let threshold = self.half + (p < 0) as i32;
        (p >> self.right) + ((p & self.mask) > threshold) as i32
    }

    /// [`Self::apply`] for `|x| ≤ NARROW_MAX` (the caller's bound; every element-wise
    /// input is): the high multiply as [`rounded_high_mul`] of `2x`, and the rounding
    /// division as one add, `(p + 2^(e−1) − [p < 0]) >> e` — `RoundingDivideByPOT`'s ties
    /// away from zero, without overflow because `|p| ≤ |x| < 2^30`. Same value as `apply`.
    #[inline(always)]
    pub fn apply_narrow(&self, x: i32) -> i32 {
        debug_assert!(x.unsigned_abs() <= NARROW_MAX as u32, "apply_narrow outside its range: {x}");
        if !self.simple {
            return multiply_by_quantized_multiplier(x, self.m);
        }
        let p = rounded_high_mul(x.wrapping_shl(1), self.m.multiplier);
        p.wrapping_add(self.round).wrapping_add((p >> 31) & self.neg) >> self.right
    }
}

/// [`PreparedMultiplier::apply_narrow`] of a simple multiplier with nothing left to decide
/// per value ([`PreparedMultiplier::narrow_form`]): the high multiply of `2x` and the
/// rounding shift, branch-free. Same value as `apply_narrow` for `|x| ≤ NARROW_MAX`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NarrowMultiplier {
    multiplier: i32,
    round: i32,
    neg: i32,
    right: u32,
}

impl NarrowMultiplier {
    /// `(multiplier, round, neg, right)`: the constants of [`Self::apply_doubled`], for
    /// kernels that apply it lane-wise.
    pub const fn parts(&self) -> (i32, i32, i32, u32) {
        (self.multiplier, self.round, self.neg, self.right)
    }

    #[inline(always)]
    pub fn apply(&self, x: i32) -> i32 {
        self.apply_doubled(x.wrapping_shl(1))
    }

    /// [`Self::apply`] of `x2 / 2`, for a caller that folds the doubling into a shift of its own.
    #[inline(always)]
    pub fn apply_doubled(&self, x2: i32) -> i32 {
        let p = rounded_high_mul(x2, self.multiplier);
        p.wrapping_add(self.round).wrapping_add((p >> 31) & self.neg) >> self.right
    }
}

/// TFLite-Micro's default `MultiplyByQuantizedMultiplier` (double rounding):
/// `RoundingDivideByPOT(SaturatingRoundingDoublingHighMul(acc · 2^left, m), right)` with
/// `left = max(shift, 0)`, `right = max(−shift, 0)`.
///
/// Difference from the C++ code: the left shift **saturates** instead of overflowing
/// (signed overflow is undefined behaviour there); for every non-overflowing input the
/// result is identical.
#[inline(always)]
pub fn multiply_by_quantized_multiplier(acc: i32, m: QuantMultiplier) -> i32 {
    let left = if m.shift > 0 { m.shift.min(31) as u32 } else { 0 };
    let right = if m.shift > 0 { 0 } else { -m.shift.max(-31) };
    let x = if left == 0 { acc } else { super::round::sat_i32((acc as i64) << left) };
    rounding_divide_by_pot(saturating_rounding_doubling_high_mul(x, m.multiplier), right)
}
