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
//! `(w1, w3)` = `SXTB16 w, ROR #8`; a column word the same with `−zp` added to both halves
//! (`SXTAB16`, exact: `|x − zp| ≤ 255`); two `SMLAD`s then add the four products. `SMLAD`
//! wraps like the portable `wrapping_add` (it only sets the sticky Q flag).

use super::conv2d_im2col::COLS;

#[cfg(all(target_arch = "arm", target_feature = "dsp"))]
mod ops {
    use core::arch::asm;

    /// `(sext(x.b0), sext(x.b2))` as halfwords (`SXTB16`).
    #[inline(always)]
    pub fn sxtb16(x: u32) -> u32 {
        let r: u32;
        // SAFETY: a register-only DSP instruction, present on every `dsp` target.
        unsafe { asm!("sxtb16 {r}, {x}", r = lateout(reg) r, x = in(reg) x, options(pure, nomem, nostack, preserves_flags)) };
        r
    }
    /// `(sext(x.b1), sext(x.b3))` (`SXTB16 …, ROR #8`).
    #[inline(always)]
    pub fn sxtb16_ror8(x: u32) -> u32 {
        let r: u32;
        // SAFETY: as above.
        unsafe { asm!("sxtb16 {r}, {x}, ror #8", r = lateout(reg) r, x = in(reg) x, options(pure, nomem, nostack, preserves_flags)) };
        r
    }
    /// Halfword-wise `a + (sext(x.b0), sext(x.b2))` (`SXTAB16`).
    #[inline(always)]
    pub fn sxtab16(a: u32, x: u32) -> u32 {
        let r: u32;
        // SAFETY: as above.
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
    /// `acc + a.lo·b.lo + a.hi·b.hi` (`SMLAD`; may set the Q flag, hence no `preserves_flags`).
    #[inline(always)]
    pub fn smlad(a: u32, b: u32, acc: i32) -> i32 {
        let r: i32;
        // SAFETY: as above.
        unsafe { asm!("smlad {r}, {a}, {b}, {c}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b, c = in(reg) acc, options(pure, nomem, nostack)) };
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

use ops::{smlad, sxtab16, sxtab16_ror8, sxtb16, sxtb16_ror8};

/// Little-endian word of a 4-byte chunk (one `LDR`; unaligned access is allowed on v7-M).
#[inline(always)]
fn word(b: &[i8]) -> u32 {
    u32::from_le_bytes([b[0] as u8, b[1] as u8, b[2] as u8, b[3] as u8])
}

/// `SMLAD`s of one weight word's pairs with one column word (`−zp` added to its halves).
#[inline(always)]
fn mac4(acc: i32, w02: u32, w13: u32, x: u32, nzp: u32) -> i32 {
    smlad(w13, sxtab16_ror8(nzp, x), smlad(w02, sxtab16(nzp, x), acc))
}

/// Four dot products `Σ w[i]·(c_j[i] − zp)`, two MACs per `SMLAD`: per 4 bytes one weight
/// word (`LDR` + 2 `SXTB16`) shared by four columns (`LDR` + 2 `SXTAB16` + 2 `SMLAD` each).
/// Not inlined: inside the large im2col driver the register allocator spilled the loop's
/// constants.
#[inline(never)]
pub(super) fn dot4(w: &[i8], c: [&[i8]; COLS], zp: i16) -> [i32; COLS] {
    let n = w.len();
    let (c0, c1, c2, c3) = (&c[0][..n], &c[1][..n], &c[2][..n], &c[3][..n]);
    let nzp = (zp.wrapping_neg() as u16 as u32) * 0x0001_0001;
    let (mut a0, mut a1, mut a2, mut a3) = (0i32, 0i32, 0i32, 0i32);
    // Chunk iterators: no bounds check in the loop.
    let quads = w.chunks_exact(4).zip(c0.chunks_exact(4)).zip(c1.chunks_exact(4)).zip(c2.chunks_exact(4)).zip(c3.chunks_exact(4));
    for ((((wq, x0), x1), x2), x3) in quads {
        let wv = word(wq);
        let (w02, w13) = (sxtb16(wv), sxtb16_ror8(wv));
        a0 = mac4(a0, w02, w13, word(x0), nzp);
        a1 = mac4(a1, w02, w13, word(x1), nzp);
        a2 = mac4(a2, w02, w13, word(x2), nzp);
        a3 = mac4(a3, w02, w13, word(x3), nzp);
    }
    for k in n & !3..n {
        let wk = w[k] as i32;
        a0 = a0.wrapping_add(wk * (c0[k] as i16 - zp) as i32);
        a1 = a1.wrapping_add(wk * (c1[k] as i16 - zp) as i32);
        a2 = a2.wrapping_add(wk * (c2[k] as i16 - zp) as i32);
        a3 = a3.wrapping_add(wk * (c3[k] as i16 - zp) as i32);
    }
    [a0, a1, a2, a3]
}
