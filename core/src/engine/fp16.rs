//! The fp16 executor: f16 activations in the arena, f32 accumulation (one rounding per
//! output), disparities and sampling positions in f32 (f16 cannot hold 1/16 px above
//! 128 px). Schedule and buffers are those of [`super::plan`].

use half::f16;

use super::arena::Arena;
use super::band::band_len;
use super::blocks::{ch, ch_ref, for_band, gather_rows, head, head_mut, up2_source_rows, Blocks, DispElem, Numeric};
use super::plan::*;
use super::sites::{gru_sites, layer_key, layer_sites, ugrsm_in, LayerTensor, SiteId};
use super::{check_config, check_frame, EngineError, GruScale, NoObserver, Observer, Probe, Steps};
use crate::config::{Config, FrameShape, Scale};
use crate::kernels::fp16 as k;
use crate::kernels::{Conv2dShape, Conv3dShape, Disp};
use crate::network::{for_each_layer, LayerId, LayerSpec};

/// Where the fp16 engine reads its weights: OIHW f16 weights and f32 biases per layer of
/// the table (the firmware blob implements it; so can a host test).
pub trait Fp16Weights {
    fn layer(&self, name: &str) -> Option<(&[f16], &[f32])>;
}

fn f16s(r: &mut [u8]) -> Result<&mut [f16], EngineError> {
    bytemuck::try_cast_slice_mut(r).map_err(|_| EngineError::Misaligned { what: "f16 region" })
}

fn f32s(r: &mut [u8]) -> Result<&mut [f32], EngineError> {
    bytemuck::try_cast_slice_mut(r).map_err(|_| EngineError::Misaligned { what: "f32 region" })
}

/// Reports a tensor to an observer that asked for every site (calibration).
fn report(obs: &mut dyn Observer, site: SiteId, data: &[f16]) {
    if obs.wants_tensors() {
        obs.tensor(site.name(), Probe::F16(data));
    }
}

/// Reports values computed on the fly (never stored in f16), in chunks, for calibration.
fn report_with(obs: &mut dyn Observer, site: SiteId, n: usize, f: impl Fn(usize) -> f32) {
    if !obs.wants_tensors() {
        return;
    }
    let mut buf = [0f32; 256];
    let mut i = 0;
    while i < n {
        let m = (n - i).min(buf.len());
        for (j, b) in buf[..m].iter_mut().enumerate() {
            *b = f(i + j);
        }
        obs.tensor(site.name(), Probe::F32(&buf[..m]));
        i += m;
    }
}

fn sigmoid(v: f32) -> f32 {
    k::sigmoid_f32(v)
}

/// Weights finite in f16 and biases finite and within f16's range: anything else overflows
/// the f16 activations (and a NaN would reach the fixed-point output conversion).
fn finite_f16(w: &[f16], b: &[f32]) -> bool {
    w.iter().all(|v| v.is_finite()) && b.iter().all(|v| v.is_finite() && v.abs() <= f16::MAX.to_f32())
}

/// One conv of the layer table with its weights, resolved and validated at creation.
#[derive(Clone, Copy)]
struct FConv<'m> {
    spec: LayerSpec,
    weights: &'m [f16],
    bias: &'m [f32],
}

/// The immutable half of the engine: model, config and frame shape.
struct Ops<'m, W: Fp16Weights> {
    /// The config's convs, indexed by [`LayerId::index`] (`None`: not in this config).
    convs: [Option<FConv<'m>>; LayerId::COUNT],
    _weights: core::marker::PhantomData<&'m W>,
    cfg: Config,
    shape: FrameShape,
    macs: super::MacCount,
}

pub struct Fp16Engine<'m, 'a, W: Fp16Weights> {
    ops: Ops<'m, W>,
    arena: Arena<'a>,
}

impl<'m, 'a, W: Fp16Weights> Fp16Engine<'m, 'a, W> {
    /// Validates the config, the frame size (padded, multiples of 16), every layer's tensors
    /// and the arena size; nothing can fail for lack of memory afterwards.
    pub fn new(weights: &'m W, cfg: Config, width: usize, height: usize, arena: &'a mut [u8]) -> Result<Self, EngineError> {
        Self::with_band_rows(weights, cfg, width, height, None, arena)
    }

    /// [`Fp16Engine::new`] with the ConvGRU stages in bands of `band_rows` rows of the 1/4
    /// map (`None`: the plan's choice; `Some(usize::MAX)`: the whole-frame schedule).
    pub fn with_band_rows(weights: &'m W, cfg: Config, width: usize, height: usize, band_rows: Option<usize>, arena: &'a mut [u8]) -> Result<Self, EngineError> {
        check_config(&cfg)?;
        let shape = check_frame(width, height)?;
        let mut bad: Option<&'static str> = None;
        let mut convs = [None; LayerId::COUNT];
        for_each_layer(&cfg, |l| {
            if bad.is_some() {
                return;
            }
            match (weights.layer(l.name), convs.get_mut(l.id.index())) {
                (Some((w, b)), Some(slot)) if w.len() == l.weight_len() && b.len() == l.c_out && finite_f16(w, b) => {
                    *slot = Some(FConv { spec: *l, weights: w, bias: b });
                }
                _ => bad = Some(l.name),
            }
        });
        if let Some(layer) = bad {
            return Err(EngineError::ModelTensor { layer });
        }
        let rows = band_rows.unwrap_or(default_band_rows(&cfg, width, height));
        let plan = plan_banded(&cfg, width, height, Precision::Fp16, rows);
        if plan.overflowed() {
            return Err(EngineError::PlanOverflow { width, height });
        }
        let arena = Arena::new(arena, plan)?;
        Ok(Fp16Engine { ops: Ops { convs, _weights: core::marker::PhantomData, cfg, shape, macs: Default::default() }, arena })
    }

    pub fn plan(&self) -> &Plan {
        self.arena.plan()
    }

    /// Conv MACs of the last frame, per module ([`crate::network::Module::ALL`] order).
    pub fn conv_macs(&self) -> [u64; 11] {
        self.ops.macs.get()
    }

    /// Runs one frame. `left` / `right`: HWC u8 with `c_in` channels at the engine's size;
    /// `disparity` (full resolution, Q16.16 px) and `uncertainty` (`U·256`, saturated).
    pub fn run(&mut self, left: &[u8], right: &[u8], disparity: &mut [Disp], uncertainty: &mut [u8]) -> Result<(), EngineError> {
        self.run_observed(left, right, disparity, uncertainty, &mut NoObserver)
    }

    pub fn run_observed(&mut self, left: &[u8], right: &[u8], disparity: &mut [Disp], uncertainty: &mut [u8], obs: &mut dyn Observer) -> Result<(), EngineError> {
        super::run_frame(&self.ops, &mut self.arena, left, right, disparity, uncertainty, obs)
    }

}

impl<'m, W: Fp16Weights> Ops<'m, W> {
    /// The prepared conv of a layer of the table.
    fn spec_w(&self, layer: LayerId) -> Result<(LayerSpec, &'m [f16], &'m [f32]), EngineError> {
        let c = self.convs.get(layer.index()).and_then(Option::as_ref).ok_or(EngineError::UnknownLayer)?;
        Ok((c.spec, c.weights, c.bias))
    }

}

impl<'m, W: Fp16Weights> Numeric for Ops<'m, W> {
    type E = f16;

    fn frame(&self) -> (&Config, &FrameShape) {
        (&self.cfg, &self.shape)
    }

    fn spec(&self, layer: LayerId) -> Result<LayerSpec, EngineError> {
        Ok(self.spec_w(layer)?.0)
    }

    /// Each output channel is its own weights and bias (f32 accumulation, one rounding to
    /// f16 per output); no scratch.
    fn conv_range(&self, layer: LayerId, range: Option<(usize, usize)>, h: usize, w: usize, input: &[f16], output: &mut [f16], _scratch: &mut [i8]) -> Result<usize, EngineError> {
        let (l, wt, b) = self.spec_w(layer)?;
        let (o0, n) = range.unwrap_or((0, l.c_out));
        let fan = l.weight_len() / l.c_out;
        if o0 + n > l.c_out || (n != l.c_out && l.groups != 1) || wt.len() < (o0 + n) * fan || b.len() < o0 + n {
            return Err(EngineError::Channels { from: o0, n, available: l.c_out });
        }
        let (wt, b) = (&wt[o0 * fan..(o0 + n) * fan], &b[o0..o0 + n]);
        let shape = Conv2dShape { c_in: l.c_in, h, w, c_out: n, kernel: l.kernel, stride: l.stride, groups: l.groups };
        let n_in = shape.input_len();
        let n_out = shape.output_len();
        let inp = head(input, n_in, l.name)?;
        let out = head_mut(output, n_out, l.name)?;
        k::conv2d(&shape, inp, wt, b, l.act, out).map_err(|e| EngineError::Layer { layer: l.name, error: e })?;
        self.macs.add(l.module, (n_out * fan) as u64);
        Ok(n_out)
    }

    fn macs(&self) -> &super::MacCount {
        &self.macs
    }


    fn report_conv(&self, obs: &mut dyn Observer, layer: LayerId, out: &[f16]) -> Result<(), EngineError> {
        report(obs, layer_sites(layer).1, out);
        Ok(())
    }

    /// x = (p − 128) / 128, HWC → CHW.
    fn load_input(&self, image: &[u8], c_in: usize, px: usize, dst: &mut [f16]) {
        for c in 0..c_in {
            for i in 0..px {
                dst[c * px + i] = f16::from_f32((image[i * c_in + c] as f32 - 128.0) / 128.0);
            }
        }
    }

    type D = f32;

    fn probe_act(&self, obs: &mut dyn Observer, name: &str, _layer: LayerId, data: &[f16]) -> Result<(), EngineError> {
        obs.tensor(name, Probe::F16(data));
        Ok(())
    }

    fn mono_input(&self, obs: &mut dyn Observer, y0: usize, rows: usize, f4: &[f16], f8: &[f16], mi: &mut [f16], tmp: &mut [f16]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let (px, len) = (w * h, rows * w);
        let (c4, c8) = (self.cfg.stages[2].feat as usize, self.cfg.stages[1].feat as usize);
        gather_rows(ch_ref(f4, px, 0, c4)?, c4, px, y0 * w, len, ch(mi, len, 0, c4)?);
        let (w8, h8) = (w / 2, h / 2);
        let (p0, p1) = up2_source_rows(y0, rows, h);
        let n8 = p1 - p0;
        let (sub, up) = head_mut(tmp, c8 * n8 * (w8 + 2 * w), "mono input rows")?.split_at_mut(c8 * n8 * w8);
        gather_rows(head(f8, c8 * h8 * w8, "F8")?, c8, h8 * w8, p0 * w8, n8 * w8, sub);
        k::upsample_bilinear(c8, n8, w8, 2, sub, &mut up[..c8 * 2 * n8 * w])?;
        gather_rows(up, c8, 2 * n8 * w, (y0 - 2 * p0) * w, len, ch(mi, len, c4, c8)?);
        report(obs, SiteId::MonoIn, head(mi, (c4 + c8) * len, "mono input")?);
        Ok(())
    }

    fn mutual_input(&self, obs: &mut dyn Observer, fl: &[f16], fr: &[f16], ds: &[f32], dm: &[f32], inp: &mut [f16]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let (px, f4, norm) = (w * h, self.cfg.stages[2].feat as usize, self.cfg.disp_norm(Scale::S4));
        k::warp_horizontal(f4, h, w, fr, ds, ch(inp, px, 0, f4)?)?;
        k::warp_horizontal(f4, h, w, fr, dm, ch(inp, px, f4, f4)?)?;
        for part in 0..2 {
            for (o, l) in ch(inp, px, part * f4, f4)?.iter_mut().zip(fl.iter()) {
                *o = f16::from_f32(l.to_f32() - o.to_f32());
            }
        }
        for (k, d) in [(2 * f4, ds), (2 * f4 + 1, dm)] {
            for (o, d) in ch(inp, px, k, 1)?.iter_mut().zip(d.iter()) {
                *o = f16::from_f32(d / norm);
            }
        }
        report(obs, SiteId::MutualIn, ch_ref(inp, px, 0, 2 * f4 + 2)?);
        Ok(())
    }

    fn mutual_update(&self, out: &[f16], ds: &mut [f32], dm: &mut [f32]) -> Result<(), EngineError> {
        let (stereo, mono) = out.split_at(ds.len().min(out.len()));
        for (d, q) in ds.iter_mut().zip(stereo) {
            *d += q.to_f32();
        }
        for (d, q) in dm.iter_mut().zip(mono) {
            *d += q.to_f32();
        }
        Ok(())
    }

    fn mono_fit(&self, raw: &[f16], d4: &[f32], u4: &[f16], dm: &mut [f32], tmp: &mut [u8]) -> Result<(), EngineError> {
        let px = raw.len();
        // The fit takes f32 views: widen M and U into the (not yet used) mutual input.
        let tmp = f32s(tmp)?;
        let (mf, uf) = tmp.split_at_mut(px);
        for i in 0..px {
            mf[i] = raw[i].to_f32();
            uf[i] = u4[i].to_f32();
        }
        let ss = k::fit_scale_shift(mf, d4, &uf[..px], self.cfg.conf_threshold)?;
        Ok(k::apply_scale_shift(mf, ss, dm)?)
    }

    fn dem_input(&self, obs: &mut dyn Observer, fl: &[f16], ds: &[f32], inp: &mut [f16]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let (px, f4, norm) = (w * h, self.cfg.stages[2].feat as usize, self.cfg.disp_norm(Scale::S4));
        ch(inp, px, 0, f4)?.copy_from_slice(ch_ref(fl, px, 0, f4)?);
        for (o, d) in ch(inp, px, f4, 1)?.iter_mut().zip(ds.iter()) {
            *o = f16::from_f32(d / norm);
        }
        report(obs, SiteId::DemIn, ch_ref(inp, px, 0, f4 + 1)?);
        Ok(())
    }

    fn dem_output(&self, obs: &mut dyn Observer, slant: &[f16], sd: &mut [f32], ds: &[f32], u4: &[f16], disparity: &mut [Disp], uncertainty: &mut [u8]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(4);
        let px = w * h;
        obs.tensor("dem.slant", Probe::F16(slant));
        for i in 0..2 * px {
            sd[i] = slant[i].to_f32();
        }
        let (sx, sy) = sd.split_at(px);
        // Expand into the caller's output, reusing its memory: f32 values first, then Q16.16.
        let out_f32: &mut [f32] = bytemuck::try_cast_slice_mut(disparity).map_err(|_| EngineError::Misaligned { what: "disparity output" })?;
        k::dem_expand(h, w, ds, sx, sy, out_f32)?;
        obs.tensor("disp.full", Probe::F32(out_f32));
        // `saturating_from_num` panics on NaN: refuse the frame instead (±inf saturates).
        if out_f32.iter().any(|v| v.is_nan()) {
            return Err(EngineError::NonFinite { tensor: "disp.full" });
        }
        for v in disparity.iter_mut() {
            let f: f32 = bytemuck::cast(*v);
            *v = Disp::saturating_from_num(f);
        }
        // U_full = up4(U4), stored as U·256 saturated to 255.
        let (w1, h1) = self.shape.at(1);
        for y in 0..h1 {
            for x in 0..w1 {
                let u = bilinear_up_at(u4, w, h, 4, x, y);
                let v = u * 256.0 + 0.5;
                uncertainty[y * w1 + x] = if v >= 255.0 { 255 } else if v <= 0.0 { 0 } else { v as u8 };
            }
        }
        Ok(())
    }

    fn full_volume(&self, obs: &mut dyn Observer, l: &[f16], r: &[f16], v: &mut [f16]) -> Result<(), EngineError> {
        let st = self.cfg.stage(Scale::S16);
        let (w, h) = self.shape.at(16);
        k::correlation_full(st.groups as usize, st.feat as usize, h, w, self.cfg.d16(), l, r, v)?;
        report(obs, SiteId::Gru16Geo, v);
        Ok(())
    }

    fn conv3d(&self, layer: LayerId, input: &[f16], out: &mut [f16]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(16);
        let (l, wt, b) = self.spec_w(layer)?;
        let shape = Conv3dShape { c_in: l.c_in, d: self.cfg.d16(), h, w, c_out: l.c_out, kernel: l.kernel };
        let n = shape.output_len();
        k::conv3d(&shape, head(input, shape.input_len(), l.name)?, wt, b, l.act, head_mut(out, n, l.name)?)
            .map_err(|e| EngineError::Layer { layer: l.name, error: e })?;
        self.macs.add(l.module, (n * l.weight_len() / l.c_out) as u64);
        Ok(())
    }

    fn softmax(&self, logits: &[f16], d: &mut [f32]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(16);
        Ok(k::softmax_regression(self.cfg.d16(), h, w, logits, d)?)
    }

    fn ugrsm_input(&self, obs: &mut dyn Observer, s: Scale, fl: &[f16], pred: &[f32], uin: &mut [f16]) -> Result<(), EngineError> {
        let (w, h) = self.shape.at(s.factor());
        let (px, feat, norm) = (w * h, self.cfg.stage(s).feat as usize, self.cfg.disp_norm(s));
        ch(uin, px, 0, feat)?.copy_from_slice(ch_ref(fl, px, 0, feat)?);
        for (o, d) in ch(uin, px, feat, 1)?.iter_mut().zip(pred.iter()) {
            *o = f16::from_f32(d / norm);
        }
        report(obs, ugrsm_in(s), uin);
        Ok(())
    }

    fn ugrsm_centre(&self, obs: &mut dyn Observer, s: Scale, u: &mut [f16], off: &mut [f16], pred: &[f32], center: &mut [f32], disp: &mut [f32]) -> Result<(), EngineError> {
        let st = self.cfg.stage(s);
        for i in 0..u.len().min(off.len()).min(pred.len()).min(center.len()).min(disp.len()) {
            let uu = f16::from_f32(sigmoid(u[i].to_f32()));
            u[i] = uu;
            let o = st.offset_max * k::tanh_f32(off[i].to_f32());
            center[i] = pred[i] + uu.to_f32() * o;
            disp[i] = center[i];
        }
        let (un, cn) = if s == Scale::S8 { ("u8", "d8.center") } else { ("u4", "d4.center") };
        obs.tensor(un, Probe::F16(u));
        obs.tensor(cn, Probe::F32(center));
        Ok(())
    }

    fn local_volume(&self, obs: &mut dyn Observer, s: Scale, rows: usize, keep: Option<(usize, usize)>, fl: &[f16], fr: &[f16], center: &[f32], lv: &mut [f16]) -> Result<(), EngineError> {
        let st = self.cfg.stage(s);
        let (w, _) = self.shape.at(s.factor());
        k::correlation_local(st.groups as usize, st.feat as usize, rows, w, st.radius as usize, st.delta, fl, fr, center, lv)?;
        if let Some((from, n)) = keep {
            report_rows(obs, gru_sites(s).geo, lv, rows * w, from * w, n * w);
        }
        Ok(())
    }
}

/// The whole-frame CHW index of element `j` of a packed band (`len` values per channel,
/// starting at offset `at` of each `px`-pixel plane).
fn band_index(j: usize, len: usize, px: usize, at: usize) -> usize {
    j / len * px + at + j % len
}

/// Reports `n` values from offset `from` of each `len`-value plane of `data` (a row window
/// of a packed band), plane by plane.
fn report_rows(obs: &mut dyn Observer, site: SiteId, data: &[f16], len: usize, from: usize, n: usize) {
    if !obs.wants_tensors() || len == 0 {
        return;
    }
    if from == 0 && n == len {
        obs.tensor(site.name(), Probe::F16(data));
        return;
    }
    for plane in data.chunks(len) {
        obs.tensor(site.name(), Probe::F16(&plane[from..from + n]));
    }
}

/// f32 disparities (f16 cannot hold 1/16 px above 128 px).
impl DispElem for f32 {
    fn probe(d: &[f32]) -> Probe<'_> {
        Probe::F32(d)
    }
    fn upsample2(h: usize, w: usize, prev: &[f32], pred: &mut [f32]) -> Result<(), EngineError> {
        Ok(k::upsample_bilinear_disp(h / 2, w / 2, 2, 2.0, prev, pred)?)
    }
}

impl<'m, W: Fp16Weights> Steps for Ops<'m, W> {
    fn gru_h0(&self, obs: &mut dyn Observer, s: Scale, ctx: &[f16], band: &mut [f16], _scratch: &mut [i8], hx: &mut [f16]) -> Result<(), EngineError> {
        // h = h0 = tanh(c[0:h]).
        let (w, h) = self.shape.at(s.factor());
        let (px, hd) = (w * h, self.cfg.stage(s).hidden as usize);
        self.ctx_part(obs, s, 0, true, ctx, band, &mut [], |_, y0, rows, v| {
            for_band(hd, y0, rows, w, px, v, |i, c| hx[i] = f16::from_f32(k::tanh_f32(c.to_f32())))
        })?;
        report(obs, gru_sites(s).hx, ch_ref(hx, px, 0, hd)?);
        Ok(())
    }

    fn lookup_positions(&self, s: Scale, disp: &[f32], center: &[f32], pos: &mut [f32]) {
        let st = self.cfg.stage(s);
        for ((p, &d), &c) in pos.iter_mut().zip(disp).zip(center) {
            *p = (d - c) / st.delta + st.radius as f32;
        }
    }

    fn geometry(&self, obs: &mut dyn Observer, s: Scale, rows: usize, keep: (usize, usize), vol: &[f16], pos: &[f32], disp: &[f32], geodn: &mut [f16]) -> Result<(), EngineError> {
        let st = self.cfg.stage(s);
        let (w, _) = self.shape.at(s.factor());
        let (px, geo, norm, g) = (w * rows, self.cfg.geo_channels(s), self.cfg.disp_norm(s), gru_sites(s));
        let vol_k = if s == Scale::S16 { self.cfg.d16() } else { self.cfg.candidates(s) };
        k::volume_lookup(st.groups as usize, vol_k, rows, w, st.lookup_radius as usize, vol, pos, ch(geodn, px, 0, geo)?)?;
        for (o, d) in ch(geodn, px, geo, 1)?.iter_mut().zip(disp.iter()) {
            *o = f16::from_f32(d / norm);
        }
        let dn = &ch_ref(geodn, px, geo, 1)?[keep.0 * w..(keep.0 + keep.1) * w];
        report(obs, g.geo, dn);
        report(obs, g.hx, dn);
        Ok(())
    }

    fn dn_hx(&self, _s: Scale, _disp: &[f32], geo_dn: &[f16], hx_dn: &mut [f16]) -> Result<(), EngineError> {
        hx_dn.copy_from_slice(head(geo_dn, hx_dn.len(), "disparity channel")?);
        Ok(())
    }

    fn band_z(&self, obs: &mut dyn Observer, s: Scale, zc: &mut [f16], cz: &[f16]) {
        report_with(obs, gru_sites(s).zpre, zc.len(), |j| zc[j].to_f32() + cz[j].to_f32());
        for (z, c) in zc.iter_mut().zip(cz) {
            *z = f16::from_f32(sigmoid(z.to_f32() + c.to_f32()));
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn band_rh(&self, obs: &mut dyn Observer, s: Scale, len: usize, keep: (usize, usize), rc: &mut [f16], cr: &[f16], h: &[f16], h_plane: usize, h_at: usize) {
        let p = gru_sites(s);
        let (from, n) = keep;
        let at = |j: usize| j / n * len + from + j % n;
        let c = rc.len() / len.max(1);
        report_with(obs, p.rpre, c * n, |j| rc[at(j)].to_f32() + cr[at(j)].to_f32());
        if len > 0 {
            // One channel row at a time: no per-element division to find h's channel.
            for (ch, (rrow, crow)) in rc.chunks_exact_mut(len).zip(cr.chunks_exact(len)).enumerate() {
                let hrow = &h[ch * h_plane + h_at..][..len];
                for ((r, cr), hv) in rrow.iter_mut().zip(crow).zip(hrow) {
                    *r = f16::from_f32(sigmoid(r.to_f32() + cr.to_f32()) * hv.to_f32());
                }
            }
        }
        report_with(obs, p.hx, c * n, |j| rc[at(j)].to_f32());
    }

    #[allow(clippy::too_many_arguments)]
    fn band_update(&self, obs: &mut dyn Observer, s: Scale, qc: &[f16], cq: &[f16], z: &[f16], h: &[f16], h_plane: usize, h_at: usize, out: &mut [f16]) {
        let p = gru_sites(s);
        let (len, n) = (out.len() / (self.cfg.stage(s).hidden as usize).max(1), out.len());
        let hv = |j: usize| h[j / len * h_plane + h_at + j % len].to_f32();
        let q = |j: usize| f16::from_f32(k::tanh_f32(qc[j].to_f32() + cq[j].to_f32())).to_f32();
        report_with(obs, p.qpre, n, |j| qc[j].to_f32() + cq[j].to_f32());
        report_with(obs, p.upd_a, n, |j| (1.0 - z[j].to_f32()) * hv(j));
        report_with(obs, p.upd_b, n, |j| z[j].to_f32() * q(j));
        if len > 0 {
            // One channel row at a time (no per-element division), the same arithmetic as `q`.
            let rows = out.chunks_exact_mut(len).zip(qc.chunks_exact(len)).zip(cq.chunks_exact(len)).zip(z.chunks_exact(len));
            for (ch, (((orow, qrow), crow), zrow)) in rows.enumerate() {
                let hrow = &h[ch * h_plane + h_at..][..len];
                for ((((o, qv), cv), zv), hv) in orow.iter_mut().zip(qrow).zip(crow).zip(zrow).zip(hrow) {
                    let qf = f16::from_f32(k::tanh_f32(qv.to_f32() + cv.to_f32())).to_f32();
                    let (zf, hf) = (zv.to_f32(), hv.to_f32());
                    *o = f16::from_f32(hf + zf * (qf - hf));
                }
            }
        }
        report(obs, p.hx, out);
    }

    /// +2 … +5: the gates and the update (the 1/4-scale row-band path when separable).
    fn gru_gates(&self, arena: &mut Arena<'_>, g: &GruScale, it: usize, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let GruScale { s, st, w, h, px, hd, m, layers: l, ctx_id, dw_id } = *g;
        let sites = gru_sites(s);
        // +2 z = σ(convz(hx) + cz), the conv output turned into z in place.
        {
            let [hx, z, ctx, dw] = arena.regions([gru_buf(s, G_HX), gru_buf(s, G_Z), ctx_id, dw_id])?;
            let (z, ctx) = (f16s(z)?, f16s(ctx)?);
            let dwb = f16s(dw)?;
            self.block(obs, l.convz, st.separable, h, w, f16s(hx)?, dwb, z, &mut [])?;
            self.ctx_part(obs, s, 1, it == 1, ctx, dwb, &mut [], |obs, y0, rows, v| {
                report_with(obs, sites.zpre, hd * rows * w, |j| z[band_index(j, rows * w, px, y0 * w)].to_f32() + v[j].to_f32());
                for_band(hd, y0, rows, w, px, v, |i, cz| z[i] = f16::from_f32(sigmoid(z[i].to_f32() + cz.to_f32())))
            })?;
        }
        if st.separable {
            // Row-band path: r ⊙ h has its own map (hx keeps h) and convq's bands go
            // straight into the update, so neither q nor the old h is kept whole.
            {
                let [hx, rh, ctx, band] = arena.regions([gru_buf(s, G_HX), gru_buf(s, G_RH), ctx_id, dw_id])?;
                let (hx, rh, ctx, band) = (f16s(hx)?, f16s(rh)?, f16s(ctx)?, f16s(band)?);
                self.block(obs, l.convr, true, h, w, hx, band, rh, &mut [])?;
                self.ctx_part(obs, s, 2, it == 1, ctx, band, &mut [], |obs, y0, rows, v| {
                    report_with(obs, sites.rpre, hd * rows * w, |j| rh[band_index(j, rows * w, px, y0 * w)].to_f32() + v[j].to_f32());
                    for_band(hd, y0, rows, w, px, v, |i, cr| rh[i] = f16::from_f32(sigmoid(rh[i].to_f32() + cr.to_f32()) * hx[i].to_f32()))
                })?;
                report(obs, sites.hx, rh);
            }
            {
                let [hx, z, rh, ctx, band] = arena.regions([gru_buf(s, G_HX), gru_buf(s, G_Z), gru_buf(s, G_RH), ctx_id, dw_id])?;
                let (hx, z, ctx, band) = (f16s(hx)?, f16s(z)?, f16s(ctx)?, f16s(band)?);
                let (band, cband) = band.split_at_mut(band_len(hd + m + 1, hd, 3, w));
                // convq reads [r ⊙ h | m | Dn] while the update writes h: disjoint channels.
                let (h_part, x_part) = hx.split_at_mut(hd * px);
                self.block_bands(obs, l.convq, h, w, &[&*f16s(rh)?, &*x_part], band, &mut [], |obs, _, y0, rows, qv| {
                    let cq = self.ctx_rows(obs, s, 3, it == 1, ctx, cband, &mut [], y0, rows)?;
                    let (len, n) = (rows * w, qv.len());
                    let at = |j: usize| band_index(j, len, px, y0 * w);
                    let q = |j: usize| f16::from_f32(k::tanh_f32(qv[j].to_f32() + cq[j].to_f32())).to_f32();
                    report_with(obs, sites.qpre, n, |j| qv[j].to_f32() + cq[j].to_f32());
                    report_with(obs, sites.upd_a, n, |j| (1.0 - z[at(j)].to_f32()) * h_part[at(j)].to_f32());
                    report_with(obs, sites.upd_b, n, |j| z[at(j)].to_f32() * q(j));
                    for j in 0..n {
                        let i = at(j);
                        let (zf, hf) = (z[i].to_f32(), h_part[i].to_f32());
                        h_part[i] = f16::from_f32(hf + zf * (q(j) - hf));
                    }
                    Ok(())
                })?;
                report(obs, sites.hx, h_part);
            }
        } else {
            // +3 r = σ(convr(hx) + cr) (conv output in the q buffer, free until +4); the old h
            // moves to h_prev and hx becomes [r ⊙ h | m | Dn], the input of convq.
            {
                let [hx, q, hp, ctx, dw] = arena.regions([gru_buf(s, G_HX), gru_buf(s, G_Q), gru_buf(s, G_HPREV), ctx_id, dw_id])?;
                let (hx, q, hp, ctx) = (f16s(hx)?, f16s(q)?, f16s(hp)?, f16s(ctx)?);
                let dwb = f16s(dw)?;
                self.block(obs, l.convr, st.separable, h, w, hx, dwb, q, &mut [])?;
                self.ctx_part(obs, s, 2, it == 1, ctx, dwb, &mut [], |obs, y0, rows, v| {
                    report_with(obs, sites.rpre, hd * rows * w, |j| q[band_index(j, rows * w, px, y0 * w)].to_f32() + v[j].to_f32());
                    for_band(hd, y0, rows, w, px, v, |i, cr| {
                        let r = sigmoid(q[i].to_f32() + cr.to_f32());
                        hp[i] = hx[i];
                        hx[i] = f16::from_f32(r * hp[i].to_f32());
                    })
                })?;
                report(obs, sites.hx, ch_ref(hx, px, 0, hd)?);
            }
            // +4 q = tanh(convq([r ⊙ h | x]) + cq), in place.
            {
                let [hx, q, ctx, dw] = arena.regions([gru_buf(s, G_HX), gru_buf(s, G_Q), ctx_id, dw_id])?;
                let (q, ctx) = (f16s(q)?, f16s(ctx)?);
                let dwb = f16s(dw)?;
                self.block(obs, l.convq, st.separable, h, w, f16s(hx)?, dwb, q, &mut [])?;
                self.ctx_part(obs, s, 3, it == 1, ctx, dwb, &mut [], |obs, y0, rows, v| {
                    report_with(obs, sites.qpre, hd * rows * w, |j| q[band_index(j, rows * w, px, y0 * w)].to_f32() + v[j].to_f32());
                    for_band(hd, y0, rows, w, px, v, |i, cq| q[i] = f16::from_f32(k::tanh_f32(q[i].to_f32() + cq.to_f32())))
                })?;
            }
            // +5 h = (1 − z) h + z q, from the saved h into hx.
            {
                let [z, q, hp, hx] = arena.regions([gru_buf(s, G_Z), gru_buf(s, G_Q), gru_buf(s, G_HPREV), gru_buf(s, G_HX)])?;
                let (z, q, hp, hx) = (f16s(z)?, f16s(q)?, f16s(hp)?, f16s(hx)?);
                report_with(obs, sites.upd_a, hd * px, |i| (1.0 - z[i].to_f32()) * hp[i].to_f32());
                report_with(obs, sites.upd_b, hd * px, |i| z[i].to_f32() * q[i].to_f32());
                k::gru_update(z, q, hp)?;
                ch(hx, px, 0, hd)?.copy_from_slice(hp);
                report(obs, sites.hx, ch_ref(hx, px, 0, hd)?);
            }
        }
        Ok(())
    }

    fn head_update(&self, _s: Scale, dd: &[f16], disp: &mut [f32]) {
        for (d, dv) in disp.iter_mut().zip(dd.iter()) {
            *d += dv.to_f32();
        }
    }

}

/// One sample of `up_f` (align_corners = False) of an f16 map, without a full-size buffer.
fn bilinear_up_at(src: &[f16], w: usize, h: usize, f: usize, x: usize, y: usize) -> f32 {
    let axis = |o: usize, n: usize| -> (usize, usize, f32) {
        let s = (o as f32 + 0.5) / f as f32 - 0.5;
        let s = if s < 0.0 { 0.0 } else { s };
        let i0 = (s as usize).min(n - 1);
        let i1 = if i0 + 1 < n { i0 + 1 } else { i0 };
        (i0, i1, s - i0 as f32)
    };
    let (x0, x1, lx) = axis(x, w);
    let (y0, y1, ly) = axis(y, h);
    let g = |yy: usize, xx: usize| src[yy * w + xx].to_f32();
    let top = (1.0 - lx) * g(y0, x0) + lx * g(y0, x1);
    let bot = (1.0 - lx) * g(y1, x0) + lx * g(y1, x1);
    (1.0 - ly) * top + ly * bot
}

/// A firmware blob of precision fp16 serves its `L.w` (f16) and `L.b` (f32) tensors.
impl Fp16Weights for crate::blob::Blob<'_> {
    fn layer(&self, name: &str) -> Option<(&[f16], &[f32])> {
        let l = LayerId::from_name(name)?;
        let w = self.f16(&layer_key(l, LayerTensor::Weights)).ok()?;
        let b = self.f32(&layer_key(l, LayerTensor::Bias)).ok()?;
        Some((w, b))
    }
}
