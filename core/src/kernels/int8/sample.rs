//! Linear interpolation taps along a row at a fixed-point position.
//!
//! A position is an `I16F16` value handled as its raw bits widened to i64 (so
//! `x − D − k·δ` cannot overflow). `x0 = ⌊q⌋`, `w = q − x0` in **Q16** (`0 ≤ w < 65536`,
//! exact: it is the position's fraction field), taps `x0` and `x0 + 1` weighted
//! `65536 − w` and `w`; a tap outside `[0, n)` is absent (contributes real zero).

/// Taps of the position `pos_bits` (Q16) in a row of `n` samples.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Taps {
    pub i0: Option<usize>,
    pub i1: Option<usize>,
    /// Q16 weight of `i1`; `i0` has `65536 − w1`.
    pub w1: i64,
}

#[inline(always)]
pub(crate) fn taps(pos_bits: i64, n: usize) -> Taps {
    let x0 = pos_bits >> 16;
    let w1 = pos_bits & 0xffff;
    let idx = |x: i64| if x >= 0 && (x as u64) < n as u64 { Some(x as usize) } else { None };
    Taps { i0: idx(x0), i1: idx(x0 + 1), w1 }
}
