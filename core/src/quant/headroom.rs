//! Accumulator headroom: proves at model load that no int8 convolution can overflow its
//! i32 accumulator, whatever the input.
//!
//! For output channel `o` with weights `w` (its `fan_in = c_in/groups · k^d` taps), bias
//! `b` and input zero point `zp`, every input value satisfies `x − zp ∈ [−128 − zp, 127 − zp]`,
//! and zero padding contributes `x − zp = 0`. Hence
//! `|acc| ≤ Σ|w| · max(|−128 − zp|, |127 − zp|) + |b|`, which is what is checked against
//! `i32::MAX` (computed in i64, so the check itself cannot overflow: at most
//! `2^31 · 128 · 256` for any realistic fan-in below 2^24).

use super::QuantError;

/// Largest `|x − zp|` an int8 input with zero point `input_zp` can produce.
#[inline]
fn max_centered(input_zp: i32) -> i64 {
    let a = (-128 - input_zp as i64).abs();
    let b = (127 - input_zp as i64).abs();
    a.max(b)
}

/// Worst-case `|Σ w·(x − zp)| + |bias|` of one output channel.
pub fn accumulator_bound(weights: &[i8], bias: i32, input_zp: i32) -> i64 {
    let s: i64 = weights.iter().map(|&w| (w as i64).abs()).sum();
    s.saturating_mul(max_centered(input_zp)).saturating_add((bias as i64).abs())
}

/// `true` when the worst-case accumulator of one output channel fits in i32.
pub fn accumulator_headroom_ok(weights: &[i8], bias: i32, input_zp: i32) -> bool {
    accumulator_bound(weights, bias, input_zp) <= i32::MAX as i64
}

/// Checks every output channel of a layer: `weights.len() == biases.len() · fan_in`,
/// weights laid out output channel first (OIHW / OIDHW).
pub fn check_accumulator_headroom(weights: &[i8], biases: &[i32], input_zp: i32) -> Result<(), QuantError> {
    let c_out = biases.len();
    if c_out == 0 || !weights.len().is_multiple_of(c_out) {
        return Err(QuantError::Shape);
    }
    let fan_in = weights.len() / c_out;
    if fan_in == 0 {
        return Err(QuantError::Shape);
    }
    for (channel, (w, &b)) in weights.chunks_exact(fan_in).zip(biases).enumerate() {
        if !accumulator_headroom_ok(w, b, input_zp) {
            return Err(QuantError::Headroom { channel });
        }
    }
    Ok(())
}
