//! 256-entry lookup-table activations (sigmoid, tanh, `O_max·tanh`, `1 − σ`, ...).
//!
//! Entry `i` holds the output for the input code `q = i as u8 as i8` (two's complement
//! order, so the lookup is `lut[q as u8 as usize]`, never out of bounds).

use crate::kernels::{check_len, KernelError};
use crate::quant::QParams;

/// Host-side (or load-time): `lut[q] = quantize_out(f(dequantize_in(q)))`. The core has no
/// libm, so the function is a parameter (`f32::tanh` on the host, a measured approximation
/// on a device).
pub fn build_lut(input: QParams, output: QParams, f: fn(f32) -> f32) -> [i8; 256] {
    let mut lut = [0i8; 256];
    for (i, e) in lut.iter_mut().enumerate() {
        let q = i as u8 as i8;
        *e = output.quantize(f(input.dequantize(q)));
    }
    lut
}

/// The table entry of input code `q` (the one indexing convention of every LUT here).
#[inline(always)]
pub fn lookup(lut: &[i8; 256], q: i8) -> i8 {
    lut[q as u8 as usize]
}

/// `dst[i] = lut[src[i]]`; lengths must match.
pub fn apply_lut(lut: &[i8; 256], src: &[i8], dst: &mut [i8]) -> Result<(), KernelError> {
    check_len("dst", dst.len(), src.len())?;
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = lookup(lut, s);
    }
    Ok(())
}

/// In-place variant of [`apply_lut`].
pub fn apply_lut_in_place(lut: &[i8; 256], data: &mut [i8]) {
    for d in data.iter_mut() {
        *d = lookup(lut, *d);
    }
}
