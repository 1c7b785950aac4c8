//! Group-wise correlation volumes in int8.
//!
//! `V[g, d, y, x] = (1/cg) Σ_{c∈g} L[c,y,x] · R[c,y,x−d]` with real values
//! `L = s_L (l − zp_L)`, `R = s_R (r − zp_R)`: the integer accumulator is
//! `A = Σ (l − zp_L)(r − zp_R)` and the output `clamp(MBQM(A, m) + zp_out)` with
//! `m = s_L s_R / (cg · s_out)` ([`CorrQuant::new`]). Taps outside the row contribute 0,
//! so an out-of-range candidate yields exactly `zp_out` (real 0).
//!
//! Local volume (UGRSM): the right features are sampled at `q = x − (D_c + (k − r)·δ)` by
//! linear interpolation. Because interpolation is linear, the correlation with the
//! interpolated right feature equals the interpolation of the two integer correlations at
//! the taps `⌊q⌋`, `⌊q⌋+1`: `A = round((65536 − w)·A0 + w·A1) / 2^16` with the Q16 weight
//! `w` (exact fraction of the `I16F16` position). `A0`, `A1` are exact i32 sums, the
//! blend is exact in i64, and the single rounding (ties away from zero) happens before the
//! usual requantisation.

use super::sample::taps;
use crate::kernels::{check_len, check_zp, dims, Disp, KernelError};
use crate::quant::exact::{ratio_multiplier, Exact};
use crate::quant::{round_shr_i64, sat_i32, PreparedMultiplier, QParams, QuantError, QuantMultiplier};

/// Quantisation of a correlation volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CorrQuant {
    pub zp_l: i32,
    pub zp_r: i32,
    pub zp_out: i32,
    /// `s_L s_R / (cg · s_out)`.
    pub m: QuantMultiplier,
}

impl CorrQuant {
    /// Host-side: `cg` = channels per group.
    pub fn new(l: QParams, r: QParams, out: QParams, cg: usize) -> Result<CorrQuant, QuantError> {
        l.validate()?;
        r.validate()?;
        out.validate()?;
        if cg == 0 {
            return Err(QuantError::Shape);
        }
        // `s_L s_R / (cg s_out)` as the f64 formula gives it, computed exactly in integers.
        let e = |q: QParams| Exact::from_f32(q.scale).ok_or(QuantError::NotPositive);
        let num = e(l)?.mul(e(r)?).ok_or(QuantError::Shape)?;
        let den = Exact::int(cg as u64).and_then(|c| c.mul(e(out).ok()?)).ok_or(QuantError::Shape)?;
        let m = ratio_multiplier(num, den)?;
        Ok(CorrQuant { zp_l: l.zero_point, zp_r: r.zero_point, zp_out: out.zero_point, m })
    }
    fn validate(&self) -> Result<(), KernelError> {
        check_zp("zp_l", self.zp_l)?;
        check_zp("zp_r", self.zp_r)?;
        check_zp("zp_out", self.zp_out)
    }
    /// The output of one accumulator; `m` is [`CorrQuant::m`] prepared once per call,
    /// `narrow` ([`narrow_dots`]) says `|acc| ≤ NARROW_MAX` for every accumulator.
    #[inline(always)]
    fn out(&self, m: &PreparedMultiplier, acc: i32, narrow: bool) -> i8 {
        let v = if narrow { m.apply_narrow(acc) } else { m.apply(acc) };
        v.saturating_add(self.zp_out).clamp(-128, 127) as i8
    }
}

/// Whether every correlation accumulator of `cg`-channel groups is within the narrow
/// multiply's range: a dot product is at most `cg·255²` in magnitude, and the linear
/// interpolation of two of them no more.
pub(super) fn narrow_dots(cg: usize) -> bool {
    (cg as u64).saturating_mul(255 * 255) <= crate::quant::NARROW_MAX as u64
}

/// Shared validation: `c % groups == 0`, `cg · 255² < 2^31`, feature lengths `c·h·w`.
fn validate_features(groups: usize, c: usize, h: usize, w: usize, left: &[i8], right: &[i8]) -> Result<usize, KernelError> {
    if groups == 0 || !c.is_multiple_of(groups) {
        return Err(KernelError::Groups);
    }
    let n = dims(&[c, h, w])?;
    check_len("left", left.len(), n)?;
    check_len("right", right.len(), n)?;
    let cg = c / groups;
    if cg > (i32::MAX as usize) / (255 * 255) {
        return Err(KernelError::Groups);
    }
    Ok(cg)
}

/// Integer correlation of the group `g` at pixel `(y, x)` with right column `xr`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn dot(q: &CorrQuant, left: &[i8], right: &[i8], g: usize, cg: usize, hw: usize, yx: usize, yr: usize, xr: usize) -> i32 {
    let mut acc = 0i32;
    for c in g * cg..(g + 1) * cg {
        let l = left[c * hw + yx] as i32 - q.zp_l;
        let r = right[c * hw + yr + xr] as i32 - q.zp_r;
        acc += l * r;
    }
    acc
}

/// Full volume `[groups, dmax, h, w]` for `d = 0 … dmax − 1` (1/16 scale).
#[allow(clippy::too_many_arguments)]
pub fn correlation_full(
    q: &CorrQuant,
    groups: usize,
    c: usize,
    h: usize,
    w: usize,
    dmax: usize,
    left: &[i8],
    right: &[i8],
    out: &mut [i8],
) -> Result<(), KernelError> {
    q.validate()?;
    let cg = validate_features(groups, c, h, w, left, right)?;
    check_len("out", out.len(), dims(&[groups, dmax, h, w])?)?;
    let hw = h * w;
    let pm = PreparedMultiplier::new(q.m);
    let narrow = narrow_dots(cg);
    for g in 0..groups {
        for d in 0..dmax {
            for y in 0..h {
                let o = &mut out[((g * dmax + d) * h + y) * w..][..w];
                for (x, v) in o.iter_mut().enumerate() {
                    *v = if x < d { q.zp_out as i8 } else { q.out(&pm, dot(q, left, right, g, cg, hw, y * w + x, y * w, x - d), narrow) };
                }
            }
        }
    }
    Ok(())
}

/// Candidate window of a local volume: `k = 0 … 2·radius`, disparity
/// `D_c + (k − radius)·delta`.
// No defmt::Format: `fixed` types do not implement it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LocalWindow {
    pub radius: usize,
    pub delta: Disp,
}

/// Local volume `[groups, 2r+1, h, w]` around the per-pixel centre `center` (`h·w`,
/// disparity in pixels of this scale).
#[allow(clippy::too_many_arguments)]
pub fn correlation_local(
    q: &CorrQuant,
    groups: usize,
    c: usize,
    h: usize,
    w: usize,
    window: LocalWindow,
    left: &[i8],
    right: &[i8],
    center: &[Disp],
    out: &mut [i8],
) -> Result<(), KernelError> {
    // SAFETY: `active()` only names variants the process promised through `simd::select`.
    unsafe { correlation_local_on(crate::kernels::simd::active(), q, groups, c, h, w, window, left, right, center, out) }
}

/// [`correlation_local`] with an explicit kernel variant (AVX-512 VNNI: 16 pixels per
/// register, in the `x86` module; every other variant the portable code).
///
/// # Safety
/// The CPU supports `simd` (see [`crate::kernels::simd::select`]).
#[allow(clippy::too_many_arguments)]
pub unsafe fn correlation_local_on(
    simd: crate::kernels::simd::Simd,
    q: &CorrQuant,
    groups: usize,
    c: usize,
    h: usize,
    w: usize,
    window: LocalWindow,
    left: &[i8],
    right: &[i8],
    center: &[Disp],
    out: &mut [i8],
) -> Result<(), KernelError> {
    let _ = simd;
    q.validate()?;
    let cg = validate_features(groups, c, h, w, left, right)?;
    if window.radius > 64 {
        return Err(KernelError::Param("radius"));
    }
    let kn = 2 * window.radius + 1;
    check_len("center", center.len(), h * w)?;
    check_len("out", out.len(), dims(&[groups, kn, h, w])?)?;
    if window.delta.to_bits() == 1 << 16 && groups * (kn + 1) <= SHARED_DOTS {
        #[cfg(target_arch = "x86_64")]
        if simd == crate::kernels::simd::Simd::Avx512Vnni {
            // SAFETY: the caller's contract (the CPU has the variant's features).
            if unsafe { super::x86::local_unit_step_vnni(q, groups, cg, h, w, window.radius, left, right, center, out) } {
                return Ok(());
            }
        }
        local_unit_step(q, groups, cg, h, w, window.radius, left, right, center, out);
    } else {
        local_any_step(q, groups, cg, h, w, window, left, right, center, out);
    }
    Ok(())
}

/// [`correlation_local`] for any candidate step: two dot products per candidate.
#[allow(clippy::too_many_arguments)]
fn local_any_step(
    q: &CorrQuant,
    groups: usize,
    cg: usize,
    h: usize,
    w: usize,
    window: LocalWindow,
    left: &[i8],
    right: &[i8],
    center: &[Disp],
    out: &mut [i8],
) {
    let (kn, hw) = (2 * window.radius + 1, h * w);
    let delta = window.delta.to_bits() as i64;
    let pm = PreparedMultiplier::new(q.m);
    let narrow = narrow_dots(cg);
    for y in 0..h {
        for x in 0..w {
            let dc = center[y * w + x].to_bits() as i64;
            for k in 0..kn {
                let pos = ((x as i64) << 16) - dc - (k as i64 - window.radius as i64) * delta;
                let t = taps(pos, w);
                for g in 0..groups {
                    let a0 = t.i0.map_or(0, |xr| dot(q, left, right, g, cg, hw, y * w + x, y * w, xr)) as i64;
                    // An integer position has weight 0 on the second tap: skip its dot product.
                    let a1 = if t.w1 == 0 { 0 } else { t.i1.map_or(0, |xr| dot(q, left, right, g, cg, hw, y * w + x, y * w, xr)) as i64 };
                    let acc = sat_i32(round_shr_i64((65536 - t.w1) * a0 + t.w1 * a1, 16));
                    out[((g * kn + k) * h + y) * w + x] = q.out(&pm, acc, narrow);
                }
            }
        }
    }
}

/// Dot products [`local_unit_step`] keeps per pixel (`groups · (2r + 2)`; 1 KiB of stack).
const SHARED_DOTS: usize = 256;

/// [`correlation_local`] for a one-pixel candidate step (every scale of the default
/// config): all candidates of a pixel share the fractional part of their positions, and
/// the second tap of candidate `k` is the first tap of candidate `k − 1`, so the `2r + 2`
/// distinct right columns are correlated once each (instead of `2·(2r + 1)` dot products)
/// and reused; the same integers enter the same interpolation, so the output is identical.
#[allow(clippy::too_many_arguments)]
fn local_unit_step(
    q: &CorrQuant,
    groups: usize,
    cg: usize,
    h: usize,
    w: usize,
    radius: usize,
    left: &[i8],
    right: &[i8],
    center: &[Disp],
    out: &mut [i8],
) {
    let (kn, hw) = (2 * radius + 1, h * w);
    let cols = kn + 1;
    let mut dots = [0i32; SHARED_DOTS];
    let pm = PreparedMultiplier::new(q.m);
    let narrow = narrow_dots(cg);
    // `|acc| ≤ NARROW_MAX` and a multiplier below one: the output zero point's add never
    // saturates, so the plain add of the fast form gives `CorrQuant::out`'s value.
    let fast = if narrow { pm.narrow_form() } else { None };
    // The M55's blend and requantisation of a group's seven candidates in two quads: the
    // lane constants (a rounding exponent ≥ 1, as the lane steps need) and the candidate
    // planes' offsets for the scatter store.
    #[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
    let mve_out = fast.and_then(|nm| {
        let (m, round, neg, e) = nm.parts();
        (e >= 1 && e <= 31 && round == 1 << (e - 1) && neg == -1 && out.len() >= groups * kn * hw && dots.len() >= groups * cols + 1)
            .then(|| BlendLanes { m, neg_e: -(e as i32), zp: q.zp_out, offs: [0, hw as u32, 2 * hw as u32, 3 * hw as u32] })
    });
    for y in 0..h {
        for x in 0..w {
            let dc = center[y * w + x].to_bits() as i64;
            // Candidate k sits at x − dc − (k − r): its taps are columns c0 − k and c0 − k + 1
            // with c0 = floor(x − dc) + r; column m of the cache is c0 + 1 − m.
            let pos = ((x as i64) << 16) - dc + ((radius as i64) << 16);
            // Every candidate's second-tap weight is this fraction (`taps` of each position).
            let (first, w1) = (pos >> 16, pos & 0xffff);
            let at = PixelColumns { hw, yx: y * w + x, yr: y * w, first: first + 1, w };
            for g in 0..groups {
                let d = &mut dots[g * cols..][..cols];
                match cg {
                    4 => group_dots::<4>(q, left, right, g, at, d),
                    8 => group_dots::<8>(q, left, right, g, at, d),
                    _ => {
                        for (m, v) in d.iter_mut().enumerate() {
                            let col = at.first - m as i64;
                            let valid = col >= 0 && (col as u64) < w as u64;
                            *v = if valid { dot(q, left, right, g, cg, hw, y * w + x, y * w, col as usize) } else { 0 };
                        }
                    }
                }
            }
            let yx = y * w + x;
            #[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
            if let (Some(lanes), true) = (&mve_out, kn == 7) {
                // SAFETY: `dots` holds `groups · 8` sums (and 256 in all: the second quad's
                // unused fourth lane reads inside it); each group's seven outputs
                // `out[(g·7 + k)·hw + yx]` are inside `out` (`groups·7·hw` values).
                unsafe { blend_out7_mve(&dots, groups, hw, yx, w1 as i32, out, lanes) };
                continue;
            }
            match fast {
                // Narrow sums and a simple multiplier: the requantisation without a check.
                Some(nm) => blend_out::<true>(&dots, groups, kn, hw, yx, w1 as i32, out, |acc| (nm.apply(acc) + q.zp_out).clamp(-128, 127) as i8),
                None if narrow => blend_out::<true>(&dots, groups, kn, hw, yx, w1 as i32, out, |acc| q.out(&pm, acc, true)),
                None => blend_out::<false>(&dots, groups, kn, hw, yx, w1 as i32, out, |acc| q.out(&pm, acc, false)),
            }
        }
    }
}

/// The `kn` candidates of each group of one pixel from its `kn + 1` shared column dots: the
/// Q16 blend of neighbouring columns, then `requant`; `NARROW` is [`narrow_dots`] (hoisted
/// out of the pixel loop: it selects the blend's width).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn blend_out<const NARROW: bool>(dots: &[i32], groups: usize, kn: usize, hw: usize, yx: usize, w1: i32, out: &mut [i8], requant: impl Fn(i32) -> i8) {
    let cols = kn + 1;
    for g in 0..groups {
        let d = &dots[g * cols..][..cols];
        let o = &mut out[g * kn * hw + yx..];
        for k in 0..kn {
            let acc = blend_q16::<NARROW>(d[k + 1], d[k], w1);
            o[k * hw] = requant(acc);
        }
    }
}

/// `sat_i32(round_shr_i64((2^16 − w)·a0 + w·a1, 16))` (ties away from zero) without the
/// branches: the blend is `v = a0·2^16 + w·(a1 − a0)`, and rounding half away from zero is
/// the floor shift of `v + 2^15 − [v < 0]` (`v >> 63` is −1 or 0). A rounded convex
/// combination of two i32s lies between them, so the saturation never acts. `NARROW`
/// (`|a0|, |a1| ≤ NARROW_MAX`) lets the difference stay an i32: one `SMULL` on Arm.
#[inline(always)]
fn blend_q16<const NARROW: bool>(a0: i32, a1: i32, w: i32) -> i32 {
    let t = if NARROW { w as i64 * a1.wrapping_sub(a0) as i64 } else { w as i64 * (a1 as i64 - a0 as i64) };
    let v = ((a0 as i64) << 16) + t;
    ((v + (1 << 15) + (v >> 63)) >> 16) as i32
}

/// Where one pixel's candidate columns are: plane size, the pixel's offset, its row's offset,
/// the column of cache slot 0 (slot `m` is column `first − m`) and the row width.
#[derive(Clone, Copy)]
struct PixelColumns {
    hw: usize,
    yx: usize,
    yr: usize,
    first: i64,
    w: usize,
}

/// The dot products of one pixel's group (`CG` channels) with the right columns of
/// `dots.len()` cache slots (0 outside the row): the pixel's `l − zp_L` are loaded once for
/// all columns and the right zero point is folded out, `Σ (l − zp_L)(r − zp_R) =
/// Σ (l − zp_L)·r − zp_R·Σ (l − zp_L)` — the same integer ([`dot`]), wrapping i32 arithmetic
/// whose exact value fits (`cg · 255² < 2³¹`, checked by the caller).
#[inline(always)]
fn group_dots<const CG: usize>(q: &CorrQuant, left: &[i8], right: &[i8], g: usize, at: PixelColumns, dots: &mut [i32]) {
    let l: [i32; CG] = core::array::from_fn(|i| left[(g * CG + i) * at.hw + at.yx] as i32 - q.zp_l);
    let zr_sl = q.zp_r.wrapping_mul(l.iter().fold(0i32, |a, &v| a.wrapping_add(v)));
    #[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
    if CG == 4 && dots.len() == 8 && at.first >= 7 && (at.first as u64) < at.w as u64 && right.len() >= 4 * (g + 1) * at.hw {
        // SAFETY: all eight columns `first − 7 ..= first` lie in the row (checked), so every
        // gathered byte is inside its channel plane; `dots` holds the eight sums.
        unsafe { group_dots4_8_mve(right, (g * CG) * at.hw + at.yr + at.first as usize - 3, at.hw, [l[0], l[1], l[2], l[3]], zr_sl, dots) };
        return;
    }
    for (m, v) in dots.iter_mut().enumerate() {
        let col = at.first - m as i64;
        *v = if col >= 0 && (col as u64) < at.w as u64 {
            let r = &right[at.yr + col as usize..];
            let mut a = 0i32;
            for (i, &li) in l.iter().enumerate() {
                a = a.wrapping_add(li.wrapping_mul(r[(g * CG + i) * at.hw] as i32));
            }
            a.wrapping_sub(zr_sl)
        } else {
            0
        };
    }
}

/// [`group_dots`] of four channels and eight columns on Helium, all columns inside the row:
/// `dots[m] = Σ_i l_i · right_i[first − m] − zr_sl` with `right[at]` the byte of channel 0 at
/// column `first − 3` and the planes `hw` apart. Lanes are columns: two byte gathers per channel (columns `first − m`,
/// `m = 0‥3` and `4‥7`, offsets 3, 2, 1, 0 from `p` and `p − 4`), one `VMLA` by the
/// channel's scalar each, the zero-point term subtracted once. The same wrapping sums.
///
/// # Safety
/// `right[at − 4 ..= at + 3]` and the same bytes `hw`, `2·hw`, `3·hw` further are in `right`.
#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
unsafe fn group_dots4_8_mve(right: &[i8], at: usize, hw: usize, l: [i32; 4], zr_sl: i32, dots: &mut [i32]) {
    use core::arch::asm;
    static OFFSETS: [u32; 4] = [3, 2, 1, 0];
    let dots = &mut dots[..8];
    // SAFETY: the caller's contract for the gathers; eight words of `dots` are written.
    unsafe {
        asm!(
            "vldrw.u32 {qo}, [{offs}]",
            "vmov.i32 {a0}, #0",
            "vmov.i32 {a1}, #0",
            "vldrb.s32 {r0}, [{p}, {qo}]",
            "subs {p}, {p}, #4",
            "vldrb.s32 {r1}, [{p}, {qo}]",
            "vmla.i32 {a0}, {r0}, {l0}",
            "vmla.i32 {a1}, {r1}, {l0}",
            "adds {p}, {p}, {hw4}",
            "vldrb.s32 {r0}, [{p}, {qo}]",
            "subs {p}, {p}, #4",
            "vldrb.s32 {r1}, [{p}, {qo}]",
            "vmla.i32 {a0}, {r0}, {l1}",
            "vmla.i32 {a1}, {r1}, {l1}",
            "adds {p}, {p}, {hw4}",
            "vldrb.s32 {r0}, [{p}, {qo}]",
            "subs {p}, {p}, #4",
            "vldrb.s32 {r1}, [{p}, {qo}]",
            "vmla.i32 {a0}, {r0}, {l2}",
            "vmla.i32 {a1}, {r1}, {l2}",
            "adds {p}, {p}, {hw4}",
            "vldrb.s32 {r0}, [{p}, {qo}]",
            "subs {p}, {p}, #4",
            "vldrb.s32 {r1}, [{p}, {qo}]",
            "vmla.i32 {a0}, {r0}, {l3}",
            "vmla.i32 {a1}, {r1}, {l3}",
            "vsub.i32 {a0}, {a0}, {zr}",
            "vsub.i32 {a1}, {a1}, {zr}",
            "vstrw.32 {a0}, [{d}]",
            "vstrw.32 {a1}, [{d}, #16]",
            offs = in(reg) OFFSETS.as_ptr(),
            // SAFETY: `at < right.len()` (the caller's contract); the pointer keeps `right`'s
            // provenance, so the reads before and after `at` are inside the slice.
            p = inout(reg) unsafe { right.as_ptr().add(at) } => _,
            hw4 = in(reg) hw + 4,
            l0 = in(reg) l[0],
            l1 = in(reg) l[1],
            l2 = in(reg) l[2],
            l3 = in(reg) l[3],
            zr = in(reg) zr_sl,
            d = in(reg) dots.as_mut_ptr(),
            qo = out(qreg) _,
            a0 = out(qreg) _,
            a1 = out(qreg) _,
            r0 = out(qreg) _,
            r1 = out(qreg) _,
            options(nostack),
        );
    }
}

/// The Q16 blend of [`blend_q16`] (`NARROW`) in 32-bit lanes, the definition the M55's
/// `blend_out7_mve` follows: with `Δ = a1 − a0 = Δh·2^16 + Δl` (`0 ≤ Δl < 2^16`),
/// `u = w·Δl + 2^15` fits a u32 (`w < 2^16`), the blend rounded half up is
/// `a0 + w·Δh + (u >> 16)`, and at an exact tie (`u mod 2^16 = 0`) with a result ≤ 0 the
/// rounding away from zero takes one less.
#[cfg_attr(not(test), allow(dead_code))]
#[inline(always)]
fn blend_lane(a0: i32, a1: i32, w: i32) -> i32 {
    let d = a1.wrapping_sub(a0);
    let p1 = (d >> 16).wrapping_mul(w);
    let u = ((d as u32) & 0xffff).wrapping_mul(w as u32).wrapping_add(1 << 15);
    let up = a0.wrapping_add(p1).wrapping_add((u >> 16) as i32);
    let tie = u << 16 == 0;
    up - (tie && up <= 0) as i32
}

/// Lane constants of the candidates' requantisation (a narrow multiplier with exponent
/// `e ≥ 1`: `VQRDMULH`, `+ (p >> 31)`, `VRSHL` by `−e`, `+ zp`, the int8 clamp) and the
/// byte offsets of four candidate planes.
#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[derive(Clone, Copy)]
struct BlendLanes {
    m: i32,
    neg_e: i32,
    zp: i32,
    offs: [u32; 4],
}

/// One pixel's `groups × 7` candidates from its shared column dots (`kn + 1 = 8` per group),
/// four per pass: [`blend_lane`]'s steps, the requantisation, a scatter store into the
/// candidate planes (`hw` apart); the second pass stores three lanes.
///
/// # Safety
/// `dots` holds `groups·8 + 1` values; `out[(g·7 + k)·hw + yx]` is inside `out` for every
/// `g < groups`, `k < 7`.
#[cfg(all(target_arch = "arm", target_feature = "dsp", urs_mve))]
#[inline(always)]
unsafe fn blend_out7_mve(dots: &[i32], groups: usize, hw: usize, yx: usize, w1: i32, out: &mut [i8], l: &BlendLanes) {
    use core::arch::asm;
    macro_rules! quad {
        ($store:literal) => {
            concat!(
                "vldrw.u32 {a1}, [{d}]\n",
                "vldrw.u32 {a0}, [{d}, #4]\n",
                "vsub.i32 {t}, {a1}, {a0}\n",
                "vshr.s32 {h}, {t}, #16\n",
                "vshl.i32 {t}, {t}, #16\n",
                "vshr.u32 {t}, {t}, #16\n",
                "vmul.i32 {h}, {h}, {w}\n",
                "vmul.i32 {t}, {t}, {w}\n",
                "vadd.i32 {t}, {t}, {c15}\n",
                "vadd.i32 {a0}, {a0}, {h}\n",
                "vshr.u32 {h}, {t}, #16\n",
                "vadd.i32 {a0}, {a0}, {h}\n",
                // Tie (u mod 2^16 = 0) and a result ≤ 0: one less.
                "vshl.i32 {t}, {t}, #16\n",
                "vneg.s32 {h}, {t}\n",
                "vorr {t}, {t}, {h}\n",
                "vsub.i32 {h}, {a0}, {one}\n",
                "vbic {h}, {h}, {t}\n",
                "vshr.s32 {h}, {h}, #31\n",
                "vadd.i32 {a0}, {a0}, {h}\n",
                "vqrdmulh.s32 {a0}, {a0}, {m}\n",
                "vshr.s32 {h}, {a0}, #31\n",
                "vadd.i32 {a0}, {a0}, {h}\n",
                "vrshl.s32 {a0}, {ne}\n",
                "vadd.i32 {a0}, {a0}, {zp}\n",
                "vqshl.s32 {a0}, {a0}, #24\n",
                "vshr.s32 {a0}, {a0}, #24\n",
                $store,
            )
        };
    }
    for g in 0..groups {
        let d = dots[g * 8..].as_ptr();
        // SAFETY: the caller's contract: both quads read dots[g·8 .. g·8 + 9), the stores
        // write candidates 0‥3 and (predicated) 4‥6 of group g.
        unsafe {
            let o = out.as_mut_ptr().add(g * 7 * hw + yx);
            asm!(
                "vldrw.u32 {offs}, [{po}]",
                quad!("vstrb.32 {a0}, [{o}, {offs}]\n"),
                "adds {d}, {d}, #16",
                "add {o}, {o}, {hw4}",
                quad!("vctp.32 {three}\nvpst\nvstrbt.32 {a0}, [{o}, {offs}]\n"),
                d = inout(reg) d => _,
                o = inout(reg) o => _,
                po = in(reg) l.offs.as_ptr(),
                hw4 = in(reg) 4 * hw,
                w = in(reg) w1,
                c15 = in(reg) 1i32 << 15,
                one = in(reg) 1i32,
                m = in(reg) l.m,
                ne = in(reg) l.neg_e,
                zp = in(reg) l.zp,
                three = in(reg) 3u32,
                offs = out(qreg) _,
                a0 = out(qreg) _,
                a1 = out(qreg) _,
                t = out(qreg) _,
                h = out(qreg) _,
                options(nostack),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::quant::{QParams, NARROW_MAX};
    use std::{vec, vec::Vec};

    /// The M55 blend's lane steps equal `blend_q16::<true>` on narrow sums: random pairs,
    /// ties (`w·Δ ≡ 2^15 mod 2^16`) on both sides of zero, and the extremes.
    #[test]
    fn blend_lane_equals_blend_q16() {
        let mut next = xorshift(0x0b1e_4d16);
        let mut ties = 0;
        let edges = [0, 1, -1, 2, -2, NARROW_MAX, -NARROW_MAX, 1 << 15, -(1 << 15), 260_100, -260_100];
        for i in 0..2_000_000u32 {
            let r = next();
            let (a0, a1) = if i % 4 == 0 {
                (edges[(r % 11) as usize], edges[((r >> 8) % 11) as usize])
            } else if i % 4 == 1 {
                // Small sums, where ties are frequent.
                (((r & 0xff) as i32) - 128, (((r >> 8) & 0xff) as i32) - 128)
            } else {
                (((r as u32 % (2 * NARROW_MAX as u32 + 1)) as i64 - NARROW_MAX as i64) as i32, (((r >> 32) as u32 % (2 * NARROW_MAX as u32 + 1)) as i64 - NARROW_MAX as i64) as i32)
            };
            let w = match i % 5 {
                0 => 1 << 15,
                1 => 0,
                2 => 0xffff,
                _ => ((r >> 40) & 0xffff) as i32,
            };
            let t = w as i64 * (a1 as i64 - a0 as i64);
            ties += (t.rem_euclid(1 << 16) == 1 << 15) as u32;
            assert_eq!(blend_lane(a0, a1, w), blend_q16::<true>(a0, a1, w), "a0 {a0} a1 {a1} w {w}");
        }
        assert!(ties > 10_000, "{ties} ties");
    }

    /// A seeded xorshift64 stream.
    fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        }
    }

    /// The branch-free blend equals the i64 blend, its rounding and saturation, at the
    /// extremes of both widths and on random accumulators and weights.
    #[test]
    fn blend_q16_equals_rounded_i64_blend() {
        let reference = |a0: i32, a1: i32, w: i32| sat_i32(round_shr_i64((65536 - w as i64) * a0 as i64 + w as i64 * a1 as i64, 16));
        let mut next = xorshift(0x2545_f491_4f6c_dd1du64);
        let edges = [0, 1, -1, 2, -2, 32767, -32768, 65535, -65536, NARROW_MAX, -NARROW_MAX, i32::MAX, i32::MIN];
        let weights = [0, 1, 2, 32767, 32768, 32769, 65534, 65535];
        for &a0 in &edges {
            for &a1 in &edges {
                for &w in &weights {
                    assert_eq!(blend_q16::<false>(a0, a1, w), reference(a0, a1, w), "{a0} {a1} {w}");
                    if a0.unsigned_abs() <= NARROW_MAX as u32 && a1.unsigned_abs() <= NARROW_MAX as u32 {
                        assert_eq!(blend_q16::<true>(a0, a1, w), reference(a0, a1, w), "narrow {a0} {a1} {w}");
                    }
                }
            }
        }
        for _ in 0..200_000 {
            let (r0, r1) = (next(), next());
            let w = (next() & 0xffff) as i32;
            let (a0, a1) = (r0 as i32, r1 as i32);
            assert_eq!(blend_q16::<false>(a0, a1, w), reference(a0, a1, w), "{a0} {a1} {w}");
            let (n0, n1) = (a0 >> 2, a1 >> 2); // within NARROW_MAX
            assert_eq!(blend_q16::<true>(n0, n1, w), reference(n0, n1, w), "narrow {n0} {n1} {w}");
        }
    }

    /// The unit-step path (its 4- and 8-channel group kernels too) equals the general one on fractional, integer, border and
    /// out-of-image centres, for radii 1..=8 and 1..=4 groups.
    #[test]
    fn unit_step_equals_any_step() {
        let mut next = xorshift(0x9e37_79b9_7f4a_7c15u64);
        for case in 0..120 {
            let (groups, radius) = (1 + case % 4, 1 + case % 8);
            let (cg, h, w) = ([1, 2, 3, 4, 5, 8][(case / 4) % 6], 2 + case % 3, 5 + case % 23);
            let c = groups * cg;
            let q = CorrQuant::new(QParams::new(0.03, (case % 7) as i32 - 3), QParams::new(0.05, -(case as i32 % 5)), QParams::new(0.004, 3), cg).unwrap();
            let left: Vec<i8> = (0..c * h * w).map(|_| next() as i8).collect();
            let right: Vec<i8> = (0..c * h * w).map(|_| next() as i8).collect();
            let center: Vec<Disp> = (0..h * w)
                .map(|i| match i % 4 {
                    0 => Disp::from_bits((next() % (70 << 16)) as i32 - (20 << 16)),
                    1 => Disp::from_num((next() % 12) as i32),
                    2 => Disp::from_bits((next() % (1 << 16)) as i32),
                    _ => Disp::from_num(w as i32 + 3),
                })
                .collect();
            let kn = 2 * radius + 1;
            let window = LocalWindow { radius, delta: Disp::from_num(1) };
            let (mut fast, mut any) = (vec![0i8; groups * kn * h * w], vec![1i8; groups * kn * h * w]);
            local_unit_step(&q, groups, cg, h, w, radius, &left, &right, &center, &mut fast);
            local_any_step(&q, groups, cg, h, w, window, &left, &right, &center, &mut any);
            assert_eq!(fast, any, "case {case}: groups {groups} radius {radius} cg {cg} {h}x{w}");
        }
    }
}
