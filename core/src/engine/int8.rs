//! The int8 executor: int8 activations with per-tensor affine parameters (one per site of
//! [`super::sites`]), per-channel int8 weights, int32 accumulators, TFLite-Micro double
//! rounding; disparities, sampling positions and slants in `Disp` (I16F16).
//!
//! Prepared once: [`Int8Engine::new`] resolves every conv (weights, bias, the blob's
//! multipliers and shifts read in place, zero points, clamp: `PConv`) and derives every
//! element-wise, correlation, disparity and fit parameter (`Prepared`) from the blob's
//! f32 site scales with exact integer arithmetic (`quant::exact`, bit-identical to the f64
//! formulas of the quantiser). A blob whose parameters cannot run is refused there. `run`
//! then does no floating-point arithmetic at all, so the same blob and input give the same
//! bytes on every target.

use fixed::types::I32F32;

use super::arena::Arena;
use super::band::band_len;
use super::blocks::{ch, ch_ref, for_band, gather_rows, head, head_mut, up2_source_rows, Blocks, DispElem, Numeric};
use super::plan::*;
use super::sites::{features_site, gru_luts, gru_sites, layer_key, layer_sites, lut_key, site_key, ugrsm_in, ugrsm_luts, LayerTensor, LutId, SiteId, EXP_KEY, SIGMOID_SCALE, SIGMOID_ZP, TANH_SCALE, TANH_ZP};
use super::{check_config, check_frame, EngineError, GruScale, NoObserver, Observer, Probe, Steps};
use crate::blob::{Blob, BlobPrecision};
use crate::config::{Config, FrameShape, Scale};
use crate::kernels::int8 as k;
use crate::kernels::{Conv2dShape, Conv3dShape, Disp};
use crate::network::{for_each_layer, LayerId, LayerSpec};
use crate::quant::exact::{ceil_scaled, ratio_multiplier, round_ne_bits, Exact};
use crate::kernels::int8::BinaryOp as _;
use crate::quant::{check_accumulator_headroom, sat_i8, PreparedMultiplier, QParams, QuantMultiplier};

fn i8s(r: &mut [u8]) -> &mut [i8] {
    bytemuck::cast_slice_mut(r)
}

const SIGMOID: QParams = QParams { scale: SIGMOID_SCALE, zero_point: SIGMOID_ZP };
const TANH: QParams = QParams { scale: TANH_SCALE, zero_point: TANH_ZP };

/// A parameter of `op` that cannot run (a multiplier ≥ 2^31, a scale that is not positive).
fn perr(op: &'static str) -> impl Fn(crate::quant::QuantError) -> EngineError {
    move |_| EngineError::Param { op }
}

/// A site's scale as an exact value (validated positive and finite when the site was read).
fn ex(q: QParams, op: &'static str) -> Result<Exact, EngineError> {
    Exact::from_f32(q.scale).ok_or(EngineError::Param { op })
}

/// `out = requant(in)` from one site's parameters to another's.
#[derive(Clone, Copy)]
struct Requant {
    zp_in: i32,
    zp_out: i32,
    m: PreparedMultiplier,
}

impl Requant {
    fn new(from: QParams, to: QParams, op: &'static str) -> Result<Requant, EngineError> {
        // `from.scale as f64 / to.scale as f64`, exactly.
        let m = ratio_multiplier(ex(from, op)?, ex(to, op)?).map_err(perr(op))?;
        Ok(Requant { zp_in: from.zero_point, zp_out: to.zero_point, m: PreparedMultiplier::new(m) })
    }
    #[inline]
    fn apply(&self, q: i8) -> i8 {
        sat_i8(self.m.apply(q as i32 - self.zp_in).saturating_add(self.zp_out))
    }
    fn copy(&self, src: &[i8], dst: &mut [i8]) {
        // A long copy first tabulates the map on all 256 inputs (one load per value after;
        // the multiply, rounding and clamps cost about 15 instructions per value on the M4).
        if src.len().min(dst.len()) >= 1024 {
            let lut: [i8; 256] = core::array::from_fn(|i| self.apply(i as u8 as i8));
            for (d, &s) in dst.iter_mut().zip(src) {
                *d = lut[s as u8 as usize];
            }
            return;
        }
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = self.apply(s);
        }
    }
}

/// Disparity (I16F16) → int8 at a site, `q = round(D / norm / scale) + zp`.
#[derive(Clone, Copy)]
struct DispQuant {
    zp: i32,
    m: PreparedMultiplier,
}

impl DispQuant {
    /// `norm = dmax / factor` ([`Config::disp_norm`]); the multiplier is
    /// `1 / (65536 · norm · scale)` (f64 in the quantiser), here exactly.
    fn new(cfg: &Config, s: Scale, to: QParams, op: &'static str) -> Result<DispQuant, EngineError> {
        let norm = Exact::int(cfg.dmax as u64).ok_or(EngineError::Param { op })?;
        let norm = Exact { mant: norm.mant, exp: norm.exp + 16 - s.factor().trailing_zeros() as i32 };
        let d = norm.mul(ex(to, op)?).ok_or(EngineError::Param { op })?;
        Ok(DispQuant { zp: to.zero_point, m: PreparedMultiplier::new(ratio_multiplier(Exact::pow2(0), d).map_err(perr(op))?) })
    }
    fn fill(&self, d: &[Disp], dst: &mut [i8]) {
        for (o, v) in dst.iter_mut().zip(d) {
            *o = sat_i8(self.m.apply(v.to_bits()).saturating_add(self.zp));
        }
    }
}

/// int8 → I16F16 disparity increment, `bits = (q − zp)·scale·2^16`.
#[derive(Clone, Copy)]
struct DispDequant {
    zp: i32,
    m: PreparedMultiplier,
}

impl DispDequant {
    fn new(p: QParams, op: &'static str) -> Result<DispDequant, EngineError> {
        let v = ex(p, op)?.mul(Exact::pow2(16)).ok_or(EngineError::Param { op })?;
        Ok(DispDequant { zp: p.zero_point, m: PreparedMultiplier::new(ratio_multiplier(v, Exact::pow2(0)).map_err(perr(op))?) })
    }
    #[inline]
    fn apply(&self, q: i8) -> Disp {
        Disp::from_bits(self.m.apply(q as i32 - self.zp))
    }
}

/// Which int8 kernel implementations the engine calls.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum KernelSet {
    /// The dispatching optimised kernels (`kernels::int8::conv2d`, `conv3d_direct`).
    Optimized,
    /// The readable reference kernels; bit-identical by construction and by test.
    Reference,
}

/// Capacity of the prepared conv table: one slot per row of the layer table
/// ([`LayerId::COUNT`], checked at compile time).
pub const MAX_LAYERS: usize = 96;
const _: () = assert!(LayerId::COUNT <= MAX_LAYERS);

/// One conv of the layer table, resolved and validated at creation.
#[derive(Clone, Copy)]
struct PConv<'m> {
    spec: LayerSpec,
    weights: &'m [i8],
    q: k::ConvQuant<'m>,
    /// The site the conv writes and its parameters (reported to observers that want sites).
    out_site: (SiteId, QParams),
}

/// Element-wise parameters of one ConvGRU scale.
#[derive(Clone, Copy)]
struct GruParams<'m> {
    geo_zp: i32,
    /// `h0 = tanh(c[0:h])` (TANH) requantised to hx.
    h0_rq: Requant,
    lut_h0: &'m [i8; 256],
    dn_hx: DispQuant,
    dn_geo: DispQuant,
    /// The gates' element-wise ops, and their branch-free forms where every one has one
    /// (decided here, once: the loops then run one or the other).
    ops: GateOps<k::PreparedAdd, k::PreparedMul>,
    fast: Option<GateOps<k::FastAdd, k::FastMul>>,
    /// The same ops as tables of all input pairs, where the caller gave the memory
    /// ([`Int8Engine::attach_gate_tables`], hosted builds).
    #[cfg_attr(target_os = "none", allow(dead_code))]
    tables: Option<GateOps<k::PairTable<'m>, k::PairTable<'m>>>,
    lut_z: &'m [i8; 256],
    lut_zinv: &'m [i8; 256],
    lut_r: &'m [i8; 256],
    lut_q: &'m [i8; 256],
    dd: DispDequant,
}

/// The element-wise ops of a ConvGRU's gates and update: `z = convz + cz`, `r = convr +
/// cr`, `q = convq + cq`, `r ⊙ h`, `a = (1 − z) ⊙ h`, `b = z ⊙ q̃`, `h = a + b`.
#[derive(Clone, Copy)]
struct GateOps<A: k::BinaryOp, M: k::BinaryOp> {
    add_z: A,
    add_r: A,
    add_q: A,
    add_h: A,
    mul_rh: M,
    mul_a: M,
    mul_b: M,
}

impl<A: k::BinaryOp, M: k::BinaryOp> GateOps<A, M> {
    /// Every op mapped, or `None` where one has no such form.
    fn try_map<A2: k::BinaryOp, M2: k::BinaryOp>(&self, fa: impl Fn(&A) -> Option<A2>, fm: impl Fn(&M) -> Option<M2>) -> Option<GateOps<A2, M2>> {
        Some(GateOps {
            add_z: fa(&self.add_z)?,
            add_r: fa(&self.add_r)?,
            add_q: fa(&self.add_q)?,
            add_h: fa(&self.add_h)?,
            mul_rh: fm(&self.mul_rh)?,
            mul_a: fm(&self.mul_a)?,
            mul_b: fm(&self.mul_b)?,
        })
    }
}

/// The Helium lane forms of the fast ops, where every one has one (the M55 runs the gates
/// as row passes of four lanes, `kernels::int8::elementwise_lanes`). Derived per call (a
/// few dozen instructions) rather than kept in the parameters, whose copies at engine
/// creation set the firmware's peak stack.
#[cfg(urs_mve)]
impl GateOps<k::FastAdd, k::FastMul> {
    fn lanes(&self) -> Option<GateOps<k::AddLanes, k::MulLanes>> {
        self.try_map(k::FastAdd::lanes, k::FastMul::lanes)
    }
}

impl GateOps<k::PreparedAdd, k::PreparedMul> {
    fn fast(&self) -> Option<GateOps<k::FastAdd, k::FastMul>> {
        self.try_map(k::PreparedAdd::fast, k::PreparedMul::fast)
    }
}

/// Runs `$body` with `$ops` bound to the scale's gate ops as tables where the caller
/// attached them, else its fast gate ops where they exist, else the prepared ones (one
/// monomorphised copy of the loop each).
#[cfg(not(target_os = "none"))]
macro_rules! with_gate_ops {
    ($gp:expr, |$ops:ident| $body:expr) => {
        match $gp.tables {
            Some($ops) => $body,
            None => match $gp.fast {
                Some($ops) => $body,
                None => {
                    let $ops = $gp.ops;
                    $body
                }
            },
        }
    };
}

/// Bare-metal builds: no table arm, so no copy of the gate loops for tables (the field
/// stays `None`: `attach_gate_tables` is hosted-only).
#[cfg(target_os = "none")]
macro_rules! with_gate_ops {
    ($gp:expr, |$ops:ident| $body:expr) => {
        match $gp.fast {
            Some($ops) => $body,
            None => {
                let $ops = $gp.ops;
                $body
            }
        }
    };
}

/// The seven gate ops of `o` as pair tables in the next seven buffers of `t`.
#[cfg(not(target_os = "none"))]
fn gate_tables<'m, A: k::BinaryOp, M: k::BinaryOp>(o: &GateOps<A, M>, t: &mut impl Iterator<Item = &'m mut [i8; k::PairTable::LEN]>) -> Option<GateOps<k::PairTable<'m>, k::PairTable<'m>>> {
    Some(GateOps {
        add_z: k::PairTable::build(&o.add_z, t.next()?),
        add_r: k::PairTable::build(&o.add_r, t.next()?),
        add_q: k::PairTable::build(&o.add_q, t.next()?),
        add_h: k::PairTable::build(&o.add_h, t.next()?),
        mul_rh: k::PairTable::build(&o.mul_rh, t.next()?),
        mul_a: k::PairTable::build(&o.mul_a, t.next()?),
        mul_b: k::PairTable::build(&o.mul_b, t.next()?),
    })
}

/// Bytes [`Int8Engine::attach_gate_tables`] takes: 7 ops of 64 KiB per ConvGRU scale.
pub const GATE_TABLE_BYTES: usize = 3 * 7 * k::PairTable::LEN;

/// Parameters of one UGRSM scale (1/8, 1/4).
#[derive(Clone, Copy)]
struct UgrsmParams<'m> {
    feat_rq: Requant,
    dn: DispQuant,
    lut_unc: &'m [i8; 256],
    lut_off: &'m [i8; 256],
    corr: k::CorrQuant,
}

/// Everything but the convs, derived once.
#[derive(Clone, Copy)]
struct Prepared<'m> {
    exp: k::ExpLut,
    omax_bits: [i64; 3],
    delta: [Disp; 3],
    vol_corr: k::CorrQuant,
    geo16: QParams,
    gru: [GruParams<'m>; 3],
    /// Index 0: 1/8, 1: 1/4.
    ugrsm: [UgrsmParams<'m>; 2],
    mono_rq4: Requant,
    mono_rq8: Requant,
    f8_zp: i32,
    mono_out: QParams,
    u_threshold: i8,
    fit: k::FitParams,
    mut_sub: k::PreparedAdd,
    mut_dn: DispQuant,
    mut_stereo: DispDequant,
    mut_mono: DispDequant,
    fq4_zp: i32,
    dem_rq: Requant,
    dem_dn: DispQuant,
    slant: DispDequant,
}

struct Ops<'m> {
    kernels: KernelSet,
    cfg: Config,
    shape: FrameShape,
    /// The config's convs, indexed by [`LayerId::index`] (`None`: not in this config).
    convs: [Option<PConv<'m>>; LayerId::COUNT],
    p: Prepared<'m>,
    macs: super::MacCount,
}

pub struct Int8Engine<'m, 'a> {
    ops: Ops<'m>,
    arena: Arena<'a>,
}

fn model_err(layer: &'static str) -> EngineError {
    EngineError::ModelTensor { layer }
}

/// Resolves one conv layer's tensors and checks them (sizes, zero points, multipliers,
/// accumulator headroom); `Err` names the failed check.
fn prepare_conv<'m>(blob: &Blob<'m>, l: &LayerSpec) -> Result<PConv<'m>, EngineError> {
    let fail = |check: &'static str| EngineError::ConvParams { layer: l.id, check };
    let missing = |_| fail("a tensor (.w .b .m .s .z) is missing or of the wrong type");
    let weights = blob.i8(&layer_key(l.id, LayerTensor::Weights)).map_err(missing)?;
    let bias = blob.i32(&layer_key(l.id, LayerTensor::Bias)).map_err(missing)?;
    let m = blob.i32(&layer_key(l.id, LayerTensor::Multiplier)).map_err(missing)?;
    let s = blob.i32(&layer_key(l.id, LayerTensor::Shift)).map_err(missing)?;
    let z = blob.i32(&layer_key(l.id, LayerTensor::ZeroPoints)).map_err(missing)?;
    if !(weights.len() == l.weight_len() && bias.len() == l.c_out && m.len() == l.c_out && s.len() == l.c_out && z.len() == 2) {
        return Err(fail("tensor sizes do not match the layer table"));
    }
    if !z.iter().all(|v| (-128..=127).contains(v)) {
        return Err(fail("zero points outside [-128, 127]"));
    }
    if !m.iter().zip(s).all(|(&m, &s)| QuantMultiplier { multiplier: m, shift: s }.is_valid()) {
        return Err(fail("a requantisation multiplier or shift is out of range"));
    }
    if check_accumulator_headroom(weights, bias, z[0]).is_err() {
        return Err(fail("weights and bias can overflow the i32 accumulator"));
    }
    let (act_min, act_max) = k::activation_range(l.act, z[1]);
    let site = layer_sites(l.id).1;
    let out_site = (site, site_params(blob, site)?);
    let q = k::ConvQuant {
        input_zp: z[0],
        output_zp: z[1],
        bias,
        multipliers: k::Multipliers::Split { multiplier: m, shift: s },
        act_min,
        act_max,
    };
    Ok(PConv { spec: *l, weights, q, out_site })
}

fn lut<'m>(blob: &Blob<'m>, n: LutId) -> Result<&'m [i8; 256], EngineError> {
    let l = blob.i8(&lut_key(n)).map_err(|_| EngineError::LutTable { lut: n, check: "missing or not i8" })?;
    l.try_into().map_err(|_| EngineError::LutTable { lut: n, check: "not 256 entries" })
}

/// `I16F16` bits of a non-negative config value (`Disp::saturating_from_num`, in integers:
/// round to nearest, ties to even).
fn disp_of(v: f32) -> Result<Disp, EngineError> {
    if v.to_bits() == 0 {
        return Ok(Disp::ZERO);
    }
    let e = Exact::from_f32(v).ok_or(EngineError::Param { op: "config disparity constant" })?;
    Ok(Disp::from_bits(round_ne_bits(e.mant, e.exp, 16).min(i32::MAX as i64) as i32))
}

// Never inlined: creation is the one place the int8 path moves the blob's f32 site scales
// through FPU registers, and the cross-check's integer-only rule recognises it by this name.
#[inline(never)]
fn prepare<'m>(blob: &Blob<'m>, cfg: &Config) -> Result<Prepared<'m>, EngineError> {
    let q = |s: SiteId| site_params(blob, s);
    let e = blob.i32(EXP_KEY).map_err(|_| model_err(EXP_KEY))?;
    if e.len() != 256 || e[0] != 65536 || e.iter().any(|&v| !(0..=65536).contains(&v)) {
        return Err(model_err(EXP_KEY));
    }
    let mut exp = k::ExpLut { q16: [0; 256] };
    for (d, &s) in exp.q16.iter_mut().zip(e) {
        *d = s as u32;
    }
    let mut omax_bits = [0i64; 3];
    let mut delta = [Disp::ZERO; 3];
    // The 1/16 stage has no UGRSM and no local window: its two fields are unused (and not
    // validated by the config), so they stay 0.
    for (i, st) in cfg.stages.iter().enumerate().skip(1) {
        omax_bits[i] = disp_of(st.offset_max)?.to_bits() as i64;
        delta[i] = disp_of(st.delta)?;
    }
    let st16 = cfg.stage(Scale::S16);
    let f16q = q(SiteId::FnetHead16)?;
    let geo16 = q(SiteId::Gru16Geo)?;
    let vol_corr = k::CorrQuant::new(f16q, f16q, geo16, (st16.feat / st16.groups) as usize).map_err(perr("volume16 correlation"))?;
    let gru_of = |s: Scale| -> Result<GruParams<'m>, EngineError> {
        let (p, l) = (gru_sites(s), gru_luts(s));
        let (hx_q, geo_q, ctx_q) = (q(p.hx)?, q(p.geo)?, q(p.ctx)?);
        let (zpre_q, rpre_q, qpre_q) = (q(p.zpre)?, q(p.rpre)?, q(p.qpre)?);
        let (a_q, b_q) = (q(p.upd_a)?, q(p.upd_b)?);
        let gate = perr("GRU gate parameters");
        let ops = GateOps {
            add_z: k::AddParams::new(q(p.convz)?, ctx_q, zpre_q, -128, 127).map_err(&gate)?.prepare(),
            add_r: k::AddParams::new(q(p.convr)?, ctx_q, rpre_q, -128, 127).map_err(&gate)?.prepare(),
            add_q: k::AddParams::new(q(p.convq)?, ctx_q, qpre_q, -128, 127).map_err(&gate)?.prepare(),
            add_h: k::AddParams::new(a_q, b_q, hx_q, -128, 127).map_err(&gate)?.prepare(),
            mul_rh: k::MulParams::new(SIGMOID, hx_q, hx_q, -128, 127).map_err(&gate)?.prepare(),
            mul_a: k::MulParams::new(SIGMOID, hx_q, a_q, -128, 127).map_err(&gate)?.prepare(),
            mul_b: k::MulParams::new(SIGMOID, TANH, b_q, -128, 127).map_err(&gate)?.prepare(),
        };
        Ok(GruParams {
            geo_zp: geo_q.zero_point,
            h0_rq: Requant::new(TANH, hx_q, "GRU h0 requantisation")?,
            lut_h0: lut(blob, l.h0)?,
            dn_hx: DispQuant::new(cfg, s, hx_q, "GRU disparity to hx")?,
            dn_geo: DispQuant::new(cfg, s, geo_q, "GRU disparity to geo")?,
            ops,
            fast: ops.fast(),
            tables: None,
            lut_z: lut(blob, l.z)?,
            lut_zinv: lut(blob, l.zinv)?,
            lut_r: lut(blob, l.r)?,
            lut_q: lut(blob, l.q)?,
            dd: DispDequant::new(q(p.head2)?, "GRU disparity update")?,
        })
    };
    let gru = [gru_of(Scale::S16)?, gru_of(Scale::S8)?, gru_of(Scale::S4)?];
    let ugrsm_of = |s: Scale| -> Result<UgrsmParams<'m>, EngineError> {
        let st = cfg.stage(s);
        let (fq, in_q) = (q(features_site(s))?, q(ugrsm_in(s))?);
        let (lut_unc, lut_off) = ugrsm_luts(s);
        Ok(UgrsmParams {
            feat_rq: Requant::new(fq, in_q, "UGRSM input requantisation")?,
            dn: DispQuant::new(cfg, s, in_q, "UGRSM disparity input")?,
            lut_unc: lut(blob, lut_unc)?,
            lut_off: lut(blob, lut_off)?,
            corr: k::CorrQuant::new(fq, fq, q(gru_sites(s).geo)?, (st.feat / st.groups) as usize).map_err(perr("local correlation"))?,
        })
    };
    let ugrsm = [ugrsm_of(Scale::S8)?, ugrsm_of(Scale::S4)?];
    let (f4q, f8q, mono_q, mono_out) = (q(SiteId::FnetHead4)?, q(SiteId::FnetHead8)?, q(SiteId::MonoIn)?, q(SiteId::MonoOut)?);
    // U < thr ⇔ (u + 128)/256 < thr ⇔ u < ceil(256·thr) − 128.
    let thr = ceil_scaled(cfg.conf_threshold, 8).ok_or(EngineError::Param { op: "conf_threshold" })?;
    let u_threshold = (thr.saturating_sub(128)).clamp(-128, 127) as i8;
    // min_var = 1e-6 / s_M² (as f64 in the float definition), exactly.
    let sm = ex(mono_out, "mono fit")?;
    let min_var = crate::quant::exact::ratio_i32f32_bits(Exact::from_f64_const(1e-6), sm.mul(sm).ok_or(EngineError::Param { op: "mono fit" })?);
    let fit = k::FitParams { min_pixels: 16, min_var: I32F32::from_bits(min_var) };
    let mut_in = q(SiteId::MutualIn)?;
    let dem_in = q(SiteId::DemIn)?;
    Ok(Prepared {
        exp,
        omax_bits,
        delta,
        vol_corr,
        geo16,
        gru,
        ugrsm,
        mono_rq4: Requant::new(f4q, mono_q, "mono input requantisation")?,
        mono_rq8: Requant::new(f8q, mono_q, "mono input requantisation")?,
        f8_zp: f8q.zero_point,
        mono_out,
        u_threshold,
        fit,
        mut_sub: k::AddParams::new_sub(f4q, f4q, mut_in, -128, 127).map_err(perr("mutual feature difference"))?.prepare(),
        mut_dn: DispQuant::new(cfg, Scale::S4, mut_in, "mutual disparity input")?,
        mut_stereo: DispDequant::new(q(SiteId::MutualStereo1)?, "mutual stereo update")?,
        mut_mono: DispDequant::new(q(SiteId::MutualMono1)?, "mutual mono update")?,
        fq4_zp: f4q.zero_point,
        dem_rq: Requant::new(f4q, dem_in, "DEM input requantisation")?,
        dem_dn: DispQuant::new(cfg, Scale::S4, dem_in, "DEM disparity input")?,
        slant: DispDequant::new(q(SiteId::DemSlant)?, "DEM slants")?,
    })
}

impl<'m, 'a> Int8Engine<'m, 'a> {
    /// Validates the blob's precision and config, every layer's tensors and their
    /// accumulator headroom, every site and LUT, the frame size and the arena, and
    /// prepares every parameter a frame needs (see the module documentation).
    pub fn new(blob: Blob<'m>, width: usize, height: usize, arena: &'a mut [u8]) -> Result<Self, EngineError> {
        Self::with_band_rows(blob, width, height, None, arena)
    }

    /// [`Int8Engine::new`] with the ConvGRU stages in bands of `band_rows` rows of the 1/4
    /// map (`None`: the plan's choice, [`default_band_rows`]; `Some(usize::MAX)`: the
    /// whole-frame schedule); the arena is [`arena_size_banded`] of the same rows.
    pub fn with_band_rows(blob: Blob<'m>, width: usize, height: usize, band_rows: Option<usize>, arena: &'a mut [u8]) -> Result<Self, EngineError> {
        if blob.precision() != BlobPrecision::Int8 {
            return Err(EngineError::WrongPrecision);
        }
        let cfg = blob.config();
        check_config(&cfg)?;
        let shape = check_frame(width, height)?;
        let mut convs = [None; LayerId::COUNT];
        let mut bad: Option<EngineError> = None;
        for_each_layer(&cfg, |l| {
            if bad.is_some() {
                return;
            }
            match (prepare_conv(&blob, l), convs.get_mut(l.id.index())) {
                (Ok(c), Some(slot)) => *slot = Some(c),
                (Err(e), _) => bad = Some(e),
                (Ok(_), None) => bad = Some(EngineError::UnknownLayer),
            }
        });
        if let Some(e) = bad {
            return Err(e);
        }
        let mut bad_site: Option<EngineError> = None;
        super::sites::for_each_site(&cfg, |n, _| {
            if let (None, Err(e)) = (bad_site, site_params(&blob, n)) {
                bad_site = Some(e);
            }
        });
        super::sites::for_each_lut(|n| {
            if let (None, Err(e)) = (bad_site, lut(&blob, n)) {
                bad_site = Some(e);
            }
        });
        if let Some(e) = bad_site {
            return Err(e);
        }
        let p = prepare(&blob, &cfg)?;
        let rows = band_rows.unwrap_or(default_band_rows(&cfg, width, height));
        let plan = plan_banded(&cfg, width, height, Precision::Int8, rows);
        if plan.overflowed() {
            return Err(EngineError::PlanOverflow { width, height });
        }
        let arena = Arena::new(arena, plan)?;
        Ok(Int8Engine { ops: Ops { kernels: KernelSet::Optimized, cfg, shape, convs, p, macs: Default::default() }, arena })
    }

    pub fn plan(&self) -> &Plan {
        self.arena.plan()
    }

    /// Gives the engine [`GATE_TABLE_BYTES`] of memory for its ConvGRU gates' element-wise
    /// ops as tables of all input pairs (filled here from the engine's own ops, so every
    /// output stays bit-identical): on a host CPU a table load is several times faster than
    /// the fixed-point rescalings. A shorter `buf` is refused and changes nothing.
    #[cfg(not(target_os = "none"))]
    pub fn attach_gate_tables(&mut self, buf: &'m mut [i8]) -> Result<(), EngineError> {
        if buf.len() < GATE_TABLE_BYTES {
            return Err(EngineError::Region { what: "gate tables", needed: GATE_TABLE_BYTES, available: buf.len() });
        }
        let mut chunks = buf.chunks_exact_mut(k::PairTable::LEN).filter_map(|c| <&mut [i8; k::PairTable::LEN]>::try_from(c).ok());
        for gp in self.ops.p.gru.iter_mut() {
            // From the branch-free forms where the scale has them (equal, and faster to fill).
            let t = match gp.fast {
                Some(f) => gate_tables(&f, &mut chunks),
                None => gate_tables(&gp.ops, &mut chunks),
            };
            gp.tables = Some(t.ok_or(EngineError::Region { what: "gate tables", needed: GATE_TABLE_BYTES, available: 0 })?);
        }
        Ok(())
    }

    /// Conv MACs of the last frame, per module ([`crate::network::Module::ALL`] order).
    pub fn conv_macs(&self) -> [u64; 11] {
        self.ops.macs.get()
    }

    pub fn config(&self) -> &Config {
        &self.ops.cfg
    }

    /// Selects the kernel implementations (the optimised set by default).
    pub fn set_kernels(&mut self, k: KernelSet) {
        self.ops.kernels = k;
    }

    /// Runs one frame: HWC u8 images with `c_in` channels at the engine's size in,
    /// full-resolution disparity (I16F16 px) and uncertainty (`U·256`, saturated) out.
    pub fn run(&mut self, left: &[u8], right: &[u8], disparity: &mut [Disp], uncertainty: &mut [u8]) -> Result<(), EngineError> {
        self.run_observed(left, right, disparity, uncertainty, &mut NoObserver)
    }

    pub fn run_observed(&mut self, left: &[u8], right: &[u8], disparity: &mut [Disp], uncertainty: &mut [u8], obs: &mut dyn Observer) -> Result<(), EngineError> {
        super::run_frame(&self.ops, &mut self.arena, left, right, disparity, uncertainty, obs)
    }
}

/// A site's `[scale, zero_point]`: scale positive and finite, zero point an integer in
/// `[-128, 127]` (checked on the bits, without floating point).
fn site_params(blob: &Blob<'_>, site: SiteId) -> Result<QParams, EngineError> {
    let fail = |check: &'static str| EngineError::SiteParams { site, check };
    let v = blob.f32(&site_key(site)).map_err(|_| fail("missing or not f32"))?;
    if v.len() != 2 {
        return Err(fail("not [scale, zero_point]"));
    }
    if Exact::from_f32(v[0]).is_none() {
        return Err(fail("scale not positive and finite"));
    }
    let zp = crate::quant::exact::small_int(v[1]).filter(|z| (-128..=127).contains(z)).ok_or(fail("zero point not an integer in [-128, 127]"))?;
    Ok(QParams { scale: v[0], zero_point: zp })
}

impl<'m> Ops<'m> {
    /// [`Steps::gru_gates`] with the scale's gate ops (fast or prepared) chosen.
    fn gru_gates_with<A: k::BinaryOp, M: k::BinaryOp>(&self, ops: GateOps<A, M>, arena: &mut Arena<'_>, g: &GruScale, it: usize, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let GruScale { s, st, w, h, px, hd, m, layers: p, ctx_id, dw_id } = *g;
        let gp = &self.p.gru[s.index()];
        let GateOps { add_z, add_r, add_q, add_h, mul_rh, mul_a, mul_b } = ops;
        let (lut_z, lut_zinv, lut_r, lut_q) = (gp.lut_z, gp.lut_zinv, gp.lut_r, gp.lut_q);
        if st.separable {
            // Row-band path: z keeps its pre-activation (both LUTs of the update read it),
            // r ⊙ h has its own map (hx keeps h), and convq's bands go straight into the
            // update, so neither q nor (1 − z) ⊙ h exists for the whole frame.
            {
                let ([hx, zp, ctx, band], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Z), ctx_id, dw_id])?;
                let (zp, ctx, band) = (i8s(zp), i8s(ctx), i8s(band));
                self.block(obs, p.convz, true, h, w, i8s(hx), band, zp, scr)?;
                self.ctx_part(obs, s, 1, it == 1, ctx, band, scr, |_, y0, rows, v| for_band(hd, y0, rows, w, px, v, |i, cz| zp[i] = add_z.apply(zp[i], cz)))?;
            }
            {
                let ([hx, rh, ctx, band], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_RH), ctx_id, dw_id])?;
                let (hx, rh, ctx, band) = (i8s(hx), i8s(rh), i8s(ctx), i8s(band));
                self.block(obs, p.convr, true, h, w, hx, band, rh, scr)?;
                self.ctx_part(obs, s, 2, it == 1, ctx, band, scr, |_, y0, rows, v| {
                    for_band(hd, y0, rows, w, px, v, |i, cr| {
                        let r = k::lookup(lut_r, add_r.apply(rh[i], cr));
                        rh[i] = mul_rh.apply(r, hx[i]);
                    })
                })?;
            }
            {
                let ([hx, zp, rh, ctx, band], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Z), gru_buf(s, G_RH), ctx_id, dw_id])?;
                let (hx, zp, ctx, band) = (i8s(hx), i8s(zp), i8s(ctx), i8s(band));
                let (band, cband) = band.split_at_mut(band_len(hd + m + 1, hd, 3, w));
                // convq reads [r ⊙ h | m | Dn] while the update writes h: disjoint channels.
                let (h_part, x_part) = hx.split_at_mut(hd * px);
                self.block_bands(obs, p.convq, h, w, &[&*i8s(rh), &*x_part], band, scr, |obs, scr, y0, rows, qv| {
                    let cq = self.ctx_rows(obs, s, 3, it == 1, ctx, cband, scr, y0, rows)?;
                    let len = rows * w;
                    if len == 0 {
                        return Ok(());
                    }
                    for (c, (qrow, crow)) in qv.chunks_exact(len).zip(cq.chunks_exact(len)).enumerate() {
                        let at = c * px + y0 * w;
                        let (hrow, zrow) = (&mut h_part[at..][..len], &zp[at..][..len]);
                        for (((hv, &pre), &qc), &cv) in hrow.iter_mut().zip(zrow).zip(qrow).zip(crow) {
                            let q = k::lookup(lut_q, add_q.apply(qc, cv));
                            *hv = add_h.apply(mul_a.apply(k::lookup(lut_zinv, pre), *hv), mul_b.apply(k::lookup(lut_z, pre), q));
                        }
                    }
                    Ok(())
                })?;
            }
        } else {
            // +2 z, and a = (1 − z) ⊙ h while h is still intact (the update needs nothing
            // else of the old h, so r ⊙ h can then overwrite it in place).
            {
                let ([hx, z, za, ctx, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Z), gru_buf(s, G_ZINV), ctx_id, dw_id])?;
                let (hx, z, za, ctx, dw) = (i8s(hx), i8s(z), i8s(za), i8s(ctx), i8s(dw));
                self.block(obs, p.convz, st.separable, h, w, hx, dw, z, scr)?;
                self.ctx_part(obs, s, 1, it == 1, ctx, dw, scr, |_, y0, rows, v| {
                    for_band(hd, y0, rows, w, px, v, |i, cz| {
                        let pre = add_z.apply(z[i], cz);
                        za[i] = mul_a.apply(k::lookup(lut_zinv, pre), hx[i]);
                        z[i] = k::lookup(lut_z, pre);
                    })
                })?;
            }
            // +3 r (conv output in the q buffer, free until +4); hx becomes [r ⊙ h | m | Dn].
            {
                let ([hx, q, ctx, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Q), ctx_id, dw_id])?;
                let (hx, q, ctx, dw) = (i8s(hx), i8s(q), i8s(ctx), i8s(dw));
                self.block(obs, p.convr, st.separable, h, w, hx, dw, q, scr)?;
                self.ctx_part(obs, s, 2, it == 1, ctx, dw, scr, |_, y0, rows, v| {
                    for_band(hd, y0, rows, w, px, v, |i, cr| {
                        let r = k::lookup(lut_r, add_r.apply(q[i], cr));
                        hx[i] = mul_rh.apply(r, hx[i]);
                    })
                })?;
            }
            // +4 q = tanh(convq([r ⊙ h | x]) + cq), in place.
            {
                let ([hx, q, ctx, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Q), ctx_id, dw_id])?;
                let (q, ctx, dw) = (i8s(q), i8s(ctx), i8s(dw));
                self.block(obs, p.convq, st.separable, h, w, i8s(hx), dw, q, scr)?;
                self.ctx_part(obs, s, 3, it == 1, ctx, dw, scr, |_, y0, rows, v| {
                    for_band(hd, y0, rows, w, px, v, |i, cq| q[i] = k::lookup(lut_q, add_q.apply(q[i], cq)))
                })?;
            }
            // +5 h = a + z ⊙ q.
            {
                let [z, za, q, hx] = arena.regions([gru_buf(s, G_Z), gru_buf(s, G_ZINV), gru_buf(s, G_Q), gru_buf(s, G_HX)])?;
                let (z, za, q, hx) = (i8s(z), i8s(za), i8s(q), i8s(hx));
                for i in 0..hd * px {
                    hx[i] = add_h.apply(za[i], mul_b.apply(z[i], q[i]));
                }
            }
        }
        Ok(())
    }

    /// The whole-frame gates of a full-conv scale ([`Self::gru_gates_with`]'s second branch)
    /// as Helium row passes: the same ops in the same order per value.
    #[cfg(urs_mve)]
    fn gru_gates_lanes(&self, l: &GateOps<k::AddLanes, k::MulLanes>, arena: &mut Arena<'_>, g: &GruScale, it: usize, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let GruScale { s, st, w, h, px, hd, layers: p, ctx_id, dw_id, .. } = *g;
        let gp = &self.p.gru[s.index()];
        let (lut_z, lut_zinv, lut_r, lut_q) = (gp.lut_z, gp.lut_zinv, gp.lut_r, gp.lut_q);
        // Channel `c`'s row `[y0, y0 + rows)` of a whole map, and of a packed band `v`.
        let at = |c: usize, y0: usize| c * px + y0 * w;
        // +2 pre = convz + cz; a = (1 − z) ⊙ h; z = σ(pre).
        {
            let ([hx, z, za, ctx, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Z), gru_buf(s, G_ZINV), ctx_id, dw_id])?;
            let (hx, z, za, ctx, dw) = (i8s(hx), i8s(z), i8s(za), i8s(ctx), i8s(dw));
            self.block(obs, p.convz, st.separable, h, w, hx, dw, z, scr)?;
            self.ctx_part(obs, s, 1, it == 1, ctx, dw, scr, |_, y0, rows, v| {
                let len = rows * w;
                for (c, vrow) in v.chunks_exact(len.max(1)).take(hd).enumerate() {
                    let (zrow, hrow, arow) = (&mut z[at(c, y0)..][..len], &hx[at(c, y0)..][..len], &mut za[at(c, y0)..][..len]);
                    k::lane_row_a(&l.add_z, None, zrow, vrow);
                    k::lane_row_into(&l.mul_a, Some(lut_zinv), zrow, hrow, arow);
                    k::lut_row(lut_z, zrow);
                }
            })?;
        }
        // +3 r (conv output in the q buffer); hx becomes [r ⊙ h | m | Dn].
        {
            let ([hx, q, ctx, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Q), ctx_id, dw_id])?;
            let (hx, q, ctx, dw) = (i8s(hx), i8s(q), i8s(ctx), i8s(dw));
            self.block(obs, p.convr, st.separable, h, w, hx, dw, q, scr)?;
            self.ctx_part(obs, s, 2, it == 1, ctx, dw, scr, |_, y0, rows, v| {
                let len = rows * w;
                for (c, vrow) in v.chunks_exact(len.max(1)).take(hd).enumerate() {
                    let (rrow, hrow) = (&mut q[at(c, y0)..][..len], &mut hx[at(c, y0)..][..len]);
                    k::lane_row_a(&l.add_r, None, rrow, vrow);
                    k::lut_row(lut_r, rrow);
                    k::lane_row_b(&l.mul_rh, None, rrow, hrow);
                }
            })?;
        }
        // +4 q = tanh(convq([r ⊙ h | x]) + cq), in place.
        {
            let ([hx, q, ctx, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Q), ctx_id, dw_id])?;
            let (q, ctx, dw) = (i8s(q), i8s(ctx), i8s(dw));
            self.block(obs, p.convq, st.separable, h, w, i8s(hx), dw, q, scr)?;
            self.ctx_part(obs, s, 3, it == 1, ctx, dw, scr, |_, y0, rows, v| {
                let len = rows * w;
                for (c, vrow) in v.chunks_exact(len.max(1)).take(hd).enumerate() {
                    let qrow = &mut q[at(c, y0)..][..len];
                    k::lane_row_a(&l.add_q, None, qrow, vrow);
                    k::lut_row(lut_q, qrow);
                }
            })?;
        }
        // +5 h = a + z ⊙ q (q is dead after: z ⊙ q overwrites it).
        {
            let [z, za, q, hx] = arena.regions([gru_buf(s, G_Z), gru_buf(s, G_ZINV), gru_buf(s, G_Q), gru_buf(s, G_HX)])?;
            let (z, za, q, hx) = (i8s(z), i8s(za), i8s(q), i8s(hx));
            let n = hd * px;
            k::lane_row_b(&l.mul_b, None, &z[..n], &mut q[..n]);
            k::lane_row_into(&l.add_h, None, &za[..n], &q[..n], &mut hx[..n]);
        }
        Ok(())
    }

    /// The prepared conv of a layer of the table.
    fn pconv(&self, layer: LayerId) -> Result<&PConv<'m>, EngineError> {
        self.convs.get(layer.index()).and_then(Option::as_ref).ok_or(EngineError::UnknownLayer)
    }
}

impl<'m> Numeric for Ops<'m> {
    type E = i8;

    fn frame(&self) -> (&Config, &FrameShape) {
        (&self.cfg, &self.shape)
    }

    fn spec(&self, layer: LayerId) -> Result<LayerSpec, EngineError> {
        Ok(self.pconv(layer)?.spec)
    }

    /// Each output channel is its own weights, bias and multiplier, so a channel range is
    /// sub-slices of the prepared conv.
    fn conv_range(&self, layer: LayerId, range: Option<(usize, usize)>, h: usize, w: usize, input: &[i8], output: &mut [i8], scratch: &mut [i8]) -> Result<usize, EngineError> {
        let c = self.pconv(layer)?;
        let l = &c.spec;
        let (o0, n) = range.unwrap_or((0, l.c_out));
        let fan = l.weight_len() / l.c_out;
        if o0 + n > l.c_out || (n != l.c_out && l.groups != 1) {
            return Err(EngineError::Channels { from: o0, n, available: l.c_out });
        }
        let sub = EngineError::Channels { from: o0, n, available: l.c_out };
        let q = k::ConvQuant { bias: c.q.bias.get(o0..o0 + n).ok_or(sub)?, multipliers: c.q.multipliers.range(o0, n).ok_or(sub)?, ..c.q };
        let wt = c.weights.get(o0 * fan..(o0 + n) * fan).ok_or(sub)?;
        let shape = Conv2dShape { c_in: l.c_in, h, w, c_out: n, kernel: l.kernel, stride: l.stride, groups: l.groups };
        let inp = head(input, shape.input_len(), l.name)?;
        let out = head_mut(output, shape.output_len(), l.name)?;
        let r = match self.kernels {
            KernelSet::Optimized => k::conv2d(&shape, &q, inp, wt, scratch, out),
            KernelSet::Reference => k::conv2d_reference(&shape, &q, inp, wt, out),
        };
        r.map_err(|e| EngineError::Layer { layer: l.name, error: e })?;
        self.macs.add(l.module, (shape.output_len() * fan) as u64);
        Ok(shape.output_len())
    }

    fn macs(&self) -> &super::MacCount {
        &self.macs
    }

    /// Reports (part of) a conv's output at its site, for observers that want every site.
    fn report_conv(&self, obs: &mut dyn Observer, layer: LayerId, out: &[i8]) -> Result<(), EngineError> {
        if obs.wants_tensors() {
            let (site, q) = self.pconv(layer)?.out_site;
            obs.tensor(site.name(), Probe::I8(out, q));
        }
        Ok(())
    }

    /// x = (p − 128)/128 at scale 1/128, zero point 0: exactly p − 128.
    fn load_input(&self, image: &[u8], c_in: usize, px: usize, dst: &mut [i8]) {
        for c in 0..c_in {
            for i in 0..px {
                dst[c * px + i] = (image[i * c_in + c] as i32 - 128) as i8;
            }
        }
    }

    type D = Disp;

    fn probe_act(&self, obs: &mut dyn Observer, name: &str, layer: LayerId, data: &[i8]) -> Result<(), EngineError> {
        obs.tensor(name, Probe::I8(data, self.pconv(layer)?.out_site.1));
        Ok(())
    }

    fn mono_input(&self, _obs: &mut dyn Observer, y0: usize, rows: usize, f4: &[i8], f8: &[i8], mi: &mut [i8], tmp: &mut [i8]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let (px, len) = (w * h, rows * w);
        let (c4, c8) = (self.cfg.stages[2].feat as usize, self.cfg.stages[1].feat as usize);
        for c in 0..c4 {
            self.p.mono_rq4.copy(&ch_ref(f4, px, c, 1)?[y0 * w..][..len], &mut ch(mi, len, c, 1)?[..]);
        }
        let (w8, h8) = (w / 2, h / 2);
        let (p0, p1) = up2_source_rows(y0, rows, h);
        let n8 = p1 - p0;
        let (sub, up) = head_mut(tmp, c8 * n8 * (w8 + 2 * w), "mono input rows")?.split_at_mut(c8 * n8 * w8);
        gather_rows(head(f8, c8 * h8 * w8, "F8")?, c8, h8 * w8, p0 * w8, n8 * w8, sub);
        k::upsample_bilinear(self.p.f8_zp, c8, n8, w8, 2, sub, up)?;
        let out = ch(mi, len, c4, c8)?;
        gather_rows(up, c8, 2 * n8 * w, (y0 - 2 * p0) * w, len, out);
        let rq = self.p.mono_rq8;
        for v in out.iter_mut() {
            *v = rq.apply(*v);
        }
        Ok(())
    }

    fn mutual_input(&self, _obs: &mut dyn Observer, fl: &[i8], fr: &[i8], ds: &[Disp], dm: &[Disp], inp: &mut [i8]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let (px, f4) = (w * h, self.cfg.stages[2].feat as usize);
        let (sub, dn, fq_zp) = (self.p.mut_sub, self.p.mut_dn, self.p.fq4_zp);
        k::warp_horizontal(fq_zp, f4, h, w, fr, ds, ch(inp, px, 0, f4)?)?;
        k::warp_horizontal(fq_zp, f4, h, w, fr, dm, ch(inp, px, f4, f4)?)?;
        for part in 0..2 {
            for (o, &l) in ch(inp, px, part * f4, f4)?.iter_mut().zip(fl.iter()) {
                *o = sub.apply(l, *o);
            }
        }
        dn.fill(ds, ch(inp, px, 2 * f4, 1)?);
        dn.fill(dm, ch(inp, px, 2 * f4 + 1, 1)?);
        Ok(())
    }

    fn mutual_update(&self, out: &[i8], ds: &mut [Disp], dm: &mut [Disp]) -> Result<(), EngineError> {
        let (sm, mm) = (self.p.mut_stereo, self.p.mut_mono);
        let (stereo, mono) = out.split_at(ds.len().min(out.len()));
        for (d, &q) in ds.iter_mut().zip(stereo) {
            *d = d.saturating_add(sm.apply(q));
        }
        for (d, &q) in dm.iter_mut().zip(mono) {
            *d = d.saturating_add(mm.apply(q));
        }
        Ok(())
    }

    fn mono_fit(&self, raw: &[i8], d4: &[Disp], u4: &[i8], dm: &mut [Disp], _tmp: &mut [u8]) -> Result<(), EngineError> {
        let zp = self.p.mono_out.zero_point;
        let ss = k::fit_scale_shift(raw, zp, d4, u4, self.p.u_threshold, &self.p.fit)?;
        Ok(k::apply_scale_shift(raw, zp, ss, dm)?)
    }

    fn dem_input(&self, _obs: &mut dyn Observer, fl: &[i8], ds: &[Disp], inp: &mut [i8]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let (px, f4) = (w * h, self.cfg.stages[2].feat as usize);
        self.p.dem_rq.copy(ch_ref(fl, px, 0, f4)?, ch(inp, px, 0, f4)?);
        self.p.dem_dn.fill(ds, ch(inp, px, f4, 1)?);
        Ok(())
    }

    fn dem_output(&self, obs: &mut dyn Observer, slant: &[i8], sd: &mut [Disp], ds: &[Disp], u4: &[i8], disparity: &mut [Disp], uncertainty: &mut [u8]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        k::dequantize_to_disp(self.p.slant.zp, self.p.slant.m.multiplier(), slant, sd)?;
        obs.tensor("dem.slant", Probe::Disp(sd));
        let (sx, sy) = sd.split_at(w * h);
        k::dem_expand(h, w, ds, sx, sy, disparity)?;
        obs.tensor("disp.full", Probe::Disp(disparity));
        // U_full = up4(U4) at the sigmoid parameters; u8 output = q + 128 = U·256.
        let out: &mut [i8] = bytemuck::cast_slice_mut(uncertainty);
        k::upsample_bilinear(SIGMOID_ZP, 1, h, w, 4, u4, out)?;
        for v in uncertainty.iter_mut() {
            *v = v.wrapping_add(128);
        }
        Ok(())
    }

    fn full_volume(&self, obs: &mut dyn Observer, l: &[i8], r: &[i8], v: &mut [i8]) -> Result<(), EngineError> {
        let st = self.cfg.stage(Scale::S16);
        let (w, h) = self.shape.at(16);
        k::correlation_full(&self.p.vol_corr, st.groups as usize, st.feat as usize, h, w, self.cfg.d16(), l, r, v)?;
        if obs.wants_tensors() {
            obs.tensor(SiteId::Gru16Geo.name(), Probe::I8(v, self.p.geo16));
        }
        Ok(())
    }

    fn conv3d(&self, layer: LayerId, input: &[i8], out: &mut [i8]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(16);
        let c = self.pconv(layer)?;
        let l = &c.spec;
        let shape = Conv3dShape { c_in: l.c_in, d: self.cfg.d16(), h, w, c_out: l.c_out, kernel: l.kernel };
        let (inp, out) = (head(input, shape.input_len(), l.name)?, head_mut(out, shape.output_len(), l.name)?);
        let r = match self.kernels {
            KernelSet::Optimized => k::conv3d_direct(&shape, &c.q, inp, c.weights, out),
            KernelSet::Reference => k::conv3d_reference(&shape, &c.q, inp, c.weights, out),
        };
        r.map_err(|e| EngineError::Layer { layer: l.name, error: e })?;
        self.macs.add(l.module, (shape.output_len() * l.weight_len() / l.c_out) as u64);
        Ok(())
    }

    fn softmax(&self, logits: &[i8], d: &mut [Disp]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(16);
        Ok(k::softmax_regression(&self.p.exp, self.cfg.d16(), h, w, logits, d)?)
    }

    fn ugrsm_input(&self, _obs: &mut dyn Observer, s: Scale, fl: &[i8], pred: &[Disp], uin: &mut [i8]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(s.factor());
        let (px, feat) = (w * h, self.cfg.stage(s).feat as usize);
        let up = &self.p.ugrsm[if s == Scale::S8 { 0 } else { 1 }];
        up.feat_rq.copy(ch_ref(fl, px, 0, feat)?, ch(uin, px, 0, feat)?);
        up.dn.fill(pred, ch(uin, px, feat, 1)?);
        Ok(())
    }

    fn ugrsm_centre(&self, obs: &mut dyn Observer, s: Scale, u: &mut [i8], off: &mut [i8], pred: &[Disp], center: &mut [Disp], disp: &mut [Disp]) -> Result<(), EngineError> {
        let up = &self.p.ugrsm[if s == Scale::S8 { 0 } else { 1 }];
        k::apply_lut_in_place(up.lut_unc, u);
        k::apply_lut_in_place(up.lut_off, off);
        let omax = self.p.omax_bits[s.index()];
        for i in 0..u.len().min(off.len()).min(pred.len()).min(center.len()).min(disp.len()) {
            // U = (u + 128)/256, tanh = t/128: U·O_max·tanh in I16F16 = (u+128)·t·O_max_bits / 2^15.
            let v = (u[i] as i64 - SIGMOID_ZP as i64) * (off[i] as i64 - TANH_ZP as i64) * omax;
            let o = crate::quant::round_shr_i64(v, 15);
            center[i] = Disp::from_bits(crate::quant::sat_i32(pred[i].to_bits() as i64 + o));
            disp[i] = center[i];
        }
        obs.tensor(if s == Scale::S8 { "u8" } else { "u4" }, Probe::I8(u, SIGMOID));
        obs.tensor(if s == Scale::S8 { "d8.center" } else { "d4.center" }, Probe::Disp(center));
        Ok(())
    }

    fn local_volume(&self, _obs: &mut dyn Observer, s: Scale, rows: usize, _keep: Option<(usize, usize)>, fl: &[i8], fr: &[i8], center: &[Disp], lv: &mut [i8]) -> Result<(), EngineError> {
        let st = self.cfg.stage(s);
        let (w, _) = self.shape.at(s.factor());
        let up = &self.p.ugrsm[if s == Scale::S8 { 0 } else { 1 }];
        let window = k::LocalWindow { radius: st.radius as usize, delta: self.p.delta[s.index()] };
        Ok(k::correlation_local(&up.corr, st.groups as usize, st.feat as usize, rows, w, window, fl, fr, center, lv)?)
    }
}

/// I16F16 disparities.
impl DispElem for Disp {
    fn probe(d: &[Disp]) -> Probe<'_> {
        Probe::Disp(d)
    }
    fn upsample2(h: usize, w: usize, prev: &[Disp], pred: &mut [Disp]) -> Result<(), EngineError> {
        Ok(k::upsample_bilinear_disp(h / 2, w / 2, 2, 2, prev, pred)?)
    }
}

impl<'m> Steps for Ops<'m> {
    fn gru_h0(&self, obs: &mut dyn Observer, s: Scale, ctx: &[i8], band: &mut [i8], scratch: &mut [i8], hx: &mut [i8]) -> Result<(), EngineError> {
        // h = h0 = tanh(c[0:h]) by LUT, requantised to hx.
        let (w, h) = self.shape.at(s.factor());
        let (px, hd) = (w * h, self.cfg.stage(s).hidden as usize);
        let (rq, lut_h0) = (self.p.gru[s.index()].h0_rq, self.p.gru[s.index()].lut_h0);
        self.ctx_part(obs, s, 0, true, ctx, band, scratch, |_, y0, rows, v| {
            for_band(hd, y0, rows, w, px, v, |i, c| hx[i] = rq.apply(k::lookup(lut_h0, c)))
        })
    }

    fn lookup_positions(&self, s: Scale, disp: &[Disp], center: &[Disp], pos: &mut [Disp]) {
        let delta = self.p.delta[s.index()];
        let r = Disp::from_num(self.cfg.stage(s).radius);
        for ((p, &d), &c) in pos.iter_mut().zip(disp).zip(center) {
            *p = d.saturating_sub(c).checked_div(delta).unwrap_or(Disp::ZERO).saturating_add(r);
        }
    }

    fn geometry(&self, _obs: &mut dyn Observer, s: Scale, rows: usize, _keep: (usize, usize), vol: &[i8], pos: &[Disp], disp: &[Disp], geodn: &mut [i8]) -> Result<(), EngineError> {
        let st = self.cfg.stage(s);
        let (w, _) = self.shape.at(s.factor());
        let (px, geo) = (w * rows, self.cfg.geo_channels(s));
        let vol_k = if s == Scale::S16 { self.cfg.d16() } else { self.cfg.candidates(s) };
        let gp = &self.p.gru[s.index()];
        k::volume_lookup(gp.geo_zp, st.groups as usize, vol_k, rows, w, st.lookup_radius as usize, vol, pos, ch(geodn, px, 0, geo)?)?;
        gp.dn_geo.fill(disp, ch(geodn, px, geo, 1)?);
        Ok(())
    }

    fn dn_hx(&self, s: Scale, disp: &[Disp], _geo_dn: &[i8], hx_dn: &mut [i8]) -> Result<(), EngineError> {
        self.p.gru[s.index()].dn_hx.fill(disp, hx_dn);
        Ok(())
    }

    fn band_z(&self, _obs: &mut dyn Observer, s: Scale, zc: &mut [i8], cz: &[i8]) {
        // z keeps its pre-activation: both LUTs of the update read it.
        let gp = &self.p.gru[s.index()];
        #[cfg(urs_mve)]
        if let Some(l) = &gp.fast.and_then(|f| f.lanes()) {
            return k::lane_row_a(&l.add_z, None, zc, cz);
        }
        with_gate_ops!(gp, |ops| {
            for (z, &c) in zc.iter_mut().zip(cz) {
                *z = ops.add_z.apply(*z, c);
            }
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn band_rh(&self, _obs: &mut dyn Observer, s: Scale, len: usize, _keep: (usize, usize), rc: &mut [i8], cr: &[i8], h: &[i8], h_plane: usize, h_at: usize) {
        let gp = &self.p.gru[s.index()];
        let lut_r = gp.lut_r;
        if len == 0 {
            return;
        }
        #[cfg(urs_mve)]
        if let Some(l) = &gp.fast.and_then(|f| f.lanes()) {
            for (c, (rrow, crow)) in rc.chunks_exact_mut(len).zip(cr.chunks_exact(len)).enumerate() {
                let hrow = &h[c * h_plane + h_at..][..len];
                k::lane_row_a(&l.add_r, None, rrow, crow);
                k::lut_row(lut_r, rrow);
                k::lane_row_a(&l.mul_rh, None, rrow, hrow);
            }
            return;
        }
        with_gate_ops!(gp, |ops| {
            // One channel row at a time: no per-element division to find h's channel.
            for (c, (rrow, crow)) in rc.chunks_exact_mut(len).zip(cr.chunks_exact(len)).enumerate() {
                let hrow = &h[c * h_plane + h_at..][..len];
                for ((r, &cv), &hv) in rrow.iter_mut().zip(crow).zip(hrow) {
                    *r = ops.mul_rh.apply(k::lookup(lut_r, ops.add_r.apply(*r, cv)), hv);
                }
            }
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn band_update(&self, _obs: &mut dyn Observer, s: Scale, qc: &[i8], cq: &[i8], z: &[i8], h: &[i8], h_plane: usize, h_at: usize, out: &mut [i8]) {
        let gp = &self.p.gru[s.index()];
        let len = out.len() / (self.cfg.stage(s).hidden as usize).max(1);
        if len == 0 {
            return;
        }
        let (lut_q, lut_z, lut_zinv) = (gp.lut_q, gp.lut_z, gp.lut_zinv);
        #[cfg(urs_mve)]
        if let Some(l) = &gp.fast.and_then(|f| f.lanes()) {
            let rows = out.chunks_exact_mut(len).zip(qc.chunks_exact(len)).zip(cq.chunks_exact(len)).zip(z.chunks_exact(len));
            for (c, (((orow, qrow), crow), zrow)) in rows.enumerate() {
                let hrow = &h[c * h_plane + h_at..][..len];
                // q̃, then b = z ⊙ q̃, then h' = (1 − z) ⊙ h + b, the last through a small
                // stack chunk for (1 − z) ⊙ h.
                k::lane_row_into(&l.add_q, None, qrow, crow, orow);
                k::lut_row(lut_q, orow);
                k::lane_row_b(&l.mul_b, Some(lut_z), zrow, orow);
                let mut a = [0i8; 128];
                for ((o, zz), hh) in orow.chunks_mut(a.len()).zip(zrow.chunks(a.len())).zip(hrow.chunks(a.len())) {
                    let a = &mut a[..o.len()];
                    k::lane_row_into(&l.mul_a, Some(lut_zinv), zz, hh, a);
                    k::lane_row_b(&l.add_h, None, a, o);
                }
            }
            return;
        }
        with_gate_ops!(gp, |ops| {
            let rows = out.chunks_exact_mut(len).zip(qc.chunks_exact(len)).zip(cq.chunks_exact(len)).zip(z.chunks_exact(len));
            for (c, (((orow, qrow), crow), zrow)) in rows.enumerate() {
                let hrow = &h[c * h_plane + h_at..][..len];
                // Three passes over the row, so each loop's op parameters fit in registers
                // (seven ops at once spilled ~40 of them per element on the M4): q̃, then
                // b = z ⊙ q̃, then h' = (1 − z) ⊙ h + b, all in `orow`.
                for ((o, &qv), &cv) in orow.iter_mut().zip(qrow).zip(crow) {
                    *o = k::lookup(lut_q, ops.add_q.apply(qv, cv));
                }
                for (o, &pre) in orow.iter_mut().zip(zrow) {
                    *o = ops.mul_b.apply(k::lookup(lut_z, pre), *o);
                }
                for ((o, &pre), &hv) in orow.iter_mut().zip(zrow).zip(hrow) {
                    *o = ops.add_h.apply(ops.mul_a.apply(k::lookup(lut_zinv, pre), hv), *o);
                }
            }
        })
    }

    /// +2 … +5: the gates and the update (the 1/4-scale row-band path when separable).
    fn gru_gates(&self, arena: &mut Arena<'_>, g: &GruScale, it: usize, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let gp = &self.p.gru[g.s.index()];
        #[cfg(urs_mve)]
        if let (Some(l), false) = (&gp.fast.and_then(|f| f.lanes()), g.st.separable) {
            return self.gru_gates_lanes(l, arena, g, it, obs);
        }
        with_gate_ops!(gp, |ops| self.gru_gates_with(ops, arena, g, it, obs))
    }

    fn head_update(&self, s: Scale, dd: &[i8], disp: &mut [Disp]) {
        let dq = self.p.gru[s.index()].dd;
        for (d, &q) in disp.iter_mut().zip(dd.iter()) {
            *d = d.saturating_add(dq.apply(q));
        }
    }

}
