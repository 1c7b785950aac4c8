//! Helium (MVE, Armv8.1-M) dot products for the im2col convolution, used on the Cortex-M55
//! (`thumbv8m.main` built with `-C target-cpu=cortex-m55 --cfg urs_mve`).
//!
//! `VMLADAVA.S8 Rda, Qn, Qm` multiplies 16 int8 pairs and adds the sum to a 32-bit scalar
//! accumulator in one instruction, so the columns stay raw int8 (no widening pass as for
//! `SMLAD`): the portable im2col driver folds the zero point into the bias as `zp·Σw`. One
//! weight row against four columns: per 16 weights, one weight load, four column loads and
//! four `VMLADAVA` (64 MACs in 11 instructions with the loop branch); the last `fan mod 16`
//! bytes under a tail predicate (`VCTP.8`, then `VLDRBT` / `VMLADAVAT`: inactive lanes read
//! no memory and add nothing). The sums are modulo 2^32 like the portable `wrapping_add`, so
//! the kernel is bit-exact with it.
//!
//! Off the M55 the same sequence is emulated in Rust (16-lane blocks, then the predicated
//! tail), so `core/tests/kernels_simd.rs` checks the blocking and the tails on the host
//! (variant `helium`); the cross-check's QEMU digests on the an547 check the instructions.

use super::conv::{Conv2d, ConvQuant};
use super::conv2d_im2col::{im2col_with, COLS};
use crate::quant::QuantMultiplier;

/// Bytes per MVE vector.
const LANES: usize = 16;

/// The im2col convolution with Helium dot products and four-lane requantisation (the
/// portable driver: gather, folded biases, a last partial block).
pub(super) fn conv2d_im2col_helium(c: &Conv2d<'_>, weights: &[i8], cols: &mut [i8], output: &mut [i8]) {
    let q = c.q;
    im2col_with(c, weights, cols, output, |w, cols, cq, out| requantize4(dot4(w, cols), cq.bias(), cq.multiplier(), q, out))
}

/// A channel's per-call requantisation constants in the form the vector sequence takes:
/// `MultiplyByQuantizedMultiplier`'s left shift, its right shift as a negative `VRSHL`
/// amount, and whether the right shift rounds (the ties-away fix-up applies only then).
#[derive(Clone, Copy)]
struct Requant4 {
    bias: i32,
    multiplier: i32,
    left: i32,
    neg_right: i32,
    fixup_mask: i32,
    zp: i32,
    lo: i32,
    hi: i32,
}

impl Requant4 {
    #[inline(always)]
    fn new(bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>) -> Self {
        // The clamps of `multiply_by_quantized_multiplier`: left ≤ 31, right ≤ 31.
        let left = if m.shift > 0 { m.shift.min(31) } else { 0 };
        let right = if m.shift > 0 { 0 } else { -m.shift.max(-31) };
        Requant4 {
            bias,
            multiplier: m.multiplier,
            left,
            neg_right: -right,
            fixup_mask: if right > 0 { -1 } else { 0 },
            zp: q.output_zp,
            lo: q.act_min as i32,
            hi: q.act_max as i32,
        }
    }
}

/// `out[j] = requantize(acc[j], bias, m, …)` for the four lanes at once, bit-exact with
/// [`super::conv::requantize`]:
/// `VADD` bias (wrapping) → `VQSHL` left (saturating, as the portable `sat_i32(x << left)`)
/// → `VQRDMULH` (gemmlowp's SRDHM, saturating only at `MIN·MIN`) → ties-away fix-up
/// (`x − 1` for negative `x`, saturating, when the right shift is > 0) → `VRSHL` by
/// `−right` (round half up of the fixed-up value = `RoundingDivideByPOT`) → `VQADD` zero
/// point → `VMAX`/`VMIN` clamp → `VSTRB.32` (the four low bytes).
#[inline(always)]
fn requantize4(acc: [i32; COLS], bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>, out: &mut [i8]) {
    let r = Requant4::new(bias, m, q);
    requantize4_mve(acc, &r, &mut out[..COLS]);
}

#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
fn requantize4_mve(acc: [i32; COLS], r: &Requant4, out: &mut [i8]) {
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
            bias = in(reg) r.bias,
            left = in(reg) r.left,
            mult = in(reg) r.multiplier,
            mask = in(reg) r.fixup_mask,
            nright = in(reg) r.neg_right,
            zp = in(reg) r.zp,
            lo = in(reg) r.lo,
            hi = in(reg) r.hi,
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
fn requantize4_mve(acc: [i32; COLS], r: &Requant4, out: &mut [i8]) {
    for (y, a) in out.iter_mut().zip(acc) {
        let x = a.wrapping_add(r.bias);
        // VQSHL by a non-negative amount ≤ 31: saturating left shift.
        let x = (x as i64).checked_shl(r.left as u32).map_or(if x < 0 { i32::MIN } else { i32::MAX }, |v| v.clamp(i32::MIN as i64, i32::MAX as i64) as i32);
        // VQRDMULH: sat((2·x·m + 2^31) >> 32).
        let p = ((2 * x as i128 * r.multiplier as i128 + (1 << 31)) >> 32).clamp(i32::MIN as i128, i32::MAX as i128) as i32;
        let p = p.saturating_add((p >> 31) & r.fixup_mask);
        // VRSHL by −e: (p + 2^(e−1)) >> e, exact in 64 bits; e = 0 leaves p.
        let e = -r.neg_right;
        let v = if e == 0 { p } else { ((p as i64 + (1i64 << (e - 1))) >> e) as i32 };
        *y = v.saturating_add(r.zp).clamp(r.lo, r.hi) as i8;
    }
}

/// `[w·c0, w·c1, w·c2, w·c3]` over `w.len()` bytes (raw int8, i32 wrapping sums).
#[inline(always)]
fn dot4(w: &[i8], c: [&[i8]; COLS]) -> [i32; COLS] {
    let n = w.len();
    let cols = [&c[0][..n], &c[1][..n], &c[2][..n], &c[3][..n]];
    dot4_mve(w, cols)
}

#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
fn dot4_mve(w: &[i8], c: [&[i8]; COLS]) -> [i32; COLS] {
    use core::arch::asm;
    let n = w.len();
    let (blocks, rem) = (n / LANES, n % LANES);
    // VMLADAVA's accumulator must be an even register: r0, r2, r4, r8.
    let (mut a0, mut a1, mut a2, mut a3) = (0i32, 0i32, 0i32, 0i32);
    // SAFETY: `dot4` gives five slices of `n` bytes; the loop reads `16·blocks` bytes of each
    // and the predicated tail `rem` more (its inactive lanes read nothing), so every access
    // is inside the slices. Registers only besides those reads; no stack.
    unsafe {
        asm!(
            "cmp {blocks}, #0",
            "beq 3f",
            "2:",
            "vldrb.u8 {q0}, [{w}], #16",
            "vldrb.u8 {q1}, [{c0}], #16",
            "vmladava.s8 r0, {q0}, {q1}",
            "vldrb.u8 {q2}, [{c1}], #16",
            "vmladava.s8 r2, {q0}, {q2}",
            "vldrb.u8 {q1}, [{c2}], #16",
            "vmladava.s8 r4, {q0}, {q1}",
            "vldrb.u8 {q2}, [{c3}], #16",
            "vmladava.s8 r8, {q0}, {q2}",
            "subs {blocks}, {blocks}, #1",
            "bne 2b",
            "3:",
            "cmp {rem}, #0",
            "beq 4f",
            "vctp.8 {rem}",
            "vpstttt",
            "vldrbt.u8 {q0}, [{w}]",
            "vldrbt.u8 {q1}, [{c0}]",
            "vmladavat.s8 r0, {q0}, {q1}",
            "vldrbt.u8 {q2}, [{c1}]",
            "vpstttt",
            "vmladavat.s8 r2, {q0}, {q2}",
            "vldrbt.u8 {q1}, [{c2}]",
            "vmladavat.s8 r4, {q0}, {q1}",
            "vldrbt.u8 {q2}, [{c3}]",
            "vpst",
            "vmladavat.s8 r8, {q0}, {q2}",
            "4:",
            blocks = inout(reg) blocks => _,
            rem = in(reg) rem,
            w = inout(reg) w.as_ptr() => _,
            c0 = inout(reg) c[0].as_ptr() => _,
            c1 = inout(reg) c[1].as_ptr() => _,
            c2 = inout(reg) c[2].as_ptr() => _,
            c3 = inout(reg) c[3].as_ptr() => _,
            q0 = out(qreg) _,
            q1 = out(qreg) _,
            q2 = out(qreg) _,
            inout("r0") a0,
            inout("r2") a1,
            inout("r4") a2,
            inout("r8") a3,
            options(nostack, readonly),
        );
    }
    [a0, a1, a2, a3]
}

/// The instruction sequence's definition, for testing the blocking and the tails on the
/// host: per 16-byte block (then the `rem`-lane predicated tail) one `VMLADAVA` per column.
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
fn dot4_mve(w: &[i8], c: [&[i8]; COLS]) -> [i32; COLS] {
    /// `acc + Σ a[i]·b[i]` over the lanes `i < active` (`VMLADAVA.S8`, `VMLADAVAT` under
    /// `VCTP.8 active`); the 16-lane sum is exact in i32, the accumulation wraps.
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
