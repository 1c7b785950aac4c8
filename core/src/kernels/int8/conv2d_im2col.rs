//! im2col + dot-product int8 2D convolution (CMSIS-NN style).
//!
//! Output pixels of a group are processed [`COLS`] at a time: the receptive field of each is
//! gathered into a caller-owned column of `c_in/groups · k²` bytes (interior pixels copy
//! whole kernel rows, border pixels fill taps outside the image with `zp_in`, which
//! contributes exactly 0), then every output channel of the group is one pass over its
//! OIHW weight row that produces the dot products with all columns at once (each weight is
//! loaded and widened once per `COLS` pixels). The portable dot product runs on the raw
//! bytes (the zero point folded into the bias as `zp·Σw` once per channel and call) with i32
//! products and accumulator. Variants: AVX2 (`vpmaddwd`) and AVX-512 VNNI
//! (`vpdpbusd`) in `x86.rs` with their own driver (zero point folded into the bias, 8-lane
//! requantisation); Armv7E-M DSP (`SXTAB16` + `SMLAD`) in `dsp.rs`, which swaps only the
//! dot product; Helium (`VMLADAVA.S8` on the raw columns) in `helium.rs`, which reuses this
//! driver with its own four-column dot product.

use super::conv::{validate_conv2d, ChannelQuant, Conv2d, Conv2dPlan, Conv2dShape, ConvQuant};
use crate::kernels::simd::{self, Simd};
use crate::kernels::KernelError;
use crate::quant::QuantMultiplier;

/// Output pixels per weight pass.
pub const COLS: usize = 4;

/// Scratch bytes [`conv2d_im2col`] needs: `COLS · c_in/groups · k²`.
pub fn conv2d_im2col_buffer_size(shape: &Conv2dShape) -> usize {
    if shape.groups == 0 {
        return 0;
    }
    (shape.c_in / shape.groups).saturating_mul(shape.kernel.saturating_mul(shape.kernel)).saturating_mul(COLS)
}

/// `Σ w[i]·x[i]` with i32 products and accumulator (the zero point is folded into the bias).
#[inline(always)]
fn dot1(w: &[i8], x: &[i8]) -> i32 {
    w.iter().zip(x).fold(0i32, |acc, (&a, &b)| acc.wrapping_add(a as i32 * b as i32))
}

/// Four dot products of one weight row with four columns, four weights per iteration: on
/// cores without SIMD (RV32IMAC) the loop counter, the five pointer increments and the
/// branch are shared by 16 MACs instead of 4 (`lb` + `mul` + `add` per MAC remain).
#[cfg(target_arch = "riscv32")]
#[inline(always)]
fn dot4(w: &[i8], c: [&[i8]; 4]) -> [i32; 4] {
    let n = w.len();
    let (c0, c1, c2, c3) = (&c[0][..n], &c[1][..n], &c[2][..n], &c[3][..n]);
    let mut a = [0i32; 4];
    let quads = w.chunks_exact(4).zip(c0.chunks_exact(4)).zip(c1.chunks_exact(4)).zip(c2.chunks_exact(4)).zip(c3.chunks_exact(4));
    for ((((wq, x0), x1), x2), x3) in quads {
        for k in 0..4 {
            let wk = wq[k] as i32;
            a[0] = a[0].wrapping_add(wk * x0[k] as i32);
            a[1] = a[1].wrapping_add(wk * x1[k] as i32);
            a[2] = a[2].wrapping_add(wk * x2[k] as i32);
            a[3] = a[3].wrapping_add(wk * x3[k] as i32);
        }
    }
    for i in n & !3..n {
        let wi = w[i] as i32;
        a[0] = a[0].wrapping_add(wi * c0[i] as i32);
        a[1] = a[1].wrapping_add(wi * c1[i] as i32);
        a[2] = a[2].wrapping_add(wi * c2[i] as i32);
        a[3] = a[3].wrapping_add(wi * c3[i] as i32);
    }
    a
}

/// Two weight rows with four columns: `[[a·c0 … a·c3], [b·c0 … b·c3]]`.
///
/// Four taps per loop pass in one `asm!` block: 24 `lb`, 32 `mul` + 32 `add`, six pointer
/// increments and a branch per 32 MACs (2.97 instructions per MAC). The one-tap Rust loop
/// ran 29 instructions per 8 MACs (3.6), and LLVM spilled the same loop unrolled in Rust
/// (it hoisted every load of the pass). The tail taps stay in Rust.
#[cfg(target_arch = "riscv32")]
#[inline(always)]
fn dot_2x4(wa: &[i8], wb: &[i8], c: [&[i8]; 4]) -> [[i32; 4]; 2] {
    let n = wa.len();
    let (wb, c0, c1, c2, c3) = (&wb[..n], &c[0][..n], &c[1][..n], &c[2][..n], &c[3][..n]);
    let (mut a, mut b) = ([0i32; 4], [0i32; 4]);
    let quads = n / 4;
    if quads > 0 {
        // SAFETY: every pointer reads `4 · quads ≤ n` bytes of a slice of `n` (checked above by
        // the re-slicing); the block touches only the named registers and no stack.
        unsafe {
            core::arch::asm!(
                "1:",
                "lb {w0}, 0({pa})", "lb {w1}, 0({pb})",
                "lb {x0}, 0({p0})", "lb {x1}, 0({p1})", "lb {x2}, 0({p2})", "lb {x3}, 0({p3})",
                "mul {t}, {w0}, {x0}", "add {a0}, {a0}, {t}", "mul {t}, {w0}, {x1}", "add {a1}, {a1}, {t}",
                "mul {t}, {w0}, {x2}", "add {a2}, {a2}, {t}", "mul {t}, {w0}, {x3}", "add {a3}, {a3}, {t}",
                "mul {t}, {w1}, {x0}", "add {b0}, {b0}, {t}", "mul {t}, {w1}, {x1}", "add {b1}, {b1}, {t}",
                "mul {t}, {w1}, {x2}", "add {b2}, {b2}, {t}", "mul {t}, {w1}, {x3}", "add {b3}, {b3}, {t}",
                "lb {w0}, 1({pa})", "lb {w1}, 1({pb})",
                "lb {x0}, 1({p0})", "lb {x1}, 1({p1})", "lb {x2}, 1({p2})", "lb {x3}, 1({p3})",
                "mul {t}, {w0}, {x0}", "add {a0}, {a0}, {t}", "mul {t}, {w0}, {x1}", "add {a1}, {a1}, {t}",
                "mul {t}, {w0}, {x2}", "add {a2}, {a2}, {t}", "mul {t}, {w0}, {x3}", "add {a3}, {a3}, {t}",
                "mul {t}, {w1}, {x0}", "add {b0}, {b0}, {t}", "mul {t}, {w1}, {x1}", "add {b1}, {b1}, {t}",
                "mul {t}, {w1}, {x2}", "add {b2}, {b2}, {t}", "mul {t}, {w1}, {x3}", "add {b3}, {b3}, {t}",
                "lb {w0}, 2({pa})", "lb {w1}, 2({pb})",
                "lb {x0}, 2({p0})", "lb {x1}, 2({p1})", "lb {x2}, 2({p2})", "lb {x3}, 2({p3})",
                "mul {t}, {w0}, {x0}", "add {a0}, {a0}, {t}", "mul {t}, {w0}, {x1}", "add {a1}, {a1}, {t}",
                "mul {t}, {w0}, {x2}", "add {a2}, {a2}, {t}", "mul {t}, {w0}, {x3}", "add {a3}, {a3}, {t}",
                "mul {t}, {w1}, {x0}", "add {b0}, {b0}, {t}", "mul {t}, {w1}, {x1}", "add {b1}, {b1}, {t}",
                "mul {t}, {w1}, {x2}", "add {b2}, {b2}, {t}", "mul {t}, {w1}, {x3}", "add {b3}, {b3}, {t}",
                "lb {w0}, 3({pa})", "lb {w1}, 3({pb})",
                "lb {x0}, 3({p0})", "lb {x1}, 3({p1})", "lb {x2}, 3({p2})", "lb {x3}, 3({p3})",
                "mul {t}, {w0}, {x0}", "add {a0}, {a0}, {t}", "mul {t}, {w0}, {x1}", "add {a1}, {a1}, {t}",
                "mul {t}, {w0}, {x2}", "add {a2}, {a2}, {t}", "mul {t}, {w0}, {x3}", "add {a3}, {a3}, {t}",
                "mul {t}, {w1}, {x0}", "add {b0}, {b0}, {t}", "mul {t}, {w1}, {x1}", "add {b1}, {b1}, {t}",
                "mul {t}, {w1}, {x2}", "add {b2}, {b2}, {t}", "mul {t}, {w1}, {x3}", "add {b3}, {b3}, {t}",
                "addi {pa}, {pa}, 4", "addi {pb}, {pb}, 4", "addi {p0}, {p0}, 4",
                "addi {p1}, {p1}, 4", "addi {p2}, {p2}, 4", "addi {p3}, {p3}, 4",
                "bltu {pa}, {end}, 1b",
                pa = inout(reg) wa.as_ptr() => _, pb = inout(reg) wb.as_ptr() => _,
                p0 = inout(reg) c0.as_ptr() => _, p1 = inout(reg) c1.as_ptr() => _,
                p2 = inout(reg) c2.as_ptr() => _, p3 = inout(reg) c3.as_ptr() => _,
                end = in(reg) wa.as_ptr().add(4 * quads),
                a0 = inout(reg) a[0], a1 = inout(reg) a[1], a2 = inout(reg) a[2], a3 = inout(reg) a[3],
                b0 = inout(reg) b[0], b1 = inout(reg) b[1], b2 = inout(reg) b[2], b3 = inout(reg) b[3],
                w0 = out(reg) _, w1 = out(reg) _, x0 = out(reg) _, x1 = out(reg) _,
                x2 = out(reg) _, x3 = out(reg) _, t = out(reg) _,
                options(nostack, readonly, preserves_flags),
            );
        }
    }
    for i in 4 * quads..n {
        let (x0, x1, x2, x3) = (c0[i] as i32, c1[i] as i32, c2[i] as i32, c3[i] as i32);
        let (wai, wbi) = (wa[i] as i32, wb[i] as i32);
        a[0] = a[0].wrapping_add(wai * x0);
        a[1] = a[1].wrapping_add(wai * x1);
        a[2] = a[2].wrapping_add(wai * x2);
        a[3] = a[3].wrapping_add(wai * x3);
        b[0] = b[0].wrapping_add(wbi * x0);
        b[1] = b[1].wrapping_add(wbi * x1);
        b[2] = b[2].wrapping_add(wbi * x2);
        b[3] = b[3].wrapping_add(wbi * x3);
    }
    [a, b]
}

/// Four dot products of one weight row with four columns.
#[cfg(not(target_arch = "riscv32"))]
#[inline(always)]
fn dot4(w: &[i8], c: [&[i8]; 4]) -> [i32; 4] {
    let n = w.len();
    let (c0, c1, c2, c3) = (&c[0][..n], &c[1][..n], &c[2][..n], &c[3][..n]);
    let (mut a0, mut a1, mut a2, mut a3) = (0i32, 0i32, 0i32, 0i32);
    for i in 0..n {
        let wi = w[i] as i32;
        a0 = a0.wrapping_add(wi * c0[i] as i32);
        a1 = a1.wrapping_add(wi * c1[i] as i32);
        a2 = a2.wrapping_add(wi * c2[i] as i32);
        a3 = a3.wrapping_add(wi * c3[i] as i32);
    }
    [a0, a1, a2, a3]
}

/// Gathers the receptive field of output pixel `(oy, ox)` of group `g` into `col`.
/// Monomorphised for the common kernel sizes, so that an interior pixel's row copies are
/// constant-size moves: a `memcpy` call per 3-byte row was 4 % of a frame, and a copy
/// dispatching on the row length per row still a quarter of the VNNI kernel's time.
#[inline(always)]
pub(super) fn fill(col: &mut [i8], c: &Conv2d<'_>, g: usize, oy: usize, ox: usize) {
    match c.shape.kernel {
        1 => fill_k::<1>(col, c, g, oy, ox),
        3 => fill_k::<3>(col, c, g, oy, ox),
        5 => fill_k::<5>(col, c, g, oy, ox),
        _ => fill_k::<0>(col, c, g, oy, ox),
    }
}

/// [`fill`] for kernel size `K` (`0`: the shape's, not known at compile time).
#[inline(always)]
fn fill_k<const K: usize>(col: &mut [i8], c: &Conv2d<'_>, g: usize, oy: usize, ox: usize) {
    let (s, p) = (c.shape, &c.plan);
    let k = if K == 0 { s.kernel } else { K };
    let (h, w, st, pad) = (s.h, s.w, s.stride, p.pad);
    let zp8 = c.q.input_zp as i8;
    let interior = oy * st >= pad && oy * st + k - pad <= h && ox * st >= pad && ox * st + k - pad <= w;
    if interior {
        let (iy0, ix0) = (oy * st - pad, ox * st - pad);
        #[cfg(all(target_arch = "arm", target_feature = "dsp"))]
        if K == 3 {
            let start = ((g * p.cin_g) * h + iy0) * w + ix0;
            super::dsp::gather3x3(col, c.input, start, h * w, w, p.cin_g);
            return;
        }
        for (i, col_c) in col.chunks_exact_mut(k * k).enumerate() {
            let ic = g * p.cin_g + i;
            for (ky, dst) in col_c.chunks_exact_mut(k).enumerate() {
                dst.copy_from_slice(&c.input[(ic * h + iy0 + ky) * w + ix0..][..k]);
            }
        }
        return;
    }
    if K == 3 && st == 1 && pad == 1 {
        // (Not on the RV32: without unaligned loads its word reads are four byte loads.)
        let base = g * p.cin_g * h * w;
        let done = !cfg!(target_arch = "riscv32") && match (ox == 0, ox + 1 >= w) {
            (false, false) => fill_border3x3::<0>(col, c.input, base, h, w, p.cin_g, oy, ox, zp8),
            (true, false) => fill_border3x3::<1>(col, c.input, base, h, w, p.cin_g, oy, ox, zp8),
            (false, true) => fill_border3x3::<2>(col, c.input, base, h, w, p.cin_g, oy, ox, zp8),
            (true, true) => false,
        };
        if done {
            return;
        }
        // A border pixel of the common 3×3 conv: which of its rows and outer columns fall
        // outside is known once for the pixel, not tested per tap and channel.
        let (top, bottom) = (oy == 0, oy + 1 >= h);
        let (left, right) = (ox == 0, ox + 1 >= w);
        for (i, col_c) in col.chunks_exact_mut(9).enumerate() {
            let plane = &c.input[(g * p.cin_g + i) * h * w..][..h * w];
            for (ky, dst) in col_c.chunks_exact_mut(3).enumerate() {
                if (ky == 0 && top) || (ky == 2 && bottom) {
                    dst.fill(zp8);
                    continue;
                }
                let r = &plane[(oy + ky - 1) * w..][..w];
                dst[0] = if left { zp8 } else { r[ox - 1] };
                dst[1] = r[ox];
                dst[2] = if right { zp8 } else { r[ox + 1] };
            }
        }
        return;
    }
    for (i, col_c) in col.chunks_exact_mut(k * k).enumerate() {
        let ic = g * p.cin_g + i;
        for (ky, dst) in col_c.chunks_exact_mut(k).enumerate() {
            let iy = oy * st + ky;
            if iy < pad || iy - pad >= h {
                dst.fill(zp8);
                continue;
            }
            let row = &c.input[(ic * h + iy - pad) * w..][..w];
            for (kx, d) in dst.iter_mut().enumerate() {
                let ix = ox * st + kx;
                *d = if ix < pad || ix - pad >= w { zp8 } else { row[ix - pad] };
            }
        }
    }
}

/// A border pixel's 3×3 receptive field (stride 1, padding 1) over `channels` planes from
/// `base` into `col` (`9·channels` bytes), each kernel row as one unaligned word: `SIDE` 0
/// (the pixel is in the top or bottom row only) reads the 4 bytes from `x − 1`, 1 (left
/// column) the 4 from `x` shifted up by a byte with `zp` below, 2 (right column) the 2 from
/// `x − 1` with `zp` above; each word is stored whole, its fourth byte overwritten by the
/// next row (the column's last row: exactly 3 bytes). Rows outside the image are read from
/// the pixel's own row, then overwritten with `zp` in a second pass, so the copy loop has no
/// branch. About 8 instructions per channel and row instead of ~4 per byte. Returns `false`
/// (nothing written) where a read could leave `input` (the last rows of the last plane, a
/// map narrower than the reads); the caller's byte loop runs then.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn fill_border3x3<const SIDE: u8>(col: &mut [i8], input: &[i8], base: usize, h: usize, w: usize, channels: usize, oy: usize, ox: usize, zp8: i8) -> bool {
    let n = 9 * channels;
    if channels == 0 || w < 2 || oy >= h || ox >= w || col.len() < n {
        return false;
    }
    let inside = |ky: usize| oy + ky >= 1 && oy + ky - 1 < h;
    let row = |ky: usize| if inside(ky) { (oy + ky - 1) * w } else { oy * w };
    let rows = [row(0), row(1), row(2)];
    let (from, len) = match SIDE {
        1 => (ox, 4),
        2 => (ox - 1, 2),
        _ => (ox - 1, 4),
    };
    let hw = h * w;
    let last = base + (channels - 1) * hw + rows[2].max(rows[0]) + from + len;
    if last > input.len() {
        return false;
    }
    let zp = zp8 as u8 as u32;
    let src = input.as_ptr();
    let read = |at: usize| -> u32 {
        // SAFETY: `at` is `base + c·hw + rows[ky] + from` for c < channels, at most
        // `last − len` (checked above), and `len` bytes are read.
        unsafe {
            let p = src.add(at);
            match SIDE {
                1 => (u32::from_le_bytes(core::ptr::read_unaligned(p as *const [u8; 4])) << 8) | zp,
                2 => u16::from_le_bytes(core::ptr::read_unaligned(p as *const [u8; 2])) as u32 | (zp << 16),
                _ => u32::from_le_bytes(core::ptr::read_unaligned(p as *const [u8; 4])),
            }
        }
    };
    let dst = col[..n].as_mut_ptr();
    let mut at = base + from;
    for c in 0..channels {
        for (ky, &r) in rows.iter().enumerate() {
            let k = 9 * c + 3 * ky;
            let v = read(at + r).to_le_bytes();
            // SAFETY: every row but the column's last (k ≤ n − 6) writes the 4 bytes at k,
            // which end at k + 4 ≤ n − 2; the last (k = n − 3) exactly 3: all inside `col[..n]`.
            unsafe {
                if k + 3 == n {
                    core::ptr::copy_nonoverlapping(v.as_ptr(), dst.add(k) as *mut u8, 3);
                } else {
                    core::ptr::write_unaligned(dst.add(k) as *mut [u8; 4], v);
                }
            }
        }
        at += hw;
    }
    for ky in (0..3).filter(|&ky| !inside(ky)) {
        for t in col[..n].chunks_exact_mut(9) {
            t[3 * ky..3 * ky + 3].fill(zp8);
        }
    }
    true
}

/// Bit-exact with [`super::conv2d_reference`] for every shape. Runs the variant
/// [`crate::kernels::simd::active`] names.
pub fn conv2d_im2col(
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    scratch: &mut [i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    // SAFETY: `active()` only names variants the process promised through `simd::select`.
    unsafe { conv2d_im2col_on(simd::active(), shape, q, input, weights, scratch, output) }
}

/// [`conv2d_im2col`] with an explicit variant (tests run every variant the CPU has).
///
/// # Safety
/// The CPU supports `simd` (see [`crate::kernels::simd::select`]).
pub unsafe fn conv2d_im2col_on(
    simd: Simd,
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    scratch: &mut [i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    let plan: Conv2dPlan = validate_conv2d(shape, q, input, weights, output)?;
    let need = COLS * plan.fan_in;
    if scratch.len() < need {
        return Err(KernelError::Scratch { needed: need, actual: scratch.len() });
    }
    let c = Conv2d { shape, plan, q, input };
    let cols = &mut scratch[..need];
    match simd {
        // SAFETY (both): the caller's contract.
        #[cfg(target_arch = "x86_64")]
        Simd::Avx512Vnni => unsafe {
            // Stride 1: the pixel-lane GEMM (no per-output reduction); else the dot products.
            if !super::x86::conv2d_stride1_vnni(&c, weights, output) {
                super::x86::conv2d_im2col_vnni(&c, weights, cols, output)
            }
        },
        #[cfg(target_arch = "x86_64")]
        Simd::Avx2 => unsafe { super::x86::conv2d_im2col_avx2(&c, weights, cols, output) },
        // On Arm with DSP the real instructions, elsewhere their emulation (for tests).
        Simd::ArmDsp => super::dsp::conv2d_im2col_dsp(&c, weights, cols, output),
        Simd::Helium => super::helium::conv2d_im2col_helium(&c, weights, cols, output),
        _ => im2col_with(&c, weights, cols, output, PortableBlock),
    }
    Ok(())
}

/// Output channels whose folded biases and requantisation [`im2col_with`] prepares at once
/// (1.1 KiB of stack); a conv with more gathers its columns once per block.
const CH_BLOCK: usize = 32;

/// The [`COLS`] columns of the adjacent pixels `p … p + 3` of a pointwise conv (1×1,
/// stride 1) gathered together: per input channel the four bytes at `base + c·px + p` go to the
/// four columns (`cols`: `COLS · fan` bytes, column `j` at `j · fan`), one pass over the
/// channels instead of one per column (each column's byte-by-byte copy cost about three
/// instructions per byte on the M55 and the RV32). Returns `false` (nothing written) when
/// the input is shorter than the call's shape says (never for a validated call), so the
/// caller's per-column path runs.
#[inline(always)]
fn fill_quad_pointwise(input: &[i8], base: usize, px: usize, p: usize, fan: usize, cols: &mut [i8]) -> bool {
    // The last byte read: channel fan − 1, pixel p + 3.
    let Some(last) = fan.checked_sub(1).and_then(|f| f.checked_mul(px)).and_then(|o| o.checked_add(base + p + COLS - 1)) else {
        return false;
    };
    if last >= input.len() || cols.len() < COLS * fan {
        return false;
    }
    let (c0, rest) = cols.split_at_mut(fan);
    let (c1, rest) = rest.split_at_mut(fan);
    let (c2, c3) = rest.split_at_mut(fan);
    let src = input[base + p..].as_ptr();
    for (c, (((d0, d1), d2), d3)) in c0.iter_mut().zip(c1.iter_mut()).zip(c2.iter_mut()).zip(c3[..fan].iter_mut()).enumerate() {
        // SAFETY: channel c < fan reads the bytes at base + p + c·px … + 3, at most `last`
        // < input.len() (checked above).
        let q = unsafe { [*src.add(c * px), *src.add(c * px + 1), *src.add(c * px + 2), *src.add(c * px + 3)] };
        (*d0, *d1, *d2, *d3) = (q[0], q[1], q[2], q[3]);
    }
    true
}

/// How a variant of [`im2col_with`] runs one block of `COLS` columns against output channels.
pub(super) trait ChannelBlock {
    /// One channel: weight row `w`, record `cq`, its `COLS` outputs `out`.
    fn one(&self, w: &[i8], cols: [&[i8]; COLS], cq: &ChannelQuant, out: &mut [i8]);
    /// Channels `j = 0, 1, …`: weight rows `w[j·fan..][..fan]`, records `cqs[j]`, outputs
    /// `out[j·npix + p0..][..COLS]` (a variant may run them in one loop of its own).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn rows(&self, w: &[i8], fan: usize, cols: [&[i8]; COLS], cqs: &[ChannelQuant], out: &mut [i8], npix: usize, p0: usize) {
        for ((w_o, cq), out_o) in w.chunks_exact(fan).zip(cqs).zip(out.chunks_mut(npix)) {
            self.one(w_o, cols, cq, &mut out_o[p0..p0 + COLS]);
        }
    }
}

/// The portable dot product and requantisation.
struct PortableBlock;

impl ChannelBlock for PortableBlock {
    #[inline(always)]
    fn one(&self, w: &[i8], cols: [&[i8]; COLS], cq: &ChannelQuant, out: &mut [i8]) {
        for (y, a) in out.iter_mut().zip(dot4(w, cols)) {
            *y = cq.apply(a);
        }
    }
}

/// The portable driver. `block(w, cols, cq, out)` writes the requantised dot products of one
/// weight row with [`COLS`] raw columns into `out[..COLS]` (`cq` is the channel's prepared
/// requantisation, its bias with the zero point folded in); a last block of fewer pixels is
/// done here, scalar.
#[inline(always)]
pub(super) fn im2col_with(
    c: &Conv2d<'_>,
    weights: &[i8],
    cols: &mut [i8],
    output: &mut [i8],
    block: impl ChannelBlock,
) {
    let (shape, plan, q) = (c.shape, c.plan, c.q);
    let fan = plan.fan_in;
    let zp = q.input_zp;
    let npix = plan.h_out * plan.w_out;
    let pointwise = shape.kernel == 1 && shape.stride == 1 && plan.pad == 0;
    let mut prepared = [ChannelQuant::new(0, QuantMultiplier { multiplier: 0, shift: 0 }, q); CH_BLOCK];
    for g in 0..shape.groups {
        // Σ w·(x − zp) = Σ w·x − zp·Σw (exact in wrapping i32): the dot products run on the
        // raw columns and the zero point is folded into each channel's bias, once per call.
        let (o_first, o_end) = (g * plan.cout_g, (g + 1) * plan.cout_g);
        for ob in (o_first..o_end).step_by(CH_BLOCK) {
            let oe = (ob + CH_BLOCK).min(o_end);
            for (o, cq) in (ob..oe).zip(prepared.iter_mut()) {
                let w_sum = weights[o * fan..][..fan].iter().fold(0i32, |s, &v| s.wrapping_add(v as i32));
                // The bound is of the true sum, which the fold leaves unchanged.
                let bound = super::conv::acc_bound(q.bias[o], fan);
                *cq = ChannelQuant::bounded(q.bias[o].wrapping_sub(w_sum.wrapping_mul(zp)), q.multipliers.get(o), q, bound);
            }
            #[cfg(target_arch = "riscv32")]
            let narrow = prepared[..oe - ob].iter().all(ChannelQuant::narrow_ok);
            let mut p0 = 0;
            while p0 < npix {
                let n = (npix - p0).min(COLS);
                if n < COLS || !(pointwise && fill_quad_pointwise(c.input, g * plan.cin_g * npix, npix, p0, fan, cols)) {
                    for (j, col) in cols.chunks_exact_mut(fan).take(n).enumerate() {
                        let p = p0 + j;
                        fill(col, c, g, p / plan.w_out, p % plan.w_out);
                    }
                }
                if n < COLS {
                    for (o, cq) in (ob..oe).zip(&prepared[..oe - ob]) {
                        let w_o = &weights[o * fan..][..fan];
                        for (j, col) in cols.chunks_exact(fan).take(n).enumerate() {
                            output[o * npix + p0 + j] = cq.apply(dot1(w_o, col));
                        }
                    }
                    p0 += n;
                    continue;
                }
                let (c0, rest) = cols.split_at(fan);
                let (c1, rest) = rest.split_at(fan);
                let (c2, c3) = rest.split_at(fan);
                let blk = [c0, c1, c2, &c3[..fan]];
                #[allow(unused_mut)]
                let mut o = ob;
                // RV32: two channels per pass (six loads per eight MACs instead of five
                // per four; the core has the registers for eight accumulators).
                #[cfg(target_arch = "riscv32")]
                while o + 1 < oe {
                    let [da, db] = dot_2x4(&weights[o * fan..][..fan], &weights[(o + 1) * fan..][..fan], blk);
                    let (cq, cqb) = (&prepared[o - ob], &prepared[o + 1 - ob]);
                    let (ya, yb) = output[o * npix + p0..].split_at_mut(npix);
                    // One branch per block of eight outputs, not two per output.
                    if narrow {
                        for (y, a) in ya[..COLS].iter_mut().zip(da) {
                            *y = cq.apply_narrow(a);
                        }
                        for (y, a) in yb[..COLS].iter_mut().zip(db) {
                            *y = cqb.apply_narrow(a);
                        }
                    } else {
                        for (y, a) in ya[..COLS].iter_mut().zip(da) {
                            *y = cq.apply(a);
                        }
                        for (y, a) in yb[..COLS].iter_mut().zip(db) {
                            *y = cqb.apply(a);
                        }
                    }
                    o += 2;
                }
                // The channels' weight rows, prepared requantisations and output planes.
                block.rows(&weights[o * fan..oe * fan], fan, blk, &prepared[o - ob..oe - ob], &mut output[o * npix..], npix, p0);
                p0 += n;
            }
        }
    }
}
