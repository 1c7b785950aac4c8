//! Row-vectorised int8 2D convolution (no scratch).
//!
//! For each output row and output channel, a tile of `TILE` i32 accumulators is updated
//! by one *axpy* per (input channel, ky, kx) tap: `acc[x] += w · (row[x·s + kx − p] − zp)`.
//! The border handling is hoisted out of the hot loop: for every tap the interval of
//! output columns whose input column is inside the image is computed once
//! ([`valid_range`]), so the inner loop is a branch-free zip over two slices. The product
//! `w·(x − zp)` is formed in i16 (|w| ≤ 128, |x − zp| ≤ 255, so it never exceeds 32 640)
//! and widened to i32 — `pmullw` + `pmovsxwd` + `paddd` on x86; on Cortex-M4 LLVM emits
//! `SMLABB` / `MLA` (one MAC per instruction; seen in the thumbv7em-none-eabihf release ELF).
//! On x86-64 the same body is compiled with AVX2 and an 8-lane requantisation, and with
//! AVX-512 VNNI pointwise convs run a `vpdpbusd` GEMM (`x86.rs`). Depthwise (`c_in/groups == 1`) and pointwise (`k == 1`) are the same loop with
//! one tap per input channel, which is why no separate kernels are needed here.

use super::conv::{valid_range, ChannelQuant, validate_conv2d, Conv2d, Conv2dShape, ConvQuant};
use crate::kernels::simd::{self, Simd};
use crate::kernels::KernelError;
use crate::quant::QuantMultiplier;

const TILE: usize = 64;

/// `acc[i] += w · (x[i] − zp)` (contiguous). Written as two passes over 16-lane chunks —
/// i16 products first, then widening adds — so the vectoriser picks 8×i16 lanes for the
/// multiply (`pmullw`) instead of emulating a 32-bit multiply on SSE2.
#[inline(always)]
pub(crate) fn axpy(acc: &mut [i32], x: &[i8], w: i16, zp: i16) {
    let n = acc.len().min(x.len());
    let (acc, x) = (&mut acc[..n], &x[..n]);
    let mut ac = acc.chunks_exact_mut(16);
    let mut xc = x.chunks_exact(16);
    for (a, xs) in (&mut ac).zip(&mut xc) {
        let mut p = [0i16; 16];
        for (pi, &v) in p.iter_mut().zip(xs) {
            *pi = w.wrapping_mul(v as i16 - zp);
        }
        for (ai, &pi) in a.iter_mut().zip(&p) {
            *ai = ai.wrapping_add(pi as i32);
        }
    }
    for (a, &v) in ac.into_remainder().iter_mut().zip(xc.remainder()) {
        *a = a.wrapping_add(w as i32 * (v as i16 - zp) as i32);
    }
}

/// The three taps of one 3-wide filter row, stride 1, added into a tile of accumulators in
/// one pass (the accumulators are loaded and stored once, not once per tap): the columns
/// where all three taps are inside the row take the branch-free loop, the border columns
/// add their valid taps one by one. Integer sums, so the order of the terms is immaterial.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn taps3(acc: &mut [i32], row: &[i8], wk: [i16; 3], zp: i16, ox0: usize, n: usize, pad: usize, w: usize, w_out: usize) {
    let end = ox0 + n;
    let (mut lo, mut hi) = (ox0, end);
    for kx in 0..3 {
        let (l, h) = valid_range(kx, pad, 1, w, w_out);
        lo = lo.max(l);
        hi = hi.min(h);
    }
    let lo = lo.min(end);
    let hi = hi.max(lo);
    for x in (ox0..lo).chain(hi..end) {
        for (kx, &wt) in wk.iter().enumerate() {
            let (l, h) = valid_range(kx, pad, 1, w, w_out);
            if x >= l && x < h {
                acc[x - ox0] = acc[x - ox0].wrapping_add(wt as i32 * (row[x + kx - pad] as i16 - zp) as i32);
            }
        }
    }
    if lo < hi {
        let (base, m) = (lo - pad, hi - lo);
        let tap = |kx: usize| &row[base + kx..base + kx + m];
        let (w0, w1, w2) = (wk[0] as i32, wk[1] as i32, wk[2] as i32);
        let z = zp as i32;
        for (((a, &x0), &x1), &x2) in acc[lo - ox0..hi - ox0].iter_mut().zip(tap(0)).zip(tap(1)).zip(tap(2)) {
            let t = w0 * (x0 as i32 - z) + w1 * (x1 as i32 - z) + w2 * (x2 as i32 - z);
            *a = a.wrapping_add(t);
        }
    }
}

/// `acc[i] += w · (x[i·s] − zp)` (strided).
#[inline(always)]
fn axpy_strided(acc: &mut [i32], x: &[i8], s: usize, w: i16, zp: i16) {
    for (a, &v) in acc.iter_mut().zip(x.iter().step_by(s)) {
        *a = a.wrapping_add(w as i32 * (v as i16 - zp) as i32);
    }
}

/// How a finished row tile of accumulators becomes int8 outputs (the portable loop, or a
/// vector variant instantiated inside a `#[target_feature]` function).
pub(crate) trait RowRequant {
    /// `bound`: a bound on `|acc + bias|` ([`super::conv::acc_bound`]).
    fn row(acc: &[i32], out: &mut [i8], bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>, bound: u64);
}

/// Scalar [`requantize`] per element.
pub(crate) struct PortableRows;

impl RowRequant for PortableRows {
    #[inline(always)]
    fn row(acc: &[i32], out: &mut [i8], bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>, bound: u64) {
        ChannelQuant::bounded(bias, m, q, bound).row(acc, out);
    }
}

/// Bit-exact with [`super::conv2d_reference`] for every shape. Runs the variant
/// [`crate::kernels::simd::active`] names.
pub fn conv2d_direct(
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    // SAFETY: `active()` only names variants the process promised through `simd::select`.
    unsafe { conv2d_direct_on(simd::active(), shape, q, input, weights, output) }
}

/// [`conv2d_direct`] with an explicit variant (tests run every variant the CPU has).
///
/// # Safety
/// The CPU supports `simd` (see [`crate::kernels::simd::select`]).
pub unsafe fn conv2d_direct_on(
    simd: Simd,
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    let plan = validate_conv2d(shape, q, input, weights, output)?;
    let c = Conv2d { shape, plan, q, input };
    match simd {
        // SAFETY: the caller's contract.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { super::x86::conv2d_direct_avx2(&c, weights, output) },
        // SAFETY: the caller's contract (pointwise GEMM with `vpdpbusd`; AVX2 otherwise).
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512Vnni => unsafe { super::x86::conv2d_direct_vnni(&c, weights, output) },
        // Helium requantises the rows four lanes at a time (emulated off the M55).
        Simd::Helium => direct::<super::helium::HeliumRows>(&c, weights, output),
        // The per-channel nine-tap passes pay on the M4/M7 (SMLAD pairs); elsewhere the row
        // passes are as short (M55: LLVM's MVE code; RV32: no paired MACs).
        Simd::ArmDsp if c.shape.kernel == 3 && c.plan.pad == 1 && c.shape.stride == 1 && depthwise3x3_stride(&c).is_none() => {
            conv3x3_channels::<PortableRows, 1>(&c, weights, output)
        }
        _ => direct::<PortableRows>(&c, weights, output),
    }
    Ok(())
}

/// The stride of a call [`depthwise3x3`] takes (one input channel per output channel, 3×3,
/// padding 1, stride 1 or 2), or `None`.
#[inline(always)]
pub(crate) fn depthwise3x3_stride(c: &Conv2d<'_>) -> Option<usize> {
    let ok = c.plan.cin_g == 1 && c.shape.kernel == 3 && c.plan.pad == 1 && matches!(c.shape.stride, 1 | 2);
    ok.then_some(c.shape.stride)
}

/// The kernel body on a validated call: depthwise 3×3 convs of stride 1 or 2 take the
/// one-pass nine-tap kernel ([`depthwise3x3`]), every other shape the row passes
/// ([`direct_rows`]; with the DSP extension other 3×3 stride-1 convs take
/// [`conv3x3_channels`]).
#[inline(always)]
pub(crate) fn direct<R: RowRequant>(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) {
    match depthwise3x3_stride(c) {
        Some(1) => depthwise3x3::<R, 1>(c, weights, output),
        Some(_) => depthwise3x3::<R, 2>(c, weights, output),
        None => direct_rows::<R>(c, weights, output),
    }
}

/// The row passes for every shape (the x86 variants call it for all: their axpy loops
/// are 256-bit vector code, the nine-tap loop is for the scalar and DSP cores).
#[inline(always)]
pub(crate) fn direct_rows<R: RowRequant>(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) {
    let (shape, p, q, input) = (c.shape, &c.plan, c.q, c.input);
    let (h, w, k, s, pad) = (shape.h, shape.w, shape.kernel, shape.stride, p.pad);
    let zp = q.input_zp as i16;
    // One tile for the call, cleared per row tile as far as it is used (a narrow map's rows
    // would otherwise pay a whole-tile memset each).
    let mut tile = [0i32; TILE];
    for o in 0..shape.c_out {
        let g = o / p.cout_g;
        let w_o = &weights[o * p.fan_in..][..p.fan_in];
        let (bias, m) = (q.bias[o], q.multipliers.get(o));
        let bound = super::conv::acc_bound(bias, p.fan_in);
        for oy in 0..p.h_out {
            let out_row = &mut output[(o * p.h_out + oy) * p.w_out..][..p.w_out];
            for (t, out_tile) in out_row.chunks_mut(TILE).enumerate() {
                let ox0 = t * TILE;
                let n = out_tile.len();
                let acc = &mut tile[..n];
                acc.fill(0);
                for i in 0..p.cin_g {
                    let ic = g * p.cin_g + i;
                    for ky in 0..k {
                        let iy = oy * s + ky;
                        if iy < pad || iy - pad >= h {
                            continue;
                        }
                        let row = &input[(ic * h + iy - pad) * w..][..w];
                        let w_row = &w_o[(i * k + ky) * k..][..k];
                        if k == 3 && s == 1 {
                            taps3(acc, row, [w_row[0] as i16, w_row[1] as i16, w_row[2] as i16], zp, ox0, n, pad, w, p.w_out);
                            continue;
                        }
                        for (kx, &wt) in w_row.iter().enumerate() {
                            let (lo, hi) = valid_range(kx, pad, s, w, p.w_out);
                            let (lo, hi) = (lo.max(ox0), hi.min(ox0 + n));
                            if lo >= hi {
                                continue;
                            }
                            let ix0 = lo * s + kx - pad;
                            let dst = &mut acc[lo - ox0..hi - ox0];
                            if s == 1 {
                                axpy(dst, &row[ix0..ix0 + (hi - lo)], wt as i16, zp);
                            } else {
                                axpy_strided(dst, &row[ix0..], s, wt as i16, zp);
                            }
                        }
                    }
                }
                R::row(acc, out_tile, bias, m, q, bound);
            }
        }
    }
}

/// The nine taps of one output row tile `acc` (columns `x0 …`), stride `S` (the calling
/// function's const parameter), padding 1, from the three input rows (`None`: outside the
/// image, read as `zp`), the zero point folded into
/// `zc` (`Σ w·x − zp·Σ w`): the interior columns in one pass ([`nine_taps`] /
/// [`nine_taps_s2`]), the border columns as below. Text shared by [`depthwise3x3`] and
/// [`NineTaps::row`] (a macro, not a function: through a shared function or struct the RV32
/// firmware frame took 1.3 M instructions more).
macro_rules! nine_tap_tile {
    ($rows:expr, $x0:expr, $acc:expr, $zp_row:expr, $wk:expr, $zc:expr, $edge:expr, $zp:expr, $w:expr, $interior_end:expr) => {{
        let (rows, x0, acc, zp_row, wk, zc, edge, zp, w, interior_end): ([Option<&[i8]>; 3], usize, &mut [i32], &[i8], &[i32; 9], i32, &[([i32; 6], i32); 2], i32, usize, usize) =
            ($rows, $x0, $acc, $zp_row, $wk, $zc, $edge, $zp, $w, $interior_end);
        let n = acc.len();
        let (lo, hi) = (x0.max(1), (x0 + n).min(interior_end));
        if lo < hi {
            let m = hi - lo;
            // Input columns S·lo − 1 … S·(hi − 1) + 1: S·(m − 1) + 3 bytes.
            fn win<'a, const S: usize>(r: Option<&'a [i8]>, zp_row: &'a [i8], lo: usize, m: usize) -> &'a [i8] {
                match r {
                    Some(r) => &r[S * lo - 1..S * (lo + m - 1) + 2],
                    None => &zp_row[..S * (m - 1) + 3],
                }
            }
            let taps = rows.map(|r| win::<S>(r, &zp_row, lo, m));
            let dst = &mut acc[lo - x0..hi - x0];
            if S == 1 {
                nine_taps(taps, wk, zc, dst);
            } else {
                nine_taps_s2(taps, wk, zc, dst);
            }
        }
        // Border columns (x = 0 and those whose right tap leaves the row), visited
        // directly (not by testing every column of the tile). The first column's
        // taps are columns 0, 1 and the last one's w − 2, w − 1 (two taps per row,
        // a missing row read as `zp`, the zero point folded as in the interior);
        // only maps one column wide take the taps one by one.
        let left = if x0 == 0 { 0..1 } else { 0..0 };
        for x in left.chain(interior_end.max(x0).max(1)..x0 + n) {
            let two = if w < 2 {
                None
            } else if x == 0 {
                Some((0, &edge[0]))
            } else if S * x + 1 == w {
                Some((w - 2, &edge[1]))
            } else {
                None
            };
            acc[x - x0] = match two {
                Some((c, (we, ze))) => {
                    let mut t = 0i32;
                    for (ky, r) in rows.iter().enumerate() {
                        let r = r.map_or(&zp_row[..2], |r| &r[c..c + 2]);
                        t += we[2 * ky] * r[0] as i32 + we[2 * ky + 1] * r[1] as i32;
                    }
                    t.wrapping_sub(*ze)
                }
                None => {
                    let mut t = 0i32;
                    for (ky, r) in rows.iter().enumerate() {
                        let Some(r) = r else { continue };
                        for kx in 0..3 {
                            if S * x + kx >= 1 && S * x + kx - 1 < w {
                                t = t.wrapping_add(wk[ky * 3 + kx] * (r[S * x + kx - 1] as i32 - zp));
                            }
                        }
                    }
                    t
                }
            };
        }
    }};
}

/// One input channel per output channel, 3×3, padding 1, stride `S` = 1 (the separable
/// blocks' depthwise convs) or 2 (the down blocks'): each output row is one pass over its
/// three input rows `S·oy − 1 … S·oy + 1`, nine taps per pixel with the zero point folded
/// into one constant, `Σ w·x − zp·Σ w`, instead of one row pass per tap that loads and
/// stores the accumulators and subtracts the zero point each time (at stride 2 the general
/// passes' axpy is strided too: ≈ 14 instructions per MAC on the Cortex-M4). A row outside
/// the image reads a row of `zp` (its terms cancel against the constant); the border columns,
/// whose left or right taps fall outside, take two taps per row (`nine_tap_tile!`). Integer
/// sums in another order: bit-exact with the general loop.
#[inline(always)]
pub(crate) fn depthwise3x3<R: RowRequant, const S: usize>(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) {
    let (shape, p, q, input) = (c.shape, &c.plan, c.q, c.input);
    let (h, w, h_out, w_out) = (shape.h, shape.w, p.h_out, p.w_out);
    let zp = q.input_zp as i32;
    let zp_row = [q.input_zp as i8; 2 * TILE + 1];
    let mut acc = [0i32; TILE];
    // Output columns [1, interior_end) have all three taps inside the row (S·ox + 1 ≤ w − 1).
    let interior_end = if w >= 2 { ((w - 2) / S + 1).min(w_out) } else { 0 };
    for o in 0..shape.c_out {
        let plane = &input[(o / p.cout_g) * h * w..][..h * w];
        let wk: [i32; 9] = core::array::from_fn(|i| weights[o * 9 + i] as i32);
        let zc = zp.wrapping_mul(wk.iter().sum::<i32>());
        // The border columns' two taps per row: (kx 1, 2) for the first, (0, 1) for the last.
        let edge: [([i32; 6], i32); 2] = [1, 0].map(|k0| {
            let we: [i32; 6] = core::array::from_fn(|i| wk[(i / 2) * 3 + k0 + i % 2]);
            (we, zp.wrapping_mul(we.iter().sum::<i32>()))
        });
        let (bias, m) = (q.bias[o], q.multipliers.get(o));
        let bound = super::conv::acc_bound(bias, 9);
        for oy in 0..h_out {
            let row = |ky: usize| (S * oy + ky >= 1 && S * oy + ky - 1 < h).then(|| &plane[(S * oy + ky - 1) * w..][..w]);
            let rows = [row(0), row(1), row(2)];
            let out_row = &mut output[(o * h_out + oy) * w_out..][..w_out];
            for (t, out_tile) in out_row.chunks_mut(TILE).enumerate() {
                let x0 = t * TILE;
                let n = out_tile.len();
                let acc = &mut acc[..n];
                nine_tap_tile!(rows, x0, acc, &zp_row, &wk, zc, &edge, zp, w, interior_end);
                R::row(acc, out_tile, bias, m, q, bound);
            }
        }
    }
}

/// A 3×3 conv of stride `S` = 1 or 2, padding 1, with several input channels per group (the
/// heads' one-channel outputs, 16 → 1): per output tile, each input channel's nine taps in
/// one pass ([`NineTaps::row`]) added into the accumulators, instead of three one-row passes
/// per channel ([`taps3`]), each loading and storing every accumulator. Bit-exact with the
/// general loop (integer sums in another order).
#[inline(always)]
pub(crate) fn conv3x3_channels<R: RowRequant, const S: usize>(c: &Conv2d<'_>, weights: &[i8], output: &mut [i8]) {
    let (shape, p, q, input) = (c.shape, &c.plan, c.q, c.input);
    let (h, w, h_out, w_out) = (shape.h, shape.w, p.h_out, p.w_out);
    let zp_row = [q.input_zp as i8; 2 * TILE + 1];
    let mut acc = [0i32; TILE];
    let mut part = [0i32; TILE];
    for o in 0..shape.c_out {
        let g = o / p.cout_g;
        let w_o = &weights[o * p.fan_in..][..p.fan_in];
        let (bias, m) = (q.bias[o], q.multipliers.get(o));
        let bound = super::conv::acc_bound(bias, p.fan_in);
        for oy in 0..h_out {
            let out_row = &mut output[(o * h_out + oy) * w_out..][..w_out];
            for (t, out_tile) in out_row.chunks_mut(TILE).enumerate() {
                let n = out_tile.len();
                let (acc, part) = (&mut acc[..n], &mut part[..n]);
                for i in 0..p.cin_g {
                    let plane = &input[(g * p.cin_g + i) * h * w..][..h * w];
                    let taps = NineTaps::<S>::new(&w_o[i * 9..][..9], q.input_zp, h, w, w_out);
                    if i == 0 {
                        taps.row(plane, oy, t * TILE, &zp_row, acc);
                    } else {
                        taps.row(plane, oy, t * TILE, &zp_row, part);
                        for (a, &v) in acc.iter_mut().zip(part.iter()) {
                            *a = a.wrapping_add(v);
                        }
                    }
                }
                R::row(acc, out_tile, bias, m, q, bound);
            }
        }
    }
}

/// One input channel's 3×3 taps (stride `S`, padding 1) over a row tile, the zero point
/// folded into constants: `Σ w·x − zp·Σ w` (a row or column outside the image read as `zp`,
/// whose terms cancel against the constant): the tile text of [`depthwise3x3`]
/// (`nine_tap_tile!`) for one channel of [`conv3x3_channels`].
pub(crate) struct NineTaps<const S: usize> {
    wk: [i32; 9],
    zc: i32,
    zp: i32,
    /// The border columns' two taps per row: (kx 1, 2) for the first, (0, 1) for the last,
    /// and their constants.
    edge: [([i32; 6], i32); 2],
    h: usize,
    w: usize,
    /// Output columns [1, interior_end) have all three taps inside the row (S·ox + 1 ≤ w − 1).
    interior_end: usize,
}

impl<const S: usize> NineTaps<S> {
    #[inline(always)]
    pub(crate) fn new(w9: &[i8], zp: i32, h: usize, w: usize, w_out: usize) -> Self {
        let wk: [i32; 9] = core::array::from_fn(|i| w9[i] as i32);
        let zc = zp.wrapping_mul(wk.iter().sum::<i32>());
        let edge = [1, 0].map(|k0| {
            let we: [i32; 6] = core::array::from_fn(|i| wk[(i / 2) * 3 + k0 + i % 2]);
            (we, zp.wrapping_mul(we.iter().sum::<i32>()))
        });
        let interior_end = if w >= 2 { ((w - 2) / S + 1).min(w_out) } else { 0 };
        NineTaps { wk, zc, zp, edge, h, w, interior_end }
    }

    /// `acc[x − x0]` for the output columns `x0 … x0 + acc.len()` of output row `oy` of the
    /// channel `plane` (`h × w`); `zp_row` holds at least `2·TILE + 1` bytes of `zp`.
    #[inline(always)]
    pub(crate) fn row(&self, plane: &[i8], oy: usize, x0: usize, zp_row: &[i8], acc: &mut [i32]) {
        let (wk, zc, zp, edge, h, w, interior_end) = (&self.wk, self.zc, self.zp, &self.edge, self.h, self.w, self.interior_end);
        let row = |ky: usize| (S * oy + ky >= 1 && S * oy + ky - 1 < h).then(|| &plane[(S * oy + ky - 1) * w..][..w]);
        let rows = [row(0), row(1), row(2)];
        nine_tap_tile!(rows, x0, acc, zp_row, wk, zc, edge, zp, w, interior_end);
    }
}

/// `dst[i] = Σ_ky Σ_kx w[3·ky + kx] · rows[ky][2·i + kx] − zc` for every `i` (the rows hold
/// `2·dst.len() + 1` bytes): each pixel's first two taps are one 2-byte chunk, its third the
/// first byte of the next chunk.
#[inline(always)]
fn nine_taps_s2(rows: [&[i8]; 3], wk: &[i32; 9], zc: i32, dst: &mut [i32]) {
    let m = dst.len();
    if m == 0 {
        return;
    }
    let [a, b, c] = rows.map(|r| &r[..2 * m + 1]);
    fn taps(r: &[i8], m: usize) -> impl Iterator<Item = (&[i8], i8)> {
        r[..2 * m].chunks_exact(2).zip(r[2..].chunks(2).map(|t| t[0]))
    }
    for (d, ((a, b), c)) in dst.iter_mut().zip(taps(a, m).zip(taps(b, m)).zip(taps(c, m))) {
        let t = wk[0] * a.0[0] as i32 + wk[1] * a.0[1] as i32 + wk[2] * a.1 as i32
            + wk[3] * b.0[0] as i32 + wk[4] * b.0[1] as i32 + wk[5] * b.1 as i32
            + wk[6] * c.0[0] as i32 + wk[7] * c.0[1] as i32 + wk[8] * c.1 as i32;
        *d = t.wrapping_sub(zc);
    }
}

/// `dst[i] = Σ_ky Σ_kx w[3·ky + kx] · rows[ky][i + kx] − zc` for every `i` (the rows hold
/// `dst.len() + 2` bytes). With the DSP extension, pixel pairs run in one `asm!` block
/// ([`super::dsp::nine_taps_pairs`]) and an odd last pixel here.
#[inline(always)]
fn nine_taps(rows: [&[i8]; 3], wk: &[i32; 9], zc: i32, dst: &mut [i32]) {
    let m = dst.len();
    let [a, b, c] = rows.map(|r| &r[..m + 2]);
    // (Not on the M55: there LLVM's MVE code for the loop below is as short.)
    #[cfg(all(target_arch = "arm", target_feature = "dsp", not(urs_mve)))]
    let done = super::dsp::nine_taps_pairs([a, b, c], wk, zc, dst);
    #[cfg(not(all(target_arch = "arm", target_feature = "dsp", not(urs_mve))))]
    let done = 0;
    let taps = a[done..].windows(3).zip(b[done..].windows(3)).zip(c[done..].windows(3));
    for (d, ((a, b), c)) in dst[done..].iter_mut().zip(taps) {
        let t = wk[0] * a[0] as i32 + wk[1] * a[1] as i32 + wk[2] * a[2] as i32
            + wk[3] * b[0] as i32 + wk[4] * b[1] as i32 + wk[5] * b[2] as i32
            + wk[6] * c[0] as i32 + wk[7] * c[1] as i32 + wk[8] * c[2] as i32;
        *d = t.wrapping_sub(zc);
    }
}
