//! fp16 convolutions: f16 weights and activations, f32 bias and accumulation, one rounding
//! per output. Same row-tiled loop structure as [`crate::kernels::int8::conv2d_direct`].

use half::slice::HalfFloatSliceExt;

use super::f16;
use crate::kernels::int8::{Conv2dShape, Conv3dShape};
use crate::kernels::{check_len, KernelError};
use crate::network::Act;

const TILE: usize = 64;
/// Longest input span one output tile reads from a row: `(TILE − 1)·stride + kernel` for the
/// largest stride (8) and kernel (15) a shape may have (`Conv2dShape::plan` checks both).
const SPAN: usize = (TILE - 1) * 8 + 15;

/// The part of `row` one output tile reads, widened to f32 in one bulk conversion (F16C
/// where the CPU has it) instead of one call per multiply-accumulate. Conversion is exact,
/// so the sums are those of converting each element where it is used. Returns the index
/// of `span[0]` in `row`.
#[inline(always)]
fn widen_span(row: &[f16], ox0: usize, n: usize, s: usize, k: usize, pad: usize, span: &mut [f32; SPAN]) -> (usize, usize) {
    let first = (ox0 * s).saturating_sub(pad);
    let end = ((ox0 + n - 1) * s + k).saturating_sub(pad).min(row.len());
    let len = end.saturating_sub(first);
    row[first..first + len].convert_to_f32_slice(&mut span[..len]);
    (first, len)
}

/// Bias, activation and the one rounding to f16 of a tile (bulk conversion, F16C where the
/// CPU has it; round-to-nearest-even either way).
#[inline(always)]
fn finish(acc: &mut [f32], bias: f32, act: Act, out: &mut [f16]) {
    for a in acc.iter_mut() {
        let v = *a + bias;
        *a = match act {
            Act::None => v,
            Act::Relu => {
                if v > 0.0 {
                    v
                } else {
                    0.0
                }
            }
        };
    }
    out.convert_from_f32_slice(acc);
}

/// Output channels [`conv2d`] accumulates together: each widened input span is read by
/// this many filters instead of being converted once per output channel.
const OUT_BLOCK: usize = 8;

/// One output tile's view of a widened input row (stride 1).
struct Tile<'a> {
    span: &'a [f32],
    first: usize,
    ox0: usize,
    n: usize,
    pad: usize,
    w: usize,
    w_out: usize,
}

#[inline(always)]
fn widen<const K: usize>(w: &[f16]) -> [f32; K] {
    let mut out = [0f32; K];
    for (o, v) in out.iter_mut().zip(w) {
        *o = v.to_f32();
    }
    out
}

/// The `K` taps of one filter row added into a tile (stride 1), in kx order per output
/// element as [`conv2d_reference`] adds them, but all `K` in one pass over the tile: the
/// accumulator is loaded and stored once instead of `K` times. Elements where every tap
/// lies inside the row take the branch-free loop; the few at the borders check each tap.
#[inline(always)]
fn taps_unit_stride<const K: usize>(acc: &mut [f32; TILE], wk: &[f32; K], t: &Tile<'_>) {
    let range = |kx: usize| crate::kernels::int8::valid_range_pub(kx, t.pad, 1, t.w, t.w_out);
    let end = t.ox0 + t.n;
    let (mut lo, mut hi) = (t.ox0, end);
    for kx in 0..K {
        let (l, h) = range(kx);
        lo = lo.max(l);
        hi = hi.min(h);
    }
    let lo = lo.min(end);
    let hi = hi.max(lo);
    for x in (t.ox0..lo).chain(hi..end) {
        let mut a = acc[x - t.ox0];
        for (kx, wt) in wk.iter().enumerate() {
            let (l, h) = range(kx);
            if x >= l && x < h {
                a += wt * t.span[x + kx - t.pad - t.first];
            }
        }
        acc[x - t.ox0] = a;
    }
    if lo < hi {
        let (base, m) = (lo - t.pad - t.first, hi - lo);
        let acc = &mut acc[lo - t.ox0..hi - t.ox0];
        let sp = &t.span[base..base + m + K - 1];
        for (x, a) in acc.iter_mut().enumerate() {
            let mut v = *a;
            for (kx, wt) in wk.iter().enumerate() {
                v += wt * sp[x + kx];
            }
            *a = v;
        }
    }
}

/// 2D convolution (CHW, OIHW weights, zero padding `k/2`, any stride and groups).
///
/// Bit-identical with [`conv2d_reference`]: every output element sums the same products in
/// the same order (input channel, then ky, then kx), with one f32 rounding per step. The
/// speed comes from sharing each f16 → f32 span conversion and each tap range among up to
/// `OUT_BLOCK` (8) output channels of a group, and from unit-stride slices that vectorise.
pub fn conv2d(shape: &Conv2dShape, input: &[f16], weights: &[f16], bias: &[f32], act: Act, output: &mut [f16]) -> Result<(), KernelError> {
    let p = shape.plan()?;
    check_len("input", input.len(), shape.input_len())?;
    check_len("weights", weights.len(), shape.weight_len())?;
    check_len("bias", bias.len(), shape.c_out)?;
    check_len("output", output.len(), shape.output_len())?;
    let (h, w, k, s, pad) = (shape.h, shape.w, shape.kernel, shape.stride, p.pad);
    let plane = p.h_out * p.w_out;
    let mut span = [0f32; SPAN];
    let mut o0 = 0;
    while o0 < shape.c_out {
        let g = o0 / p.cout_g;
        // a block never crosses a group boundary (its filters read the same input channels)
        let nb = OUT_BLOCK.min((g + 1) * p.cout_g - o0);
        for oy in 0..p.h_out {
            for ox0 in (0..p.w_out).step_by(TILE) {
                let n = TILE.min(p.w_out - ox0);
                let mut acc = [[0f32; TILE]; OUT_BLOCK];
                for i in 0..p.cin_g {
                    let ic = g * p.cin_g + i;
                    for ky in 0..k {
                        let iy = oy * s + ky;
                        if iy < pad || iy - pad >= h {
                            continue;
                        }
                        let row = &input[(ic * h + iy - pad) * w..][..w];
                        let (first, len) = widen_span(row, ox0, n, s, k, pad, &mut span);
                        let tap0 = (i * k + ky) * k;
                        if s == 1 && (k == 3 || k == 5) {
                            let at = Tile { span: &span[..len], first, ox0, n, pad, w, w_out: p.w_out };
                            for (j, acc_j) in acc[..nb].iter_mut().enumerate() {
                                let wr = &weights[(o0 + j) * p.fan_in + tap0..][..k];
                                if k == 3 {
                                    taps_unit_stride::<3>(acc_j, &widen::<3>(wr), &at);
                                } else {
                                    taps_unit_stride::<5>(acc_j, &widen::<5>(wr), &at);
                                }
                            }
                            continue;
                        }
                        for kx in 0..k {
                            let (lo, hi) = crate::kernels::int8::valid_range_pub(kx, pad, s, w, p.w_out);
                            let (lo, hi) = (lo.max(ox0), hi.min(ox0 + n));
                            if lo >= hi {
                                continue;
                            }
                            let ix0 = lo * s + kx - pad - first;
                            let tap = tap0 + kx;
                            for (j, acc_j) in acc[..nb].iter_mut().enumerate() {
                                let wt = weights[(o0 + j) * p.fan_in + tap].to_f32();
                                let acc_j = &mut acc_j[lo - ox0..hi - ox0];
                                if s == 1 {
                                    for (a, v) in acc_j.iter_mut().zip(&span[ix0..ix0 + (hi - lo)]) {
                                        *a += wt * v;
                                    }
                                } else {
                                    for (a, v) in acc_j.iter_mut().zip(span[ix0..len].iter().step_by(s)) {
                                        *a += wt * v;
                                    }
                                }
                            }
                        }
                    }
                }
                for (j, acc_j) in acc[..nb].iter_mut().enumerate() {
                    let o = o0 + j;
                    finish(&mut acc_j[..n], bias[o], act, &mut output[o * plane + oy * p.w_out + ox0..][..n]);
                }
            }
        }
        o0 += nb;
    }
    Ok(())
}

/// 2D convolution (CHW, OIHW weights, zero padding `k/2`, any stride and groups): the
/// reference loop, one output channel at a time. [`conv2d`] gives bit-identical outputs.
pub fn conv2d_reference(shape: &Conv2dShape, input: &[f16], weights: &[f16], bias: &[f32], act: Act, output: &mut [f16]) -> Result<(), KernelError> {
    let p = shape.plan()?;
    check_len("input", input.len(), shape.input_len())?;
    check_len("weights", weights.len(), shape.weight_len())?;
    check_len("bias", bias.len(), shape.c_out)?;
    check_len("output", output.len(), shape.output_len())?;
    let (h, w, k, s, pad) = (shape.h, shape.w, shape.kernel, shape.stride, p.pad);
    let mut span = [0f32; SPAN];
    for o in 0..shape.c_out {
        let g = o / p.cout_g;
        let w_o = &weights[o * p.fan_in..][..p.fan_in];
        for oy in 0..p.h_out {
            let out_row = &mut output[(o * p.h_out + oy) * p.w_out..][..p.w_out];
            for (t, out_tile) in out_row.chunks_mut(TILE).enumerate() {
                let ox0 = t * TILE;
                let n = out_tile.len();
                let mut acc = [0f32; TILE];
                for i in 0..p.cin_g {
                    let ic = g * p.cin_g + i;
                    for ky in 0..k {
                        let iy = oy * s + ky;
                        if iy < pad || iy - pad >= h {
                            continue;
                        }
                        let row = &input[(ic * h + iy - pad) * w..][..w];
                        let (first, len) = widen_span(row, ox0, n, s, k, pad, &mut span);
                        for kx in 0..k {
                            let wt = w_o[(i * k + ky) * k + kx].to_f32();
                            let (lo, hi) = crate::kernels::int8::valid_range_pub(kx, pad, s, w, p.w_out);
                            let (lo, hi) = (lo.max(ox0), hi.min(ox0 + n));
                            if lo >= hi {
                                continue;
                            }
                            let ix0 = lo * s + kx - pad;
                            let taps = span[ix0 - first..len].iter().step_by(s);
                            for (a, v) in acc[lo - ox0..hi - ox0].iter_mut().zip(taps) {
                                *a += wt * v;
                            }
                        }
                    }
                }
                finish(&mut acc[..n], bias[o], act, out_tile);
            }
        }
    }
    Ok(())
}

/// 3D convolution over `[C, D, H, W]`, stride 1, padding `k/2`, OIDHW weights.
pub fn conv3d(shape: &Conv3dShape, input: &[f16], weights: &[f16], bias: &[f32], act: Act, output: &mut [f16]) -> Result<(), KernelError> {
    shape.validate()?;
    check_len("input", input.len(), shape.input_len())?;
    check_len("weights", weights.len(), shape.weight_len())?;
    check_len("bias", bias.len(), shape.c_out)?;
    check_len("output", output.len(), shape.output_len())?;
    let (d, h, w, k) = (shape.d, shape.h, shape.w, shape.kernel);
    let pad = k / 2;
    let k3 = k * k * k;
    let mut span = [0f32; SPAN];
    for o in 0..shape.c_out {
        for z in 0..d {
            for y in 0..h {
                let out_row = &mut output[((o * d + z) * h + y) * w..][..w];
                for (t, out_tile) in out_row.chunks_mut(TILE).enumerate() {
                    let x0 = t * TILE;
                    let n = out_tile.len();
                    let mut acc = [0f32; TILE];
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
                                let (first, len) = widen_span(row, x0, n, 1, k, pad, &mut span);
                                for kx in 0..k {
                                    let wt = weights[(o * shape.c_in + i) * k3 + (kd * k + ky) * k + kx].to_f32();
                                    let (lo, hi) = crate::kernels::int8::valid_range_pub(kx, pad, 1, w, w);
                                    let (lo, hi) = (lo.max(x0), hi.min(x0 + n));
                                    if lo >= hi {
                                        continue;
                                    }
                                    let ix0 = lo + kx - pad;
                                    for (a, v) in acc[lo - x0..hi - x0].iter_mut().zip(&span[ix0 - first..len]) {
                                        *a += wt * v;
                                    }
                                }
                            }
                        }
                    }
                    finish(&mut acc[..n], bias[o], act, out_tile);
                }
            }
        }
    }
    Ok(())
}
