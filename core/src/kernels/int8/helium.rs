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

use super::conv::Conv2d;
use super::conv2d_im2col::{im2col_with, COLS};

/// Bytes per MVE vector.
const LANES: usize = 16;

/// The im2col convolution with Helium dot products (the portable driver: gather, folded
/// biases, requantisation).
pub(super) fn conv2d_im2col_helium(c: &Conv2d<'_>, weights: &[i8], cols: &mut [i8], output: &mut [i8]) {
    im2col_with(c, weights, cols, output, dot4)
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
