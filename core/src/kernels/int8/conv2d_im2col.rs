//! im2col + dot-product int8 2D convolution (CMSIS-NN style).
//!
//! For each output pixel the receptive field of its group is gathered into a caller-owned
//! column of `c_in/groups · k²` bytes (interior pixels copy whole kernel rows, border
//! pixels fill taps outside the image with `zp_in`, which contributes exactly 0), then
//! every output channel of the group is one dot product of its OIHW weight row with the
//! column. The dot product widens both operands to i16 and accumulates in i32, the shape
//! LLVM lowers to `pmaddwd` on x86 (`SMLAD` on Cortex-M with DSP).

use super::conv::{requantize, validate_conv2d, Conv2dShape, ConvQuant};
use crate::kernels::KernelError;

/// Scratch bytes [`conv2d_im2col`] needs: `c_in/groups · k²`.
pub fn conv2d_im2col_buffer_size(shape: &Conv2dShape) -> usize {
    if shape.groups == 0 {
        return 0;
    }
    (shape.c_in / shape.groups).saturating_mul(shape.kernel.saturating_mul(shape.kernel))
}

/// `Σ w[i]·(x[i] − zp)` with i16 operands and an i32 accumulator.
#[inline(always)]
pub(crate) fn dot_centered(w: &[i8], x: &[i8], zp: i16) -> i32 {
    w.iter()
        .zip(x)
        .fold(0i32, |acc, (&a, &b)| acc.wrapping_add((a as i16 as i32) * ((b as i16 - zp) as i32)))
}

/// Bit-exact with [`super::conv2d_reference`] for every shape.
pub fn conv2d_im2col(
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    scratch: &mut [i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    let p = validate_conv2d(shape, q, input, weights, output)?;
    if scratch.len() < p.fan_in {
        return Err(KernelError::Scratch { needed: p.fan_in, actual: scratch.len() });
    }
    let col = &mut scratch[..p.fan_in];
    let (h, w, k, s, pad) = (shape.h, shape.w, shape.kernel, shape.stride, p.pad);
    let zp = q.input_zp as i16;
    let zp8 = q.input_zp as i8;
    for g in 0..shape.groups {
        for oy in 0..p.h_out {
            let y_in = oy * s >= pad && oy * s + k - pad <= h;
            for ox in 0..p.w_out {
                let interior = y_in && ox * s >= pad && ox * s + k - pad <= w;
                if interior {
                    let (iy0, ix0) = (oy * s - pad, ox * s - pad);
                    for (i, col_c) in col.chunks_exact_mut(k * k).enumerate() {
                        let ic = g * p.cin_g + i;
                        for (ky, dst) in col_c.chunks_exact_mut(k).enumerate() {
                            dst.copy_from_slice(&input[(ic * h + iy0 + ky) * w + ix0..][..k]);
                        }
                    }
                } else {
                    for (i, col_c) in col.chunks_exact_mut(k * k).enumerate() {
                        let ic = g * p.cin_g + i;
                        for (ky, dst) in col_c.chunks_exact_mut(k).enumerate() {
                            let iy = oy * s + ky;
                            if iy < pad || iy - pad >= h {
                                dst.fill(zp8);
                                continue;
                            }
                            let row = &input[(ic * h + iy - pad) * w..][..w];
                            for (kx, d) in dst.iter_mut().enumerate() {
                                let ix = ox * s + kx;
                                *d = if ix < pad || ix - pad >= w { zp8 } else { row[ix - pad] };
                            }
                        }
                    }
                }
                for o in g * p.cout_g..(g + 1) * p.cout_g {
                    let acc = dot_centered(&weights[o * p.fan_in..][..p.fan_in], col, zp);
                    output[(o * p.h_out + oy) * p.w_out + ox] =
                        requantize(acc, q.bias[o], q.multipliers[o], q.output_zp, q.act_min, q.act_max);
                }
            }
        }
    }
    Ok(())
}
