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

use super::conv::{ChannelQuant, Conv2d, Conv3dShape, ConvQuant, SatParams};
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
/// (Used by the Rust forms, which the M4/M7 build replaces with `asm!`.)
#[cfg_attr(all(target_arch = "arm", target_feature = "dsp", not(urs_mve)), allow(dead_code))]
#[inline(always)]
fn word(b: &[i8]) -> u32 {
    u32::from_le_bytes([b[0] as u8, b[1] as u8, b[2] as u8, b[3] as u8])
}

// ------------------------------------------------------------------------ 2×2 im2col kernel

/// The `asm!` text of one 2×2 `SMLAD` weight quad: two `LDR`s and four `SXTB16`s for rows
/// `{wa}`, `{wb}`, four column words through `r7`, eight `SMLAD`s into `{a0} {a1} {b0} {b1}`
/// (16 MACs in 18 instructions).
#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
macro_rules! smlad_2x2_quad {
    () => {
        concat!(
            "ldr {t0}, [{wa}], #4\n",
            "ldr {t1}, [{wb}], #4\n",
            "sxtb16 {t2}, {t0}\n",
            "sxtb16 {t0}, {t0}, ror #8\n",
            "sxtb16 {t3}, {t1}\n",
            "sxtb16 {t1}, {t1}, ror #8\n",
            "ldr r7, [{c0}], #4\n",
            "smlad {a0}, {t2}, r7, {a0}\n",
            "smlad {b0}, {t3}, r7, {b0}\n",
            "ldr r7, [{c0}], #4\n",
            "smlad {a0}, {t0}, r7, {a0}\n",
            "smlad {b0}, {t1}, r7, {b0}\n",
            "ldr r7, [{c1}], #4\n",
            "smlad {a1}, {t2}, r7, {a1}\n",
            "smlad {b1}, {t3}, r7, {b1}\n",
            "ldr r7, [{c1}], #4\n",
            "smlad {a1}, {t0}, r7, {a1}\n",
            "smlad {b1}, {t1}, r7, {b1}\n",
        )
    };
}

/// The `asm!` text of the 2×2 `SMLAD` loop over `{n} ≥ 1` weight quads
/// ([`smlad_2x2_quad`]): an odd first quad alone, then two quads per pass, so the loop's
/// `SUBS`/`BNE` cost one instruction per quad (labels `6`, `7`). Shared by [`dot_2x2`] and
/// `sat_pairs_asm`.
#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
macro_rules! smlad_2x2_quads {
    () => {
        concat!(
            "tst {n}, #1\n",
            "beq 6f\n",
            smlad_2x2_quad!(),
            "subs {n}, {n}, #1\n",
            "beq 7f\n",
            "6:\n",
            smlad_2x2_quad!(),
            smlad_2x2_quad!(),
            "subs {n}, {n}, #2\n",
            "bne 6b\n",
            "7:\n",
        )
    };
}

/// The `asm!` text requantising two accumulators `$x`, `$y` of one channel with the
/// [`SatParams`] record at `{t1}` + `$o0` (its words at `$o0`, `$o8`, `$o16`; loaded into
/// `{wa} {wb} {c0} {c1} {t0}` = bias2, mult, half_zp, right, lo) and storing them at `[$dst]`,
/// `[$dst, #1]`: nine instructions per output ([`SatParams::apply`]'s steps).
#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
macro_rules! sat_requant_pair {
    ($x:ident, $y:ident, $dst:ident, $o0:literal, $o8:literal, $o16:literal) => {
        concat!(
            "ldrd {wa}, {wb}, [{t1}, #", $o0, "]\n",
            "ldrd {c0}, {c1}, [{t1}, #", $o8, "]\n",
            "ldr {t0}, [{t1}, #", $o16, "]\n",
            "add {", stringify!($x), "}, {wa}, {", stringify!($x), "}, lsl #1\n",
            "add {", stringify!($y), "}, {wa}, {", stringify!($y), "}, lsl #1\n",
            "smmulr {", stringify!($x), "}, {", stringify!($x), "}, {wb}\n",
            "smmulr {", stringify!($y), "}, {", stringify!($y), "}, {wb}\n",
            "add {", stringify!($x), "}, {", stringify!($x), "}, {", stringify!($x), "}, asr #31\n",
            "add {", stringify!($y), "}, {", stringify!($y), "}, {", stringify!($y), "}, asr #31\n",
            "add {", stringify!($x), "}, {", stringify!($x), "}, {c0}\n",
            "add {", stringify!($y), "}, {", stringify!($y), "}, {c0}\n",
            "asr {", stringify!($x), "}, {", stringify!($x), "}, {c1}\n",
            "asr {", stringify!($y), "}, {", stringify!($y), "}, {c1}\n",
            "ssat {", stringify!($x), "}, #8, {", stringify!($x), "}\n",
            "ssat {", stringify!($y), "}, #8, {", stringify!($y), "}\n",
            "cmp {", stringify!($x), "}, {t0}\n",
            "it lt\n",
            "movlt {", stringify!($x), "}, {t0}\n",
            "cmp {", stringify!($y), "}, {t0}\n",
            "it lt\n",
            "movlt {", stringify!($y), "}, {t0}\n",
            "strb {", stringify!($x), "}, [{", stringify!($dst), "}]\n",
            "strb {", stringify!($y), "}, [{", stringify!($dst), "}, #1]",
        )
    };
}

/// Output pixels per weight pass of [`conv2d_im2col_dsp`].
const PIX: usize = 2;

/// `[x0 x1 x2 x3]` → the halfword words `(x0−zp, x2−zp)`, `(x1−zp, x3−zp)` (what `SMLAD`
/// pairs with `SXTB16 w`, `SXTB16 w, ROR #8`).
#[cfg_attr(all(target_arch = "arm", target_feature = "dsp", not(urs_mve)), allow(dead_code))]
#[inline(always)]
fn widen(raw: u32, nzp: u32) -> [u32; 2] {
    [sxtab16(nzp, raw), sxtab16_ror8(nzp, raw)]
}

/// Expands the raw column bytes stored in `col[fan..2·fan]` into `fan` halfwords over all
/// of `col` (`2·fan` bytes), in place and front to back: quad `q` (4 bytes read from
/// `fan + 4q`) becomes 8 bytes at `8q`, which never reaches an unread quad
/// (`8q + 8 ≤ fan + 4q + 4` for every full quad); the tail the same, 1 → 2 bytes.
/// [`widen_column`] in Rust: the host (tests), RV32 and the M55 (where LLVM's MVE code for
/// it is shorter than the scalar `asm!` loop).
#[cfg(not(all(target_arch = "arm", target_feature = "dsp", not(urs_mve))))]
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

/// [`widen_column`] on the M4/M7: one `LDR`, two `SXTAB16`, two `STR` and the loop per quad
/// (LLVM's loop of the same steps kept its bounds checks and spilled the base: 23).
#[cfg(all(target_arch = "arm", target_feature = "dsp", not(urs_mve)))]
#[inline(always)]
fn widen_column(col: &mut [i8], fan: usize, zp: i16) {
    let nzp = (zp.wrapping_neg() as u16 as u32) * 0x0001_0001;
    let quads = fan / 4;
    if quads > 0 {
        let col = &mut col[..2 * fan];
        let base = col.as_mut_ptr();
        // One `LDR`, two `SXTAB16` and two `STR` per quad, an odd first quad alone, then two
        // quads per pass with one `SUBS`/`BNE` (LLVM's loop of the same steps kept its bounds
        // checks and spilled the base: 23 per quad; one quad per pass: 7).
        // SAFETY: reads the words at fan + 4q and writes the 8 bytes at 8q (q < quads), all
        // inside `col` (`8·quads ≤ 2·fan`); a pass reads its quads before it writes, and its
        // writes never reach a word not yet read (8q + 16 ≤ fan + 4q + 8 for q + 1 < quads ≤
        // fan/4); unaligned LDR/STR are allowed.
        unsafe {
            core::arch::asm!(
                "tst {n}, #1",
                "beq 2f",
                "ldr {t}, [{src}], #4",
                "sxtab16 {lo}, {nzp}, {t}",
                "sxtab16 {hi}, {nzp}, {t}, ror #8",
                "str {lo}, [{dst}], #4",
                "str {hi}, [{dst}], #4",
                "subs {n}, {n}, #1",
                "beq 3f",
                "2:",
                "ldr {t}, [{src}], #4",
                "ldr {u}, [{src}], #4",
                "sxtab16 {lo}, {nzp}, {t}",
                "sxtab16 {hi}, {nzp}, {t}, ror #8",
                "str {lo}, [{dst}], #4",
                "str {hi}, [{dst}], #4",
                "sxtab16 {lo}, {nzp}, {u}",
                "sxtab16 {hi}, {nzp}, {u}, ror #8",
                "str {lo}, [{dst}], #4",
                "str {hi}, [{dst}], #4",
                "subs {n}, {n}, #2",
                "bne 2b",
                "3:",
                src = inout(reg) base.add(fan) => _,
                dst = inout(reg) base => _,
                n = inout(reg) quads => _,
                nzp = in(reg) nzp,
                t = out(reg) _,
                u = out(reg) _,
                lo = out(reg) _,
                hi = out(reg) _,
                options(nostack),
            );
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
/// (16 MACs) and the loop's `SUBS`/`BNE` (one per quad, two quads per pass): 19 instructions, written out in `asm!` because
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
                smlad_2x2_quads!(),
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

/// The depthwise 3×3 kernel's interior pixels two at a time ([`super::conv2d_direct`]'s
/// `nine_taps`): returns how many of `dst` it wrote (the even part). Per pixel pair and
/// input row, one unaligned `LDR` of the four bytes `r[x−1] … r[x+2]`, `SXTB16` into
/// `(r[x−1], r[x+1])` and `SXTB16 …, ROR #8` into `(r[x], r[x+2])`, then `SMLAD` with the
/// packed outer taps `(w0, w2)` and one `SMLA<x><y>` with the middle tap for each pixel:
/// 7 instructions per 6 MACs; with the constant, the store and the loop 26 per 18 MACs
/// (the Rust loop LLVM made of the same sums spilled its nine weights: 49). Registers: the
/// 13 an operand may take and `r7` (pushed); the constant `−zc` lives on the stack.
#[cfg(all(target_arch = "arm", target_feature = "dsp", not(urs_mve)))]
#[inline(always)]
pub(super) fn nine_taps_pairs(rows: [&[i8]; 3], wk: &[i32; 9], zc: i32, dst: &mut [i32]) -> usize {
    use core::arch::asm;
    let pairs = dst.len() / 2;
    if pairs == 0 {
        return 0;
    }
    let [a, b, c] = rows;
    // Each pair reads 4 bytes at 2·pair, the last at 2·pairs + 1 < dst.len() + 2.
    let (a, b, c) = (&a[..2 * pairs + 2], &b[..2 * pairs + 2], &c[..2 * pairs + 2]);
    let pack = |lo: i32, hi: i32| (lo as u16 as u32) | ((hi as u16 as u32) << 16);
    let (w02a, w02b, w02c) = (pack(wk[0], wk[2]), pack(wk[3], wk[5]), pack(wk[6], wk[8]));
    let (w1ab, w1c) = (pack(wk[1], wk[4]), pack(wk[7], 0));
    let dst = &mut dst[..2 * pairs];
    // SAFETY: reads 4 bytes at offsets 0, 2, …, 2·(pairs − 1) of each row (inside the
    // re-sliced rows, unaligned word loads are allowed on v7-M), writes `2·pairs` words of
    // `dst` (word aligned, as STRD needs on v7-M); r7 and the constant are pushed and popped.
    unsafe {
        asm!(
            "push {{{acc0}}}",
            "push {{r7}}",
            "2:",
            "ldr {e}, [{pa}], #2",
            "ldr {acc0}, [sp, #4]",
            "sxtb16 r7, {e}, ror #8",
            "sxtb16 {e}, {e}",
            "mov {acc1}, {acc0}",
            "smlad {acc0}, {w02a}, {e}, {acc0}",
            "smlabb {acc0}, {w1ab}, r7, {acc0}",
            "smlad {acc1}, {w02a}, r7, {acc1}",
            "smlabt {acc1}, {w1ab}, {e}, {acc1}",
            "ldr {e}, [{pb}], #2",
            "sxtb16 r7, {e}, ror #8",
            "sxtb16 {e}, {e}",
            "smlad {acc0}, {w02b}, {e}, {acc0}",
            "smlatb {acc0}, {w1ab}, r7, {acc0}",
            "smlad {acc1}, {w02b}, r7, {acc1}",
            "smlatt {acc1}, {w1ab}, {e}, {acc1}",
            "ldr {e}, [{pc}], #2",
            "sxtb16 r7, {e}, ror #8",
            "sxtb16 {e}, {e}",
            "smlad {acc0}, {w02c}, {e}, {acc0}",
            "smlabb {acc0}, {w1c}, r7, {acc0}",
            "smlad {acc1}, {w02c}, r7, {acc1}",
            "smlabt {acc1}, {w1c}, {e}, {acc1}",
            "strd {acc0}, {acc1}, [{dst}], #8",
            "cmp {dst}, {end}",
            "bne 2b",
            "pop {{r7}}",
            "add sp, sp, #4",
            pa = inout(reg) a.as_ptr() => _,
            pb = inout(reg) b.as_ptr() => _,
            pc = inout(reg) c.as_ptr() => _,
            dst = inout(reg) dst.as_mut_ptr() => _,
            end = in(reg) dst.as_mut_ptr().add(2 * pairs),
            w02a = in(reg) w02a,
            w02b = in(reg) w02b,
            w02c = in(reg) w02c,
            w1ab = in(reg) w1ab,
            w1c = in(reg) w1c,
            e = out(reg) _,
            // −zc comes in through acc0's register and is pushed before the first use.
            acc0 = inout(reg) zc.wrapping_neg() => _,
            acc1 = out(reg) _,
        );
    }
    2 * pairs
}

/// An interior pixel's 3×3 receptive field over `channels` input channels into `col`
/// (`9·channels` bytes; rows of 3 bytes at `start + i·plane + ky·w`): each kernel row as one
/// unaligned 4-byte `LDR`/`STR` whose fourth byte the next row overwrites, the column's last
/// row as exactly 3 bytes; 9 instructions per channel (LLVM's loop of 3-byte copies, with its
/// bounds checks, about 3 per byte).
#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
#[inline(always)]
pub(super) fn gather3x3(col: &mut [i8], input: &[i8], start: usize, plane: usize, w: usize, channels: usize) {
    use core::arch::asm;
    if channels == 0 {
        return;
    }
    let col = &mut col[..9 * channels];
    // The last row read, exactly 3 bytes; every earlier row's 4-byte read ends before it
    // (a later row starts at least w ≥ 3 bytes on, an interior 3×3 pixel has w ≥ 3).
    let last = start + (channels - 1) * plane + 2 * w;
    let _ = &input[start..last + 3];
    debug_assert!(w >= 3 && plane >= 3 * w);
    // SAFETY: reads the 4 bytes at each row but the last (inside `input`, see above) and 3
    // bytes at the last; writes `9·channels` bytes of `col` and, for every row but the last,
    // one byte the next row's store overwrites, all inside `col`; unaligned LDR/STR/LDRH/STRH
    // are allowed on v7-M.
    unsafe {
        asm!(
            "cbz {n}, 3f",
            "2:",
            "ldr {t}, [{src}]",
            "str {t}, [{dst}], #3",
            "ldr {t}, [{src}, {w}]",
            "str {t}, [{dst}], #3",
            "ldr {t}, [{src}, {w2}]",
            "str {t}, [{dst}], #3",
            "add {src}, {src}, {plane}",
            "subs {n}, {n}, #1",
            "bne 2b",
            "3:",
            "ldr {t}, [{src}]",
            "str {t}, [{dst}], #3",
            "ldr {t}, [{src}, {w}]",
            "str {t}, [{dst}], #3",
            "add {src}, {src}, {w2}",
            "ldrh {t}, [{src}]",
            "ldrb {u}, [{src}, #2]",
            "strh {t}, [{dst}]",
            "strb {u}, [{dst}, #2]",
            src = inout(reg) input.as_ptr().add(start) => _,
            dst = inout(reg) col.as_mut_ptr() => _,
            n = inout(reg) channels - 1 => _,
            w = in(reg) w,
            w2 = in(reg) 2 * w,
            plane = in(reg) plane,
            t = out(reg) _,
            u = out(reg) _,
            options(nostack),
        );
    }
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
    let (shape, plan) = (c.shape, c.plan);
    let npix = plan.h_out * plan.w_out;
    let fan = plan.fan_in;
    let pointwise = shape.kernel == 1 && shape.stride == 1;
    let zp = c.q.input_zp as i16;
    im2col_2x2(
        shape.groups,
        plan.cout_g,
        fan,
        npix,
        c.q,
        weights,
        cols,
        output,
        |col, g, p| fill(col, c, g, p / plan.w_out, p % plan.w_out),
        |c0, c1, g, p| pointwise && widen_pair_pointwise(c.input, g * fan * npix, npix, p, fan, zp, c0, c1),
    );
}

/// Pointwise convs (1×1, stride 1): the widened columns of the adjacent pixels `p`, `p + 1`
/// written straight from the CHW input (channels from `base`, planes of `px`), without the
/// raw gather and the in-place widening. Per quad of channels the two pixels' bytes of
/// channels `c` and `c + 2` (then `c + 1`, `c + 3`) are one halfword load each, packed into
/// a word whose `SXTAB16` is pixel p's halfword pair `(x_c − zp, x_{c+2} − zp)` and whose
/// `SXTAB16 … ROR #8` is pixel p + 1's: the layout [`widen_column`] gives. Returns `false`
/// (nothing written) when the input is shorter than the call's shape says (never for a
/// validated call), so the caller's general path runs.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn widen_pair_pointwise(input: &[i8], base: usize, px: usize, p: usize, fan: usize, zp: i16, c0: &mut [i8], c1: &mut [i8]) -> bool {
    // The last byte read: channel fan − 1, pixel p + 1.
    let Some(last) = fan.checked_sub(1).and_then(|f| f.checked_mul(px)).and_then(|o| o.checked_add(base + p + 1)) else {
        return false;
    };
    if last >= input.len() || c0.len() < 2 * fan || c1.len() < 2 * fan {
        return false;
    }
    let nzp = (zp.wrapping_neg() as u16 as u32) * 0x0001_0001;
    let src = input[base + p..].as_ptr();
    // SAFETY: channel c < fan reads the bytes at base + p + c·px and the one after, both at
    // most `last` < input.len() (checked above).
    let pair = |c: usize| unsafe { u16::from_le_bytes([*src.add(c * px) as u8, *src.add(c * px + 1) as u8]) as u32 };
    let quads = fan / 4;
    let (q0, t0) = c0[..2 * fan].split_at_mut(8 * quads);
    let (q1, t1) = c1[..2 * fan].split_at_mut(8 * quads);
    for (q, (d0, d1)) in q0.chunks_exact_mut(8).zip(q1.chunks_exact_mut(8)).enumerate() {
        let c = 4 * q;
        let (t02, t13) = (pair(c) | pair(c + 2) << 16, pair(c + 1) | pair(c + 3) << 16);
        let put = |d: &mut [i8], lo: u32, hi: u32| {
            for (b, v) in d.iter_mut().zip(lo.to_le_bytes().into_iter().chain(hi.to_le_bytes())) {
                *b = v as i8;
            }
        };
        put(d0, sxtab16(nzp, t02), sxtab16(nzp, t13));
        put(d1, sxtab16_ror8(nzp, t02), sxtab16_ror8(nzp, t13));
    }
    for (k, (d0, d1)) in t0.chunks_exact_mut(2).zip(t1.chunks_exact_mut(2)).enumerate() {
        let v = pair(4 * quads + k);
        d0.copy_from_slice(&((v as u8 as i8) as i16 - zp).to_le_bytes().map(|b| b as i8));
        d1.copy_from_slice(&(((v >> 8) as u8 as i8) as i16 - zp).to_le_bytes().map(|b| b as i8));
    }
    true
}

/// The driver of both im2col kernels: per group, two output pixels' columns gathered by
/// `fill_raw(raw_column, group, pixel)` into the upper half of their `2·fan`-byte slots and
/// widened to `x − zp` halfwords once, then two output channels at a time take their dot
/// products with both (each weight and column word loaded once per 2×2 block). `cols` holds
/// at least `2·PIX·fan` bytes. With one pixel left, the second slot holds an earlier pixel
/// (or zeros): its products are computed and dropped; an odd last channel pairs with itself.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn im2col_2x2(
    groups: usize,
    cout_g: usize,
    fan: usize,
    npix: usize,
    q: &ConvQuant<'_>,
    weights: &[i8],
    cols: &mut [i8],
    output: &mut [i8],
    mut fill_raw: impl FnMut(&mut [i8], usize, usize),
    mut fill_pair: impl FnMut(&mut [i8], &mut [i8], usize, usize) -> bool,
) {
    let cols = &mut cols[..2 * PIX * fan];
    let zp = q.input_zp as i16;
    // The requantisation of up to CH_BLOCK channels, prepared once per call (not per pixel
    // pair: for the small fan-ins of the 1/4 stage it cost as much as the dot product).
    let mut prepared = [ChannelQuant::new(0, QuantMultiplier { multiplier: 0, shift: 0 }, q); CH_BLOCK];
    let mut sat = [SatParams::default(); CH_BLOCK];
    for g in 0..groups {
        let (o_lo, o_hi) = (g * cout_g, (g + 1) * cout_g);
        for ob in (o_lo..o_hi).step_by(CH_BLOCK) {
            let oe = (ob + CH_BLOCK).min(o_hi);
            for (o, cq) in (ob..oe).zip(prepared.iter_mut()) {
                *cq = ChannelQuant::bounded(q.bias[o], q.multipliers.get(o), q, super::conv::acc_bound(q.bias[o], fan));
            }
            let block = Block { g, ob, oe, fan, npix, zp, prepared: &prepared[..oe - ob] };
            // One branch per channel block instead of two per output: where every channel
            // takes the short narrow path with a ceiling of 127, the branch-free form, its
            // constants gathered for paired loads.
            if block.prepared.iter().all(ChannelQuant::sat_ok) {
                for (s, cq) in sat.iter_mut().zip(block.prepared) {
                    *s = cq.sat_params();
                }
                block.run_sat(weights, cols, output, &mut fill_raw, &mut fill_pair, &sat[..oe - ob]);
            } else {
                block.run(weights, cols, output, &mut fill_raw, &mut fill_pair, |c, a| c.apply(a));
            }
        }
    }
}

/// One group's block of up to `CH_BLOCK` output channels `[ob, oe)` of [`im2col_2x2`].
struct Block<'a> {
    g: usize,
    ob: usize,
    oe: usize,
    fan: usize,
    npix: usize,
    zp: i16,
    prepared: &'a [ChannelQuant],
}

impl Block<'_> {
    /// Every pixel pair of the block: gather and widen, then the 2×2 dot products,
    /// requantised by `req`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        weights: &[i8],
        cols: &mut [i8],
        output: &mut [i8],
        fill_raw: &mut impl FnMut(&mut [i8], usize, usize),
        fill_pair: &mut impl FnMut(&mut [i8], &mut [i8], usize, usize) -> bool,
        req: impl Fn(&ChannelQuant, i32) -> i8,
    ) {
        let Block { ob, oe, fan, npix, prepared, .. } = *self;
        let mut p0 = 0;
        while p0 < npix {
            let n = (npix - p0).min(PIX);
            self.gather(cols, p0, n, fill_raw, fill_pair);
            let (c0, c1) = cols.split_at(2 * fan);
            let mut o = ob;
            while o < oe {
                let o2 = if o + 1 < oe { o + 1 } else { o };
                let d = dot_2x2(&weights[o * fan..][..fan], &weights[o2 * fan..][..fan], c0, c1, fan);
                let (qa, qb) = (&prepared[o - ob], &prepared[o2 - ob]);
                let (ya, yb) = (&mut output[o * npix + p0..][..n], o2 * npix + p0);
                ya[0] = req(qa, d[0][0]);
                if n == PIX {
                    ya[1] = req(qa, d[0][1]);
                }
                if o2 != o {
                    let yb = &mut output[yb..][..n];
                    yb[0] = req(qb, d[1][0]);
                    if n == PIX {
                        yb[1] = req(qb, d[1][1]);
                    }
                }
                o += 2;
            }
            p0 += n;
        }
    }
}

impl Block<'_> {
    /// Pixels `p0 … p0 + n` (n ≤ 2) gathered and widened into their column slots.
    #[inline(always)]
    fn gather(&self, cols: &mut [i8], p0: usize, n: usize, fill_raw: &mut impl FnMut(&mut [i8], usize, usize), fill_pair: &mut impl FnMut(&mut [i8], &mut [i8], usize, usize) -> bool) {
        let (g, fan, zp) = (self.g, self.fan, self.zp);
        let (c0, c1) = cols.split_at_mut(2 * fan);
        if n < PIX || !fill_pair(c0, c1, g, p0) {
            for (j, col) in cols.chunks_exact_mut(2 * fan).take(n).enumerate() {
                fill_raw(&mut col[fan..], g, p0 + j);
                widen_column(col, fan, zp);
            }
        }
    }

    /// [`Self::run`] for blocks whose channels all take [`ChannelQuant::apply_sat`]
    /// (`sat[i]`: channel `ob + i`'s constants): every full 2×2 block's four sums are
    /// requantised and stored by [`store_sat_2x2`] (in registers, three paired loads per
    /// channel); an odd last channel and a last single pixel take the Rust form.
    #[inline(always)]
    fn run_sat(
        &self,
        weights: &[i8],
        cols: &mut [i8],
        output: &mut [i8],
        fill_raw: &mut impl FnMut(&mut [i8], usize, usize),
        fill_pair: &mut impl FnMut(&mut [i8], &mut [i8], usize, usize) -> bool,
        sat: &[SatParams],
    ) {
        let Block { ob, oe, fan, npix, .. } = *self;
        let mut p0 = 0;
        while p0 < npix {
            let n = (npix - p0).min(PIX);
            self.gather(cols, p0, n, fill_raw, fill_pair);
            let (c0, c1) = cols.split_at(2 * fan);
            let mut o = ob;
            if n == PIX {
                let pairs = (oe - ob) / 2;
                sat_pairs(&weights[ob * fan..], c0, c1, fan, sat, &mut output[ob * npix + p0..], npix, pairs);
                o += 2 * pairs;
            }
            while o < oe {
                let o2 = if o + 1 < oe { o + 1 } else { o };
                let d = dot_2x2(&weights[o * fan..][..fan], &weights[o2 * fan..][..fan], c0, c1, fan);
                for (k, (oc, dk)) in [(o, d[0]), (o2, d[1])].into_iter().enumerate() {
                    if k == 1 && o2 == o {
                        break;
                    }
                    let y = &mut output[oc * npix + p0..][..n];
                    for (yj, &a) in y.iter_mut().zip(&dk) {
                        *yj = sat[oc - ob].apply(a);
                    }
                }
                o += 2;
            }
            p0 += n;
        }
    }
}

/// `pairs` channel pairs `(2i, 2i + 1)` of one pixel pair: the 2×2 dot products of weight
/// rows `w[2i·fan..]`, `w[(2i + 1)·fan..]` with the widened columns `c0`, `c1`, requantised
/// with `q[2i]`, `q[2i + 1]` into `y[2i·npix..][..2]`, `y[(2i + 1)·npix..][..2]`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn sat_pairs(w: &[i8], c0: &[i8], c1: &[i8], fan: usize, q: &[SatParams], y: &mut [i8], npix: usize, pairs: usize) {
    if pairs == 0 {
        return;
    }
    #[cfg(all(target_arch = "arm", target_feature = "dsp"))]
    {
        let fits = w.len() >= 2 * pairs * fan && c0.len() >= 2 * fan && c1.len() >= 2 * fan && q.len() >= 2 * pairs && npix >= PIX && y.len() >= (2 * pairs - 1) * npix + PIX;
        if fits {
            let mut job = PairJob { w: w.as_ptr(), c0: c0.as_ptr(), c1: c1.as_ptr(), q: q.as_ptr(), y: y.as_mut_ptr(), fan, npix, pairs };
            // SAFETY: the lengths above are what `sat_pairs_asm` reads and writes.
            unsafe { sat_pairs_asm(&mut job) };
            return;
        }
    }
    for i in 0..pairs {
        let (o, o2) = (2 * i, 2 * i + 1);
        let d = dot_2x2(&w[o * fan..][..fan], &w[o2 * fan..][..fan], c0, c1, fan);
        let (ya, yb) = y[o * npix..].split_at_mut(npix);
        store_sat_2x2(d, &q[o..][..2], &mut ya[..PIX], &mut yb[..PIX]);
    }
}

/// What [`sat_pairs_asm`] reads, and advances pair by pair (`w`, `q`, `y`, `pairs`).
#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
#[repr(C)]
struct PairJob {
    w: *const i8,
    c0: *const i8,
    c1: *const i8,
    q: *const SatParams,
    y: *mut i8,
    fan: usize,
    npix: usize,
    pairs: usize,
}

/// [`sat_pairs`] as one `asm!` loop over the channel pairs: per pair the `SMLAD` quads of
/// [`dot_2x2`] (`smlad_2x2_quads!`), the `fan mod 4` last taps by `MLA`, and
/// [`store_sat_2x2`]'s requantisation in registers (`sat_requant_pair!`),
/// the job's pointers advanced in memory. As separate Rust calls LLVM rebuilt and spilled
/// the pointers around each `asm!` block (about 60 instructions per pair besides the MACs
/// and the requantisation). Registers: the 13 an operand may take and `r7` (pushed); the
/// job's address lives on the stack.
///
/// # Safety
/// `job` describes slices as [`sat_pairs`] checks them: `2·pairs·fan` weights, two widened
/// columns of `2·fan` bytes, `2·pairs` records and the output bytes `y[o·npix..][..2]` for
/// every channel `o < 2·pairs`; `fan ≥ 1`, `pairs ≥ 1`.
#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
#[inline(never)]
unsafe fn sat_pairs_asm(job: &mut PairJob) {
    use core::arch::asm;
    use core::mem::offset_of;
    // SAFETY: the caller's contract; every load and store is inside the slices `job`
    // describes (the quads read 4·⌊fan/4⌋ weight bytes and 8·⌊fan/4⌋ column bytes, the tail
    // the rest of each, byte and halfword wise), the records are word aligned for `LDRD`.
    unsafe {
        asm!(
            "push {{r7}}",
            // The job's address comes in through t3's register.
            "push {{{t3}}}",
            "1:",
            "ldr {t3}, [sp]",
            "ldr {wa}, [{t3}, #{o_w}]",
            "ldr {c0}, [{t3}, #{o_c0}]",
            "ldr {c1}, [{t3}, #{o_c1}]",
            "ldr {n}, [{t3}, #{o_fan}]",
            "add {wb}, {wa}, {n}",
            "movs {a0}, #0",
            "movs {a1}, #0",
            "movs {b0}, #0",
            "movs {b1}, #0",
            "lsrs {n}, {n}, #2",
            "beq 3f",
            smlad_2x2_quads!(),
            "3:",
            "ldr {t3}, [sp]",
            "ldr {n}, [{t3}, #{o_fan}]",
            "ands {n}, {n}, #3",
            "beq 5f",
            "4:",
            "ldrsb {t0}, [{wa}], #1",
            "ldrsb {t1}, [{wb}], #1",
            "ldrsh {t2}, [{c0}], #2",
            "ldrsh {t3}, [{c1}], #2",
            "mla {a0}, {t0}, {t2}, {a0}",
            "mla {a1}, {t0}, {t3}, {a1}",
            "mla {b0}, {t1}, {t2}, {b0}",
            "mla {b1}, {t1}, {t3}, {b1}",
            "subs {n}, {n}, #1",
            "bne 4b",
            "5:",
            // Requantisation: p0…p5 = wa, wb, c0, c1, n, t0; q = t1; ya = t2; yb = t3.
            "ldr r7, [sp]",
            // wb has passed its row: it is the next pair's first row (w + 2·fan).
            "str {wb}, [r7, #{o_w}]",
            "ldr {t1}, [r7, #{o_q}]",
            "ldr {t2}, [r7, #{o_y}]",
            "ldr {t3}, [r7, #{o_npix}]",
            "add {t3}, {t2}, {t3}",
            sat_requant_pair!(a0, a1, t2, 0, 8, 16),
            sat_requant_pair!(b0, b1, t3, 24, 32, 40),
            // Next pair: q += 2 records (t1 is still q), y += 2·npix (t3 is y + npix).
            "add {t1}, {t1}, #{rec2}",
            "str {t1}, [r7, #{o_q}]",
            "ldr {t0}, [r7, #{o_npix}]",
            "add {t3}, {t3}, {t0}",
            "str {t3}, [r7, #{o_y}]",
            "ldr {t1}, [r7, #{o_pairs}]",
            "subs {t1}, {t1}, #1",
            "str {t1}, [r7, #{o_pairs}]",
            "bne 1b",
            "add sp, sp, #4",
            "pop {{r7}}",
            wa = out(reg) _,
            wb = out(reg) _,
            c0 = out(reg) _,
            c1 = out(reg) _,
            n = out(reg) _,
            a0 = out(reg) _,
            a1 = out(reg) _,
            b0 = out(reg) _,
            b1 = out(reg) _,
            t0 = out(reg) _,
            t1 = out(reg) _,
            t2 = out(reg) _,
            t3 = inout(reg) job as *mut PairJob => _,
            o_w = const offset_of!(PairJob, w),
            o_c0 = const offset_of!(PairJob, c0),
            o_c1 = const offset_of!(PairJob, c1),
            o_q = const offset_of!(PairJob, q),
            o_y = const offset_of!(PairJob, y),
            o_fan = const offset_of!(PairJob, fan),
            o_npix = const offset_of!(PairJob, npix),
            o_pairs = const offset_of!(PairJob, pairs),
            rec2 = const 2 * core::mem::size_of::<SatParams>(),
        );
    }
}

/// Requantises a 2×2 block `[[a·c0, a·c1], [b·c0, b·c1]]` with channel a's constants
/// `q[0]` and b's `q[1]` into `ya[..2]`, `yb[..2]` (the Rust form of `sat_pairs_asm`'s
/// requantisation: off Arm, where the host tests run it, and for a call `sat_pairs` does
/// not hand to the `asm!` loop).
#[inline(always)]
fn store_sat_2x2(d: [[i32; PIX]; 2], q: &[SatParams], ya: &mut [i8], yb: &mut [i8]) {
    for (y, &a) in ya[..PIX].iter_mut().zip(&d[0]) {
        *y = q[0].apply(a);
    }
    for (y, &a) in yb[..PIX].iter_mut().zip(&d[1]) {
        *y = q[1].apply(a);
    }
}

// --------------------------------------------------------------- 3D im2col (1/16 volume)

/// Largest fan-in (`c_in · k³`) [`conv3d_im2col_dsp`] gathers: its two widened columns
/// (`4 · fan` bytes) live on the stack (1.7 KiB); a larger 3D conv takes the row kernel.
pub(super) const CONV3D_MAX_FAN: usize = 432;

/// The 3D conv as im2col + the 2×2 `SMLAD` dot product: the 1/16 volume is a few voxels
/// wide (6 at 96×64, 20 at 320×240), so the row kernel's per-row setup costs more than its
/// taps (12.7 instructions per MAC on the M4); a voxel's `c_in · 27` receptive field is
/// gathered and widened once and shared by all output channels. Returns `false` (nothing
/// written) when the fan-in exceeds [`CONV3D_MAX_FAN`]. Bit-exact: i32 wrapping sums.
pub(super) fn conv3d_im2col_dsp(shape: &Conv3dShape, q: &ConvQuant<'_>, input: &[i8], weights: &[i8], output: &mut [i8]) -> bool {
    let k = shape.kernel;
    let fan = shape.c_in * k * k * k;
    if fan > CONV3D_MAX_FAN || fan == 0 {
        return false;
    }
    let mut buf = [0i8; 4 * CONV3D_MAX_FAN];
    let npix = shape.d * shape.h * shape.w;
    let zp8 = q.input_zp as i8;
    im2col_2x2(
        1,
        shape.c_out,
        fan,
        npix,
        q,
        weights,
        &mut buf,
        output,
        |col, _, p| gather3d(col, shape, input, zp8, p),
        |_, _, _, _| false,
    );
    true
}

/// [`fill3d`] monomorphised for the 3×3×3 kernel, the shape's size otherwise.
#[inline(always)]
pub(super) fn gather3d(col: &mut [i8], s: &Conv3dShape, input: &[i8], zp8: i8, p: usize) {
    match s.kernel {
        3 => fill3d::<3>(col, s, input, zp8, p),
        _ => fill3d::<0>(col, s, input, zp8, p),
    }
}

/// The receptive field of voxel `p` (`(z·h + y)·w + x`) in the weights' order
/// `(i, kd, ky, kx)`; taps outside the volume are `zp` (they contribute 0). `K`: the
/// kernel size when known at compile time (`0`: the shape's).
#[inline(always)]
fn fill3d<const K: usize>(col: &mut [i8], s: &Conv3dShape, input: &[i8], zp8: i8, p: usize) {
    let k = if K == 0 { s.kernel } else { K };
    let (d, h, w, pad) = (s.d, s.h, s.w, s.kernel / 2);
    let (z, y, x) = (p / (h * w), (p / w) % h, p % w);
    // The kx with x + kx − pad inside the row: [kx_lo, kx_hi).
    let kx_lo = pad.saturating_sub(x);
    let kx_hi = k.min(w + pad - x);
    let full = kx_lo == 0 && kx_hi == k;
    for (i, col_i) in col.chunks_exact_mut(k * k * k).enumerate() {
        for (kd, col_d) in col_i.chunks_exact_mut(k * k).enumerate() {
            let iz = z + kd;
            let z_in = iz >= pad && iz - pad < d;
            for (ky, dst) in col_d.chunks_exact_mut(k).enumerate() {
                let iy = y + ky;
                if !z_in || iy < pad || iy - pad >= h {
                    dst.fill(zp8);
                    continue;
                }
                let row = &input[((i * d + iz - pad) * h + iy - pad) * w..][..w];
                if full {
                    dst.copy_from_slice(&row[x - pad..][..k]);
                } else {
                    for (kx, v) in dst.iter_mut().enumerate() {
                        *v = if kx >= kx_lo && kx < kx_hi { row[x + kx - pad] } else { zp8 };
                    }
                }
            }
        }
    }
}

/// The `asm!` text of [`sat_row`]'s loop up to the saturation: two accumulators loaded from
/// `{a}` into `{x}`, `{y}` and requantised to int8 range (`SMMULR`, the rounding with the zero
/// point folded in, the arithmetic shift, `SSAT`).
#[cfg(all(target_arch = "arm", target_feature = "dsp", not(urs_mve)))]
macro_rules! sat_row_pair {
    () => {
        concat!(
            "ldrd {x}, {y}, [{a}], #8\n",
            "add {x}, {b2}, {x}, lsl #1\n",
            "add {y}, {b2}, {y}, lsl #1\n",
            "smmulr {x}, {x}, {m}\n",
            "smmulr {y}, {y}, {m}\n",
            "add {x}, {x}, {x}, asr #31\n",
            "add {y}, {y}, {y}, asr #31\n",
            "add {x}, {x}, {hz}\n",
            "add {y}, {y}, {hz}\n",
            "asr {x}, {x}, {r}\n",
            "asr {y}, {y}, {r}\n",
            "ssat {x}, #8, {x}\n",
            "ssat {y}, #8, {y}\n",
        )
    };
}

/// [`SatParams::apply`] over a row (`out[i]` from `acc[i]`) in one `asm!` loop, two outputs
/// per pass: `SMMULR`, the rounding `p + (p >> 31) + half` and the output zero point in one
/// add (`half_zp`, [`SatParams`]), `SSAT`, and the floor by a compare only where it is above
/// −128: 8½ or 10 instructions per output (LLVM's loop of the same steps took 14 on the M4).
#[cfg(all(target_arch = "arm", target_feature = "dsp", not(urs_mve)))]
pub(super) fn sat_row(sp: &SatParams, acc: &[i32], out: &mut [i8]) {
    use core::arch::asm;
    let n = acc.len().min(out.len());
    let pairs = n / 2;
    if pairs > 0 {
        let a = acc.as_ptr();
        let o = out.as_mut_ptr();
        // SAFETY: reads words 0 … 2·pairs − 1 of `acc` (word aligned for LDRD), writes bytes
        // 0 … 2·pairs − 1 of `out`; both inside the slices (`2·pairs ≤ n`).
        unsafe {
            if sp.lo <= -128 {
                asm!(
                    "2:",
                    sat_row_pair!(),
                    "strb {x}, [{o}], #1",
                    "strb {y}, [{o}], #1",
                    "cmp {a}, {end}",
                    "bne 2b",
                    a = inout(reg) a => _,
                    o = inout(reg) o => _,
                    end = in(reg) a.add(2 * pairs),
                    b2 = in(reg) sp.bias2,
                    m = in(reg) sp.mult,
                    hz = in(reg) sp.half_zp,
                    r = in(reg) sp.right,
                    x = out(reg) _,
                    y = out(reg) _,
                    options(nostack),
                );
            } else {
                asm!(
                    "2:",
                    sat_row_pair!(),
                    "cmp {x}, {lo}",
                    "it lt",
                    "movlt {x}, {lo}",
                    "cmp {y}, {lo}",
                    "it lt",
                    "movlt {y}, {lo}",
                    "strb {x}, [{o}], #1",
                    "strb {y}, [{o}], #1",
                    "cmp {a}, {end}",
                    "bne 2b",
                    a = inout(reg) a => _,
                    o = inout(reg) o => _,
                    end = in(reg) a.add(2 * pairs),
                    b2 = in(reg) sp.bias2,
                    m = in(reg) sp.mult,
                    hz = in(reg) sp.half_zp,
                    r = in(reg) sp.right,
                    lo = in(reg) sp.lo,
                    x = out(reg) _,
                    y = out(reg) _,
                    options(nostack),
                );
            }
        }
    }
    if n % 2 == 1 {
        out[n - 1] = sp.apply(acc[n - 1]);
    }
}
