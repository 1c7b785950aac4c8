//! Helium (MVE, Armv8.1-M) dot products for the im2col convolution, used on the Cortex-M55
//! (`thumbv8m.main` built with `-C target-cpu=cortex-m55 --cfg urs_mve`).
//!
//! `VMLADAVA.S8 Rda, Qn, Qm` multiplies 16 int8 pairs and adds the sum to a 32-bit scalar
//! accumulator in one instruction, so the columns stay raw int8 (no widening pass as for
//! `SMLAD`): the portable im2col driver folds the zero point into the bias as `zp·Σw`. One
//! weight row against four columns: per 16 weights, one weight load, four column loads and
//! four `VMLADAVA` (64 MACs in 10 instructions with the loop's `LETP`), in a tail-predicated
//! low-overhead loop (`WLSTP.8`: the last pass's `fan mod 16` inactive lanes read no memory
//! and add nothing). The sums are modulo 2^32 like the portable `wrapping_add`, so the kernel
//! is bit-exact with it.
//!
//! Off the M55 the same sequence is emulated in Rust (16-lane blocks, then the predicated
//! tail), so `core/tests/kernels_simd.rs` checks the blocking and the tails on the host
//! (variant `helium`); the cross-check's QEMU digests on the an547 check the instructions.

use super::conv::{ChannelQuant, Conv2d, Conv3dShape, ConvQuant};
use super::conv2d_direct::RowRequant;
use super::conv2d_im2col::{im2col_with, ChannelBlock, COLS};
use crate::quant::QuantMultiplier;

/// Bytes per MVE vector.
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
const LANES: usize = 16;

/// The `asm!` text of the Helium dot loop of one weight row against four columns: `{n}` bytes
/// (`WLSTP.8` … `LETP`, the last pass predicated to the active lanes) from `{w}`, `{c0}` …
/// `{c3}` into `r0 r2 r4 r8` (`VMLADAVA`), then the four sums into `{q0}`'s lanes. Shared by
/// [`dot4_requant`] and [`dot4_requant_rows`].
#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
macro_rules! mve_dot4_loop {
    () => {
        concat!(
            "wlstp.8 lr, {n}, 3f\n",
            "2:\n",
            "vldrb.u8 {q0}, [{w}], #16\n",
            "vldrb.u8 {q1}, [{c0}], #16\n",
            "vmladava.s8 r0, {q0}, {q1}\n",
            "vldrb.u8 {q2}, [{c1}], #16\n",
            "vmladava.s8 r2, {q0}, {q2}\n",
            "vldrb.u8 {q1}, [{c2}], #16\n",
            "vmladava.s8 r4, {q0}, {q1}\n",
            "vldrb.u8 {q2}, [{c3}], #16\n",
            "vmladava.s8 r8, {q0}, {q2}\n",
            "letp lr, 2b\n",
            "3:\n",
            "vmov.32 {q0}[0], r0\n",
            "vmov.32 {q0}[1], r2\n",
            "vmov.32 {q0}[2], r4\n",
            "vmov.32 {q0}[3], r8\n",
        )
    };
}

/// The `asm!` text requantising the four lanes of `{q0}` with the [`ChannelQuant`] record at
/// `$base` (its fields at the offsets `{bias}` … `{hi}`; `r0` and `{q1}` are scratch, label
/// `4`): bias, saturating left shift, `VQRDMULH`, the ties-away fix-up exactly when the right
/// shift rounds (`fixup = −1` iff `right > 0`: a branch on `right`), `VRSHL`, zero point,
/// clamp — [`requantize4_mve`]'s sequence. Shared by the three Helium requantising loops.
#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
macro_rules! mve_requant4 {
    ($base:literal) => {
        concat!(
            "ldr r0, [", $base, ", #{bias}]\n",
            "vadd.i32 {q0}, {q0}, r0\n",
            "ldr r0, [", $base, ", #{left}]\n",
            "vqshl.s32 {q0}, r0\n",
            "ldr r0, [", $base, ", #{mult}]\n",
            "vqrdmulh.s32 {q0}, {q0}, r0\n",
            "ldr r0, [", $base, ", #{right}]\n",
            "cbz r0, 4f\n",
            "vshr.s32 {q1}, {q0}, #31\n",
            "vqadd.s32 {q0}, {q0}, {q1}\n",
            "4:\n",
            "rsbs r0, r0, #0\n",
            "vrshl.s32 {q0}, r0\n",
            "ldr r0, [", $base, ", #{zp}]\n",
            "vqadd.s32 {q0}, {q0}, r0\n",
            "ldr r0, [", $base, ", #{lo}]\n",
            "vdup.32 {q1}, r0\n",
            "vmax.s32 {q0}, {q0}, {q1}\n",
            "ldr r0, [", $base, ", #{hi}]\n",
            "vdup.32 {q1}, r0\n",
            "vmin.s32 {q0}, {q0}, {q1}\n",
        )
    };
}

/// The im2col convolution with Helium dot products and four-lane requantisation (the
/// portable driver: gather, folded biases, a last partial block).
pub(super) fn conv2d_im2col_helium(c: &Conv2d<'_>, weights: &[i8], cols: &mut [i8], output: &mut [i8]) {
    im2col_with(c, weights, cols, output, HeliumBlock)
}

/// The Helium column block: channel by channel off the M55, one loop over the channels on it.
struct HeliumBlock;

impl ChannelBlock for HeliumBlock {
    #[inline(always)]
    fn one(&self, w: &[i8], cols: [&[i8]; COLS], cq: &ChannelQuant, out: &mut [i8]) {
        dot4_requant(w, cols, cq, out)
    }

    #[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
    #[inline(always)]
    fn rows(&self, w: &[i8], fan: usize, cols: [&[i8]; COLS], cqs: &[ChannelQuant], out: &mut [i8], npix: usize, p0: usize) {
        if let Some(out) = out.get_mut(p0..) {
            dot4_requant_rows(w, fan, cols, cqs, out, npix)
        }
    }
}

/// [`dot4_requant`] for a block of channels on one block of columns: channel `j`'s weight
/// row `w[j·fan..][..fan]`, record `cqs[j]`, outputs `out[j·stride..][..4]`. On the M55 one
/// `asm!` loop over the channels: the column pointers stay in registers (rewound by the dot
/// loop's step after each channel), the next channel's record, output and count live in a
/// small block on the stack — as one call per channel the call, its accumulator set-up and
/// its slice checks cost 25 instructions per four outputs.
#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
fn dot4_requant_rows(w: &[i8], fan: usize, c: [&[i8]; COLS], cqs: &[ChannelQuant], out: &mut [i8], stride: usize) {
    use core::arch::asm;
    use core::mem::{offset_of, size_of};
    let n_ch = cqs.len().min(w.len() / fan.max(1));
    if n_ch == 0 || fan == 0 || c.iter().any(|col| col.len() < fan) || out.len() < (n_ch - 1) * stride + COLS {
        // Not a block the driver makes: channel by channel, through the slice checks.
        for ((w_o, cq), out_o) in w.chunks_exact(fan.max(1)).zip(cqs).zip(out.chunks_mut(stride.max(1))) {
            dot4_requant(w_o, c, cq, &mut out_o[..COLS]);
        }
        return;
    }
    if fan <= 16 {
        // SAFETY: as `dot4_requant_rows_short`'s contract, checked above.
        unsafe { dot4_requant_rows_short(w.as_ptr(), fan, c.map(|col| col.as_ptr()), cqs.as_ptr(), out.as_mut_ptr(), stride, n_ch) };
        return;
    }
    // [record, output, channels left, output stride, dot-loop step]: the state the loop
    // keeps in memory (its 12 core registers hold the dot loop).
    let mut st: [usize; 5] = [cqs.as_ptr() as usize, out.as_mut_ptr() as usize, n_ch, stride, fan.div_ceil(16) * 16];
    // SAFETY: per channel the dot loop reads `fan` bytes of its weight row and of each
    // column (16-byte steps, the last predicated to the active lanes), then rewinds the
    // columns and moves the weights to the next row; the epilogue reads the record's
    // fields at their offsets and writes four bytes at `out + j·stride` (checked above to
    // lie inside `out`). `st` is read and written at its five words only.
    unsafe {
        asm!(
            "1:",
            "movs r0, #0",
            "movs r2, #0",
            "movs r4, #0",
            "mov.w r8, #0",
            mve_dot4_loop!(),
            // Rewind the columns; the weights go on to the next row.
            "ldr r0, [{st}, #16]",
            "subs {c0}, {c0}, r0",
            "subs {c1}, {c1}, r0",
            "subs {c2}, {c2}, r0",
            "subs {c3}, {c3}, r0",
            "subs {w}, {w}, r0",
            "adds {w}, {w}, {n}",
            "ldr r2, [{st}]",
            mve_requant4!("r2"),
            // The narrowing store takes a low base register.
            "ldr r4, [{st}, #4]",
            "vstrb.32 {q0}, [r4]",
            "ldr r0, [{st}, #12]",
            "add r4, r4, r0",
            "str r4, [{st}, #4]",
            "adds r2, r2, #{rec}",
            "str r2, [{st}]",
            "ldr r0, [{st}, #8]",
            "subs r0, r0, #1",
            "str r0, [{st}, #8]",
            "bne 1b",
            n = in(reg) fan,
            st = in(reg) st.as_mut_ptr(),
            w = inout(reg) w.as_ptr() => _,
            c0 = inout(reg) c[0].as_ptr() => _,
            c1 = inout(reg) c[1].as_ptr() => _,
            c2 = inout(reg) c[2].as_ptr() => _,
            c3 = inout(reg) c[3].as_ptr() => _,
            bias = const offset_of!(ChannelQuant, bias),
            left = const offset_of!(ChannelQuant, left),
            mult = const offset_of!(ChannelQuant, m.multiplier),
            right = const offset_of!(ChannelQuant, right),
            zp = const offset_of!(ChannelQuant, zp),
            lo = const offset_of!(ChannelQuant, lo),
            hi = const offset_of!(ChannelQuant, hi),
            rec = const size_of::<ChannelQuant>(),
            q0 = out(qreg) _,
            q1 = out(qreg) _,
            q2 = out(qreg) _,
            out("lr") _,
            out("r0") _,
            out("r2") _,
            out("r4") _,
            out("r8") _,
            options(nostack),
        );
    }
}

/// [`dot4_requant_rows`] for a fan of at most 16 (the stem, the narrow pointwise convs): the
/// four columns are loaded once into vector registers (predicated to the fan: `VCTP.8`), and
/// per channel one predicated weight load and four predicated `VMLADAV`s make the sums — no
/// loop set-up, no pointer rewinds, the record, output, stride and count in registers.
///
/// # Safety
/// `fan ≤ 16`; the columns have `fan` readable bytes each, the weights
/// `n_ch · fan` bytes at `w`, `n_ch ≥ 1` records at `cqs`, and `out + j·stride` (`j < n_ch`)
/// has four writable bytes.
#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
unsafe fn dot4_requant_rows_short(w: *const i8, fan: usize, cols: [*const i8; COLS], cqs: *const ChannelQuant, out: *mut i8, stride: usize, n_ch: usize) {
    use core::arch::asm;
    use core::mem::{offset_of, size_of};
    // SAFETY: the caller's contract; predicated loads read only the fan's bytes.
    unsafe {
        asm!(
            "vctp.8 {fan}",
            "vpstttt",
            "vldrbt.u8 {c0}, [r0]",
            "vldrbt.u8 {c1}, [r2]",
            "vldrbt.u8 {c2}, [r4]",
            "vldrbt.u8 {c3}, [r8]",
            "1:",
            "vpst",
            "vldrbt.u8 {wq}, [{w}]",
            "add {w}, {w}, {fan}",
            "vpstttt",
            "vmladavt.s8 r0, {wq}, {c0}",
            "vmladavt.s8 r2, {wq}, {c1}",
            "vmladavt.s8 r4, {wq}, {c2}",
            "vmladavt.s8 r8, {wq}, {c3}",
            "vmov.32 {q0}[0], r0",
            "vmov.32 {q0}[1], r2",
            "vmov.32 {q0}[2], r4",
            "vmov.32 {q0}[3], r8",
            mve_requant4!("{cq}"),
            "vstrb.32 {q0}, [r1]",
            "add r1, r1, {stride}",
            "adds {cq}, {cq}, #{rec}",
            "subs {n}, {n}, #1",
            "bne 1b",
            fan = in(reg) fan,
            w = inout(reg) w => _,
            cq = inout(reg) cqs => _,
            n = inout(reg) n_ch => _,
            stride = in(reg) stride,
            bias = const offset_of!(ChannelQuant, bias),
            left = const offset_of!(ChannelQuant, left),
            mult = const offset_of!(ChannelQuant, m.multiplier),
            right = const offset_of!(ChannelQuant, right),
            zp = const offset_of!(ChannelQuant, zp),
            lo = const offset_of!(ChannelQuant, lo),
            hi = const offset_of!(ChannelQuant, hi),
            rec = const size_of::<ChannelQuant>(),
            c0 = out(qreg) _,
            c1 = out(qreg) _,
            c2 = out(qreg) _,
            c3 = out(qreg) _,
            wq = out(qreg) _,
            q0 = out(qreg) _,
            q1 = out(qreg) _,
            // The column pointers come in through the accumulators' registers.
            inout("r0") cols[0] => _,
            inout("r2") cols[1] => _,
            inout("r4") cols[2] => _,
            inout("r8") cols[3] => _,
            // The narrowing store takes a low base register.
            inout("r1") out => _,
            options(nostack),
        );
    }
}

/// Off the M55: channel by channel through [`dot4_requant`] (tests on the host).
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
#[inline(always)]
fn dot4_requant_rows(w: &[i8], fan: usize, c: [&[i8]; COLS], cqs: &[ChannelQuant], out: &mut [i8], stride: usize) {
    for ((w_o, cq), out_o) in w.chunks_exact(fan.max(1)).zip(cqs).zip(out.chunks_mut(stride.max(1))) {
        dot4_requant(w_o, c, cq, &mut out_o[..COLS]);
    }
}

/// [`dot4`] then [`requantize4`] in one `asm!` block on the M55: the four sums go from
/// their accumulator registers into the vector's lanes, and the requantisation reads the
/// channel's constants from its [`ChannelQuant`] by field offset (as two separate calls,
/// LLVM copied the record through the stack around them: 61 instructions per four outputs
/// besides the dot loop, 33 fused).
#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
fn dot4_requant(w: &[i8], c: [&[i8]; COLS], cq: &ChannelQuant, out: &mut [i8]) {
    use core::arch::asm;
    use core::mem::offset_of;
    let n = w.len();
    let (c, out) = ([&c[0][..n], &c[1][..n], &c[2][..n], &c[3][..n]], &mut out[..COLS]);
    // SAFETY: the loop reads `n` bytes of each of the five slices (16-byte steps, the last
    // predicated to the active lanes, as in `dot4_mve`); the epilogue reads eight i32
    // fields of `*cq` at their offsets and writes the four bytes of `out`. No stack.
    unsafe {
        asm!(
            mve_dot4_loop!(),
            mve_requant4!("{cq}"),
            "vstrb.32 {q0}, [r1]",
            n = inout(reg) n => _,
            w = inout(reg) w.as_ptr() => _,
            c0 = inout(reg) c[0].as_ptr() => _,
            c1 = inout(reg) c[1].as_ptr() => _,
            c2 = inout(reg) c[2].as_ptr() => _,
            c3 = inout(reg) c[3].as_ptr() => _,
            cq = in(reg) cq as *const ChannelQuant,
            bias = const offset_of!(ChannelQuant, bias),
            left = const offset_of!(ChannelQuant, left),
            mult = const offset_of!(ChannelQuant, m.multiplier),
            right = const offset_of!(ChannelQuant, right),
            zp = const offset_of!(ChannelQuant, zp),
            lo = const offset_of!(ChannelQuant, lo),
            hi = const offset_of!(ChannelQuant, hi),
            q0 = out(qreg) _,
            q1 = out(qreg) _,
            q2 = out(qreg) _,
            out("lr") _,
            inout("r0") 0i32 => _,
            inout("r2") 0i32 => _,
            inout("r4") 0i32 => _,
            inout("r8") 0i32 => _,
            // The narrowing store takes a low register as its base.
            in("r1") out.as_mut_ptr(),
            options(nostack),
        );
    }
}

/// Off the M55: the two steps' definitions (tests on the host).
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
#[inline(always)]
fn dot4_requant(w: &[i8], c: [&[i8]; COLS], cq: &ChannelQuant, out: &mut [i8]) {
    requantize4(dot4(w, c), cq, out)
}

/// The 3D convolution of the 1/16 volume as im2col with the Helium dot product: four
/// voxels' raw receptive fields (`c_in · k³` bytes each, taps outside the volume `zp`) are
/// gathered once and shared by every output channel, the zero point folded into each
/// channel's bias (`zp·Σw`, as the 2D driver does); a last group of fewer voxels is done
/// scalar. The DSP form widened every column to halfwords and ran `SMLAD`s (4.3
/// instructions per MAC for the stage on the M55). Returns `false` (nothing written) when
/// the fan-in exceeds [`super::dsp::CONV3D_MAX_FAN`].
pub(super) fn conv3d_im2col_helium(shape: &Conv3dShape, q: &ConvQuant<'_>, input: &[i8], weights: &[i8], output: &mut [i8]) -> bool {
    use super::dsp::{gather3d, CONV3D_MAX_FAN};
    let k = shape.kernel;
    let fan = shape.c_in * k * k * k;
    if fan > CONV3D_MAX_FAN || fan == 0 {
        return false;
    }
    let mut buf = [0i8; COLS * CONV3D_MAX_FAN];
    let cols = &mut buf[..COLS * fan];
    let npix = shape.d * shape.h * shape.w;
    let zp8 = q.input_zp as i8;
    // Channel blocks with their folded biases and requantisations prepared once (1.5 KiB).
    const BLOCK: usize = 32;
    let mut prepared = [ChannelQuant::new(0, QuantMultiplier { multiplier: 0, shift: 0 }, q); BLOCK];
    for ob in (0..shape.c_out).step_by(BLOCK) {
        let oe = (ob + BLOCK).min(shape.c_out);
        for (o, cq) in (ob..oe).zip(prepared.iter_mut()) {
            let w_sum = weights[o * fan..][..fan].iter().fold(0i32, |a, &v| a.wrapping_add(v as i32));
            // The bound is of the true sum, which the fold leaves unchanged.
            let bound = super::conv::acc_bound(q.bias[o], fan);
            *cq = ChannelQuant::bounded(q.bias[o].wrapping_sub(w_sum.wrapping_mul(q.input_zp)), q.multipliers.get(o), q, bound);
        }
        let mut p0 = 0;
        while p0 < npix {
            let n = (npix - p0).min(COLS);
            for (j, col) in cols.chunks_exact_mut(fan).take(n).enumerate() {
                gather3d(col, shape, input, zp8, p0 + j);
            }
            if n == COLS {
                let (c0, rest) = cols.split_at(fan);
                let (c1, rest) = rest.split_at(fan);
                let (c2, c3) = rest.split_at(fan);
                dot4_requant_rows(&weights[ob * fan..oe * fan], fan, [c0, c1, c2, c3], &prepared[..oe - ob], &mut output[ob * npix + p0..], npix);
                p0 += n;
                continue;
            }
            let rows = weights[ob * fan..oe * fan].chunks_exact(fan).zip(&prepared[..oe - ob]);
            for ((w_o, cq), out_o) in rows.zip(output[ob * npix..].chunks_mut(npix)) {
                for (j, col) in cols.chunks_exact(fan).take(n).enumerate() {
                    let acc = w_o.iter().zip(col).fold(0i32, |a, (&wv, &x)| a.wrapping_add(wv as i32 * x as i32));
                    out_o[p0 + j] = cq.apply(acc);
                }
            }
            p0 += n;
        }
    }
    true
}

/// `out[j] = requantize(acc[j], bias, m, …)` for the four lanes at once, bit-exact with
/// [`super::conv::requantize`]:
/// `VADD` bias (wrapping) → `VQSHL` left (saturating, as the portable `sat_i32(x << left)`)
/// → `VQRDMULH` (gemmlowp's SRDHM, saturating only at `MIN·MIN`) → ties-away fix-up
/// (`x − 1` for negative `x`, saturating, when the right shift is > 0) → `VRSHL` by
/// `−right` (round half up of the fixed-up value = `RoundingDivideByPOT`) → `VQADD` zero
/// point → `VMAX`/`VMIN` clamp → `VSTRB.32` (the four low bytes). The constants come from
/// the channel's [`ChannelQuant`], prepared once per call.
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
#[inline(always)]
fn requantize4(acc: [i32; COLS], cq: &ChannelQuant, out: &mut [i8]) {
    requantize4_mve(acc, cq, &mut out[..COLS]);
}

/// The direct kernel's row requantisation on Helium: the same sequence over whole rows,
/// four accumulators per `VLDRW`, the constants in registers for the whole row; the last
/// `len mod 4` outputs through a zero-padded quad.
pub(super) struct HeliumRows;

impl RowRequant for HeliumRows {
    #[inline(always)]
    fn row(acc: &[i32], out: &mut [i8], bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>, _bound: u64) {
        let cq = ChannelQuant::new(bias, m, q);
        let n = acc.len().min(out.len());
        let quads = n / COLS;
        requantize_quads_mve(&acc[..quads * COLS], &cq, &mut out[..quads * COLS]);
        let rest = n - quads * COLS;
        if rest > 0 {
            let mut a = [0i32; COLS];
            a[..rest].copy_from_slice(&acc[quads * COLS..n]);
            let mut o = [0i8; COLS];
            requantize4_mve(a, &cq, &mut o);
            out[quads * COLS..n].copy_from_slice(&o[..rest]);
        }
    }
}

#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
fn requantize_quads_mve(acc: &[i32], cq: &ChannelQuant, out: &mut [i8]) {
    use core::arch::asm;
    let quads = acc.len() / COLS;
    if quads == 0 {
        return;
    }
    // The lane constants, replicated for one `VLDRW` each (three fewer live registers).
    let k = [[cq.fixup; 4], [cq.lo; 4], [cq.hi; 4]];
    // SAFETY: `acc` holds `4·quads` i32 and `out` `4·quads` bytes (the caller slices both);
    // the loop reads and writes exactly those, and `k` (48 bytes) is read once.
    unsafe {
        asm!(
            "vldrw.u32 {t}, [{k}]",
            "vldrw.u32 {lo}, [{k}, #16]",
            "vldrw.u32 {hi}, [{k}, #32]",
            "2:",
            "vldrw.u32 {x}, [{pa}], #16",
            "vadd.i32 {x}, {x}, {bias}",
            "vqshl.s32 {x}, {left}",
            "vqrdmulh.s32 {x}, {x}, {mult}",
            "vshr.s32 {u}, {x}, #31",
            "vand {u}, {u}, {t}",
            "vqadd.s32 {x}, {x}, {u}",
            "vrshl.s32 {x}, {nright}",
            "vqadd.s32 {x}, {x}, {zp}",
            "vmax.s32 {x}, {x}, {lo}",
            "vmin.s32 {x}, {x}, {hi}",
            "vstrb.32 {x}, [r1], #4",
            "subs {n}, {n}, #1",
            "bne 2b",
            k = in(reg) k.as_ptr(),
            pa = inout(reg) acc.as_ptr() => _,
            n = inout(reg) quads => _,
            bias = in(reg) cq.bias,
            left = in(reg) cq.left,
            mult = in(reg) cq.m.multiplier,
            nright = in(reg) -(cq.right as i32),
            zp = in(reg) cq.zp,
            // The narrowing store takes a low register as its base.
            inout("r1") out.as_mut_ptr() => _,
            x = out(qreg) _,
            u = out(qreg) _,
            t = out(qreg) _,
            lo = out(qreg) _,
            hi = out(qreg) _,
            options(nostack),
        );
    }
}

/// Off the M55: the quads one by one through the sequence's lane definition.
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
fn requantize_quads_mve(acc: &[i32], cq: &ChannelQuant, out: &mut [i8]) {
    for (a, o) in acc.chunks_exact(COLS).zip(out.chunks_exact_mut(COLS)) {
        requantize4_mve([a[0], a[1], a[2], a[3]], cq, o);
    }
}

#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
fn requantize4_mve(acc: [i32; COLS], cq: &ChannelQuant, out: &mut [i8]) {
    use core::arch::asm;
    // SAFETY: `out` has four bytes (the caller's slice), which `VSTRB.32` writes; registers
    // only otherwise.
    unsafe {
        asm!(
            // One lane per move: the two-lane `VMOV Qd[i], Qd[i−2], Rt, Rt2` form came out
            // with its lanes paired the other way round under QEMU than the syntax reads, so
            // the unambiguous single-lane form is used.
            "vmov.32 {x}[0], {a0}",
            "vmov.32 {x}[1], {a1}",
            "vmov.32 {x}[2], {a2}",
            "vmov.32 {x}[3], {a3}",
            "vadd.i32 {x}, {x}, {bias}",
            "vqshl.s32 {x}, {left}",
            "vqrdmulh.s32 {x}, {x}, {mult}",
            "vdup.32 {t}, {mask}",
            "vshr.s32 {u}, {x}, #31",
            "vand {t}, {t}, {u}",
            "vqadd.s32 {x}, {x}, {t}",
            "vrshl.s32 {x}, {nright}",
            "vqadd.s32 {x}, {x}, {zp}",
            "vdup.32 {t}, {lo}",
            "vmax.s32 {x}, {x}, {t}",
            "vdup.32 {t}, {hi}",
            "vmin.s32 {x}, {x}, {t}",
            "vstrb.32 {x}, [r1]",
            a0 = in(reg) acc[0],
            a1 = in(reg) acc[1],
            a2 = in(reg) acc[2],
            a3 = in(reg) acc[3],
            bias = in(reg) cq.bias,
            left = in(reg) cq.left,
            mult = in(reg) cq.m.multiplier,
            mask = in(reg) cq.fixup,
            nright = in(reg) -(cq.right as i32),
            zp = in(reg) cq.zp,
            lo = in(reg) cq.lo,
            hi = in(reg) cq.hi,
            // The narrowing store takes a low register as its base.
            in("r1") out.as_mut_ptr(),
            x = out(qreg) _,
            t = out(qreg) _,
            u = out(qreg) _,
            options(nostack, preserves_flags),
        );
    }
}

/// The vector sequence's definition lane by lane (tests on the host).
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
fn requantize4_mve(acc: [i32; COLS], cq: &ChannelQuant, out: &mut [i8]) {
    for (y, a) in out.iter_mut().zip(acc) {
        let x = a.wrapping_add(cq.bias);
        // VQSHL by a non-negative amount ≤ 31: saturating left shift.
        let x = (x as i64).checked_shl(cq.left as u32).map_or(if x < 0 { i32::MIN } else { i32::MAX }, |v| v.clamp(i32::MIN as i64, i32::MAX as i64) as i32);
        // VQRDMULH: sat((2·x·m + 2^31) >> 32).
        let p = ((2 * x as i128 * cq.m.multiplier as i128 + (1 << 31)) >> 32).clamp(i32::MIN as i128, i32::MAX as i128) as i32;
        let p = p.saturating_add((p >> 31) & cq.fixup);
        // VRSHL by −e: (p + 2^(e−1)) >> e, exact in 64 bits; e = 0 leaves p.
        let e = cq.right as i32;
        let v = if e == 0 { p } else { ((p as i64 + (1i64 << (e - 1))) >> e) as i32 };
        *y = v.saturating_add(cq.zp).clamp(cq.lo, cq.hi) as i8;
    }
}

/// `[w·c0, w·c1, w·c2, w·c3]` over `w.len()` bytes (raw int8, i32 wrapping sums).
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
#[inline(always)]
fn dot4(w: &[i8], c: [&[i8]; COLS]) -> [i32; COLS] {
    let n = w.len();
    let cols = [&c[0][..n], &c[1][..n], &c[2][..n], &c[3][..n]];
    dot4_mve(w, cols)
}

/// The instruction sequence's definition, for testing the blocking and the tails on the
/// host: per 16-byte block (then the `rem`-lane predicated tail) one `VMLADAVA` per column.
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
fn dot4_mve(w: &[i8], c: [&[i8]; COLS]) -> [i32; COLS] {
    /// `acc + Σ a[i]·b[i]` over the lanes `i < active` (`VMLADAVA.S8`, `VMLADAVAT` under
    /// the loop's tail predicate); the 16-lane sum is exact in i32, the accumulation wraps.
    fn vmladava(acc: i32, a: &[i8], b: &[i8], active: usize) -> i32 {
        let sum = a.iter().zip(b).take(active).fold(0i32, |s, (&x, &y)| s + x as i32 * y as i32);
        acc.wrapping_add(sum)
    }
    let mut acc = [0i32; COLS];
    for (b, wq) in w.chunks(LANES).enumerate() {
        for (a, col) in acc.iter_mut().zip(c) {
            *a = vmladava(*a, wq, &col[b * LANES..], wq.len());
        }
    }
    acc
}
