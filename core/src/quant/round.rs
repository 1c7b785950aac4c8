//! Integer rounding helpers: round to nearest, ties away from zero, saturating.

/// `round(x / 2^shift)`, ties away from zero. `shift` ≥ 63 gives 0 (or ±1 never: |x| < 2^63).
#[inline(always)]
pub fn round_shr_i64(x: i64, shift: u32) -> i64 {
    if shift == 0 {
        return x;
    }
    if shift >= 63 {
        return 0;
    }
    let half = 1i64 << (shift - 1);
    if x >= 0 {
        // x + half cannot overflow unless x is within 2^(shift-1) of i64::MAX.
        (x.saturating_add(half)) >> shift
    } else {
        // -(((-x) + half) >> shift), written without negating i64::MIN.
        let m = (x as i128).unsigned_abs();
        -(((m + half as u128) >> shift) as i64)
    }
}

/// `round(n / d)` for `d > 0`, ties away from zero. `d <= 0` returns 0 (callers validate).
#[inline]
pub fn round_div_i64(n: i64, d: i64) -> i64 {
    if d <= 0 {
        return 0;
    }
    round_div_i128(n as i128, d as i128) as i64
}

/// `round(n / d)` for `d > 0` in i128, ties away from zero. `d <= 0` returns 0.
#[inline]
pub fn round_div_i128(n: i128, d: i128) -> i128 {
    if d <= 0 {
        return 0;
    }
    let mag = n.unsigned_abs();
    let du = d as u128;
    // (|n| + floor(d/2)) / d: a tie (even d, remainder d/2) goes up in magnitude; odd d has
    // no ties. |n| ≤ 2^127 and d < 2^127, so the sum fits in u128.
    let q = ((mag + du / 2) / du) as i128;
    if n < 0 {
        -q
    } else {
        q
    }
}

/// Saturating conversion to i32.
#[inline(always)]
pub fn sat_i32(x: i64) -> i32 {
    if x > i32::MAX as i64 {
        i32::MAX
    } else if x < i32::MIN as i64 {
        i32::MIN
    } else {
        x as i32
    }
}

/// Saturating conversion to i8.
#[inline(always)]
pub fn sat_i8(x: i32) -> i8 {
    x.clamp(-128, 127) as i8
}

/// `round(x)` for finite `x`, ties away from zero, saturated to i64 (NaN → 0). Uses only
/// core (`as` truncates towards zero and saturates), so it runs in `no_std` builds too.
pub fn round_f64(x: f64) -> i64 {
    if x.is_nan() {
        return 0;
    }
    let t = x as i64; // truncation towards zero, saturating
    let frac = x - t as f64; // exact for |x| < 2^63
    if frac >= 0.5 {
        t.saturating_add(1)
    } else if frac <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    }
}
