//! Shapes and quantisation parameters shared by the int8 convolutions, and their
//! validation (the "prepare" half of prepare/eval).

use crate::kernels::{check_len, check_zp, conv_out, dims, KernelError};
use crate::network::Act;
use crate::quant::{multiply_by_quantized_multiplier, rounded_high_mul, QuantMultiplier, NARROW_MAX};

/// A 2D convolution on a CHW tensor (batch 1), zero padding `kernel/2`, weights OIHW
/// `[c_out, c_in/groups, kernel, kernel]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Conv2dShape {
    pub c_in: usize,
    pub h: usize,
    pub w: usize,
    pub c_out: usize,
    pub kernel: usize,
    pub stride: usize,
    pub groups: usize,
}

/// Derived sizes of a validated [`Conv2dShape`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Conv2dPlan {
    pub h_out: usize,
    pub w_out: usize,
    pub cin_g: usize,
    pub cout_g: usize,
    pub pad: usize,
    pub fan_in: usize,
}

impl Conv2dShape {
    /// Output `(height, width)` (0, 0 for an invalid shape).
    pub fn out_hw(&self) -> (usize, usize) {
        if self.kernel == 0 || self.stride == 0 {
            return (0, 0);
        }
        (conv_out(self.h, self.kernel, self.stride), conv_out(self.w, self.kernel, self.stride))
    }
    pub fn input_len(&self) -> usize {
        self.c_in.saturating_mul(self.h).saturating_mul(self.w)
    }
    pub fn output_len(&self) -> usize {
        let (h, w) = self.out_hw();
        self.c_out.saturating_mul(h).saturating_mul(w)
    }
    pub fn weight_len(&self) -> usize {
        if self.groups == 0 {
            return 0;
        }
        self.c_out.saturating_mul(self.c_in / self.groups).saturating_mul(self.kernel.saturating_mul(self.kernel))
    }

    pub(crate) fn plan(&self) -> Result<Conv2dPlan, KernelError> {
        if self.kernel == 0 || self.kernel > 15 {
            return Err(KernelError::Kernel);
        }
        if self.stride == 0 || self.stride > 8 {
            return Err(KernelError::Stride);
        }
        if self.groups == 0 || !self.c_in.is_multiple_of(self.groups) || !self.c_out.is_multiple_of(self.groups) {
            return Err(KernelError::Groups);
        }
        dims(&[self.c_in, self.h, self.w])?;
        // Keep `iy = oy·s + ky − pad` representable: h, w bounded by the dims check.
        let (h_out, w_out) = self.out_hw();
        dims(&[self.c_out, h_out, w_out])?;
        let cin_g = self.c_in / self.groups;
        let fan_in = dims(&[cin_g, self.kernel, self.kernel])?;
        dims(&[self.c_out, fan_in])?;
        Ok(Conv2dPlan { h_out, w_out, cin_g, cout_g: self.c_out / self.groups, pad: self.kernel / 2, fan_in })
    }
}

/// A 3D convolution on a `[C, D, H, W]` tensor, stride 1, zero padding `kernel/2` on all
/// three axes, groups 1, weights OIDHW `[c_out, c_in, k, k, k]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Conv3dShape {
    pub c_in: usize,
    pub d: usize,
    pub h: usize,
    pub w: usize,
    pub c_out: usize,
    pub kernel: usize,
}

impl Conv3dShape {
    pub fn input_len(&self) -> usize {
        self.c_in.saturating_mul(self.d).saturating_mul(self.h).saturating_mul(self.w)
    }
    /// Stride 1 and odd kernels keep `D, H, W`.
    pub fn output_len(&self) -> usize {
        self.c_out.saturating_mul(self.d).saturating_mul(self.h).saturating_mul(self.w)
    }
    pub fn weight_len(&self) -> usize {
        self.c_out.saturating_mul(self.c_in).saturating_mul(self.kernel.saturating_pow(3))
    }
    pub(crate) fn validate(&self) -> Result<(), KernelError> {
        if self.kernel == 0 || self.kernel.is_multiple_of(2) || self.kernel > 7 {
            return Err(KernelError::Kernel);
        }
        dims(&[self.c_in, self.d, self.h, self.w])?;
        dims(&[self.c_out, self.d, self.h, self.w])?;
        dims(&[self.c_out, self.c_in, self.kernel, self.kernel, self.kernel])?;
        Ok(())
    }
}

/// Per-output-channel requantisation multipliers: an array of [`QuantMultiplier`], or a
/// model blob's mantissas and shifts side by side (`L.m`, `L.s`), read in place.
#[derive(Clone, Copy, Debug)]
pub enum Multipliers<'a> {
    Pairs(&'a [QuantMultiplier]),
    Split { multiplier: &'a [i32], shift: &'a [i32] },
}

impl<'a> Multipliers<'a> {
    /// Channels (for `Split`, the shorter of the two slices; validation requires equal).
    pub fn len(&self) -> usize {
        match self {
            Multipliers::Pairs(p) => p.len(),
            Multipliers::Split { multiplier, shift } => multiplier.len().min(shift.len()),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Output channel `o` (`o < len()`, which the kernels validate before their loops).
    #[inline(always)]
    pub fn get(&self, o: usize) -> QuantMultiplier {
        match self {
            Multipliers::Pairs(p) => p[o],
            Multipliers::Split { multiplier, shift } => QuantMultiplier { multiplier: multiplier[o], shift: shift[o] },
        }
    }
    /// Channels `[from, from + n)`, or `None` past the end.
    pub fn range(&self, from: usize, n: usize) -> Option<Multipliers<'a>> {
        let end = from.checked_add(n)?;
        match *self {
            Multipliers::Pairs(p) => p.get(from..end).map(Multipliers::Pairs),
            Multipliers::Split { multiplier, shift } => {
                Some(Multipliers::Split { multiplier: multiplier.get(from..end)?, shift: shift.get(from..end)? })
            }
        }
    }
}

impl<'a> From<&'a [QuantMultiplier]> for Multipliers<'a> {
    fn from(p: &'a [QuantMultiplier]) -> Self {
        Multipliers::Pairs(p)
    }
}

impl<'a, const N: usize> From<&'a [QuantMultiplier; N]> for Multipliers<'a> {
    fn from(p: &'a [QuantMultiplier; N]) -> Self {
        Multipliers::Pairs(p)
    }
}

/// Requantisation parameters of one int8 convolution.
#[derive(Clone, Copy, Debug)]
pub struct ConvQuant<'a> {
    /// Zero point of the input activations (padding is this value, i.e. real 0).
    pub input_zp: i32,
    /// Zero point of the output activations.
    pub output_zp: i32,
    /// int32 bias per output channel, in units of `s_in · s_w[o]`.
    pub bias: &'a [i32],
    /// `s_in · s_w[o] / s_out` per output channel, computed offline.
    pub multipliers: Multipliers<'a>,
    /// Output clamp (fused activation): `[-128, 127]` linear, `[output_zp, 127]` ReLU.
    pub act_min: i8,
    pub act_max: i8,
}

/// Output clamp `(min, max)` for a fused activation: ReLU clamps at the output zero point.
pub fn activation_range(act: Act, output_zp: i32) -> (i8, i8) {
    match act {
        Act::None => (-128, 127),
        Act::Relu => (output_zp.clamp(-128, 127) as i8, 127),
    }
}

impl ConvQuant<'_> {
    pub(crate) fn validate(&self, c_out: usize) -> Result<(), KernelError> {
        check_zp("input_zp", self.input_zp)?;
        check_zp("output_zp", self.output_zp)?;
        check_len("bias", self.bias.len(), c_out)?;
        check_len("multipliers", self.multipliers.len(), c_out)?;
        if let Multipliers::Split { multiplier, shift } = self.multipliers {
            check_len("multiplier shifts", shift.len(), multiplier.len())?;
        }
        if self.act_min > self.act_max {
            return Err(KernelError::Param("act_min > act_max"));
        }
        Ok(())
    }
}

/// `clamp(MBQM(acc + bias, m) + zp_out, lo, hi)`; wrapping bias add (headroom is proven at
/// load, see [`crate::quant::check_accumulator_headroom`]).
#[inline(always)]
pub(crate) fn requantize(acc: i32, bias: i32, m: QuantMultiplier, zp_out: i32, lo: i8, hi: i8) -> i8 {
    let v = multiply_by_quantized_multiplier(acc.wrapping_add(bias), m).saturating_add(zp_out);
    v.clamp(lo as i32, hi as i32) as i8
}

/// One output channel's requantisation, prepared once per channel and call: the same
/// result as [`requantize`] for every input, with a shorter path for the channels that
/// allow it (a right shift of 1..=23, no left shift, multiplier ≠ `i32::MIN`, which is
/// every channel of a `quantize_multiplier` model below 1/2). There, with `p` the
/// doubling high multiply:
/// - SRDHM is `(x·m + 2^30) >> 31` without the `MIN·MIN` check (it cannot occur);
/// - `RoundingDivideByPOT(p, e)` (ties away from zero) is `(p + 2^(e−1) − [p < 0]) >> e`,
///   with the first add saturating: it only saturates for `p > MAX − 2^(e−1)`, where both
///   forms give at least `2^(31−e) − 1 ≥ 255` and the output clamps to `hi` either way;
/// - the zero point is added without saturation (`|r| ≤ 2^30`).
///
/// Other channels take [`requantize`] itself.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ChannelQuant {
    pub(super) bias: i32,
    /// `2·bias` (wrapping) for the narrow path.
    bias2: i32,
    /// `|acc + bias| ≤ NARROW_MAX` for every accumulator of this channel (the caller's
    /// bound, [`acc_bound`]): the high multiply is then one rounded high multiply of `2x`.
    narrow: bool,
    pub(super) m: QuantMultiplier,
    /// `multiply_by_quantized_multiplier`'s shifts, clamped as it clamps them (≤ 31).
    pub(super) left: i32,
    pub(super) right: u32,
    /// `-1` when the right shift rounds (the vector form's ties-away fix-up), else `0`.
    pub(super) fixup: i32,
    half: i32,
    pub(super) zp: i32,
    pub(super) lo: i32,
    pub(super) hi: i32,
    fast: bool,
}

impl ChannelQuant {
    #[inline(always)]
    pub fn new(bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>) -> Self {
        let right = if m.shift < 0 { m.shift.unsigned_abs().min(31) } else { 0 };
        let left = if m.shift > 0 { m.shift.min(31) } else { 0 };
        let fast = m.shift < 0 && right <= 23 && m.multiplier != i32::MIN;
        let half = if right > 0 { 1i32 << (right - 1) } else { 0 };
        let fixup = if right > 0 { -1 } else { 0 };
        ChannelQuant { bias, bias2: bias.wrapping_shl(1), narrow: false, m, left, right, fixup, half, zp: q.output_zp, lo: q.act_min as i32, hi: q.act_max as i32, fast }
    }

    /// [`Self::new`] for a channel whose `|acc + bias|` never exceeds `bound` (see
    /// [`acc_bound`]): below [`NARROW_MAX`] the short path multiplies `2x` with one rounded
    /// high multiply (`SMMULR` on Arm) instead of a 64-bit multiply-accumulate and shift.
    #[inline(always)]
    pub fn bounded(bias: i32, m: QuantMultiplier, q: &ConvQuant<'_>, bound: u64) -> Self {
        let mut c = Self::new(bias, m, q);
        c.narrow = c.fast && bound <= NARROW_MAX as u64;
        c
    }

    /// `requantize(acc, bias, m, zp, lo, hi)`.
    #[inline(always)]
    pub fn apply(&self, acc: i32) -> i8 {
        if !self.fast {
            return requantize(acc, self.bias, self.m, self.zp, self.lo as i8, self.hi as i8);
        }
        self.short_path(acc).clamp(self.lo, self.hi) as i8
    }

    /// Whether [`SatParams::apply`] of [`Self::sat_params`] gives [`Self::apply`]'s value:
    /// the short narrow path and an int8 ceiling of 127 (every ReLU or linear layer of the
    /// model): the clamp as a saturation to int8 (`SSAT`) and a max with the floor.
    #[inline(always)]
    pub fn sat_ok(&self) -> bool {
        self.fast && self.narrow && self.hi == 127
    }

    /// The constants of the branch-free form in one record, for kernels that requantise in
    /// registers (`sat_ok` channels only).
    #[inline(always)]
    pub fn sat_params(&self) -> SatParams {
        let half_zp = self.half.wrapping_add(self.zp.wrapping_shl(self.right));
        SatParams { bias2: self.bias2, mult: self.m.multiplier, half_zp, right: self.right as i32, lo: self.lo, pad: 0 }
    }

    /// Whether [`Self::apply_narrow`] gives [`Self::apply`]'s value (the short narrow path).
    /// (Used by the RV32 im2col driver.)
    #[cfg_attr(not(target_arch = "riscv32"), allow(dead_code))]
    #[inline(always)]
    pub fn narrow_ok(&self) -> bool {
        self.fast && self.narrow
    }

    /// [`Self::apply`] for channels with [`Self::narrow_ok`], without its two path branches.
    #[cfg_attr(not(target_arch = "riscv32"), allow(dead_code))]
    #[inline(always)]
    pub fn apply_narrow(&self, acc: i32) -> i8 {
        self.short::<true>(acc).clamp(self.lo, self.hi) as i8
    }

    /// The short path before the clamp (`fast` channels only).
    #[inline(always)]
    fn short_path(&self, acc: i32) -> i32 {
        if self.narrow {
            self.short::<true>(acc)
        } else {
            self.short::<false>(acc)
        }
    }

    /// The short path with the narrow high multiply or the general one: the same `p`
    /// (`(2x·m + 2^31) >> 32 = (x·m + 2^30) >> 31` when `2x` fits).
    #[inline(always)]
    fn short<const NARROW: bool>(&self, acc: i32) -> i32 {
        let p = if NARROW {
            rounded_high_mul(acc.wrapping_shl(1).wrapping_add(self.bias2), self.m.multiplier)
        } else {
            let x = acc.wrapping_add(self.bias);
            ((x as i64 * self.m.multiplier as i64 + (1 << 30)) >> 31) as i32
        };
        let r = p.saturating_add(self.half).wrapping_add(p >> 31) >> self.right;
        // |r| ≤ 2^30 after a right shift ≥ 1, so adding the zero point cannot overflow.
        r.wrapping_add(self.zp)
    }

    /// [`ChannelQuant::apply`] over a row (the branch on the path is taken once).
    #[inline(always)]
    pub fn row(&self, acc: &[i32], out: &mut [i8]) {
        if self.fast && self.hi == 127 && !cfg!(target_arch = "riscv32") {
            if self.narrow {
                self.row_sat::<true>(acc, out)
            } else {
                self.row_sat::<false>(acc, out)
            }
        } else if self.fast && self.narrow {
            for (y, &a) in out.iter_mut().zip(acc) {
                *y = self.short::<true>(a).clamp(self.lo, self.hi) as i8;
            }
        } else if self.fast {
            for (y, &a) in out.iter_mut().zip(acc) {
                *y = self.apply(a);
            }
        } else {
            for (y, &a) in out.iter_mut().zip(acc) {
                *y = requantize(a, self.bias, self.m, self.zp, self.lo as i8, self.hi as i8);
            }
        }
    }

    /// The clamp as a saturation to int8 (one `SSAT` on Arm) and a max with the floor (a
    /// no-op at −128; RV32 has no saturating instruction: there the plain clamp is
    /// shorter). Not inlined: inside the conv kernels LLVM kept this loop's constants on the
    /// stack and re-tested the floor per element (22 instructions per output on the M4,
    /// 14 with the loop in a function of its own).
    #[inline(never)]
    fn row_sat<const NARROW: bool>(&self, acc: &[i32], out: &mut [i8]) {
        #[cfg(all(target_arch = "arm", target_feature = "dsp", not(urs_mve)))]
        if NARROW {
            return super::dsp::sat_row(&self.sat_params(), acc, out);
        }
        let lo = self.lo;
        for (y, &a) in out.iter_mut().zip(acc) {
            *y = self.short::<NARROW>(a).clamp(-128, 127).max(lo) as i8;
        }
    }
}

/// The constants of a [`ChannelQuant::sat_ok`] channel's branch-free requantisation, laid
/// out for paired loads (`LDRD`): the value is `max(sat8((p + (p >> 31) + half_zp) >>
/// right), lo)` with `p = SMMULR(2·acc + bias2, mult)` (the narrow path) and `half_zp = half +
/// zp·2^right`: the rounding constant with the output zero point folded in (adding a multiple
/// of `2^right` before the arithmetic shift adds exactly `zp` after it). No add can overflow:
/// `|p| ≤ 2^30`, `1 ≤ right ≤ 23`, so `|zp·2^right| < 2^30` and `half ≤ 2^22`
/// (`channel_quant_equals_requantize` checks every step).
#[derive(Clone, Copy, Debug, Default)]
#[repr(C)]
pub(crate) struct SatParams {
    pub bias2: i32,
    pub mult: i32,
    pub half_zp: i32,
    pub right: i32,
    pub lo: i32,
    /// Keeps the record a multiple of 8 bytes (paired loads of the next record).
    pub pad: i32,
}

impl SatParams {
    /// The value in Rust (the reference for the DSP kernels' `asm!` form).
    #[inline(always)]
    pub fn apply(&self, acc: i32) -> i8 {
        let p = crate::quant::rounded_high_mul(acc.wrapping_shl(1).wrapping_add(self.bias2), self.mult);
        let r = p.wrapping_add(p >> 31).wrapping_add(self.half_zp) >> self.right;
        r.clamp(-128, 127).max(self.lo) as i8
    }
}

/// A bound on `|acc + bias|` for a channel with `fan_in` taps: `|bias| + fan_in·128·255`
/// (int8 weights, inputs minus a zero point within `[−255, 255]`), however the kernel
/// splits the sum (a zero point folded into the bias leaves the total unchanged).
#[inline(always)]
pub(crate) fn acc_bound(bias: i32, fan_in: usize) -> u64 {
    (bias.unsigned_abs() as u64).saturating_add((fan_in as u64).saturating_mul(128 * 255))
}

/// Validates the slices of a 2D conv call; returns the plan.
pub(crate) fn validate_conv2d(
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    output: &[i8],
) -> Result<Conv2dPlan, KernelError> {
    let plan = shape.plan()?;
    q.validate(shape.c_out)?;
    check_len("input", input.len(), shape.input_len())?;
    check_len("weights", weights.len(), shape.weight_len())?;
    check_len("output", output.len(), shape.output_len())?;
    Ok(plan)
}

/// Output positions `[lo, hi)` whose tap `t` (kernel offset) lands inside `[0, n_in)`:
/// `0 ≤ o·s + t − pad ≤ n_in − 1`, intersected with `[0, n_out)`.
#[inline(always)]
pub(crate) fn valid_range(t: usize, pad: usize, s: usize, n_in: usize, n_out: usize) -> (usize, usize) {
    let lo = if t >= pad { 0 } else { (pad - t).div_ceil(s) };
    let hi = if n_in - 1 + pad < t { 0 } else { ((n_in - 1 + pad - t) / s + 1).min(n_out) };
    (lo, hi.max(lo))
}

/// [`valid_range`] for the fp16 kernels.
#[inline(always)]
pub(crate) fn valid_range_pub(t: usize, pad: usize, s: usize, n_in: usize, n_out: usize) -> (usize, usize) {
    valid_range(t, pad, s, n_in, n_out)
}

/// A validated conv call (what the hot loops read).
pub(crate) struct Conv2d<'a> {
    pub shape: &'a Conv2dShape,
    pub plan: Conv2dPlan,
    pub q: &'a ConvQuant<'a>,
    pub input: &'a [i8],
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`ChannelQuant::apply`] and [`ChannelQuant::row`] equal [`requantize`] on every shift, the multiplier and
    /// accumulator extremes and 200 000 random cases (both paths, and the edge of the
    /// saturating add: `p` near `i32::MAX` with right shifts up to 23).
    #[test]
    fn channel_quant_equals_requantize() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state as u32 as i32
        };
        let specials = [i32::MIN, i32::MIN + 1, -1, 0, 1, 1 << 30, (1 << 30) + 1, i32::MAX - 1, i32::MAX];
        for shift in -33..=33 {
            for &mult in specials.iter().chain([1_518_500_250, 1_073_741_824, 2_147_000_000].iter()) {
                for k in 0..400 {
                    let acc = if k < specials.len() { specials[k] } else { next() };
                    let bias = if k % 7 == 0 { specials[k % specials.len()] } else { next() >> (k % 20) };
                    let zp = (next() % 128).clamp(-128, 127);
                    let (lo, hi) = if k % 3 == 0 { (-128i8, 127i8) } else { (zp as i8, 127) };
                    let q = ConvQuant { input_zp: 0, output_zp: zp, bias: &[], multipliers: Multipliers::Pairs(&[]), act_min: lo, act_max: hi };
                    let m = QuantMultiplier { multiplier: mult, shift };
                    let want = requantize(acc, bias, m, zp, lo, hi);
                    let cq = ChannelQuant::new(bias, m, &q);
                    assert_eq!(cq.apply(acc), want, "acc {acc} bias {bias} m {m:?} zp {zp} lo {lo}");
                    let mut row = [0i8; 1];
                    cq.row(&[acc], &mut row);
                    assert_eq!(row[0], want, "row: acc {acc} bias {bias} m {m:?} zp {zp} lo {lo}");
                }
            }
        }
        // The narrow path: every accumulator with |acc + bias| ≤ NARROW_MAX, at the ends of
        // that range, through `apply` and `row`.
        let n = NARROW_MAX;
        for k in 0..200_000u32 {
            let shift = -((next() as u32 % 25) as i32);
            let m = QuantMultiplier { multiplier: (1 << 30) | (next() & 0x3fff_ffff), shift };
            let x = match k % 5 {
                0 => [n, -n, n - 1, -n + 1, 0][(k / 5 % 5) as usize],
                1 => next() >> 20,
                _ => next() >> 2,
            };
            let x = x.clamp(-n, n);
            let bias = next() >> (2 + next() as u32 % 28);
            let acc = x.wrapping_sub(bias);
            let zp = (next() % 128).clamp(-128, 127);
            let (lo, hi) = if k % 3 == 0 { (-128i8, 127i8) } else { (zp as i8, if k % 4 == 0 { (zp as i8).max(100) } else { 127 }) };
            let q = ConvQuant { input_zp: 0, output_zp: zp, bias: &[], multipliers: Multipliers::Pairs(&[]), act_min: lo, act_max: hi };
            let cq = ChannelQuant::bounded(bias, m, &q, x.unsigned_abs() as u64);
            let want = requantize(acc, bias, m, zp, lo, hi);
            assert_eq!(cq.apply(acc), want, "narrow: acc {acc} bias {bias} m {m:?} zp {zp} lo {lo} hi {hi}");
            let mut row = [0i8; 1];
            cq.row(&[acc], &mut row);
            assert_eq!(row[0], want, "narrow row: acc {acc} bias {bias} m {m:?} zp {zp} lo {lo} hi {hi}");
            if cq.sat_ok() {
                let sp = cq.sat_params();
                assert_eq!(sp.apply(acc), want, "sat params: acc {acc} bias {bias} m {m:?} zp {zp} lo {lo}");
                // The record's fold (zero point inside the rounding constant), every step
                // checked: none may wrap.
                let p = crate::quant::rounded_high_mul(acc.wrapping_shl(1).wrapping_add(sp.bias2), sp.mult);
                let half_zp = cq.half.checked_add(cq.zp.checked_mul(1 << cq.right).expect("zp·2^right overflows")).expect("half_zp overflows");
                assert_eq!(half_zp, sp.half_zp);
                let r = p.checked_add(p >> 31).and_then(|v| v.checked_add(half_zp)).expect("folded sum overflows") >> sp.right;
                assert_eq!(r.clamp(-128, 127).max(sp.lo) as i8, want, "folded: acc {acc} bias {bias} m {m:?} zp {zp} lo {lo}");
            }
        }
        for _ in 0..200_000 {
            let shift = -((next() as u32 % 32) as i32);
            let m = QuantMultiplier { multiplier: next(), shift };
            let (acc, bias, zp) = (next(), next() >> (next() as u32 % 32), (next() % 128).clamp(-128, 127));
            let q = ConvQuant { input_zp: 0, output_zp: zp, bias: &[], multipliers: Multipliers::Pairs(&[]), act_min: -128, act_max: 127 };
            assert_eq!(ChannelQuant::new(bias, m, &q).apply(acc), requantize(acc, bias, m, zp, -128, 127), "acc {acc} bias {bias} m {m:?} zp {zp}");
        }
    }
}
