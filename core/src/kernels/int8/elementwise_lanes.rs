//! Four-lane forms of the branch-free element-wise ops ([`FastAdd`], [`FastMul`]) and of the
//! LUT, for the ConvGRU's gates on Helium (Cortex-M55, `--cfg urs_mve`), where the scalar
//! forms cost 20–60 instructions per element (their 10–17 constants do not fit the core
//! registers at once).
//!
//! Each op becomes one pass over a row in a tail-predicated low-overhead loop (`WLSTP.32` …
//! `LETP`): four int8 values widened to 32-bit lanes (`VLDRB.S32`), the op's fixed-point steps
//! lane-wise, the result narrowed back (`VSTRB.32`). The LUT is a byte gather (`VLDRB.S16`
//! with the values as unsigned offsets), eight lanes per pass. The lane steps:
//! - the high multiply `rounded_high_mul(2x, m)` of [`NarrowMultiplier::apply`] is
//!   `VQRDMULH(x, m)` (`(2·x·m + 2^31) >> 32`; it saturates only for `MIN·MIN`, which a
//!   narrow input cannot reach);
//! - its rounding division `(p + 2^(e−1) − [p < 0]) >> e` is `VRSHL(p + (p >> 31), −e)`
//!   (`VRSHL` rounds half up in a wider intermediate). This holds for `e ≥ 1` only, so an op
//!   with a multiplier of exponent 0 has no lane form ([`FastAdd::lanes`] is `None`) and
//!   keeps the scalar loop;
//! - the clamp to int8 is `VQSHL #24` then `VSHR #24`.
//!
//! Off the M55 the rows run the same steps per value in Rust ([`AddLanes::apply`],
//! [`MulLanes::apply`]), checked against the scalar ops on every input pair in
//! `core/tests/kernels_int8.rs`; the QEMU digests on the an547 check the instructions.

use super::elementwise::{BinaryOp, FastAdd, FastMul};
use crate::quant::NarrowMultiplier;

/// `VQRDMULH.S32` of one lane.
#[inline(always)]
fn vqrdmulh(a: i32, b: i32) -> i32 {
    ((2 * a as i64 * b as i64 + (1 << 31)) >> 32).clamp(i32::MIN as i64, i32::MAX as i64) as i32
}

/// `VRSHL.S32` of one lane by `−e`, `e` in 1..=31: `(x + 2^(e−1)) >> e` without overflow.
#[inline(always)]
fn rshr(x: i32, e: u32) -> i32 {
    ((x as i64 + (1i64 << (e - 1))) >> e) as i32
}

/// A narrow multiplier's lane steps: `VQRDMULH`, `+ (p >> 31)`, `VRSHL`.
#[inline(always)]
fn mul_lane(x: i32, m: i32, e: u32) -> i32 {
    let p = vqrdmulh(x, m);
    rshr(p.wrapping_add(p >> 31), e)
}

/// `(multiplier, e)` of a narrow multiplier with a rounding exponent `e ≥ 1`.
fn lane_parts(m: &NarrowMultiplier) -> Option<(i32, u32)> {
    let (multiplier, round, neg, right) = m.parts();
    // `round = 2^(right − 1)` and `neg = −1` exactly when `right ≥ 1` (PreparedMultiplier::new).
    ((1..=31).contains(&right) && round == 1 << (right - 1) && neg == -1).then_some((multiplier, right))
}

/// An add input's `(multiplier, e, extra left shift)`. The input of the larger scale has the
/// multiplier ½ exactly (mantissa 2^30, exponent 0), which has no rounding step; with its
/// input shifted one bit further and `e = 1` the lane steps give the same value: the high
/// multiply `(x·2^(L+1)·2^31 + 2^31) >> 32 = x·2^L` is exact and even, so the rounding
/// halving is exact too (`x·2^(L−1)`, what the scalar op computes).
fn add_input_parts(m: &NarrowMultiplier) -> Option<(i32, u32, i32)> {
    match m.parts() {
        (multiplier, 0, 0, 0) if multiplier == 1 << 30 => Some((multiplier, 1, 1)),
        _ => lane_parts(m).map(|(mult, e)| (mult, e, 0)),
    }
}

/// [`FastAdd`]'s constants as the Helium loop loads them: five lane vectors, then scalars.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AddLanes {
    /// The values the loop broadcasts to vector registers: `m_a`, `m_b`, `m_out`, `−e_a`,
    /// `−e_b` (scalars here, so a gate's seven ops stay small in the engine's parameters).
    q: [i32; 5],
    zp_a: i32,
    zp_b: i32,
    /// The inputs' left shifts (`left_shift`, plus one for an input of multiplier ½).
    sh_a: i32,
    sh_b: i32,
    /// `−e_out`.
    neg_e_out: i32,
    zp_out: i32,
    /// `a − b`.
    sub: bool,
}

impl FastAdd {
    /// The lane form, where every multiplier has a rounding exponent ≥ 1 (see the module).
    pub fn lanes(&self) -> Option<AddLanes> {
        let (ma, ea, xa) = add_input_parts(&self.m_a)?;
        let (mb, eb, xb) = add_input_parts(&self.m_b)?;
        let (mo, eo) = lane_parts(&self.m_out)?;
        let left = self.shift1 as i32 - 1;
        Some(AddLanes {
            q: [ma, mb, mo, -(ea as i32), -(eb as i32)],
            zp_a: self.zp_a,
            zp_b: self.zp_b,
            sh_a: left + xa,
            sh_b: left + xb,
            neg_e_out: -(eo as i32),
            zp_out: self.zp_out,
            sub: self.sub != 0,
        })
    }
}

impl AddLanes {
    /// One lane, as the Helium loop computes it (equal to [`FastAdd::apply`]).
    #[inline(always)]
    pub fn apply(&self, a: i8, b: i8) -> i8 {
        let sa = mul_lane(((a as i32) - self.zp_a) << self.sh_a, self.q[0], (-self.q[3]) as u32);
        let sb = mul_lane(((b as i32) - self.zp_b) << self.sh_b, self.q[1], (-self.q[4]) as u32);
        let s = if self.sub { sa.wrapping_sub(sb) } else { sa.wrapping_add(sb) };
        let o = mul_lane(s, self.q[2], (-self.neg_e_out) as u32).wrapping_add(self.zp_out);
        o.clamp(-128, 127) as i8
    }
}

impl BinaryOp for AddLanes {
    #[inline(always)]
    fn apply(&self, a: i8, b: i8) -> i8 {
        AddLanes::apply(self, a, b)
    }
}

/// [`FastMul`]'s constants, which the loop broadcasts to vector registers: `zp_a`, `zp_b`,
/// `m`, `−e`, `zp_out`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MulLanes {
    q: [i32; 5],
}

impl FastMul {
    /// The lane form, where the multiplier has a rounding exponent ≥ 1.
    pub fn lanes(&self) -> Option<MulLanes> {
        let (m, e) = lane_parts(&self.m)?;
        Some(MulLanes { q: [self.zp_a, self.zp_b, m, -(e as i32), self.zp_out] })
    }
}

impl MulLanes {
    /// One lane, as the Helium loop computes it (equal to [`FastMul::apply`]).
    #[inline(always)]
    pub fn apply(&self, a: i8, b: i8) -> i8 {
        let [za, zb, m, ne, zo] = self.q;
        let prod = ((a as i32) - za) * ((b as i32) - zb);
        (mul_lane(prod, m, (-ne) as u32).wrapping_add(zo)).clamp(-128, 127) as i8
    }
}

impl BinaryOp for MulLanes {
    #[inline(always)]
    fn apply(&self, a: i8, b: i8) -> i8 {
        MulLanes::apply(self, a, b)
    }
}

/// A lane op's row pass (the Helium loop on the M55; by default, and off the M55, the lane
/// steps per value).
pub trait LaneRow: BinaryOp {
    /// # Safety
    /// `a`, `b` and `out` point to `n` valid values each; `out` may equal `a` or `b` (each
    /// value is read before its own position is written, and no other position is).
    unsafe fn row(&self, lut_a: Option<&[i8; 256]>, a: *const i8, b: *const i8, out: *mut i8, n: usize) {
        // SAFETY: the caller's contract.
        unsafe { row_scalar(self, lut_a, a, b, out, n) }
    }
}

/// `out[i] = op(a[i], b[i])` (`op(lut_a[a[i]], b[i])` with a LUT); lengths: the shortest.
pub fn lane_row_into<O: LaneRow>(op: &O, lut_a: Option<&[i8; 256]>, a: &[i8], b: &[i8], out: &mut [i8]) {
    let n = a.len().min(b.len()).min(out.len());
    // SAFETY: three rows of at least `n` values; `out` is a distinct `&mut`, so no alias.
    unsafe { op.row(lut_a, a.as_ptr(), b.as_ptr(), out.as_mut_ptr(), n) }
}

/// Over `a` in place with a read-only `b`: `a[i] = op(a[i], b[i])`.
pub fn lane_row_a<O: LaneRow>(op: &O, lut_a: Option<&[i8; 256]>, a: &mut [i8], b: &[i8]) {
    let n = a.len().min(b.len());
    // SAFETY: two rows of `n` values; the output is `a` (an allowed alias of `LaneRow::row`).
    unsafe { op.row(lut_a, a.as_ptr(), b.as_ptr(), a.as_mut_ptr(), n) }
}

/// In place over `b` with a read-only `a`: `b[i] = op(a[i], b[i])`.
pub fn lane_row_b<O: LaneRow>(op: &O, lut_a: Option<&[i8; 256]>, a: &[i8], b: &mut [i8]) {
    let n = a.len().min(b.len());
    // SAFETY: two rows of `n` values; the output is `b` (an allowed alias of `LaneRow::row`).
    unsafe { op.row(lut_a, a.as_ptr(), b.as_ptr(), b.as_mut_ptr(), n) }
}

/// `a[i] = lut[a[i]]` (eight lanes per pass on the M55).
pub fn lut_row(lut: &[i8; 256], a: &mut [i8]) {
    #[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
    {
        use core::arch::asm;
        // SAFETY: the loop reads and writes the `a.len()` bytes of `a` (predicated tail) and
        // gathers from the 256-byte table at offsets 0..=255 (the values as unsigned bytes).
        unsafe {
            asm!(
                "wlstp.16 lr, {n}, 3f",
                "2:",
                "vldrb.u16 {t}, [r0], #8",
                "vldrb.s16 {x}, [{lut}, {t}]",
                "vstrb.16 {x}, [r2], #8",
                "letp lr, 2b",
                "3:",
                n = in(reg) a.len(),
                lut = in(reg) lut.as_ptr(),
                inout("r0") a.as_ptr() => _,
                inout("r2") a.as_mut_ptr() => _,
                out("lr") _,
                t = out(qreg) _,
                x = out(qreg) _,
                options(nostack),
            );
        }
    }
    #[cfg(not(all(target_arch = "arm", target_feature = "dsp", urs_mve)))]
    for v in a.iter_mut() {
        *v = lut[*v as u8 as usize];
    }
}

/// The lane steps per value (off the M55, and the definition the loops follow).
unsafe fn row_scalar<O: BinaryOp>(op: &O, lut_a: Option<&[i8; 256]>, a: *const i8, b: *const i8, out: *mut i8, n: usize) {
    for i in 0..n {
        // SAFETY: `i < n`; both values are read before `out[i]` is written.
        unsafe {
            let (x, y) = (*a.add(i), *b.add(i));
            let x = match lut_a {
                Some(l) => l[x as u8 as usize],
                None => x,
            };
            *out.add(i) = op.apply(x, y);
        }
    }
}

impl LaneRow for AddLanes {
    #[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
    unsafe fn row(&self, lut_a: Option<&[i8; 256]>, a: *const i8, b: *const i8, out: *mut i8, n: usize) {
        use core::arch::asm;
        use core::mem::offset_of;
        // The loop has no register left for a LUT: the gates run the add's LUTs as passes
        // of their own; any other caller gets the per-value steps.
        if lut_a.is_some() {
            // SAFETY: the caller's contract.
            return unsafe { row_scalar(self, lut_a, a, b, out, n) };
        }
        macro_rules! add_loop {
            ($combine:literal) => {
                // SAFETY: the loop reads `n` bytes from `a` and `b` and writes `n` to `out`
                // (predicated tail); `self` is read at its field offsets before the loop.
                unsafe {
                    asm!(
                        "ldr {zpa}, [{k}]",
                        "vdup.32 {qma}, {zpa}",
                        "ldr {zpa}, [{k}, #4]",
                        "vdup.32 {qmb}, {zpa}",
                        "ldr {zpa}, [{k}, #8]",
                        "vdup.32 {qmo}, {zpa}",
                        "ldr {zpa}, [{k}, #12]",
                        "vdup.32 {qea}, {zpa}",
                        "ldr {zpa}, [{k}, #16]",
                        "vdup.32 {qeb}, {zpa}",
                        "ldr {zpa}, [{k}, #{o_zpa}]",
                        "ldr {zpb}, [{k}, #{o_zpb}]",
                        "ldr {sha}, [{k}, #{o_sha}]",
                        "ldr {shb}, [{k}, #{o_shb}]",
                        "ldr {eo}, [{k}, #{o_eo}]",
                        "ldr {k}, [{k}, #{o_zpo}]",
                        "wlstp.32 lr, {n}, 3f",
                        "2:",
                        "vldrb.s32 {x}, [r0], #4",
                        "vldrb.s32 {y}, [r1], #4",
                        "vsub.i32 {x}, {x}, {zpa}",
                        "vsub.i32 {y}, {y}, {zpb}",
                        "vshl.s32 {x}, {sha}",
                        "vshl.s32 {y}, {shb}",
                        "vqrdmulh.s32 {x}, {x}, {qma}",
                        "vqrdmulh.s32 {y}, {y}, {qmb}",
                        "vshr.s32 {t}, {x}, #31",
                        "vadd.i32 {x}, {x}, {t}",
                        "vrshl.s32 {x}, {x}, {qea}",
                        "vshr.s32 {t}, {y}, #31",
                        "vadd.i32 {y}, {y}, {t}",
                        "vrshl.s32 {y}, {y}, {qeb}",
                        $combine,
                        "vqrdmulh.s32 {x}, {x}, {qmo}",
                        "vshr.s32 {t}, {x}, #31",
                        "vadd.i32 {x}, {x}, {t}",
                        "vrshl.s32 {x}, {eo}",
                        "vadd.i32 {x}, {x}, {k}",
                        "vqshl.s32 {x}, {x}, #24",
                        "vshr.s32 {x}, {x}, #24",
                        "vstrb.32 {x}, [r2], #4",
                        "letp lr, 2b",
                        "3:",
                        k = inout(reg) self as *const AddLanes => _,
                        n = in(reg) n,
                        o_zpa = const offset_of!(AddLanes, zp_a),
                        o_zpb = const offset_of!(AddLanes, zp_b),
                        o_sha = const offset_of!(AddLanes, sh_a),
                        o_shb = const offset_of!(AddLanes, sh_b),
                        o_eo = const offset_of!(AddLanes, neg_e_out),
                        o_zpo = const offset_of!(AddLanes, zp_out),
                        zpa = out(reg) _,
                        zpb = out(reg) _,
                        sha = out(reg) _,
                        shb = out(reg) _,
                        eo = out(reg) _,
                        // The widening loads and the narrowing store take low base registers.
                        inout("r0") a => _,
                        inout("r1") b => _,
                        inout("r2") out => _,
                        out("lr") _,
                        x = out(qreg) _,
                        y = out(qreg) _,
                        t = out(qreg) _,
                        qma = out(qreg) _,
                        qmb = out(qreg) _,
                        qmo = out(qreg) _,
                        qea = out(qreg) _,
                        qeb = out(qreg) _,
                        options(nostack),
                    )
                }
            };
        }
        if self.sub {
            add_loop!("vsub.i32 {x}, {x}, {y}")
        } else {
            add_loop!("vadd.i32 {x}, {x}, {y}")
        }
    }
}

impl LaneRow for MulLanes {
    #[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
    unsafe fn row(&self, lut_a: Option<&[i8; 256]>, a: *const i8, b: *const i8, out: *mut i8, n: usize) {
        use core::arch::asm;
        macro_rules! mul_loop {
            ($load_a:literal, $lut:expr) => {
                // SAFETY: the loop reads `n` bytes from `a` and `b` and writes `n` to `out`
                // (predicated tail); with a LUT, gathers at offsets 0..=255 of its 256 bytes;
                // `self` (20 bytes) is read before the loop.
                unsafe {
                    asm!(
                        "ldr {t0}, [{k}]",
                        "vdup.32 {qza}, {t0}",
                        "ldr {t0}, [{k}, #4]",
                        "vdup.32 {qzb}, {t0}",
                        "ldr {t0}, [{k}, #8]",
                        "vdup.32 {qm}, {t0}",
                        "ldr {t0}, [{k}, #12]",
                        "vdup.32 {qe}, {t0}",
                        "ldr {t0}, [{k}, #16]",
                        "vdup.32 {qzo}, {t0}",
                        "wlstp.32 lr, {n}, 3f",
                        "2:",
                        $load_a,
                        "vldrb.s32 {y}, [r1], #4",
                        "vsub.i32 {x}, {x}, {qza}",
                        "vsub.i32 {y}, {y}, {qzb}",
                        "vmul.i32 {x}, {x}, {y}",
                        "vqrdmulh.s32 {x}, {x}, {qm}",
                        "vshr.s32 {t}, {x}, #31",
                        "vadd.i32 {x}, {x}, {t}",
                        "vrshl.s32 {x}, {x}, {qe}",
                        "vadd.i32 {x}, {x}, {qzo}",
                        "vqshl.s32 {x}, {x}, #24",
                        "vshr.s32 {x}, {x}, #24",
                        "vstrb.32 {x}, [r2], #4",
                        "letp lr, 2b",
                        "3:",
                        k = in(reg) self as *const MulLanes,
                        t0 = out(reg) _,
                        n = in(reg) n,
                        lut = in(reg) $lut,
                        inout("r0") a => _,
                        inout("r1") b => _,
                        inout("r2") out => _,
                        out("lr") _,
                        x = out(qreg) _,
                        y = out(qreg) _,
                        t = out(qreg) _,
                        qza = out(qreg) _,
                        qzb = out(qreg) _,
                        qm = out(qreg) _,
                        qe = out(qreg) _,
                        qzo = out(qreg) _,
                        options(nostack),
                    )
                }
            };
        }
        match lut_a {
            // The LUT index is the value as an unsigned byte: load it zero-extended.
            Some(l) => mul_loop!("vldrb.u32 {t}, [r0], #4\nvldrb.s32 {x}, [{lut}, {t}]", l.as_ptr()),
            None => mul_loop!("vldrb.s32 {x}, [r0], #4\nmov {lut}, {lut}", core::ptr::null::<i8>()),
        }
    }
}
