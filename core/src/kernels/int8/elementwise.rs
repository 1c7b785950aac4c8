//! Element-wise int8 add / subtract / multiply with requantisation (TFLite-Micro style).
//!
//! The GRU update `h = (1 − z)·h + z·q̃` is composed from these: `1 − z = σ(−x)` is one more
//! LUT on the gate pre-activation ([`super::build_lut`] with `|x| 1 − σ(x)`), then
//! `add(mul(1 − z, h), mul(z, q̃))`. `r ⊙ h` is one [`mul`].

use crate::kernels::{check_len, KernelError};
use crate::quant::exact::{ratio_multiplier, Exact};
use crate::quant::{multiply_by_quantized_multiplier as mbqm, NarrowMultiplier, PreparedMultiplier, QParams, QuantError, QuantMultiplier};

/// A validated scale as an exact value.
fn ex(q: QParams) -> Result<Exact, QuantError> {
    Exact::from_f32(q.scale).ok_or(QuantError::NotPositive)
}

/// Offline parameters of `out = a ± b` (TFLite's `ADD`/`SUB` quantised kernel): both inputs
/// are shifted left by 20 bits, rescaled to the common scale `2·max(s_a, s_b)` by Q31
/// multipliers `< 1`, summed, and requantised to the output.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AddParams {
    pub zp_a: i32,
    pub zp_b: i32,
    pub zp_out: i32,
    pub left_shift: i32,
    pub m_a: QuantMultiplier,
    pub m_b: QuantMultiplier,
    pub m_out: QuantMultiplier,
    /// `out = a − b` instead of `a + b`.
    pub subtract: bool,
    pub act_min: i8,
    pub act_max: i8,
}

impl AddParams {
    /// Host-side: parameters of `a + b` with output clamp `[act_min, act_max]`.
    pub fn new(a: QParams, b: QParams, out: QParams, act_min: i8, act_max: i8) -> Result<AddParams, QuantError> {
        a.validate()?;
        b.validate()?;
        out.validate()?;
        let left_shift = 20;
        // The f64 formulas `s_a / 2max`, `s_b / 2max`, `2max / (2^20 s_out)`, computed exactly
        // in integers (`quant::exact`): no floating point on the device.
        let (ea, eb, eo) = (ex(a)?, ex(b)?, ex(out)?);
        let twice_max = ea.max(eb).mul(Exact::pow2(1)).ok_or(QuantError::Shape)?;
        let den_out = Exact::pow2(left_shift).mul(eo).ok_or(QuantError::Shape)?;
        Ok(AddParams {
            zp_a: a.zero_point,
            zp_b: b.zero_point,
            zp_out: out.zero_point,
            left_shift,
            m_a: ratio_multiplier(ea, twice_max)?,
            m_b: ratio_multiplier(eb, twice_max)?,
            m_out: ratio_multiplier(twice_max, den_out)?,
            subtract: false,
            act_min: act_min.min(act_max),
            act_max,
        })
    }
    /// Host-side: parameters of `a − b`.
    pub fn new_sub(a: QParams, b: QParams, out: QParams, act_min: i8, act_max: i8) -> Result<AddParams, QuantError> {
        Ok(AddParams { subtract: true, ..AddParams::new(a, b, out, act_min, act_max)? })
    }

    /// One element.
    #[inline(always)]
    pub fn apply(&self, a: i8, b: i8) -> i8 {
        // Wrapping forms only matter for unvalidated hand-built params (never panics);
        // with validated zero points and left_shift ≤ 22 nothing wraps.
        let sh = self.left_shift as u32;
        let sa = mbqm((a as i32).wrapping_sub(self.zp_a).wrapping_shl(sh), self.m_a);
        let sb = mbqm((b as i32).wrapping_sub(self.zp_b).wrapping_shl(sh), self.m_b);
        let sum = if self.subtract { sa.saturating_sub(sb) } else { sa.saturating_add(sb) };
        let v = mbqm(sum, self.m_out).saturating_add(self.zp_out);
        v.clamp(self.act_min as i32, self.act_max as i32) as i8
    }

    fn validate(&self) -> Result<(), KernelError> {
        for (n, z) in [("zp_a", self.zp_a), ("zp_b", self.zp_b), ("zp_out", self.zp_out)] {
            crate::kernels::check_zp(n, z)?;
        }
        if !(0..=22).contains(&self.left_shift) {
            return Err(KernelError::Param("left_shift"));
        }
        if self.act_min > self.act_max {
            return Err(KernelError::Param("act_min > act_max"));
        }
        Ok(())
    }
}

/// Offline parameters of `out = a · b`: `m = s_a·s_b / s_out`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MulParams {
    pub zp_a: i32,
    pub zp_b: i32,
    pub zp_out: i32,
    pub m: QuantMultiplier,
    pub act_min: i8,
    pub act_max: i8,
}

impl MulParams {
    pub fn new(a: QParams, b: QParams, out: QParams, act_min: i8, act_max: i8) -> Result<MulParams, QuantError> {
        a.validate()?;
        b.validate()?;
        out.validate()?;
        Ok(MulParams {
            zp_a: a.zero_point,
            zp_b: b.zero_point,
            zp_out: out.zero_point,
            // `s_a s_b / s_out` (the product is exact in f64 too), exactly.
            m: ratio_multiplier(ex(a)?.mul(ex(b)?).ok_or(QuantError::Shape)?, ex(out)?)?,
            act_min: act_min.min(act_max),
            act_max,
        })
    }
    /// One element: `clamp(MBQM((a − zp_a)(b − zp_b), m) + zp_out)`.
    #[inline(always)]
    pub fn apply(&self, a: i8, b: i8) -> i8 {
        let p = (a as i32).wrapping_sub(self.zp_a).wrapping_mul((b as i32).wrapping_sub(self.zp_b));
        let v = mbqm(p, self.m).saturating_add(self.zp_out);
        v.clamp(self.act_min as i32, self.act_max as i32) as i8
    }
    fn validate(&self) -> Result<(), KernelError> {
        for (n, z) in [("zp_a", self.zp_a), ("zp_b", self.zp_b), ("zp_out", self.zp_out)] {
            crate::kernels::check_zp(n, z)?;
        }
        if self.act_min > self.act_max {
            return Err(KernelError::Param("act_min > act_max"));
        }
        Ok(())
    }
}

/// [`AddParams`] prepared for loops: the three multipliers decoded once
/// ([`PreparedMultiplier`]); [`PreparedAdd::apply`] equals [`AddParams::apply`] everywhere.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PreparedAdd {
    p: AddParams,
    m_a: PreparedMultiplier,
    m_b: PreparedMultiplier,
    m_out: PreparedMultiplier,
    /// Zero points of int8 range, a left shift ≤ 20 and input multipliers ≤ 1 (no left
    /// shift; every `AddParams::new` gives that): each rescaled input is at most `255·2^20`
    /// and their sum `255·2^21 < NARROW_MAX`, so all three multiplies take
    /// [`PreparedMultiplier::apply_narrow`].
    narrow: bool,
}

/// A zero point of int8 range (what [`crate::kernels::check_zp`] accepts).
const fn zp_ok(z: i32) -> bool {
    z >= -128 && z <= 127
}

impl AddParams {
    /// The prepared form (once per engine, not per element).
    pub const fn prepare(&self) -> PreparedAdd {
        let narrow = zp_ok(self.zp_a) && zp_ok(self.zp_b) && self.left_shift >= 0 && self.left_shift <= 20 && self.m_a.shift <= 0 && self.m_b.shift <= 0;
        PreparedAdd { p: *self, m_a: PreparedMultiplier::new(self.m_a), m_b: PreparedMultiplier::new(self.m_b), m_out: PreparedMultiplier::new(self.m_out), narrow }
    }
}

impl PreparedAdd {
    /// One element, as [`AddParams::apply`].
    #[inline(always)]
    pub fn apply(&self, a: i8, b: i8) -> i8 {
        let p = &self.p;
        let sh = p.left_shift as u32;
        let (xa, xb) = ((a as i32).wrapping_sub(p.zp_a).wrapping_shl(sh), (b as i32).wrapping_sub(p.zp_b).wrapping_shl(sh));
        let v = if self.narrow {
            let (sa, sb) = (self.m_a.apply_narrow(xa), self.m_b.apply_narrow(xb));
            self.m_out.apply_narrow(if p.subtract { sa.saturating_sub(sb) } else { sa.saturating_add(sb) })
        } else {
            let (sa, sb) = (self.m_a.apply(xa), self.m_b.apply(xb));
            self.m_out.apply(if p.subtract { sa.saturating_sub(sb) } else { sa.saturating_add(sb) })
        };
        v.saturating_add(p.zp_out).clamp(p.act_min as i32, p.act_max as i32) as i8
    }
}

/// [`MulParams`] prepared for loops; [`PreparedMul::apply`] equals [`MulParams::apply`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PreparedMul {
    p: MulParams,
    m: PreparedMultiplier,
    /// Zero points of int8 range: the product is at most `255²` in magnitude.
    narrow: bool,
}

impl MulParams {
    /// The prepared form (once per engine, not per element).
    pub const fn prepare(&self) -> PreparedMul {
        PreparedMul { p: *self, m: PreparedMultiplier::new(self.m), narrow: zp_ok(self.zp_a) && zp_ok(self.zp_b) }
    }
}

impl PreparedMul {
    /// One element, as [`MulParams::apply`].
    #[inline(always)]
    pub fn apply(&self, a: i8, b: i8) -> i8 {
        let p = &self.p;
        let prod = (a as i32).wrapping_sub(p.zp_a).wrapping_mul((b as i32).wrapping_sub(p.zp_b));
        let v = if self.narrow { self.m.apply_narrow(prod) } else { self.m.apply(prod) };
        v.saturating_add(p.zp_out).clamp(p.act_min as i32, p.act_max as i32) as i8
    }
}

/// A requantised element-wise op of two int8 values, so a loop can be written once for the
/// prepared forms ([`PreparedAdd`], [`PreparedMul`]) and their branch-free fast forms
/// ([`FastAdd`], [`FastMul`]), which give the same value wherever they exist.
pub trait BinaryOp: Copy {
    fn apply(&self, a: i8, b: i8) -> i8;
}

impl BinaryOp for PreparedAdd {
    #[inline(always)]
    fn apply(&self, a: i8, b: i8) -> i8 {
        PreparedAdd::apply(self, a, b)
    }
}

impl BinaryOp for PreparedMul {
    #[inline(always)]
    fn apply(&self, a: i8, b: i8) -> i8 {
        PreparedMul::apply(self, a, b)
    }
}

/// [`PreparedAdd`] where all three multipliers take the simple narrow path and the output
/// range is all of int8: no branch per element (the path, the sign of `b` and the
/// saturations are decided in [`PreparedAdd::fast`]), the clamp one `SSAT` on Arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastAdd {
    pub(super) zp_a: i32,
    pub(super) zp_b: i32,
    /// The left shift and the high multiply's doubling in one.
    pub(super) shift1: u32,
    pub(super) m_a: NarrowMultiplier,
    pub(super) m_b: NarrowMultiplier,
    pub(super) m_out: NarrowMultiplier,
    /// −1 for `a − b` (`x ^ −1 − (−1) = −x`), 0 for `a + b`.
    pub(super) sub: i32,
    pub(super) zp_out: i32,
}

impl PreparedAdd {
    /// The branch-free form, where it exists (`narrow`, simple multipliers and the full
    /// int8 output range; every `AddParams::new(…, -128, 127)` with a usual output scale
    /// gives one). In that range the rescaled
    /// inputs are at most `255·2^20`, so their sum, its rescaling and the output zero point
    /// never saturate: plain adds give what the saturating ones give.
    pub const fn fast(&self) -> Option<FastAdd> {
        if !self.narrow || self.p.act_min != -128 || self.p.act_max != 127 {
            return None;
        }
        match (self.m_a.narrow_form(), self.m_b.narrow_form(), self.m_out.narrow_form()) {
            (Some(m_a), Some(m_b), Some(m_out)) => Some(FastAdd {
                zp_a: self.p.zp_a,
                zp_b: self.p.zp_b,
                shift1: self.p.left_shift as u32 + 1,
                m_a,
                m_b,
                m_out,
                sub: if self.p.subtract { -1 } else { 0 },
                zp_out: self.p.zp_out,
            }),
            _ => None,
        }
    }
}

impl BinaryOp for FastAdd {
    #[inline(always)]
    fn apply(&self, a: i8, b: i8) -> i8 {
        let sa = self.m_a.apply_doubled(((a as i32) - self.zp_a) << self.shift1);
        let sb = self.m_b.apply_doubled(((b as i32) - self.zp_b) << self.shift1);
        let sum = sa + ((sb ^ self.sub) - self.sub);
        (self.m_out.apply(sum) + self.zp_out).clamp(-128, 127) as i8
    }
}

/// [`PreparedMul`] with the simple narrow multiplier and the full int8 output range: no
/// branch per element.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FastMul {
    pub(super) zp_a: i32,
    pub(super) zp_b: i32,
    pub(super) m: NarrowMultiplier,
    pub(super) zp_out: i32,
}

impl PreparedMul {
    /// The branch-free form, where it exists (int8 zero points and a simple multiplier):
    /// the product is at most `255²`, its rescaling no more, so the zero point's add never
    /// saturates.
    pub const fn fast(&self) -> Option<FastMul> {
        if !self.narrow || self.p.act_min != -128 || self.p.act_max != 127 {
            return None;
        }
        match self.m.narrow_form() {
            Some(m) => Some(FastMul { zp_a: self.p.zp_a, zp_b: self.p.zp_b, m, zp_out: self.p.zp_out }),
            None => None,
        }
    }
}

impl BinaryOp for FastMul {
    #[inline(always)]
    fn apply(&self, a: i8, b: i8) -> i8 {
        let prod = ((a as i32) - self.zp_a) * ((b as i32) - self.zp_b);
        (self.m.apply(prod) + self.zp_out).clamp(-128, 127) as i8
    }
}

/// A binary op as the table of its value on all 65 536 input pairs (index `a·256 + b` as
/// unsigned bytes): one load per element instead of two or three fixed-point rescalings.
/// Hosted builds only use it (`Int8Engine::attach_gate_tables`: the caller gives the memory,
/// 64 KiB per op); equal to the op it was built from by construction.
#[derive(Clone, Copy)]
pub struct PairTable<'t> {
    t: &'t [i8; PairTable::LEN],
}

impl<'t> PairTable<'t> {
    /// Entries of one table.
    pub const LEN: usize = 1 << 16;

    /// Fills `t` with `op` on every pair.
    pub fn build(op: &impl BinaryOp, t: &'t mut [i8; PairTable::LEN]) -> PairTable<'t> {
        for (i, d) in t.iter_mut().enumerate() {
            *d = op.apply((i >> 8) as u8 as i8, i as u8 as i8);
        }
        PairTable { t }
    }
}

impl BinaryOp for PairTable<'_> {
    #[inline(always)]
    fn apply(&self, a: i8, b: i8) -> i8 {
        self.t[((a as u8 as usize) << 8) | b as u8 as usize]
    }
}

/// `out[i] = a[i] ± b[i]` requantised; all three slices of equal length.
pub fn add(p: &AddParams, a: &[i8], b: &[i8], out: &mut [i8]) -> Result<(), KernelError> {
    p.validate()?;
    check_len("b", b.len(), a.len())?;
    check_len("out", out.len(), a.len())?;
    let p = p.prepare();
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = p.apply(x, y);
    }
    Ok(())
}

/// `out[i] = a[i] · b[i]` requantised; all three slices of equal length.
pub fn mul(p: &MulParams, a: &[i8], b: &[i8], out: &mut [i8]) -> Result<(), KernelError> {
    p.validate()?;
    check_len("b", b.len(), a.len())?;
    check_len("out", out.len(), a.len())?;
    let p = p.prepare();
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = p.apply(x, y);
    }
    Ok(())
}
