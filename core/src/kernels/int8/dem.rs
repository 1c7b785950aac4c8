//! DEM expansion (NETWORK.md §7) and int8 → fixed-point conversion of head outputs.
//!
//! `D_full(4X + i, 4Y + j) = 4·D(X, Y) + (i − 1.5)·sx(X, Y) + (j − 1.5)·sy(X, Y)`, computed
//! as `(8·D + (2i − 3)·sx + (2j − 3)·sy) / 2` on `I16F16` bits in i64: exact except the
//! final halving (ties away from zero), saturating to `I16F16`. `i` runs along x.

use crate::kernels::{check_len, check_zp, dims, Disp, KernelError};
use crate::quant::{sat_i32, PreparedMultiplier, QuantMultiplier};

/// `round(v / 2)`, ties away from zero (`round_div_i64(v, 2)` without its 128-bit division).
#[inline(always)]
fn half_away(v: i64) -> i64 {
    let q = ((v.unsigned_abs() + 1) >> 1) as i64;
    if v < 0 {
        -q
    } else {
        q
    }
}

/// `disp`, `sx`, `sy` `[h, w]` (1/4 scale, pixels of that scale) → `out` `[4h, 4w]`.
pub fn dem_expand(h: usize, w: usize, disp: &[Disp], sx: &[Disp], sy: &[Disp], out: &mut [Disp]) -> Result<(), KernelError> {
    let n = dims(&[h, w])?;
    check_len("disp", disp.len(), n)?;
    check_len("sx", sx.len(), n)?;
    check_len("sy", sy.len(), n)?;
    check_len("out", out.len(), dims(&[h, w, 16])?)?;
    let wo = 4 * w;
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            let (d, a, b) = (disp[p].to_bits() as i64, sx[p].to_bits() as i64, sy[p].to_bits() as i64);
            for j in 0..4i64 {
                let row = &mut out[(4 * y + j as usize) * wo + 4 * x..][..4];
                for (i, o) in row.iter_mut().enumerate() {
                    let v = 8 * d + (2 * i as i64 - 3) * a + (2 * j - 3) * b;
                    *o = Disp::from_bits(sat_i32(half_away(v)));
                }
            }
        }
    }
    Ok(())
}

/// int8 head output → `I16F16`: `bits = MBQM(q − zp, m)` with `m = scale · 2^16`
/// (computed offline by [`crate::quant::quantize_multiplier`]), saturating.
pub fn dequantize_to_disp(zp: i32, m: QuantMultiplier, src: &[i8], dst: &mut [Disp]) -> Result<(), KernelError> {
    check_zp("zp", zp)?;
    check_len("dst", dst.len(), src.len())?;
    let m = PreparedMultiplier::new(m);
    for (d, &q) in dst.iter_mut().zip(src) {
        *d = Disp::from_bits(m.apply(q as i32 - zp));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_away_is_the_rounded_division_by_two() {
        for v in (-4099i64..=4099).chain([i64::MAX / 3, -(i64::MAX / 3), (1 << 40) + 1, -(1 << 40) - 1]) {
            assert_eq!(half_away(v), crate::quant::round_div_i64(v, 2), "{v}");
        }
    }
}
