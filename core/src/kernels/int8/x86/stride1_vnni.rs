//! Stride-1 `k × k` convolution (any groups, `k ≤ 7`) as a pixel-lane GEMM with `vpdpbusd`.
//!
//! The im2col kernel ([`super::conv2d_im2col_vnni`]) takes one dot product per output
//! (channel, pixel) and pays a horizontal reduction for each; at this network's fan-ins
//! (`9 · 16 … 9 · 48`) the reductions and the column gathers cost more than the MACs. Here the
//! 16 lanes of a 512-bit register are 16 neighbouring output pixels of one row instead, so no
//! reduction is ever needed:
//! - each input row of a group is stored once, padded and interleaved by channel quads
//!   (`[quad][padded x][4 channel bytes]`, biased to unsigned like [`super::VnniDot`]), in a
//!   ring of `k` rows;
//! - the operand of tap `(ky, kx)` and quad `qd` for pixels `x0 … x0 + 15` is then one
//!   unaligned 64-byte load at padded position `x0 + kx` of row `y + ky`;
//! - each output channel adds `vpdpbusd` of it with its broadcast weight quad (64 MACs per
//!   instruction); up to 16 channels share each load.
//!
//! Bit-exact with the reference for the reasons in [`super`]: i32 wrapping sums of exact
//! products, padding stored as the zero point (its products cancel in the folded bias
//! `bias − (zp + 128) · Σ w`), missing channels of the last quad with weight 0, and the same
//! [`super::requant16`]. The rows and the reordered weights live on the stack (the host's);
//! a conv above [`ROW_BYTES`] / [`WEIGHT_QUADS`] returns `false` and the caller runs the
//! im2col kernel.

use core::arch::x86_64::*;
use core::mem::MaybeUninit;

use super::requant16::{requant16, store16, Rq16};
use super::{Dot4, VnniDot};
use crate::kernels::int8::conv::Conv2d;
use crate::quant::QuantMultiplier;

/// Output pixels per register (16 i32 lanes).
const LANES: usize = 16;
/// Largest kernel size.
const MAX_K: usize = 7;
/// Bytes of the ring of `k` interleaved input rows.
const ROW_BYTES: usize = 96 * 1024;
/// Reordered weight quads of one group (`k² · ⌈c_in/4⌉ · c_out` i32).
const WEIGHT_QUADS: usize = 16 * 1024;
/// Output channels per group (their folded biases and multipliers).
const MAX_CHANNELS: usize = 256;

/// The sizes of one call, derived once.
#[derive(Clone, Copy)]
struct Geometry {
    k: usize,
    pad: usize,
    h: usize,
    w: usize,
    h_out: usize,
    w_out: usize,
    cin: usize,
    cout: usize,
    quads: usize,
    /// Padded positions per quad row (a multiple of [`LANES`]).
    wps: usize,
    /// Bytes of one interleaved row.
    row_len: usize,
}

/// Runs the conv when its shape fits (stride 1, `k ≤ 7`, the stack buffers); `false`
/// (nothing written) otherwise.
///
/// # Safety
/// The CPU supports AVX2, AVX-512 F/BW and AVX-512 VNNI; `c` was validated with `weights`
/// and `output` (`validate_conv2d`).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(in crate::kernels::int8) unsafe fn conv2d_stride1_vnni(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) -> bool {
    let (shape, plan, q) = (c.shape, c.plan, c.q);
    let k = shape.kernel;
    if shape.stride != 1 || k == 0 || k > MAX_K || plan.cout_g > MAX_CHANNELS {
        return false;
    }
    let quads = plan.cin_g.div_ceil(4);
    let wps = (plan.w_out.next_multiple_of(LANES) + k - 1).next_multiple_of(LANES);
    let row_len = quads * wps * 4;
    if k * row_len > ROW_BYTES || k * k * quads * plan.cout_g > WEIGHT_QUADS {
        return false;
    }
    let g = Geometry {
        k,
        pad: plan.pad,
        h: shape.h,
        w: shape.w,
        h_out: plan.h_out,
        w_out: plan.w_out,
        cin: plan.cin_g,
        cout: plan.cout_g,
        quads,
        wps,
        row_len,
    };
    if g.h_out == 0 || g.w_out == 0 || g.cout == 0 {
        return true;
    }
    let mut rows = [MaybeUninit::<u8>::uninit(); ROW_BYTES];
    let mut wq = [MaybeUninit::<i32>::uninit(); WEIGHT_QUADS];
    let mut bias = [0i32; MAX_CHANNELS];
    let mut mult = [QuantMultiplier::default(); MAX_CHANNELS];
    let offset = q.input_zp + VnniDot::BIAS;
    let fan = plan.fan_in;
    let (in_plane, out_plane) = (g.h * g.w, g.h_out * g.w_out);
    for grp in 0..shape.groups {
        let (o_lo, i_lo) = (grp * g.cout, grp * g.cin);
        // Per channel once: the folded bias and the weight quads in tap-major order
        // `[(ky·k + kx)·quads + qd][channel]`.
        for j in 0..g.cout {
            let w_o = &weights[(o_lo + j) * fan..][..fan];
            let wsum = w_o.iter().fold(0i32, |s, &v| s.wrapping_add(v as i32));
            bias[j] = q.bias[o_lo + j].wrapping_sub(offset.wrapping_mul(wsum));
            mult[j] = q.multipliers.get(o_lo + j);
            for t in 0..k * k {
                for qd in 0..quads {
                    let mut b = [0u8; 4];
                    for (r, d) in b.iter_mut().enumerate() {
                        let i = 4 * qd + r;
                        if i < g.cin {
                            *d = w_o[i * k * k + t] as u8;
                        }
                    }
                    wq[(t * quads + qd) * g.cout + j] = MaybeUninit::new(i32::from_le_bytes(b));
                }
            }
        }
        let input = &c.input[i_lo * in_plane..][..g.cin * in_plane];
        let rows_ptr = rows.as_mut_ptr().cast::<u8>();
        // SAFETY (both): the features are this function's contract; `rows` holds
        // `k · row_len ≤ ROW_BYTES` bytes and `wq` the `k²·quads·cout` quads written above.
        unsafe {
            for r in 0..k - 1 {
                build_row(&g, input, q.input_zp, r, rows_ptr.add((r % k) * row_len));
            }
            for y in 0..g.h_out {
                let r = y + k - 1;
                build_row(&g, input, q.input_zp, r, rows_ptr.add((r % k) * row_len));
                let out = &mut output[o_lo * out_plane + y * g.w_out..];
                output_row(&g, rows_ptr, wq.as_ptr().cast::<i32>(), y, &bias, &mult, q, out, out_plane);
            }
        }
    }
    true
}

/// Padded row `r` (input row `r − pad`) of the group's channels into `dst` (`row_len`
/// bytes): `[quad][padded x][4 bytes]`, `x + 128` for real pixels, `zp + 128` for padding,
/// 0 for the missing channels of the last quad (weight 0).
///
/// # Safety
/// AVX2; `dst` is valid for `row_len` bytes.
#[target_feature(enable = "avx2")]
unsafe fn build_row(g: &Geometry, input: &[i8], zp: i32, r: usize, dst: *mut u8) {
    let plane = g.h * g.w;
    let iy = r.wrapping_sub(g.pad);
    let row_ok = r >= g.pad && iy < g.h;
    let flip = _mm_set1_epi8(i8::MIN);
    for qd in 0..g.quads {
        for p0 in (0..g.wps).step_by(LANES) {
            // Input x of padded position p0: p0 − pad; the chunk is interior when all 16 are in [0, w).
            let interior = row_ok && p0 >= g.pad && p0 - g.pad + LANES <= g.w;
            let mut lanes = [_mm_setzero_si128(); 4];
            for (ri, lane) in lanes.iter_mut().enumerate() {
                let ch = 4 * qd + ri;
                if ch >= g.cin {
                    continue;
                }
                let src = &input[ch * plane..][..plane];
                *lane = if interior {
                    let at = &src[iy * g.w + p0 - g.pad..][..LANES];
                    // SAFETY: 16 bytes inside `src` (the slice above).
                    _mm_xor_si128(unsafe { _mm_loadu_si128(at.as_ptr().cast()) }, flip)
                } else {
                    // A border chunk: lanes [j_lo, j_hi) have x = p0 + j − pad in [0, w),
                    // copied in one piece; the rest is padding (the zero point, flipped back
                    // below with the copied bytes).
                    let mut b = [zp as i8; LANES];
                    if row_ok {
                        let j_lo = g.pad.saturating_sub(p0).min(LANES);
                        let j_hi = (g.w + g.pad).saturating_sub(p0).min(LANES);
                        if j_lo < j_hi {
                            let x_lo = p0 + j_lo - g.pad;
                            b[j_lo..j_hi].copy_from_slice(&src[iy * g.w + x_lo..][..j_hi - j_lo]);
                        }
                    }
                    // SAFETY: a 16-byte array.
                    _mm_xor_si128(unsafe { _mm_loadu_si128(b.as_ptr().cast()) }, flip)
                };
            }
            let out = super::interleave_quads(lanes);
            // SAFETY: quad qd's row starts inside `dst`.
            let at = unsafe { dst.add((qd * g.wps + p0) * 4) };
            for (i, v) in out.into_iter().enumerate() {
                // SAFETY: positions p0 … p0 + 15 of quad qd, inside the row (wps is a multiple of 16).
                unsafe { _mm_storeu_si128(at.add(16 * i).cast(), v) };
            }
        }
    }
}

/// Output row `y` of every channel of the group: 16-pixel blocks, channel blocks of 16, 8, 4, 1.
///
/// # Safety
/// The features; the ring holds padded rows `y … y + k − 1`; `wq` the group's quads.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[allow(clippy::too_many_arguments)]
unsafe fn output_row(
    g: &Geometry,
    rows: *const u8,
    wq: *const i32,
    y: usize,
    bias: &[i32; MAX_CHANNELS],
    mult: &[QuantMultiplier; MAX_CHANNELS],
    q: &crate::kernels::int8::ConvQuant<'_>,
    out: &mut [i8],
    out_plane: usize,
) {
    for x0 in (0..g.w_out).step_by(LANES) {
        let n = (g.w_out - x0).min(LANES);
        let mut o = 0;
        while o < g.cout {
            let left = g.cout - o;
            let s = Store { bias, mult, q, out: &mut *out, out_plane, x0, n };
            // SAFETY: forwarded; each block stays inside the group's channels.
            o += unsafe {
                if left >= 16 {
                    channels::<16>(g, rows, wq, y, o, s)
                } else if left >= 8 {
                    channels::<8>(g, rows, wq, y, o, s)
                } else if left >= 4 {
                    channels::<4>(g, rows, wq, y, o, s)
                } else {
                    channels::<1>(g, rows, wq, y, o, s)
                }
            };
        }
    }
}

/// Where a block's outputs go: the group's requantisation and its output rows.
struct Store<'a, 'q> {
    bias: &'a [i32; MAX_CHANNELS],
    mult: &'a [QuantMultiplier; MAX_CHANNELS],
    q: &'a crate::kernels::int8::ConvQuant<'q>,
    out: &'a mut [i8],
    out_plane: usize,
    x0: usize,
    n: usize,
}

/// `NB` channels from `o` for the 16-pixel block at `s.x0`: the sums, requantised and
/// stored (the first `s.n` pixels); returns `NB`.
///
/// # Safety
/// As [`output_row`]; `o + NB ≤ cout`.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn channels<const NB: usize>(g: &Geometry, rows: *const u8, wq: *const i32, y: usize, o: usize, s: Store<'_, '_>) -> usize {
    // SAFETY: forwarded.
    let sums = unsafe { block::<NB>(g, rows, wq, y, s.x0, o) };
    for (b, acc) in sums.into_iter().enumerate() {
        let j = o + b;
        let p = Rq16::new(s.bias[j], s.mult[j], s.q.output_zp, s.q.act_min, s.q.act_max);
        store16(requant16(acc, &p), &mut s.out[j * s.out_plane + s.x0..][..s.n], s.n);
    }
    NB
}

/// The raw sums of `NB` channels from `o` for pixels `x0 … x0 + 15` of output row `y`.
///
/// # Safety
/// As [`output_row`]; `o + NB ≤ cout`.
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[inline]
unsafe fn block<const NB: usize>(g: &Geometry, rows: *const u8, wq: *const i32, y: usize, x0: usize, o: usize) -> [__m512i; NB] {
    let mut acc = [_mm512_setzero_si512(); NB];
    for ky in 0..g.k {
        // SAFETY: slot (y + ky) mod k of the ring.
        let slot = unsafe { rows.add(((y + ky) % g.k) * g.row_len) };
        for kx in 0..g.k {
            // SAFETY: inside the group's quads.
            let wt = unsafe { wq.add((ky * g.k + kx) * g.quads * g.cout + o) };
            for qd in 0..g.quads {
                // SAFETY: positions x0 + kx … x0 + kx + 15 < wps of quad qd (x0 + 16 ≤
                // w_out rounded up to 16, kx ≤ k − 1).
                let a = unsafe { _mm512_loadu_si512(slot.add((qd * g.wps + x0 + kx) * 4).cast()) };
                for (b, s) in acc.iter_mut().enumerate() {
                    // SAFETY: channel o + b < cout of quad row qd.
                    let wv = unsafe { *wt.add(qd * g.cout + b) };
                    *s = _mm512_dpbusd_epi32(*s, a, _mm512_set1_epi32(wv));
                }
            }
        }
    }
    acc
}
