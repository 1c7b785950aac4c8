//! int8 3D convolution over `[C, D, H, W]` (the 1/16 cost-volume regularisation):
//! stride 1, zero padding `k/2` on every axis, groups 1, weights OIDHW.

use super::conv::{requantize, valid_range, Conv3dShape, ConvQuant};
use super::conv2d_direct::{axpy, taps3, PortableRows, RowRequant};
use crate::kernels::simd::{self, Simd};
use crate::kernels::{check_len, KernelError};

fn validate(shape: &Conv3dShape, q: &ConvQuant<'_>, input: &[i8], weights: &[i8], output: &[i8]) -> Result<(), KernelError> {
    shape.validate()?;
    q.validate(shape.c_out)?;
    check_len("input", input.len(), shape.input_len())?;
    check_len("weights", weights.len(), shape.weight_len())?;
    check_len("output", output.len(), shape.output_len())
}

/// Reference: `out[o,z,y,x] = requant(Σ_{i,kd,ky,kx} w·(in[i, z+kd−p, y+ky−p, x+kx−p] − zp) + b[o])`.
pub fn conv3d_reference(
    shape: &Conv3dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    validate(shape, q, input, weights, output)?;
    let (d, h, w, k) = (shape.d as isize, shape.h as isize, shape.w as isize, shape.kernel);
    let p = (k / 2) as isize;
    for o in 0..shape.c_out {
        for z in 0..d {
            for y in 0..h {
                for x in 0..w {
                    let mut acc: i32 = 0;
                    for i in 0..shape.c_in {
                        for kd in 0..k {
                            for ky in 0..k {
                                for kx in 0..k {
                                    let (iz, iy, ix) = (z + kd as isize - p, y + ky as isize - p, x + kx as isize - p);
                                    if iz < 0 || iz >= d || iy < 0 || iy >= h || ix < 0 || ix >= w {
                                        continue;
                                    }
                                    let idx = (((i as isize * d + iz) * h + iy) * w + ix) as usize;
                                    let wt = weights[(((o * shape.c_in + i) * k + kd) * k + ky) * k + kx] as i32;
                                    acc = acc.wrapping_add(wt * (input[idx] as i32 - q.input_zp));
                                }
                            }
                        }
                    }
                    let oi = (((o as isize * d + z) * h + y) * w + x) as usize;
                    output[oi] = requantize(acc, q.bias[o], q.multipliers.get(o), q.output_zp, q.act_min, q.act_max);
                }
            }
        }
    }
    Ok(())
}

/// Row-vectorised 3D convolution, bit-exact with [`conv3d_reference`]. Output rows are
/// accumulated in a stack tile, one contiguous axpy per (input channel, kd, ky, kx). Runs
/// the variant [`crate::kernels::simd::active`] names.
pub fn conv3d_direct(
    shape: &Conv3dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    // SAFETY: `active()` only names variants the process promised through `simd::select`.
    unsafe { conv3d_direct_on(simd::active(), shape, q, input, weights, output) }
}

/// [`conv3d_direct`] with an explicit variant.
///
/// # Safety
/// The CPU supports `simd` (see [`crate::kernels::simd::select`]).
pub unsafe fn conv3d_direct_on(
    simd: Simd,
    shape: &Conv3dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    validate(shape, q, input, weights, output)?;
    match simd {
        // SAFETY: the caller's contract.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { super::x86::conv3d_direct_avx2(shape, q, input, weights, output) },
        // SAFETY: the caller's contract (the pixel-lane GEMM where it fits, else the row kernel).
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512Vnni => unsafe {
            if !super::x86::conv3d_vnni(shape, q, input, weights, output) {
                super::x86::conv3d_direct_avx2(shape, q, input, weights, output)
            }
        },
        // The Arm variants (emulated off Arm): im2col + the Helium or DSP dot product where
        // the fan-in fits.
        Simd::Helium => {
            if !super::helium::conv3d_im2col_helium(shape, q, input, weights, output) {
                direct::<PortableRows>(shape, q, input, weights, output)
            }
        }
        Simd::ArmDsp => {
            if !super::dsp::conv3d_im2col_dsp(shape, q, input, weights, output) {
                direct::<PortableRows>(shape, q, input, weights, output)
            }
        }
        _ => direct::<PortableRows>(shape, q, input, weights, output),
    }
    Ok(())
}

/// The kernel body on a validated call.
#[inline(always)]
pub(crate) fn direct<R: RowRequant>(shape: &Conv3dShape, q: &ConvQuant<'_>, input: &[i8], weights: &[i8], output: &mut [i8]) {
    const TILE: usize = 64;
    let (d, h, w, k) = (shape.d, shape.h, shape.w, shape.kernel);
    let pad = k / 2;
    let k3 = k * k * k;
    let zp = q.input_zp as i16;
    let mut tile = [0i32; TILE];
    for o in 0..shape.c_out {
        let w_o = &weights[o * shape.c_in * k3..][..shape.c_in * k3];
        let (bias, m) = (q.bias[o], q.multipliers.get(o));
        let bound = super::conv::acc_bound(bias, shape.c_in * k3);
        for z in 0..d {
            for y in 0..h {
                let out_row = &mut output[((o * d + z) * h + y) * w..][..w];
                for (t, out_tile) in out_row.chunks_mut(TILE).enumerate() {
                    let x0 = t * TILE;
                    let n = out_tile.len();
                    // Cleared as far as used: the 1/16 volume's rows are a few pixels wide.
                    let acc = &mut tile[..n];
                    acc.fill(0);
                    for i in 0..shape.c_in {
                        for kd in 0..k {
                            let iz = z + kd;
                            if iz < pad || iz - pad >= d {
                                continue;
                            }
                            for ky in 0..k {
                                let iy = y + ky;
                                if iy < pad || iy - pad >= h {
                                    continue;
                                }
                                let row = &input[((i * d + iz - pad) * h + iy - pad) * w..][..w];
                                let w_row = &w_o[((i * k + kd) * k + ky) * k..][..k];
                                if k == 3 {
                                    taps3(acc, row, [w_row[0] as i16, w_row[1] as i16, w_row[2] as i16], zp, x0, n, pad, w, w);
                                    continue;
                                }
                                for (kx, &wt) in w_row.iter().enumerate() {
                                    let (lo, hi) = valid_range(kx, pad, 1, w, w);
                                    let (lo, hi) = (lo.max(x0), hi.min(x0 + n));
                                    if lo >= hi {
                                        continue;
                                    }
                                    let ix0 = lo + kx - pad;
                                    axpy(&mut acc[lo - x0..hi - x0], &row[ix0..ix0 + (hi - lo)], wt as i16, zp);
                                }
                            }
                        }
                    }
                    R::row(acc, out_tile, bias, m, q, bound);
                }
            }
        }
    }
}
