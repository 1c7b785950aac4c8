//! Armv7E-M DSP-extension dot product (`SXTB16` / `SXTAB16` + `SMLAD`: two 16-bit MACs per
//! instruction), used by the im2col convolution on Cortex-M4/M7 (`thumbv7em`, chosen at
//! compile time by `target_feature = "dsp"`).
//!
//! Off Arm the three instructions are emulated in Rust (same definitions as the Armv7-M
//! ARM), so the kernel's data layout, zero-point handling and tails are tested on the host
//! by `core/tests/kernels_simd.rs` (variant `arm-dsp`); on the target, the QEMU digests of
//! `scripts/cross-check.sh` check the real instructions.
//!
//! One weight word `[w0 w1 w2 w3]` becomes the halfword pairs `(w0, w2)` = `SXTB16 w` and
//! `(w1, w3)` = `SXTB16 w, ROR #8`; the columns are widened once per pixel block into the
//! matching pairs `(x0 − zp, x2 − zp)`, `(x1 − zp, x3 − zp)` (`SXTAB16`, exact:
//! `|x − zp| ≤ 255`); two `SMLAD`s then add the four products. `SMLAD` wraps like the
//! portable `wrapping_add` (it only sets the sticky Q flag).

use super::conv::{ChannelQuant, Conv2d};
use crate::quant::QuantMultiplier;

/// Output channels whose requantisation [`conv2d_im2col_dsp`] prepares at once (1.1 KiB of
/// stack); a conv with more gathers its columns once per block.
const CH_BLOCK: usize = 32;
use super::conv2d_im2col::fill;

#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
mod ops {
    use core::arch::asm;

    /// Halfword-wise `a + (sext(x.b0), sext(x.b2))` (`SXTAB16`).
    #[inline(always)]
    pub fn sxtab16(a: u32, x: u32) -> u32 {
        let r: u32;
        // SAFETY: a register-only DSP instruction, present on every `dsp` target.
        unsafe { asm!("sxtab16 {r}, {a}, {x}", r = lateout(reg) r, a = in(reg) a, x = in(reg) x, options(pure, nomem, nostack, preserves_flags)) };
        r
    }
    /// Halfword-wise `a + (sext(x.b1), sext(x.b3))` (`SXTAB16 …, ROR #8`).
    #[inline(always)]
    pub fn sxtab16_ror8(a: u32, x: u32) -> u32 {
        let r: u32;
        // SAFETY: as above.
        unsafe { asm!("sxtab16 {r}, {a}, {x}, ror #8", r = lateout(reg) r, a = in(reg) a, x = in(reg) x, options(pure, nomem, nostack, preserves_flags)) };
        r
    }
}

#[cfg(not(all(target_arch = "arm", target_feature = "dsp")))]
mod ops {
    //! The instructions' definitions, for testing the kernel on the host.
    #[inline(always)]
    fn halves(lo: u16, hi: u16) -> u32 {
        lo as u32 | (hi as u32) << 16
    }
    #[inline(always)]
    fn sext_b(x: u32, byte: u32) -> u16 {
        (x >> (8 * byte)) as u8 as i8 as i16 as u16
    }
    pub fn sxtb16(x: u32) -> u32 {
        halves(sext_b(x, 0), sext_b(x, 2))
    }
    pub fn sxtb16_ror8(x: u32) -> u32 {
        sxtb16(x.rotate_right(8))
    }
    pub fn sxtab16(a: u32, x: u32) -> u32 {
        halves((a as u16).wrapping_add(sext_b(x, 0)), ((a >> 16) as u16).wrapping_add(sext_b(x, 2)))
    }
    pub fn sxtab16_ror8(a: u32, x: u32) -> u32 {
        sxtab16(a, x.rotate_right(8))
    }
    pub fn smlad(a: u32, b: u32, acc: i32) -> i32 {
        let p = |s: u32| (a >> s) as u16 as i16 as i32 * ((b >> s) as u16 as i16 as i32);
        acc.wrapping_add(p(0)).wrapping_add(p(16))
    }
}

use ops::{sxtab16, sxtab16_ror8};
// The dot product's instructions are `asm!` on the target; their definitions serve the host.
#[cfg(not(all(target_arch = "arm", target_feature = "dsp")))]
use ops::{smlad, sxtb16, sxtb16_ror8};

/// Little-endian word of a 4-byte chunk (one `LDR`; unaligned access is allowed on v7-M).
#[inline(always)]
fn word(b: &[i8]) -> u32 {
    u32::from_le_bytes([b[0] as u8, b[1] as u8, b[2] as u8, b[3] as u8])
}

// ------------------------------------------------------------------------ 2×2 im2col kernel

/// Output pixels per weight pass of [`conv2d_im2col_dsp`].
const PIX: usize = 2;

/// `[x0 x1 x2 x3]` → the halfword words `(x0−zp, x2−zp)`, `(x1−zp, x3−zp)` (what `SMLAD`
/// pairs with `SXTB16 w`, `SXTB16 w, ROR #8`).
#[inline(always)]
fn widen(raw: u32, nzp: u32) -> [u32; 2] {
    [sxtab16(nzp, raw), sxtab16_ror8(nzp, raw)]
}

/// Expands the raw column bytes stored in `col[fan..2·fan]` into `fan` halfwords over all
/// of `col` (`2·fan` bytes), in place and front to back: quad `q` (4 bytes read from
/// `fan + 4q`) becomes 8 bytes at `8q`, which never reaches an unread quad
/// (`8q + 8 ≤ fan + 4q + 4` for every full quad); the tail the same, 1 → 2 bytes.
#[inline(always)]
fn widen_column(col: &mut [i8], fan: usize, zp: i16) {
    let nzp = (zp.wrapping_neg() as u16 as u32) * 0x0001_0001;
    let quads = fan / 4;
    for q in 0..quads {
        let raw = word(&col[fan + 4 * q..][..4]);
        let [lo, hi] = widen(raw, nzp);
        let (lo, hi) = (lo.to_le_bytes(), hi.to_le_bytes());
        for (d, s) in col[8 * q..8 * q + 8].iter_mut().zip(lo.iter().chain(&hi)) {
            *d = *s as i8;
        }
    }
    for t in 4 * quads..fan {
        let v = (col[fan + t] as i16 - zp).to_le_bytes();
        col[2 * t] = v[0] as i8;
        col[2 * t + 1] = v[1] as i8;
    }
}

/// Halfword `k` of a widened column's tail (after the quads, in natural order).
#[inline(always)]
fn half(col: &[i8], k: usize) -> i32 {
    i16::from_le_bytes([col[2 * k] as u8, col[2 * k + 1] as u8]) as i32
}

/// Dot products of two weight rows with two widened columns: `[[a·c0, a·c1], [b·c0, b·c1]]`.
/// Per weight quad: 2 `LDR` + 4 `SXTB16` for the weights, 4 `LDR` for the columns, 8 `SMLAD`
/// (16 MACs) and the loop's `SUBS`/`BNE`: 20 instructions, written out in `asm!` because
/// LLVM, given the same loop in Rust, spilled six values per quad to the stack (it needs 14
/// registers: the 13 an operand may take, and `r7`, the Thumb frame pointer, which the block
/// saves and restores around the loop).
/// Inlined: as a call, its prologue and slice checks cost 35 instructions per block, more
/// than the driver's spills around the `asm!` block.
#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
#[inline(always)]
fn dot_2x2(wa: &[i8], wb: &[i8], c0: &[i8], c1: &[i8], fan: usize) -> [[i32; PIX]; 2] {
    use core::arch::asm;
    let (wa, wb, c0, c1) = (&wa[..fan], &wb[..fan], &c0[..2 * fan], &c1[..2 * fan]);
    let quads = fan / 4;
    let (mut a0, mut a1, mut b0, mut b1) = (0i32, 0i32, 0i32, 0i32);
    if quads > 0 {
        // SAFETY: reads `4·quads ≤ fan` bytes of each weight row and `8·quads ≤ 2·fan` bytes
        // of each widened column, all inside the slices; r7 is pushed and popped around its
        // use; only SMLAD touches the flags (Q), which nothing here reads.
        unsafe {
            asm!(
                "push {{r7}}",
                "2:",
                "ldr {t0}, [{wa}], #4",
                "ldr {t1}, [{wb}], #4",
                "sxtb16 {t2}, {t0}",
                "sxtb16 {t0}, {t0}, ror #8",
                "sxtb16 {t3}, {t1}",
                "sxtb16 {t1}, {t1}, ror #8",
                "ldr r7, [{c0}], #4",
                "smlad {a0}, {t2}, r7, {a0}",
                "smlad {b0}, {t3}, r7, {b0}",
                "ldr r7, [{c0}], #4",
                "smlad {a0}, {t0}, r7, {a0}",
                "smlad {b0}, {t1}, r7, {b0}",
                "ldr r7, [{c1}], #4",
                "smlad {a1}, {t2}, r7, {a1}",
                "smlad {b1}, {t3}, r7, {b1}",
                "ldr r7, [{c1}], #4",
                "smlad {a1}, {t0}, r7, {a1}",
                "smlad {b1}, {t1}, r7, {b1}",
                "subs {n}, {n}, #1",
                "bne 2b",
                "pop {{r7}}",
                wa = inout(reg) wa.as_ptr() => _,
                wb = inout(reg) wb.as_ptr() => _,
                c0 = inout(reg) c0.as_ptr() => _,
                c1 = inout(reg) c1.as_ptr() => _,
                n = inout(reg) quads => _,
                a0 = inout(reg) a0,
                a1 = inout(reg) a1,
                b0 = inout(reg) b0,
                b1 = inout(reg) b1,
                t0 = out(reg) _,
                t1 = out(reg) _,
                t2 = out(reg) _,
                t3 = out(reg) _,
                options(readonly),
            );
        }
    }
    tail_2x2(wa, wb, c0, c1, 4 * quads, [[a0, a1], [b0, b1]])
}

/// The same dot products on the emulated instructions (tests on the host).
#[cfg(not(all(target_arch = "arm", target_feature = "dsp")))]
fn dot_2x2(wa: &[i8], wb: &[i8], c0: &[i8], c1: &[i8], fan: usize) -> [[i32; PIX]; 2] {
    let (wa, wb, c0, c1) = (&wa[..fan], &wb[..fan], &c0[..2 * fan], &c1[..2 * fan]);
    let (mut a0, mut a1, mut b0, mut b1) = (0i32, 0i32, 0i32, 0i32);
    let quads = wa.chunks_exact(4).zip(wb.chunks_exact(4)).zip(c0.chunks_exact(8)).zip(c1.chunks_exact(8));
    for (((qa, qb), x0), x1) in quads {
        let (wa, wb) = (word(qa), word(qb));
        let (a02, a13, b02, b13) = (sxtb16(wa), sxtb16_ror8(wa), sxtb16(wb), sxtb16_ror8(wb));
        let (x0l, x0h) = (word(&x0[..4]), word(&x0[4..]));
        a0 = smlad(a13, x0h, smlad(a02, x0l, a0));
        b0 = smlad(b13, x0h, smlad(b02, x0l, b0));
        let (x1l, x1h) = (word(&x1[..4]), word(&x1[4..]));
        a1 = smlad(a13, x1h, smlad(a02, x1l, a1));
        b1 = smlad(b13, x1h, smlad(b02, x1l, b1));
    }
    tail_2x2(wa, wb, c0, c1, fan & !3, [[a0, a1], [b0, b1]])
}

/// The `fan mod 4` last weights of [`dot_2x2`], added to `acc` (the columns' halfwords
/// past the quads are in natural order).
#[inline(always)]
fn tail_2x2(wa: &[i8], wb: &[i8], c0: &[i8], c1: &[i8], from: usize, acc: [[i32; PIX]; 2]) -> [[i32; PIX]; 2] {
    let [[mut a0, mut a1], [mut b0, mut b1]] = acc;
    for k in from..wa.len() {
        let (wak, wbk) = (wa[k] as i32, wb[k] as i32);
        let (x0, x1) = (half(c0, k), half(c1, k));
        a0 = a0.wrapping_add(wak * x0);
        a1 = a1.wrapping_add(wak * x1);
        b0 = b0.wrapping_add(wbk * x0);
        b1 = b1.wrapping_add(wbk * x1);
    }
    [[a0, a1], [b0, b1]]
}

/// im2col convolution, CMSIS-NN style: two output pixels' columns are gathered and widened
/// to `x − zp` halfwords once (the `4·fan`-byte scratch holds exactly two), then two output
/// channels at a time take their dot products with both (each weight and column word
/// loaded once per 2×2 block). Bit-exact with the portable kernel: i32 wrapping sums.
pub(super) fn conv2d_im2col_dsp(c: &Conv2d<'_>, weights: &[i8], cols: &mut [i8], output: &mut [i8]) {
    let (shape, plan, q) = (c.shape, c.plan, c.q);
    let fan = plan.fan_in;
    let cols = &mut cols[..2 * PIX * fan];
    let zp = q.input_zp as i16;
    let npix = plan.h_out * plan.w_out;
    // The requantisation of up to CH_BLOCK channels, prepared once per call (not per pixel
    // pair: for the small fan-ins of the 1/4 stage it cost as much as the dot product).
    let mut prepared = [ChannelQuant::new(0, QuantMultiplier { multiplier: 0, shift: 0 }, q); CH_BLOCK];
    for g in 0..shape.groups {
        let (o_lo, o_hi) = (g * plan.cout_g, (g + 1) * plan.cout_g);
        for ob in (o_lo..o_hi).step_by(CH_BLOCK) {
            let oe = (ob + CH_BLOCK).min(o_hi);
            for (o, cq) in (ob..oe).zip(prepared.iter_mut()) {
                *cq = ChannelQuant::new(q.bias[o], q.multipliers.get(o), q);
            }
            let mut p0 = 0;
            while p0 < npix {
                let n = (npix - p0).min(PIX);
                for (j, col) in cols.chunks_exact_mut(2 * fan).take(n).enumerate() {
                    let p = p0 + j;
                    fill(&mut col[fan..], c, g, p / plan.w_out, p % plan.w_out);
                    widen_column(col, fan, zp);
                }
                let (c0, c1) = cols.split_at(2 * fan);
                let mut o = ob;
                while o < oe {
                    // An odd last channel pairs with itself (its second result is dropped).
                    let o2 = if o + 1 < oe { o + 1 } else { o };
                    let d = dot_2x2(&weights[o * fan..][..fan], &weights[o2 * fan..][..fan], c0, c1, fan);
                    let (qa, qb) = (&prepared[o - ob], &prepared[o2 - ob]);
                    let (ya, yb) = (&mut output[o * npix + p0..][..n], o2 * npix + p0);
                    ya[0] = qa.apply(d[0][0]);
                    if n == PIX {
                        ya[1] = qa.apply(d[0][1]);
                    }
                    if o2 != o {
                        let yb = &mut output[yb..][..n];
                        yb[0] = qb.apply(d[1][0]);
                        if n == PIX {
                            yb[1] = qb.apply(d[1][1]);
                        }
                    }
                    o += 2;
                }
                p0 += n;
            }
        }
    }
}
