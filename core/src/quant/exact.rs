//! Exact integer derivation of the int8 engine's real multipliers from the blob's f32 site
//! scales, bit-identical to the f64 expressions they replace
//! (`quantize_multiplier(n as f64 / d as f64)` where `n`, `d` are exact products of f32
//! scales and small integers), so creating an int8 engine needs no floating point either
//! (no soft-float helper on a single-precision FPU or none).
//!
//! A value is `mant · 2^exp` with an integer mantissa. Products of two f32 mantissas (24 bits
//! each) and integers up to 2^16 stay below 2^53, i.e. exact in f64, which is what makes the
//! f64 expressions themselves exact up to their one division: that division is reproduced
//! here with IEEE round-to-nearest-even to 53 bits, then TFLite's decomposition
//! ([`super::quantize_multiplier`]: Q31 mantissa rounded ties away from zero).

use super::{QuantError, QuantMultiplier};

/// A positive number `mant · 2^exp`, held exactly.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Exact {
    pub mant: u64,
    pub exp: i32,
}

/// Mantissas are kept below this, so every [`Exact`] is a finite f64 exactly.
const F64_MANT: u64 = 1 << 53;

impl Exact {
    /// A positive, finite, non-zero f32 (by its bits; subnormals included).
    pub const fn from_f32(v: f32) -> Option<Exact> {
        let bits = v.to_bits();
        let e = ((bits >> 23) & 0xff) as i32;
        let f = (bits & 0x7f_ffff) as u64;
        if bits >> 31 != 0 || e == 0xff || (e == 0 && f == 0) {
            return None;
        }
        Some(if e == 0 { Exact { mant: f, exp: -149 } } else { Exact { mant: f | 0x80_0000, exp: e - 150 } })
    }
    /// A positive integer.
    pub const fn int(v: u64) -> Option<Exact> {
        if v == 0 || v >= F64_MANT {
            None
        } else {
            Some(Exact { mant: v, exp: 0 })
        }
    }
    /// `2^e`.
    pub const fn pow2(e: i32) -> Exact {
        Exact { mant: 1, exp: e }
    }
    /// The exact product, or `None` if it needs 53 bits or more (no longer an exact f64).
    pub const fn mul(self, o: Exact) -> Option<Exact> {
        let p = self.mant as u128 * o.mant as u128;
        let tz = p.trailing_zeros();
        let m = p >> tz;
        if m >= F64_MANT as u128 {
            return None;
        }
        Some(Exact { mant: m as u64, exp: self.exp + o.exp + tz as i32 })
    }
    /// The larger of two values.
    pub fn max(self, o: Exact) -> Exact {
        // Compare m1·2^e1 with m2·2^e2 through normalised (top bit 63) mantissas.
        let (a, ea) = norm(self);
        let (b, eb) = norm(o);
        if ea > eb || (ea == eb && a >= b) {
            self
        } else {
            o
        }
    }
}

/// Mantissa shifted so its top bit is bit 63, and the matching exponent.
const fn norm(x: Exact) -> (u64, i32) {
    let z = x.mant.leading_zeros();
    (x.mant << z, x.exp - z as i32)
}

/// `n / d` rounded to 53 significant bits, to nearest, ties to even (IEEE f64 division of
/// two exact f64 values, without overflow or underflow: exponents stay far inside f64's
/// range here): `(mant, exp)` with `mant ∈ [2^52, 2^53)`.
pub const fn div_f64(n: Exact, d: Exact) -> (u64, i32) {
    let (nm, ne) = norm(n);
    let (dm, de) = norm(d);
    let num = (nm as u128) << 64;
    let q = num / dm as u128; // nm/dm ∈ (1/2, 2): q ∈ (2^63, 2^65)
    let sticky = !num.is_multiple_of(dm as u128);
    let bits = 128 - q.leading_zeros();
    let drop = bits - 53;
    let mut mant = (q >> drop) as u64;
    let low = q & ((1u128 << drop) - 1);
    let half = 1u128 << (drop - 1);
    let mut exp = ne - 64 - de + drop as i32;
    if low > half || (low == half && (sticky || mant & 1 == 1)) {
        mant += 1;
        if mant == F64_MANT {
            mant >>= 1;
            exp += 1;
        }
    }
    (mant, exp)
}

/// `quantize_multiplier(n as f64 / d as f64)`, bit for bit, in integers.
pub fn ratio_multiplier(n: Exact, d: Exact) -> Result<QuantMultiplier, QuantError> {
    let (mant, exp) = div_f64(n, d);
    // frexp: value = (mant / 2^53) · 2^(exp + 53), the mantissa in [1/2, 1).
    let mut e = exp + 53;
    // round(m · 2^31), ties away from zero: drop 22 bits, adding the highest dropped one.
    let mut q = (mant >> 22) + ((mant >> 21) & 1);
    if q == 1 << 31 {
        q >>= 1;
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

/// `I32F32::saturating_from_num(n as f64 / d as f64).to_bits()` in integers (fixed's
/// conversion rounds to nearest, ties to even, then saturates).
pub fn ratio_i32f32_bits(n: Exact, d: Exact) -> i64 {
    let (mant, exp) = div_f64(n, d);
    round_ne_bits(mant, exp, 32)
}

/// `ceil(x · 2^k)` of a non-negative finite f32 `x`, saturated to `i64` (NaN → `None`).
pub fn ceil_scaled(x: f32, k: i32) -> Option<i64> {
    if x.to_bits() == 0 || x.to_bits() == 1 << 31 {
        return Some(0);
    }
    let v = Exact::from_f32(x)?;
    let sh = v.exp + k;
    if sh >= 0 {
        return Some(if sh >= 39 { i64::MAX } else { (v.mant << sh) as i64 });
    }
    let r = (-sh) as u32;
    if r >= 64 {
        return Some(1);
    }
    let t = v.mant >> r;
    Some((t + (v.mant & ((1u64 << r) - 1) != 0) as u64) as i64)
}

/// `round(mant · 2^(exp + frac_bits))`, to nearest, ties to even, saturated to `i64`.
pub fn round_ne_bits(mant: u64, exp: i32, frac_bits: i32) -> i64 {
    let sh = exp + frac_bits;
    if mant == 0 {
        return 0;
    }
    if sh >= 0 {
        if sh >= 64 || mant.leading_zeros() <= sh as u32 {
            return i64::MAX;
        }
        return (mant << sh) as i64;
    }
    let r = (-sh) as u32;
    if r >= 64 {
        // < 2^-(r - 64) ≤ 1/2 only when exactly... mant < 2^64 ≤ 2^r: below one half unless
        // r == 64 and mant ≥ 2^63; ties go to the even 0.
        return if r == 64 && mant > 1 << 63 { 1 } else { 0 };
    }
    let t = mant >> r;
    let low = mant & ((1u64 << r) - 1);
    let half = 1u64 << (r - 1);
    let up = low > half || (low == half && t & 1 == 1);
    ((t + up as u64).min(i64::MAX as u64)) as i64
}

impl Exact {
    /// A positive normal f64 constant (for compile-time constants such as `1e-6`).
    pub const fn from_f64_const(v: f64) -> Exact {
        let b = v.to_bits();
        let e = ((b >> 52) & 0x7ff) as i32;
        let mut mant = (b & ((1u64 << 52) - 1)) | (1u64 << 52);
        let mut exp = e - 1075;
        while mant & 1 == 0 {
            mant >>= 1;
            exp += 1;
        }
        Exact { mant, exp }
    }
}

/// An f32 that is exactly an integer of magnitude below 2^24, as that integer.
pub fn small_int(v: f32) -> Option<i32> {
    let bits = v.to_bits();
    let neg = bits >> 31 != 0;
    if bits & 0x7fff_ffff == 0 {
        return Some(0);
    }
    let x = Exact::from_f32(f32::from_bits(bits & 0x7fff_ffff))?;
    let m = if x.exp >= 0 {
        if x.exp > 7 {
            return None;
        }
        x.mant << x.exp
    } else {
        let r = (-x.exp) as u32;
        if r >= 32 || x.mant & ((1u64 << r) - 1) != 0 {
            return None;
        }
        x.mant >> r
    };
    let m = m as i32;
    Some(if neg { -m } else { m })
}
