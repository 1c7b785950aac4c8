//! Reference int8 2D convolution: the definition, written as plainly as possible.

use super::conv::{requantize, validate_conv2d, Conv2dShape, ConvQuant};
use crate::kernels::KernelError;

/// ```text
/// out[o,y,x] = clamp(MBQM(Σ_{i∈group(o),ky,kx} w[o,i,ky,kx]·(in[i, y·s+ky−p, x·s+kx−p] − zp_in)
///                         + bias[o], m[o]) + zp_out, act_min, act_max)
/// ```
/// Taps outside the image contribute 0.
pub fn conv2d_reference(
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    let p = validate_conv2d(shape, q, input, weights, output)?;
    let (h, w, k, s) = (shape.h as isize, shape.w as isize, shape.kernel, shape.stride);
    for o in 0..shape.c_out {
        let g = o / p.cout_g;
        for oy in 0..p.h_out {
            for ox in 0..p.w_out {
                let mut acc: i32 = 0;
                for i in 0..p.cin_g {
                    let ic = g * p.cin_g + i;
                    for ky in 0..k {
                        for kx in 0..k {
                            let iy = (oy * s + ky) as isize - p.pad as isize;
                            let ix = (ox * s + kx) as isize - p.pad as isize;
                            if iy < 0 || iy >= h || ix < 0 || ix >= w {
                                continue;
                            }
                            let x = input[(ic * shape.h + iy as usize) * shape.w + ix as usize] as i32;
                            let wt = weights[((o * p.cin_g + i) * k + ky) * k + kx] as i32;
                            acc = acc.wrapping_add(wt * (x - q.input_zp));
                        }
                    }
                }
                output[(o * p.h_out + oy) * p.w_out + ox] =
                    requantize(acc, q.bias[o], q.multipliers.get(o), q.output_zp, q.act_min, q.act_max);
            }
        }
    }
    Ok(())
}
