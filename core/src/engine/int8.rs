//! The int8 executor: int8 activations with per-tensor affine parameters (one per site of
//! [`super::sites`]), per-channel int8 weights, int32 accumulators, TFLite-Micro double
//! rounding; disparities, sampling positions and slants in `Disp` (I16F16). Integer-only at
//! run time, so the same blob and input give the same bytes on every target.
//!
//! Conv requantisation multipliers come precomputed in the blob (offline, on the host).
//! The few element-wise multipliers (adds, muls, requantising copies, disparity → int8) are
//! derived from the blob's site scales when an op starts, with IEEE-754 f64 arithmetic,
//! which is exactly reproducible on every target.

use fixed::types::I32F32;

use super::arena::Arena;
use super::band::{band_len, bands, compact, gather, scatter};
use super::plan::*;
use super::sites::{gru_prefix, SiteName, SIGMOID_SCALE, SIGMOID_ZP, TANH_SCALE, TANH_ZP};
use super::{check_config, check_frame, EngineError, NoObserver, Observer, Probe, Steps};
use crate::blob::{Blob, BlobPrecision};
use crate::config::{Config, FrameShape, Scale, MAX_CHANNELS};
use crate::kernels::int8 as k;
use crate::kernels::{Conv2dShape, Conv3dShape, Disp, KernelError};
use crate::network::{find_layer, for_each_layer, LayerSpec};
use crate::quant::{check_accumulator_headroom, multiply_by_quantized_multiplier as mbqm, quantize_multiplier, sat_i8, QParams, QuantMultiplier};

type Name = heapless::String<48>;

fn name(base: &str, suffix: &str) -> Name {
    let mut n = Name::new();
    let _ = n.push_str(base);
    let _ = n.push_str(suffix);
    n
}

fn site(prefix: &str, suffix: &str) -> SiteName {
    let mut n = SiteName::new();
    let _ = n.push_str(prefix);
    let _ = n.push_str(suffix);
    n
}

fn i8s(r: &mut [u8]) -> &mut [i8] {
    bytemuck::cast_slice_mut(r)
}

fn disps(r: &mut [u8]) -> Result<&mut [Disp], EngineError> {
    bytemuck::try_cast_slice_mut(r).map_err(|_| EngineError::Align)
}

fn ch(buf: &mut [i8], px: usize, from: usize, n: usize) -> Result<&mut [i8], EngineError> {
    buf.get_mut(from * px..(from + n) * px).ok_or(EngineError::Align)
}

fn ch_ref(buf: &[i8], px: usize, from: usize, n: usize) -> Result<&[i8], EngineError> {
    buf.get(from * px..(from + n) * px).ok_or(EngineError::Align)
}

const SIGMOID: QParams = QParams { scale: SIGMOID_SCALE, zero_point: SIGMOID_ZP };
const TANH: QParams = QParams { scale: TANH_SCALE, zero_point: TANH_ZP };

fn qerr<E>(_: E) -> EngineError {
    EngineError::Kernel(KernelError::Param("quantisation parameters"))
}

/// `out = requant(in)` from one site's parameters to another's.
#[derive(Clone, Copy)]
struct Requant {
    zp_in: i32,
    zp_out: i32,
    m: QuantMultiplier,
}

impl Requant {
    fn new(from: QParams, to: QParams) -> Result<Requant, EngineError> {
        Ok(Requant { zp_in: from.zero_point, zp_out: to.zero_point, m: quantize_multiplier(from.scale as f64 / to.scale as f64).map_err(qerr)? })
    }
    #[inline]
    fn apply(&self, q: i8) -> i8 {
        sat_i8(mbqm(q as i32 - self.zp_in, self.m).saturating_add(self.zp_out))
    }
    fn copy(&self, src: &[i8], dst: &mut [i8]) {
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = self.apply(s);
        }
    }
}

/// Disparity (I16F16) → int8 at a site, `q = round(D / norm / scale) + zp`.
#[derive(Clone, Copy)]
struct DispQuant {
    zp: i32,
    m: QuantMultiplier,
}

impl DispQuant {
    fn new(norm: f32, to: QParams) -> Result<DispQuant, EngineError> {
        let real = 1.0 / (65536.0 * norm as f64 * to.scale as f64);
        Ok(DispQuant { zp: to.zero_point, m: quantize_multiplier(real).map_err(qerr)? })
    }
    fn fill(&self, d: &[Disp], dst: &mut [i8]) {
        for (o, v) in dst.iter_mut().zip(d) {
            *o = sat_i8(mbqm(v.to_bits(), self.m).saturating_add(self.zp));
        }
    }
}

/// int8 → I16F16 disparity increment, `bits = (q − zp)·scale·2^16`.
fn disp_dequant(p: QParams) -> Result<QuantMultiplier, EngineError> {
    quantize_multiplier(p.scale as f64 * 65536.0).map_err(qerr)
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

struct Ops<'m> {
    kernels: KernelSet,
    blob: Blob<'m>,
    cfg: Config,
    shape: FrameShape,
    exp: k::ExpLut,
    omax: [Disp; 3],
    delta: [Disp; 3],
}

pub struct Int8Engine<'m, 'a> {
    ops: Ops<'m>,
    arena: Arena<'a>,
}

fn model_err(layer: &'static str) -> EngineError {
    EngineError::ModelTensor { layer }
}

impl<'m, 'a> Int8Engine<'m, 'a> {
    /// Validates the blob's precision and config, every layer's tensors and their
    /// accumulator headroom, every site and LUT, the frame size and the arena.
    pub fn new(blob: Blob<'m>, width: usize, height: usize, arena: &'a mut [u8]) -> Result<Self, EngineError> {
        if blob.precision() != BlobPrecision::Int8 {
            return Err(EngineError::WrongPrecision);
        }
        let cfg = blob.config();
        check_config(&cfg)?;
        let shape = check_frame(width, height)?;
        let mut bad: Option<&'static str> = None;
        for_each_layer(&cfg, |l| {
            if bad.is_some() {
                return;
            }
            let ok = (|| -> Option<()> {
                let w = blob.i8(&name(l.name, ".w")).ok()?;
                let b = blob.i32(&name(l.name, ".b")).ok()?;
                let m = blob.i32(&name(l.name, ".m")).ok()?;
                let s = blob.i32(&name(l.name, ".s")).ok()?;
                let z = blob.i32(&name(l.name, ".z")).ok()?;
                let sizes = w.len() == l.weight_len() && b.len() == l.c_out && m.len() == l.c_out && s.len() == l.c_out && z.len() == 2;
                let zps = z.iter().all(|v| (-128..=127).contains(v));
                let mults = m.iter().zip(s).all(|(&m, &s)| QuantMultiplier { multiplier: m, shift: s }.is_valid());
                (sizes && zps && mults && check_accumulator_headroom(w, b, z[0]).is_ok()).then_some(())
            })();
            if ok.is_none() {
                bad = Some(l.name);
            }
        });
        if let Some(layer) = bad {
            return Err(model_err(layer));
        }
        let mut bad_site = false;
        super::sites::for_each_site(&cfg, |n, _| {
            if site_params(&blob, n).is_err() {
                bad_site = true;
            }
        });
        super::sites::for_each_lut(|n, _, _| {
            if blob.i8(&name("lut.", n)).map(|l| l.len() != 256).unwrap_or(true) {
                bad_site = true;
            }
        });
        if bad_site {
            return Err(model_err("quantisation site or LUT"));
        }
        let e = blob.i32("exp.reg16").map_err(|_| model_err("exp.reg16"))?;
        if e.len() != 256 || e[0] != 65536 || e.iter().any(|&v| !(0..=65536).contains(&v)) {
            return Err(model_err("exp.reg16"));
        }
        let mut exp = k::ExpLut { q16: [0; 256] };
        for (d, &s) in exp.q16.iter_mut().zip(e) {
            *d = s as u32;
        }
        let omax = cfg.stages.map(|s| Disp::saturating_from_num(s.offset_max));
        let delta = cfg.stages.map(|s| Disp::saturating_from_num(s.delta));
        let plan = plan(&cfg, width, height, Precision::Int8);
        let arena = Arena::new(arena, plan)?;
        Ok(Int8Engine { ops: Ops { kernels: KernelSet::Optimized, blob, cfg, shape, exp, omax, delta }, arena })
    }

    pub fn plan(&self) -> &Plan {
        self.arena.plan()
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

fn site_params(blob: &Blob<'_>, site: &str) -> Result<QParams, EngineError> {
    let v = blob.f32(&name("q.", site)).map_err(|_| model_err("q.<site>"))?;
    if v.len() != 2 || !(v[0].is_finite() && v[0] > 0.0) || !(-128.0..=127.0).contains(&v[1]) || v[1] != (v[1] as i32) as f32 {
        return Err(model_err("q.<site>"));
    }
    Ok(QParams { scale: v[0], zero_point: v[1] as i32 })
}

impl<'m> Ops<'m> {
    fn q(&self, site: &str) -> Result<QParams, EngineError> {
        site_params(&self.blob, site)
    }

    fn lut(&self, n: &str) -> Result<&'m [i8; 256], EngineError> {
        let l = self.blob.i8(&name("lut.", n)).map_err(|_| model_err("lut"))?;
        l.try_into().map_err(|_| model_err("lut"))
    }

    fn layer(&self, layer: &str) -> Result<(LayerSpec, k::ConvQuant<'m>, &'m [i8], [QuantMultiplier; MAX_CHANNELS as usize]), EngineError> {
        let l = find_layer(&self.cfg, layer).ok_or(model_err("?"))?;
        let get = |suffix: &str| self.blob.i32(&name(l.name, suffix)).map_err(|_| model_err(l.name));
        let w = self.blob.i8(&name(l.name, ".w")).map_err(|_| model_err(l.name))?;
        let (b, m, s, z) = (get(".b")?, get(".m")?, get(".s")?, get(".z")?);
        let mut mults = [QuantMultiplier::default(); MAX_CHANNELS as usize];
        for (o, (&mm, &ss)) in mults.iter_mut().zip(m.iter().zip(s)) {
            *o = QuantMultiplier { multiplier: mm, shift: ss };
        }
        let zp_in = *z.first().ok_or(model_err(l.name))?;
        let zp_out = *z.get(1).ok_or(model_err(l.name))?;
        let (act_min, act_max) = k::activation_range(l.act, zp_out);
        // `multipliers` is filled in by the caller from `mults` (it borrows the array).
        Ok((l, k::ConvQuant { input_zp: zp_in, output_zp: zp_out, bias: b, multipliers: &[], act_min, act_max }, w, mults))
    }

    fn conv(&self, obs: &mut dyn Observer, layer: &str, h: usize, w: usize, input: &[i8], output: &mut [i8], scratch: &mut [i8]) -> Result<(), EngineError> {
        let n = self.conv_quiet(layer, h, w, input, output, scratch)?;
        self.report_conv(obs, layer, &output[..n])
    }

    /// The conv without its site report; returns the output length.
    fn conv_quiet(&self, layer: &str, h: usize, w: usize, input: &[i8], output: &mut [i8], scratch: &mut [i8]) -> Result<usize, EngineError> {
        self.conv_range(layer, None, h, w, input, output, scratch)
    }

    /// Like [`Self::conv_quiet`], optionally for output channels `[o0, o0 + n)` only
    /// (groups 1): each output channel is its own weights, bias and multiplier.
    #[allow(clippy::too_many_arguments)]
    fn conv_range(&self, layer: &str, range: Option<(usize, usize)>, h: usize, w: usize, input: &[i8], output: &mut [i8], scratch: &mut [i8]) -> Result<usize, EngineError> {
        let (l, mut q, wt, mults) = self.layer(layer)?;
        let (o0, n) = range.unwrap_or((0, l.c_out));
        let fan = l.weight_len() / l.c_out;
        if o0 + n > l.c_out || (n != l.c_out && l.groups != 1) {
            return Err(EngineError::Align);
        }
        q.multipliers = &mults[o0..o0 + n];
        q.bias = &q.bias[o0..o0 + n];
        let wt = &wt[o0 * fan..(o0 + n) * fan];
        let shape = Conv2dShape { c_in: l.c_in, h, w, c_out: n, kernel: l.kernel, stride: l.stride, groups: l.groups };
        let inp = input.get(..shape.input_len()).ok_or(EngineError::Align)?;
        let out = output.get_mut(..shape.output_len()).ok_or(EngineError::Align)?;
        match self.kernels {
            KernelSet::Optimized => k::conv2d(&shape, &q, inp, wt, scratch, out)?,
            KernelSet::Reference => k::conv2d_reference(&shape, &q, inp, wt, out)?,
        }
        Ok(shape.output_len())
    }

    /// Reports (part of) a conv's output at its site, for observers that want every site.
    fn report_conv(&self, obs: &mut dyn Observer, layer: &str, out: &[i8]) -> Result<(), EngineError> {
        if obs.wants_tensors() {
            if let Some((_, site)) = super::sites::conv_sites(&self.cfg, layer) {
                obs.tensor(&site, Probe::I8(out, self.q(&site)?));
            }
        }
        Ok(())
    }

    /// A block: one full conv, or (separable) depthwise + pointwise in row bands through
    /// `band` (see [`super::band`]; sites are reported band by band).
    #[allow(clippy::too_many_arguments)]
    fn block(&self, obs: &mut dyn Observer, base: &str, separable: bool, h: usize, w: usize, input: &[i8], band: &mut [i8], output: &mut [i8], scratch: &mut [i8]) -> Result<(), EngineError> {
        if !separable {
            return self.conv(obs, base, h, w, input, output, scratch);
        }
        let c = find_layer(&self.cfg, &name(base, ".dw")).ok_or(model_err("?"))?.c_in;
        let px = h * w;
        let input = input.get(..c * px).ok_or(EngineError::Align)?;
        self.block_bands(obs, base, h, w, &[input], band, scratch, |_, _, y0, rows, v| {
            let co = v.len() / (rows * w);
            let out = output.get_mut(..co * px).ok_or(EngineError::Align)?;
            scatter(v, co, rows * w, out, px, y0 * w);
            Ok(())
        })
    }

    /// A separable block over the channels of `srcs` in order (whole CHW maps of `h × w`),
    /// in row bands through `band`: `sink(obs, scratch, first_row, rows, out)` receives each
    /// band's output packed `c_out × rows × w`.
    #[allow(clippy::too_many_arguments)]
    fn block_bands(
        &self,
        obs: &mut dyn Observer,
        base: &str,
        h: usize,
        w: usize,
        srcs: &[&[i8]],
        band: &mut [i8],
        scratch: &mut [i8],
        mut sink: impl FnMut(&mut dyn Observer, &mut [i8], usize, usize, &[i8]) -> Result<(), EngineError>,
    ) -> Result<(), EngineError> {
        let (dw, pw) = (name(base, ".dw"), name(base, ".pw"));
        let ld = find_layer(&self.cfg, &dw).ok_or(model_err("?"))?;
        let lp = find_layer(&self.cfg, &pw).ok_or(model_err("?"))?;
        let (c, co, px) = (ld.c_in, lp.c_out, h * w);
        if ld.stride != 1 || srcs.iter().map(|s| s.len()).sum::<usize>() != c * px || srcs.iter().any(|s| s.len() % px != 0) {
            return Err(EngineError::Align);
        }
        for b in bands(h, ld.kernel / 2) {
            let need = band_len(c, co, ld.kernel, w);
            let (bin, rest) = band.get_mut(..need).ok_or(EngineError::Align)?.split_at_mut(c * b.n * w);
            let (bdw, bout) = rest.split_at_mut(c * b.n * w);
            let mut at = 0;
            for src in srcs {
                let ck = src.len() / px;
                gather(src, ck, px, b.top * w, b.n * w, &mut bin[at..]);
                at += ck * b.n * w;
            }
            self.conv_quiet(&dw, b.n, w, bin, bdw, scratch)?;
            compact(bdw, c, b.n * w, (b.y0 - b.top) * w, b.rows * w);
            let bdw = &bdw[..c * b.rows * w];
            self.report_conv(obs, &dw, bdw)?;
            let n = self.conv_quiet(&pw, b.rows, w, bdw, bout, scratch)?;
            self.report_conv(obs, &pw, &bout[..n])?;
            sink(obs, scratch, b.y0, b.rows, &bout[..n])?;
        }
        Ok(())
    }

    /// Part `part` of the context of scale `s` (`[h0 | cz | cr | cq]`, `hidden` channels each,
    /// h0 before its tanh) handed to `sink(first_row, rows, values)`, values packed
    /// `hidden × rows × w`. A full-conv context is stored whole (one band). A separable one is
    /// stored as its depthwise output and its pointwise rows are computed here, band by band
    /// (see [`Self::ctx_rows`]), so the 4·hidden-channel map never exists.
    #[allow(clippy::too_many_arguments)]
    fn ctx_part(&self, obs: &mut dyn Observer, s: Scale, part: usize, report: bool, ctx: &[i8], band: &mut [i8], scratch: &mut [i8], mut sink: impl FnMut(&mut dyn Observer, usize, usize, &[i8])) -> Result<(), EngineError> {
        let st = *self.cfg.stage(s);
        let (w, h) = self.shape.at(s.factor());
        let (px, hd) = (w * h, st.hidden as usize);
        if !st.separable {
            sink(obs, 0, h, ch_ref(ctx, px, part * hd, hd)?);
            return Ok(());
        }
        for b in bands(h, 0) {
            let v = self.ctx_rows(obs, s, part, report, ctx, band, scratch, b.y0, b.rows)?;
            sink(obs, b.y0, b.rows, v);
        }
        Ok(())
    }

    /// Rows `[y0, y0 + rows)` of part `part` of a separable context (stored as its depthwise
    /// output), packed `hidden × rows × w` in `band`; `report` reports them at the context's
    /// site (once per frame and part).
    #[allow(clippy::too_many_arguments)]
    fn ctx_rows<'b>(&self, obs: &mut dyn Observer, s: Scale, part: usize, report: bool, ctx: &[i8], band: &'b mut [i8], scratch: &mut [i8], y0: usize, rows: usize) -> Result<&'b [i8], EngineError> {
        let st = *self.cfg.stage(s);
        let (w, h) = self.shape.at(s.factor());
        let (px, hd, c) = (w * h, st.hidden as usize, st.trunk as usize);
        let pw = name(cnet_name(s), ".pw");
        let (bin, bout) = band.get_mut(..(c + hd) * rows * w).ok_or(EngineError::Align)?.split_at_mut(c * rows * w);
        gather(ch_ref(ctx, px, 0, c)?, c, px, y0 * w, rows * w, bin);
        self.conv_range(&pw, Some((part * hd, hd)), rows, w, bin, bout, scratch)?;
        if report {
            self.report_conv(obs, &pw, bout)?;
        }
        Ok(bout)
    }
}

fn cnet_name(s: Scale) -> &'static str {
    match s {
        Scale::S16 => "cnet16",
        Scale::S8 => "cnet8",
        Scale::S4 => "cnet4",
    }
}

/// `f(i, v)` for every value `v` of a packed band `hd × rows × w` from [`Ops::ctx_part`],
/// `i` its index in the whole-frame CHW map of `px` pixels per channel.
fn for_band(hd: usize, y0: usize, rows: usize, w: usize, px: usize, vals: &[i8], mut f: impl FnMut(usize, i8)) {
    let len = rows * w;
    for c in 0..hd {
        for (j, &v) in vals[c * len..][..len].iter().enumerate() {
            f(c * px + y0 * w + j, v);
        }
    }
}

impl<'m> Steps for Ops<'m> {
    fn frame(&self) -> (&Config, &FrameShape) {
        (&self.cfg, &self.shape)
    }

    fn features(&self, arena: &mut Arena<'_>, image: &[u8], left: bool, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let c_in = self.cfg.c_in as usize;
        let (w1, h1) = self.shape.at(1);
        // Each image has its own input, stem and ping-pong buffers, so each is live only
        // during its own pass.
        let (input_id, stem_id, a_id, b_id) = if left { (INPUT_L, STEM_L, FEAT_A_L, FEAT_B_L) } else { (INPUT, STEM, FEAT_A, FEAT_B) };
        let ids = if left { [TRUNK4L, TRUNK8L, TRUNK16L, F4L, F8L, F16L] } else { [b_id, b_id, b_id, F4R, F8R, F16R] };
        {
            let ([inp, stem], scr) = arena.regions_s([input_id, stem_id])?;
            let inp = i8s(inp);
            // x = (p − 128)/128 at scale 1/128, zero point 0: exactly p − 128.
            for c in 0..c_in {
                for i in 0..h1 * w1 {
                    inp[c * h1 * w1 + i] = (image[i * c_in + c] as i32 - 128) as i8;
                }
            }
            self.conv(obs, "fnet.stem", h1, w1, inp, i8s(stem), scr)?;
        }
        let stages: [(&str, &str, &str, &str, &str, usize); 3] = [
            ("fnet.down4.dw", "fnet.down4.pw", "fnet.res4.dw", "fnet.res4.pw", "fnet.head4", 4),
            ("fnet.down8.dw", "fnet.down8.pw", "fnet.res8.dw", "fnet.res8.pw", "fnet.head8", 8),
            ("fnet.down16.dw", "fnet.down16.pw", "fnet.res16.dw", "fnet.res16.pw", "fnet.head16", 16),
        ];
        for (i, (down_dw, down_pw, res_dw, res_pw, head, f)) in stages.into_iter().enumerate() {
            let (wi, hi) = self.shape.at(f / 2);
            let (wo, ho) = self.shape.at(f);
            let src_id = if i == 0 { stem_id } else { ids[i - 1] };
            let trunk_id = ids[i];
            if src_id == b_id {
                let ([a, b], scr) = arena.regions_s([a_id, b_id])?;
                self.conv(obs, down_dw, hi, wi, i8s(b), i8s(a), scr)?;
            } else {
                let ([src, a], scr) = arena.regions_s([src_id, a_id])?;
                self.conv(obs, down_dw, hi, wi, i8s(src), i8s(a), scr)?;
            }
            {
                let ([a, b], scr) = arena.regions_s([a_id, b_id])?;
                let (a, b) = (i8s(a), i8s(b));
                self.conv(obs, down_pw, ho, wo, a, b, scr)?;
                self.conv(obs, res_dw, ho, wo, b, a, scr)?;
                if trunk_id == b_id {
                    self.conv(obs, res_pw, ho, wo, a, b, scr)?;
                }
            }
            if trunk_id != b_id {
                let ([a, t], scr) = arena.regions_s([a_id, trunk_id])?;
                self.conv(obs, res_pw, ho, wo, i8s(a), i8s(t), scr)?;
            }
            let ([t, out], scr) = arena.regions_s([trunk_id, ids[3 + i]])?;
            self.conv(obs, head, ho, wo, i8s(t), i8s(out), scr)?;
        }
        Ok(())
    }

    /// Context of one scale from its left trunk: a full conv stores `[h0 | cz | cr | cq]`;
    /// a separable block stores only its depthwise output (see [`Ops::ctx_part`]).
    fn context(&self, arena: &mut Arena<'_>, s: Scale, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let trunk = [TRUNK16L, TRUNK8L, TRUNK4L][s.index()];
        let ctx = [CTX16, CTX8, CTX4][s.index()];
        let st = *self.cfg.stage(s);
        let (w, h) = self.shape.at(s.factor());
        let ([t, c], scr) = arena.regions_s([trunk, ctx])?;
        let base = cnet_name(s);
        let layer = if st.separable { name(base, ".dw") } else { name(base, "") };
        self.conv(obs, &layer, h, w, i8s(t), i8s(c), scr)
    }

    fn volume16(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let st = *self.cfg.stage(Scale::S16);
        let (w, h) = self.shape.at(16);
        let d16 = self.cfg.d16();
        let f16q = self.q("fnet.head16")?;
        let cq = k::CorrQuant::new(f16q, f16q, self.q("gru16.geo")?, (st.feat / st.groups) as usize).map_err(qerr)?;
        {
            let [l, r, v] = arena.regions([F16L, F16R, VOL16])?;
            let v = i8s(v);
            k::correlation_full(&cq, st.groups as usize, st.feat as usize, h, w, d16, i8s(l), i8s(r), v)?;
            if obs.wants_tensors() {
                obs.tensor("gru16.geo", Probe::I8(v, self.q("gru16.geo")?));
            }
        }
        let conv3d = |layer: &str, input: &[i8], out: &mut [i8]| -> Result<(), EngineError> {
            let (l, mut q, wt, mults) = self.layer(layer)?;
            q.multipliers = &mults[..l.c_out];
            let shape = Conv3dShape { c_in: l.c_in, d: d16, h, w, c_out: l.c_out, kernel: l.kernel };
            let n = shape.output_len();
            let (inp, out) = (input.get(..shape.input_len()).ok_or(EngineError::Align)?, out.get_mut(..n).ok_or(EngineError::Align)?);
            match self.kernels {
                KernelSet::Optimized => k::conv3d_direct(&shape, &q, inp, wt, out)?,
                KernelSet::Reference => k::conv3d_reference(&shape, &q, inp, wt, out)?,
            }
            Ok(())
        };
        {
            let [v, a, b, lg] = arena.regions([VOL16, REG_A, REG_B, LOGITS])?;
            let (a, b) = (i8s(a), i8s(b));
            let lg = i8s(lg);
            conv3d("reg16.conv0", i8s(v), a)?;
            conv3d("reg16.conv1", a, b)?;
            conv3d("reg16.cls", b, lg)?;
            if obs.wants_tensors() {
                for (n, t) in [("reg16.conv0", &*a), ("reg16.conv1", &*b), ("reg16.cls", &*lg)] {
                    obs.tensor(n, Probe::I8(t, self.q(n)?));
                }
            }
        }
        let [lg, d] = arena.regions([LOGITS, gru_buf(Scale::S16, G_DISP)])?;
        let d = disps(d)?;
        k::softmax_regression(&self.exp, d16, h, w, i8s(lg), d)?;
        obs.tensor("d16.init", Probe::Disp(d));
        Ok(())
    }

    fn ugrsm(&self, arena: &mut Arena<'_>, s: Scale, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let st = *self.cfg.stage(s);
        let f = s.factor();
        let (w, h) = self.shape.at(f);
        let px = w * h;
        let coarser = if s == Scale::S8 { Scale::S16 } else { Scale::S8 };
        let norm = self.cfg.disp_norm(s);
        let (fl_id, fr_id, head) = if s == Scale::S8 { (F8L, F8R, "fnet.head8") } else { (F4L, F4R, "fnet.head4") };
        let u_name = if s == Scale::S8 { "ugrsm8" } else { "ugrsm4" };
        let feat = st.feat as usize;
        let fq = self.q(head)?;
        let in_q = self.q(&site(u_name, ".in"))?;
        {
            let [prev, pred] = arena.regions([gru_buf(coarser, G_DISP), gru_buf(s, G_PRED)])?;
            let pred = disps(pred)?;
            k::upsample_bilinear_disp(h / 2, w / 2, 2, 2, disps(prev)?, pred)?;
            obs.tensor(if s == Scale::S8 { "d8.pred" } else { "d4.pred" }, Probe::Disp(pred));
        }
        {
            let ([fl, pred, uin, uhid], scr) = arena.regions_s([fl_id, gru_buf(s, G_PRED), gru_buf(s, G_UIN), gru_buf(s, G_UHID)])?;
            let uin = i8s(uin);
            Requant::new(fq, in_q)?.copy(ch_ref(i8s(fl), px, 0, feat)?, ch(uin, px, 0, feat)?);
            DispQuant::new(norm, in_q)?.fill(disps(pred)?, ch(uin, px, feat, 1)?);
            self.conv(obs, &name(u_name, ".conv"), h, w, uin, i8s(uhid), scr)?;
        }
        {
            let ([uhid, u, off, pred, center, disp], scr) = arena.regions_s([
                gru_buf(s, G_UHID),
                gru_buf(s, G_U),
                gru_buf(s, G_OFF),
                gru_buf(s, G_PRED),
                gru_buf(s, G_CENTER),
                gru_buf(s, G_DISP),
            ])?;
            let (uhid, u, off) = (i8s(uhid), i8s(u), i8s(off));
            self.conv(obs, &name(u_name, ".unc"), h, w, uhid, u, scr)?;
            self.conv(obs, &name(u_name, ".off"), h, w, uhid, off, scr)?;
            k::apply_lut_in_place(self.lut(&name(u_name, ".unc"))?, u);
            k::apply_lut_in_place(self.lut(&name(u_name, ".off"))?, off);
            let (pred, center, disp) = (disps(pred)?, disps(center)?, disps(disp)?);
            let omax = self.omax[s.index()].to_bits() as i64;
            for i in 0..px {
                // U = (u + 128)/256, tanh = t/128: U·O_max·tanh in I16F16 = (u+128)·t·O_max_bits / 2^15.
                let v = (u[i] as i64 - SIGMOID_ZP as i64) * (off[i] as i64 - TANH_ZP as i64) * omax;
                let o = crate::quant::round_shr_i64(v, 15);
                center[i] = Disp::from_bits(crate::quant::sat_i32(pred[i].to_bits() as i64 + o));
                disp[i] = center[i];
            }
            obs.tensor(if s == Scale::S8 { "u8" } else { "u4" }, Probe::I8(u, SIGMOID));
            obs.tensor(if s == Scale::S8 { "d8.center" } else { "d4.center" }, Probe::Disp(center));
        }
        let cq = k::CorrQuant::new(fq, fq, self.q(&site(gru_prefix(s), ".geo"))?, feat / st.groups as usize).map_err(qerr)?;
        let [fl, fr, center, lv] = arena.regions([fl_id, fr_id, gru_buf(s, G_CENTER), gru_buf(s, G_LV)])?;
        let window = k::LocalWindow { radius: st.radius as usize, delta: self.delta[s.index()] };
        k::correlation_local(&cq, st.groups as usize, feat, h, w, window, i8s(fl), i8s(fr), disps(center)?, i8s(lv))?;
        Ok(())
    }

    fn gru(&self, arena: &mut Arena<'_>, s: Scale, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let st = *self.cfg.stage(s);
        let f = s.factor();
        let (w, h) = self.shape.at(f);
        let px = w * h;
        let (hd, m) = (st.hidden as usize, st.motion as usize);
        let geo = self.cfg.geo_channels(s);
        let norm = self.cfg.disp_norm(s);
        let p = gru_prefix(s);
        let (ctx_id, cnet) = match s {
            Scale::S16 => (CTX16, "cnet16"),
            Scale::S8 => (CTX8, "cnet8"),
            Scale::S4 => (CTX4, "cnet4"),
        };
        let vol_id = if s == Scale::S16 { VOL16 } else { gru_buf(s, G_LV) };
        let vol_k = if s == Scale::S16 { self.cfg.d16() } else { self.cfg.candidates(s) };
        let dw_id = gru_buf(s, G_DWTMP);
        let (hx_q, geo_q, ctx_q) = (self.q(&site(p, ".hx"))?, self.q(&site(p, ".geo"))?, self.q(cnet)?);
        let dn_hx = DispQuant::new(norm, hx_q)?;
        let dn_geo = DispQuant::new(norm, geo_q)?;
        // Element-wise parameters of the gates and the update.
        let (zpre_q, rpre_q, qpre_q) = (self.q(&site(p, ".zpre"))?, self.q(&site(p, ".rpre"))?, self.q(&site(p, ".qpre"))?);
        let add_z = k::AddParams::new(self.q(&site(p, ".convz"))?, ctx_q, zpre_q, -128, 127).map_err(qerr)?;
        let add_r = k::AddParams::new(self.q(&site(p, ".convr"))?, ctx_q, rpre_q, -128, 127).map_err(qerr)?;
        let add_q = k::AddParams::new(self.q(&site(p, ".convq"))?, ctx_q, qpre_q, -128, 127).map_err(qerr)?;
        let mul_rh = k::MulParams::new(SIGMOID, hx_q, hx_q, -128, 127).map_err(qerr)?;
        let (a_q, b_q) = (self.q(&site(p, ".upd_a"))?, self.q(&site(p, ".upd_b"))?);
        let mul_a = k::MulParams::new(SIGMOID, hx_q, a_q, -128, 127).map_err(qerr)?;
        let mul_b = k::MulParams::new(SIGMOID, TANH, b_q, -128, 127).map_err(qerr)?;
        let add_h = k::AddParams::new(a_q, b_q, hx_q, -128, 127).map_err(qerr)?;
        let (lut_z, lut_zinv, lut_r, lut_q) = (self.lut(&site(p, ".z"))?, self.lut(&site(p, ".zinv"))?, self.lut(&site(p, ".r"))?, self.lut(&site(p, ".q"))?);
        let head2 = self.q(&site(p, ".head2"))?;
        let dd_m = disp_dequant(head2)?;
        // h = h0 = tanh(c[0:h]) by LUT, requantised to hx.
        {
            let ([ctx, hx, band], scr) = arena.regions_s([ctx_id, gru_buf(s, G_HX), dw_id])?;
            let (hx, rq, lut_h0) = (i8s(hx), Requant::new(TANH, hx_q)?, self.lut(&name("h0.", cnet))?);
            self.ctx_part(obs, s, 0, true, i8s(ctx), i8s(band), scr, |_, y0, rows, v| {
                for_band(hd, y0, rows, w, px, v, |i, c| hx[i] = rq.apply(k::lookup(lut_h0, c)))
            })?;
        }
        for it in 1..=st.iters {
            if s != Scale::S16 {
                let [disp, pos, center] = arena.regions([gru_buf(s, G_DISP), gru_buf(s, G_POS), gru_buf(s, G_CENTER)])?;
                let (disp, pos, center) = (disps(disp)?, disps(pos)?, disps(center)?);
                let delta = self.delta[s.index()];
                let r = Disp::from_num(st.radius);
                for i in 0..px {
                    pos[i] = disp[i].saturating_sub(center[i]).checked_div(delta).unwrap_or(Disp::ZERO).saturating_add(r);
                }
            }
            {
                let [vol, pos, geodn, disp] = arena.regions([vol_id, gru_buf(s, G_POS), gru_buf(s, G_GEODN), gru_buf(s, G_DISP)])?;
                let (disp, pos, geodn) = (disps(disp)?, disps(pos)?, i8s(geodn));
                if s == Scale::S16 {
                    pos.copy_from_slice(disp);
                }
                k::volume_lookup(geo_q.zero_point, st.groups as usize, vol_k, h, w, st.lookup_radius as usize, i8s(vol), pos, ch(geodn, px, 0, geo)?)?;
                dn_geo.fill(disp, ch(geodn, px, geo, 1)?);
            }
            {
                let ([geodn, hx, disp], scr) = arena.regions_s([gru_buf(s, G_GEODN), gru_buf(s, G_HX), gru_buf(s, G_DISP)])?;
                let hx = i8s(hx);
                self.conv(obs, &name(p, ".enc"), h, w, i8s(geodn), ch(hx, px, hd, m)?, scr)?;
                dn_hx.fill(disps(disp)?, ch(hx, px, hd + m, 1)?);
            }
            if st.separable {
                // Row-band path: z keeps its pre-activation (both LUTs of the update read it),
                // r ⊙ h has its own map (hx keeps h), and convq's bands go straight into the
                // update, so neither q nor (1 − z) ⊙ h exists for the whole frame.
                {
                    let ([hx, zp, ctx, band], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_Z), ctx_id, dw_id])?;
                    let (zp, ctx, band) = (i8s(zp), i8s(ctx), i8s(band));
                    self.block(obs, &name(p, ".convz"), true, h, w, i8s(hx), band, zp, scr)?;
                    self.ctx_part(obs, s, 1, it == 1, ctx, band, scr, |_, y0, rows, v| for_band(hd, y0, rows, w, px, v, |i, cz| zp[i] = add_z.apply(zp[i], cz)))?;
                }
                {
                    let ([hx, rh, ctx, band], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_RH), ctx_id, dw_id])?;
                    let (hx, rh, ctx, band) = (i8s(hx), i8s(rh), i8s(ctx), i8s(band));
                    self.block(obs, &name(p, ".convr"), true, h, w, hx, band, rh, scr)?;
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
                    self.block_bands(obs, &name(p, ".convq"), h, w, &[&*i8s(rh), &*x_part], band, scr, |obs, scr, y0, rows, qv| {
                        let cq = self.ctx_rows(obs, s, 3, it == 1, ctx, cband, scr, y0, rows)?;
                        let len = rows * w;
                        for (j, (&qc, &c)) in qv.iter().zip(cq).enumerate() {
                            let i = j / len * px + y0 * w + j % len;
                            let q = k::lookup(lut_q, add_q.apply(qc, c));
                            let pre = zp[i];
                            h_part[i] = add_h.apply(mul_a.apply(k::lookup(lut_zinv, pre), h_part[i]), mul_b.apply(k::lookup(lut_z, pre), q));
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
                    self.block(obs, &name(p, ".convz"), st.separable, h, w, hx, dw, z, scr)?;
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
                    self.block(obs, &name(p, ".convr"), st.separable, h, w, hx, dw, q, scr)?;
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
                    self.block(obs, &name(p, ".convq"), st.separable, h, w, i8s(hx), dw, q, scr)?;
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
            {
                let ([hx, head, dd, disp, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_HEAD), gru_buf(s, G_DD), gru_buf(s, G_DISP), dw_id])?;
                let (head, dd, disp) = (i8s(head), i8s(dd), disps(disp)?);
                self.block(obs, &name(p, ".head1"), st.separable, h, w, ch_ref(i8s(hx), px, 0, hd)?, i8s(dw), head, scr)?;
                self.conv(obs, &name(p, ".head2"), h, w, head, dd, scr)?;
                for (d, &q) in disp.iter_mut().zip(dd.iter()) {
                    *d = d.saturating_add(Disp::from_bits(mbqm(q as i32 - head2.zero_point, dd_m)));
                }
                let mut n = Name::new();
                let _ = core::fmt::write(&mut n, format_args!("d{f}.iter{it}"));
                obs.tensor(&n, Probe::Disp(disp));
            }
        }
        Ok(())
    }

    fn mono_head(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let px = w * h;
        let (f4, f8) = (self.cfg.stages[2].feat as usize, self.cfg.stages[1].feat as usize);
        let mono_q = self.q("mono.in")?;
        let f8q = self.q("fnet.head8")?;
        {
            let [fl4, fl8, mi] = arena.regions([F4L, F8L, MONO_IN])?;
            let mi = i8s(mi);
            Requant::new(self.q("fnet.head4")?, mono_q)?.copy(ch_ref(i8s(fl4), px, 0, f4)?, ch(mi, px, 0, f4)?);
            let up = ch(mi, px, f4, f8)?;
            k::upsample_bilinear(f8q.zero_point, f8, h / 2, w / 2, 2, i8s(fl8), up)?;
            let rq = Requant::new(f8q, mono_q)?;
            for v in up.iter_mut() {
                *v = rq.apply(*v);
            }
        }
        {
            let ([mi, a, b, raw], scr) = arena.regions_s([MONO_IN, MONO_A, MONO_B, MONO_RAW])?;
            let (a, b) = (i8s(a), i8s(b));
            self.conv(obs, "mono.conv0", h, w, i8s(mi), a, scr)?;
            self.conv(obs, "mono.conv1", h, w, a, b, scr)?;
            self.conv(obs, "mono.conv2", h, w, b, a, scr)?;
            let raw = i8s(raw);
            self.conv(obs, "mono.out", h, w, a, raw, scr)?;
            obs.tensor("mono.raw", Probe::I8(raw, self.q("mono.out")?));
        }
        Ok(())
    }

    fn mono(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let mq = self.q("mono.out")?;
        // U < thr ⇔ (u + 128)/256 < thr ⇔ u < ceil(256·thr) − 128.
        let thr = 256.0 * self.cfg.conf_threshold as f64;
        let thr_i = (thr as i64 + if thr > (thr as i64) as f64 { 1 } else { 0 }) - 128;
        let u_threshold = thr_i.clamp(-128, 127) as i8;
        let fit = k::FitParams { min_pixels: 16, min_var: I32F32::saturating_from_num(1e-6 / (mq.scale as f64 * mq.scale as f64)) };
        let [raw, d4, u4, dm] = arena.regions([MONO_RAW, gru_buf(Scale::S4, G_DISP), gru_buf(Scale::S4, G_U), DISP_MONO])?;
        let raw = i8s(raw);
        let ss = k::fit_scale_shift(raw, mq.zero_point, disps(d4)?, i8s(u4), u_threshold, &fit)?;
        let dm = disps(dm)?;
        k::apply_scale_shift(raw, mq.zero_point, ss, dm)?;
        obs.tensor("mono.aligned", Probe::Disp(dm));
        Ok(())
    }

    fn mutual(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let px = w * h;
        let f4 = self.cfg.stages[2].feat as usize;
        let norm = self.cfg.disp_norm(Scale::S4);
        let fq = self.q("fnet.head4")?;
        let in_q = self.q("mutual.in")?;
        let sub = k::AddParams::new_sub(fq, fq, in_q, -128, 127).map_err(qerr)?;
        let dn = DispQuant::new(norm, in_q)?;
        let (sq, mq) = (self.q("mutual.stereo1")?, self.q("mutual.mono1")?);
        let (sm, mm) = (disp_dequant(sq)?, disp_dequant(mq)?);
        for t in 1..=self.cfg.mutual_iters {
            {
                let [fl, fr, ds, dm, inp] = arena.regions([F4L, F4R, gru_buf(Scale::S4, G_DISP), DISP_MONO, MUT_IN])?;
                let (fl, fr, ds, dm, inp) = (i8s(fl), i8s(fr), disps(ds)?, disps(dm)?, i8s(inp));
                k::warp_horizontal(fq.zero_point, f4, h, w, fr, ds, ch(inp, px, 0, f4)?)?;
                k::warp_horizontal(fq.zero_point, f4, h, w, fr, dm, ch(inp, px, f4, f4)?)?;
                for part in 0..2 {
                    for (o, &l) in ch(inp, px, part * f4, f4)?.iter_mut().zip(fl.iter()) {
                        *o = sub.apply(l, *o);
                    }
                }
                dn.fill(ds, ch(inp, px, 2 * f4, 1)?);
                dn.fill(dm, ch(inp, px, 2 * f4 + 1, 1)?);
            }
            {
                let ([inp, hid, out], scr) = arena.regions_s([MUT_IN, MUT_HID, MUT_OUT])?;
                let (inp, hid, out) = (i8s(inp), i8s(hid), i8s(out));
                self.conv(obs, "mutual.stereo0", h, w, inp, hid, scr)?;
                self.conv(obs, "mutual.stereo1", h, w, hid, ch(out, px, 0, 1)?, scr)?;
                self.conv(obs, "mutual.mono0", h, w, inp, hid, scr)?;
                self.conv(obs, "mutual.mono1", h, w, hid, ch(out, px, 1, 1)?, scr)?;
            }
            let [out, ds, dm] = arena.regions([MUT_OUT, gru_buf(Scale::S4, G_DISP), DISP_MONO])?;
            let (out, ds, dm) = (i8s(out), disps(ds)?, disps(dm)?);
            for i in 0..px {
                ds[i] = ds[i].saturating_add(Disp::from_bits(mbqm(out[i] as i32 - sq.zero_point, sm)));
                dm[i] = dm[i].saturating_add(Disp::from_bits(mbqm(out[px + i] as i32 - mq.zero_point, mm)));
            }
            let mut n = Name::new();
            let _ = core::fmt::write(&mut n, format_args!("mutual.stereo{t}"));
            obs.tensor(&n, Probe::Disp(ds));
            let mut n = Name::new();
            let _ = core::fmt::write(&mut n, format_args!("mutual.mono{t}"));
            obs.tensor(&n, Probe::Disp(dm));
        }
        Ok(())
    }

    fn dem(&self, arena: &mut Arena<'_>, disparity: &mut [Disp], uncertainty: &mut [u8], obs: &mut dyn Observer) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let px = w * h;
        let f4 = self.cfg.stages[2].feat as usize;
        let norm = self.cfg.disp_norm(Scale::S4);
        let in_q = self.q("dem.in")?;
        {
            let ([fl, ds, inp, hid, slant], scr) = arena.regions_s([F4L, gru_buf(Scale::S4, G_DISP), DEM_IN, DEM_HID, SLANT])?;
            let (inp, hid, slant) = (i8s(inp), i8s(hid), i8s(slant));
            Requant::new(self.q("fnet.head4")?, in_q)?.copy(ch_ref(i8s(fl), px, 0, f4)?, ch(inp, px, 0, f4)?);
            DispQuant::new(norm, in_q)?.fill(disps(ds)?, ch(inp, px, f4, 1)?);
            self.conv(obs, "dem.conv0", h, w, inp, hid, scr)?;
            self.conv(obs, "dem.slant", h, w, hid, slant, scr)?;
        }
        let sq = self.q("dem.slant")?;
        let [slant, sd, ds, u4] = arena.regions([SLANT, SLANT_D, gru_buf(Scale::S4, G_DISP), gru_buf(Scale::S4, G_U)])?;
        let sd = disps(sd)?;
        k::dequantize_to_disp(sq.zero_point, disp_dequant(sq)?, i8s(slant), sd)?;
        obs.tensor("dem.slant", Probe::Disp(sd));
        let (sx, sy) = sd.split_at(px);
        k::dem_expand(h, w, disps(ds)?, sx, sy, disparity)?;
        obs.tensor("disp.full", Probe::Disp(disparity));
        // U_full = up4(U4) at the sigmoid parameters; u8 output = q + 128 = U·256.
        let out: &mut [i8] = bytemuck::cast_slice_mut(uncertainty);
        k::upsample_bilinear(SIGMOID_ZP, 1, h, w, 4, i8s(u4), out)?;
        for v in uncertainty.iter_mut() {
            *v = v.wrapping_add(128);
        }
        Ok(())
    }
}
