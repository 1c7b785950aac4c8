//! The building blocks of both executors, written once over [`Numeric`] (an executor's
//! element type, its conv and its site reports, and the per-stage numerics the stages of
//! [`super::stages`] call): single convs, separable blocks in row bands, the parts of a
//! context. Each executor file (`int8.rs`, `fp16.rs`) keeps only its numerics.

use bytemuck::Pod;

use super::band::{band_len, bands, compact, gather, scatter};
pub(crate) use super::band::gather as gather_rows;
use super::{EngineError, Observer, Probe};
use crate::config::{Config, FrameShape, Scale};
use crate::network::{context_layers, BlockIds, LayerId, LayerSpec};

pub(crate) type Name = heapless::String<48>;

/// `{a}{n}{b}` (a stage output's name with its iteration).
pub(crate) fn numbered(a: &str, n: usize, b: &str) -> Name {
    let mut s = Name::new();
    let _ = core::fmt::write(&mut s, format_args!("{a}{n}{b}"));
    s
}

/// An arena region as elements of `E` (alignment checked, never assumed).
pub(crate) fn elems<E: Pod>(r: &mut [u8]) -> Result<&mut [E], EngineError> {
    bytemuck::try_cast_slice_mut(r).map_err(|_| EngineError::Misaligned { what: "arena region" })
}

/// Channels `[from, from + n)` of a CHW buffer with `px` pixels per channel.
pub(crate) fn ch<E>(buf: &mut [E], px: usize, from: usize, n: usize) -> Result<&mut [E], EngineError> {
    let len = buf.len();
    buf.get_mut(from * px..(from + n) * px).ok_or(EngineError::Channels { from, n, available: len / px.max(1) })
}

pub(crate) fn ch_ref<E>(buf: &[E], px: usize, from: usize, n: usize) -> Result<&[E], EngineError> {
    buf.get(from * px..(from + n) * px).ok_or(EngineError::Channels { from, n, available: buf.len() / px.max(1) })
}

/// The first `n` elements of a region (`what` names it in the error).
pub(crate) fn head<'b, E>(buf: &'b [E], n: usize, what: &'static str) -> Result<&'b [E], EngineError> {
    buf.get(..n).ok_or(EngineError::Region { what, needed: n, available: buf.len() })
}

pub(crate) fn head_mut<'b, E>(buf: &'b mut [E], n: usize, what: &'static str) -> Result<&'b mut [E], EngineError> {
    let len = buf.len();
    buf.get_mut(..n).ok_or(EngineError::Region { what, needed: n, available: len })
}

/// `f(i, v)` for every value `v` of a packed band `hd × rows × w` from
/// [`Blocks::ctx_part`], `i` its index in the whole-frame CHW map of `px` pixels per channel.
pub(crate) fn for_band<E: Copy>(hd: usize, y0: usize, rows: usize, w: usize, px: usize, vals: &[E], mut f: impl FnMut(usize, E)) {
    let len = rows * w;
    for c in 0..hd {
        for (j, &v) in vals[c * len..][..len].iter().enumerate() {
            f(c * px + y0 * w + j, v);
        }
    }
}

/// A disparity element: how it is reported and up-sampled.
pub(crate) trait DispElem: Pod {
    fn probe(d: &[Self]) -> Probe<'_>;
    /// §5 `D_pred = 2·up2(D_coarser)` for an `h × w` output.
    fn upsample2(h: usize, w: usize, prev: &[Self], pred: &mut [Self]) -> Result<(), EngineError>;
}

/// What an executor provides for the shared blocks.
pub(crate) trait Numeric {
    /// The activation element stored in the arena (`i8`, `f16`).
    type E: Pod;
    /// The config and the padded frame.
    fn frame(&self) -> (&Config, &FrameShape);
    fn cfg(&self) -> &Config {
        self.frame().0
    }
    fn shape(&self) -> &FrameShape {
        self.frame().1
    }
    fn spec(&self, layer: LayerId) -> Result<LayerSpec, EngineError>;
    /// The conv MACs of the current frame (each backend's conv adds to it).
    fn macs(&self) -> &super::MacCount;
    /// Conv `layer` on an `h × w` input, optionally for output channels `[o0, o0 + n)` only
    /// (groups 1); `scratch` is the arena's conv scratch (empty where unused). Returns the
    /// output length.
    #[allow(clippy::too_many_arguments)]
    fn conv_range(&self, layer: LayerId, range: Option<(usize, usize)>, h: usize, w: usize, input: &[Self::E], output: &mut [Self::E], scratch: &mut [i8]) -> Result<usize, EngineError>;
    /// Reports (part of) a conv's output at its site, for observers that want every site.
    fn report_conv(&self, obs: &mut dyn Observer, layer: LayerId, out: &[Self::E]) -> Result<(), EngineError>;
    /// The network input `x = (p − 128)/128`, HWC u8 → CHW, at the input site.
    fn load_input(&self, image: &[u8], c_in: usize, px: usize, dst: &mut [Self::E]);

    /// The disparity element (`Disp` I16F16, `f32`).
    type D: DispElem;
    /// Reports an activation stage output that sits at conv `layer`'s output site.
    fn probe_act(&self, obs: &mut dyn Observer, name: &str, layer: LayerId, data: &[Self::E]) -> Result<(), EngineError>;
    /// §6 rows `[y0, y0 + rows)` of the mono head's input `[F4 | up2(F8)]` (at the `mono.in`
    /// site), packed in `mi`; `tmp` ([`mono_input_tmp`] elements) holds the up-sampled F8 rows.
    #[allow(clippy::too_many_arguments)]
    fn mono_input(&self, obs: &mut dyn Observer, y0: usize, rows: usize, f4: &[Self::E], f8: &[Self::E], mi: &mut [Self::E], tmp: &mut [Self::E]) -> Result<(), EngineError>;
    /// §6 one mutual iteration's input `[F_L − warp(F_R, D_s) | F_L − warp(F_R, D_m) | D_s/n | D_m/n]`.
    #[allow(clippy::too_many_arguments)]
    fn mutual_input(&self, obs: &mut dyn Observer, fl: &[Self::E], fr: &[Self::E], ds: &[Self::D], dm: &[Self::D], inp: &mut [Self::E]) -> Result<(), EngineError>;
    /// §6 `D_s += out[0]`, `D_m += out[1]` (the two heads' residuals).
    fn mutual_update(&self, out: &[Self::E], ds: &mut [Self::D], dm: &mut [Self::D]) -> Result<(), EngineError>;
    /// §6 the least-squares alignment `dm = scale·M + shift` of the mono output against the
    /// 1/4 disparity over its confident pixels; `tmp` is free arena space (the mutual input).
    fn mono_fit(&self, raw: &[Self::E], d4: &[Self::D], u4: &[Self::E], dm: &mut [Self::D], tmp: &mut [u8]) -> Result<(), EngineError>;
    /// §7 the DEM input `[F4 | D4 / norm]`.
    fn dem_input(&self, obs: &mut dyn Observer, fl: &[Self::E], ds: &[Self::D], inp: &mut [Self::E]) -> Result<(), EngineError>;
    /// §7 slants to disparities (`sd`, 2 planes), the 4×4 expansion into `disparity` and the
    /// full-resolution uncertainty `U·256`; reports `dem.slant` and `disp.full`.
    #[allow(clippy::too_many_arguments)]
    fn dem_output(&self, obs: &mut dyn Observer, slant: &[Self::E], sd: &mut [Self::D], ds: &[Self::D], u4: &[Self::E], disparity: &mut [crate::kernels::Disp], uncertainty: &mut [u8]) -> Result<(), EngineError>;
    /// §3 the full 1/16 cost volume (groupwise correlation over `d16` disparities).
    fn full_volume(&self, obs: &mut dyn Observer, l: &[Self::E], r: &[Self::E], v: &mut [Self::E]) -> Result<(), EngineError>;
    /// §3 one 3D conv of the 1/16 regularisation over `[C, d16, h, w]`.
    fn conv3d(&self, layer: LayerId, input: &[Self::E], out: &mut [Self::E]) -> Result<(), EngineError>;
    /// §3 the soft-argmin of the logits: the initial 1/16 disparity.
    fn softmax(&self, logits: &[Self::E], d: &mut [Self::D]) -> Result<(), EngineError>;
    /// §5 the UGRSM input `[F_L | D_pred / norm]` of scale `s`.
    fn ugrsm_input(&self, obs: &mut dyn Observer, s: Scale, fl: &[Self::E], pred: &[Self::D], uin: &mut [Self::E]) -> Result<(), EngineError>;
    /// §5 `U = σ(u)`, `centre = D_pred + U·O_max·tanh(off)` (also the start disparity),
    /// from the two heads' raw outputs; reports `u<s>` and `d<s>.center`.
    #[allow(clippy::too_many_arguments)]
    fn ugrsm_centre(&self, obs: &mut dyn Observer, s: Scale, u: &mut [Self::E], off: &mut [Self::E], pred: &[Self::D], center: &mut [Self::D], disp: &mut [Self::D]) -> Result<(), EngineError>;
    /// §5 the local cost volume around `center` over `rows` rows (a whole map, or a band's);
    /// rows `keep = (first, n)` are reported at the volume's site (`None`: not reported).
    #[allow(clippy::too_many_arguments)]
    fn local_volume(&self, obs: &mut dyn Observer, s: Scale, rows: usize, keep: Option<(usize, usize)>, fl: &[Self::E], fr: &[Self::E], center: &[Self::D], lv: &mut [Self::E]) -> Result<(), EngineError>;
}

/// The shared blocks, for every [`Numeric`].
pub(crate) trait Blocks: Numeric {
    #[allow(clippy::too_many_arguments)]
    fn conv(&self, obs: &mut dyn Observer, layer: LayerId, h: usize, w: usize, input: &[Self::E], output: &mut [Self::E], scratch: &mut [i8]) -> Result<(), EngineError> {
        let n = self.conv_range(layer, None, h, w, input, output, scratch)?;
        self.report_conv(obs, layer, &output[..n])
    }

    /// A block: one full conv, or (separable) depthwise + pointwise in row bands through
    /// `band` (see [`super::band`]; sites are reported band by band).
    #[allow(clippy::too_many_arguments)]
    fn block(&self, obs: &mut dyn Observer, base: BlockIds, separable: bool, h: usize, w: usize, input: &[Self::E], band: &mut [Self::E], output: &mut [Self::E], scratch: &mut [i8]) -> Result<(), EngineError> {
        if !separable {
            return self.conv(obs, base.full, h, w, input, output, scratch);
        }
        let c = self.spec(base.dw)?.c_in;
        let px = h * w;
        let input = head(input, c * px, "separable block input")?;
        self.block_bands(obs, base, h, w, &[input], band, scratch, |_, _, y0, rows, v| {
            let co = v.len() / (rows * w);
            let out = head_mut(output, co * px, "separable block output")?;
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
        base: BlockIds,
        h: usize,
        w: usize,
        srcs: &[&[Self::E]],
        band: &mut [Self::E],
        scratch: &mut [i8],
        mut sink: impl FnMut(&mut dyn Observer, &mut [i8], usize, usize, &[Self::E]) -> Result<(), EngineError>,
    ) -> Result<(), EngineError> {
        let (dw, pw) = (base.dw, base.pw);
        let ld = self.spec(dw)?;
        let lp = self.spec(pw)?;
        let (c, co, px) = (ld.c_in, lp.c_out, h * w);
        let given = srcs.iter().map(|s| s.len()).sum::<usize>();
        if ld.stride != 1 || given != c * px || srcs.iter().any(|s| s.len() % px != 0) {
            return Err(EngineError::Region { what: ld.name, needed: c * px, available: given });
        }
        for b in bands(h, ld.kernel / 2) {
            let need = band_len(c, co, ld.kernel, w);
            let (bin, rest) = head_mut(band, need, "band buffer")?.split_at_mut(c * b.n * w);
            let (bdw, bout) = rest.split_at_mut(c * b.n * w);
            let mut at = 0;
            for src in srcs {
                let ck = src.len() / px;
                gather(src, ck, px, b.top * w, b.n * w, &mut bin[at..]);
                at += ck * b.n * w;
            }
            self.conv_range(dw, None, b.n, w, bin, bdw, scratch)?;
            compact(bdw, c, b.n * w, (b.y0 - b.top) * w, b.rows * w);
            let bdw = &bdw[..c * b.rows * w];
            self.report_conv(obs, dw, bdw)?;
            let n = self.conv_range(pw, None, b.rows, w, bdw, bout, scratch)?;
            self.report_conv(obs, pw, &bout[..n])?;
            sink(obs, scratch, b.y0, b.rows, &bout[..n])?;
        }
        Ok(())
    }

    /// Reports values `[from, from + n)` of each `len`-value channel of a packed band at
    /// conv `layer`'s site (the band's own rows; the others are its halo), channel by channel.
    #[allow(clippy::too_many_arguments)]
    fn report_rows(&self, obs: &mut dyn Observer, layer: LayerId, buf: &[Self::E], len: usize, from: usize, n: usize) -> Result<(), EngineError> {
        if !obs.wants_tensors() || len == 0 {
            return Ok(());
        }
        if from == 0 && n == len {
            return self.report_conv(obs, layer, buf);
        }
        for plane in buf.chunks(len) {
            self.report_conv(obs, layer, &plane[from..from + n])?;
        }
        Ok(())
    }

    /// A block on a packed band `c_in × n × w` (rows that are not the frame's own edges are
    /// a halo): the depthwise conv (or the full conv) over all `n` rows into `tmp`, then rows
    /// `[from, from + keep)` (exact: each sees every tap it has in the whole frame) packed
    /// into `out` as `c_out × keep × w` (a separable block's pointwise conv runs on those
    /// rows only). Rows `report = (first, rows)` of the kept ones are reported.
    #[allow(clippy::too_many_arguments)]
    fn block_sub(&self, obs: &mut dyn Observer, base: BlockIds, separable: bool, n: usize, w: usize, input: &[Self::E], tmp: &mut [Self::E], from: usize, keep: usize, out: &mut [Self::E], report: (usize, usize), scratch: &mut [i8]) -> Result<(), EngineError> {
        let (rf, rn) = (report.0 * w, report.1 * w);
        if separable {
            let (dw, pw) = (base.dw, base.pw);
            let c = self.spec(dw)?.c_in;
            let tmp = head_mut(tmp, c * n * w, "band conv buffer")?;
            self.conv_range(dw, None, n, w, input, tmp, scratch)?;
            compact(tmp, c, n * w, from * w, keep * w);
            let kept = &tmp[..c * keep * w];
            self.report_rows(obs, dw, kept, keep * w, rf, rn)?;
            let k = self.conv_range(pw, None, keep, w, kept, out, scratch)?;
            self.report_rows(obs, pw, &out[..k], keep * w, rf, rn)
        } else {
            let co = self.spec(base.full)?.c_out;
            self.conv_range(base.full, None, n, w, input, tmp, scratch)?;
            let out = head_mut(out, co * keep * w, "band block output")?;
            gather(head(tmp, co * n * w, "band conv buffer")?, co, n * w, from * w, keep * w, out);
            self.report_rows(obs, base.full, out, keep * w, rf, rn)
        }
    }

    /// Rows `[y0, y0 + rows)` of part `part` of the context of scale `s`, packed
    /// `hidden × rows × w` in `band` (a full-conv context is gathered from its whole map, a
    /// separable one computed by [`Self::ctx_rows`]); `report` reports rows `keep` of them.
    #[allow(clippy::too_many_arguments)]
    fn ctx_band<'b>(&self, obs: &mut dyn Observer, s: Scale, part: usize, report: Option<(usize, usize)>, ctx: &[Self::E], band: &'b mut [Self::E], scratch: &mut [i8], y0: usize, rows: usize) -> Result<&'b [Self::E], EngineError> {
        let st = *self.cfg().stage(s);
        let (w, h) = self.shape().at(s.factor());
        let (px, hd) = (w * h, st.hidden as usize);
        if !st.separable {
            let out = head_mut(band, hd * rows * w, "context band")?;
            gather(ch_ref(ctx, px, part * hd, hd)?, hd, px, y0 * w, rows * w, out);
            return Ok(out);
        }
        let v = self.ctx_rows(obs, s, part, false, ctx, band, scratch, y0, rows)?;
        if let Some((from, n)) = report {
            self.report_rows(obs, context_layers(s).pw, v, rows * w, from * w, n * w)?;
        }
        Ok(v)
    }

    /// A chain of convs `layers` (3×3 stride 1 or 2, or 1×1, each padding `k/2`) on an
    /// `h × w` input, streamed in waves of `band` input rows through line buffers (`buf`:
    /// [`chain_len`] elements): `input(obs, top, rows, dst)` writes input rows
    /// `[top, top + rows)` packed `c_in × rows × w`; `sink(obs, y0, rows, out)` receives the
    /// last layer's output rows in order, packed. `report`: report each layer's rows at its
    /// site (once each).
    ///
    /// Each layer keeps a window of its input rows (starting at an even row before a stride-2
    /// conv, so the sub-image's output grid is the frame's); a conv over the window is exact on
    /// every row whose taps all lie in the window or beyond the frame's edges, so those rows go
    /// on to the next layer once each, and the window keeps only the rows later outputs still
    /// read. With `band ≥ h` it is one wave: the whole-frame chain.
    #[allow(clippy::too_many_arguments)]
    fn chain_bands(
        &self,
        obs: &mut dyn Observer,
        layers: &[LayerId],
        h: usize,
        w: usize,
        band: usize,
        report: bool,
        buf: &mut [Self::E],
        scratch: &mut [i8],
        mut input: impl FnMut(&mut dyn Observer, usize, usize, &mut [Self::E]) -> Result<(), EngineError>,
        mut sink: impl FnMut(&mut dyn Observer, usize, usize, &[Self::E]) -> Result<(), EngineError>,
    ) -> Result<(), EngineError> {
        let n_layers = layers.len();
        if n_layers == 0 || n_layers > MAX_CHAIN {
            return Err(EngineError::Region { what: "conv chain length", needed: n_layers, available: MAX_CHAIN });
        }
        let mut specs = [ChainLayer { c_in: 0, c_out: 0, kernel: 1, stride: 1 }; MAX_CHAIN];
        for (i, l) in layers.iter().enumerate() {
            let sp = self.spec(*l)?;
            let ok = (sp.kernel == 1 && sp.stride == 1) || (sp.kernel == 3 && (sp.stride == 1 || sp.stride == 2));
            if !ok || (sp.groups != 1 && sp.groups != sp.c_in) {
                return Err(EngineError::Region { what: sp.name, needed: 1, available: sp.stride });
            }
            specs[i] = ChainLayer { c_in: sp.c_in, c_out: sp.c_out, kernel: sp.kernel, stride: sp.stride };
        }
        let geo = chain_geometry(&specs[..n_layers], band, h, w);
        let mut rest = &mut *buf;
        let mut windows: [&mut [Self::E]; MAX_CHAIN] = Default::default();
        for (i, win) in windows.iter_mut().enumerate().take(n_layers) {
            let len = specs[i].c_in * geo.cap[i] * geo.w[i];
            let avail = rest.len();
            let (a, b) = core::mem::take(&mut rest).split_at_mut_checked(len).ok_or(EngineError::Region { what: "conv chain buffer", needed: len, available: avail })?;
            *win = a;
            rest = b;
        }
        let tmp = rest;
        // Per layer: window rows [start, start + rows) of its input, next output row to produce.
        let mut start = [0usize; MAX_CHAIN];
        let mut rows = [0usize; MAX_CHAIN];
        let mut done = [0usize; MAX_CHAIN];
        let band = band.clamp(1, h);
        let mut fed = 0;
        while done[n_layers - 1] < geo.h[n_layers] {
            if fed >= h {
                // Every input row was fed and a layer still cannot finish: a bug.
                return Err(EngineError::Region { what: "conv chain rows", needed: geo.h[n_layers], available: done[n_layers - 1] });
            }
            let new = band.min(h - fed);
            let (c0, w0) = (specs[0].c_in, w);
            let t = head_mut(tmp, c0 * new * w0, "conv chain input")?;
            input(obs, fed, new, t)?;
            append_rows(windows[0], c0, rows[0], new, w0, t, geo.cap[0])?;
            rows[0] += new;
            fed += new;
            for i in 0..n_layers {
                let ChainLayer { c_in, c_out, kernel, stride } = specs[i];
                let r = kernel / 2;
                let (hi_in, wi, wo, ho) = (geo.h[i], geo.w[i], geo.w[i + 1], geo.h[i + 1]);
                let (s, n) = (start[i], rows[i]);
                if n == 0 {
                    break;
                }
                // Output rows of this window that see all their taps.
                let (lo, hi, first_out) = if stride == 1 {
                    (if s == 0 { 0 } else { s + r }, if s + n == hi_in { ho } else { (s + n).saturating_sub(r) }, s)
                } else {
                    (if s == 0 { 0 } else { s / 2 + 1 }, (s + n) / 2, s / 2)
                };
                let lo = lo.max(done[i]);
                if hi <= lo {
                    break;
                }
                let n_out = if stride == 1 { n } else { n.div_ceil(2) };
                let win = head(&*windows[i], c_in * n * wi, "conv chain window")?;
                let out = head_mut(tmp, c_out * n_out * wo, "conv chain output")?;
                self.conv_range(layers[i], None, n, wi, win, out, scratch)?;
                compact(out, c_out, n_out * wo, (lo - first_out) * wo, (hi - lo) * wo);
                let out = &out[..c_out * (hi - lo) * wo];
                if report {
                    self.report_conv(obs, layers[i], out)?;
                }
                done[i] = hi;
                if i + 1 < n_layers {
                    append_rows(windows[i + 1], c_out, rows[i + 1], hi - lo, wo, out, geo.cap[i + 1])?;
                    rows[i + 1] += hi - lo;
                } else {
                    sink(obs, lo, hi - lo, out)?;
                }
                // Keep the input rows the next outputs read (from an even row before a
                // stride-2 conv).
                let need = if stride == 1 { done[i].saturating_sub(r) } else { (2 * done[i]).saturating_sub(2) };
                let keep_from = need.max(s).min(s + n);
                compact(windows[i], c_in, n * wi, (keep_from - s) * wi, (s + n - keep_from) * wi);
                start[i] = keep_from;
                rows[i] = s + n - keep_from;
            }
        }
        Ok(())
    }

    /// Part `part` of the context of scale `s` (`[h0 | cz | cr | cq]`, `hidden` channels each,
    /// h0 before its tanh) handed to `sink(first_row, rows, values)`, values packed
    /// `hidden × rows × w`. A full-conv context is stored whole (one band). A separable one is
    /// stored as its depthwise output and its pointwise rows are computed here, band by band
    /// (see [`Self::ctx_rows`]), so the 4·hidden-channel map never exists.
    #[allow(clippy::too_many_arguments)]
    fn ctx_part(&self, obs: &mut dyn Observer, s: Scale, part: usize, report: bool, ctx: &[Self::E], band: &mut [Self::E], scratch: &mut [i8], mut sink: impl FnMut(&mut dyn Observer, usize, usize, &[Self::E])) -> Result<(), EngineError> {
        let st = *self.cfg().stage(s);
        let (w, h) = self.shape().at(s.factor());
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
    fn ctx_rows<'b>(&self, obs: &mut dyn Observer, s: Scale, part: usize, report: bool, ctx: &[Self::E], band: &'b mut [Self::E], scratch: &mut [i8], y0: usize, rows: usize) -> Result<&'b [Self::E], EngineError> {
        let st = *self.cfg().stage(s);
        let (w, h) = self.shape().at(s.factor());
        let (px, hd, c) = (w * h, st.hidden as usize, st.trunk as usize);
        let pw = context_layers(s).pw;
        let (bin, bout) = head_mut(band, (c + hd) * rows * w, "context band")?.split_at_mut(c * rows * w);
        gather(ch_ref(ctx, px, 0, c)?, c, px, y0 * w, rows * w, bin);
        self.conv_range(pw, Some((part * hd, hd)), rows, w, bin, bout, scratch)?;
        if report {
            self.report_conv(obs, pw, bout)?;
        }
        Ok(bout)
    }
}

impl<T: Numeric> Blocks for T {}

/// Most layers of a [`Blocks::chain_bands`] chain.
pub(crate) const MAX_CHAIN: usize = 8;

/// One layer of a conv chain: channels, kernel (1 or 3) and stride (1 or 2).
#[derive(Clone, Copy)]
pub(crate) struct ChainLayer {
    pub c_in: usize,
    pub c_out: usize,
    pub kernel: usize,
    pub stride: usize,
}

impl ChainLayer {
    pub(crate) const fn new(c_in: usize, c_out: usize, kernel: usize, stride: usize) -> ChainLayer {
        ChainLayer { c_in, c_out, kernel, stride }
    }
}

/// Heights and widths of each layer's input (`[L]`: the last output) and the rows each
/// window may hold: a wave's new rows (`band` at the input, divided by the strides so far),
/// the ≤ 3 rows a window keeps, and one more per layer at the frame's bottom (where every
/// remaining row is exact at once); never more than the map.
pub(crate) struct ChainGeometry {
    pub h: [usize; MAX_CHAIN + 1],
    pub w: [usize; MAX_CHAIN + 1],
    pub cap: [usize; MAX_CHAIN],
}

pub(crate) const fn chain_geometry(layers: &[ChainLayer], band: usize, h: usize, w: usize) -> ChainGeometry {
    let mut g = ChainGeometry { h: [0; MAX_CHAIN + 1], w: [0; MAX_CHAIN + 1], cap: [0; MAX_CHAIN] };
    g.h[0] = h;
    g.w[0] = w;
    let mut per_wave = if band < h { band } else { h };
    let mut i = 0;
    while i < layers.len() && i < MAX_CHAIN {
        // A window keeps ≤ 3 rows (2 before a stride-1 3×3 conv, ≤ 3 before a stride-2 one).
        let cap = per_wave + 3;
        g.cap[i] = if cap < g.h[i] { cap } else { g.h[i] };
        g.h[i + 1] = g.h[i] / layers[i].stride;
        g.w[i + 1] = g.w[i] / layers[i].stride;
        per_wave = per_wave.div_ceil(layers[i].stride) + 1;
        i += 1;
    }
    g
}

/// Elements of the buffer of [`Blocks::chain_bands`]: the windows, then one conv output
/// (where the input's new rows are also written).
pub(crate) const fn chain_len(layers: &[ChainLayer], band: usize, h: usize, w: usize) -> usize {
    let g = chain_geometry(layers, band, h, w);
    let mut total: usize = 0;
    let first = if band < h { band } else { h };
    let mut out = layers[0].c_in.saturating_mul(first).saturating_mul(w);
    let mut i = 0;
    while i < layers.len() && i < MAX_CHAIN {
        total = total.saturating_add(layers[i].c_in.saturating_mul(g.cap[i]).saturating_mul(g.w[i]));
        let n_out = g.cap[i].div_ceil(layers[i].stride);
        let o = layers[i].c_out.saturating_mul(n_out).saturating_mul(g.w[i + 1]);
        if o > out {
            out = o;
        }
        i += 1;
    }
    total.saturating_add(out)
}

/// Appends `new` packed rows (`c × new × w`) to a packed window of `rows` rows (`c × rows × w`),
/// re-packing it as `c × (rows + new) × w` (channels moved from the last, so none is overwritten
/// before it moved).
fn append_rows<E: Copy>(win: &mut [E], c: usize, rows: usize, new: usize, w: usize, src: &[E], cap: usize) -> Result<(), EngineError> {
    let total = rows + new;
    if total > cap || win.len() < c * total * w {
        return Err(EngineError::Region { what: "conv chain window rows", needed: total, available: cap });
    }
    for ch in (0..c).rev() {
        win.copy_within(ch * rows * w..(ch + 1) * rows * w, ch * total * w);
        win[ch * total * w + rows * w..][..new * w].copy_from_slice(&src[ch * new * w..][..new * w]);
    }
    Ok(())
}

/// The 1/8 rows `[p0, p1)` whose up-sampling gives rows `[y0, y0 + rows)` of a map of `h`
/// rows exactly: bilinear (align_corners = False) output row `y` reads input rows
/// `⌊(y − 1)/2⌋` and the next, so one more row either side, clipped at the frame.
pub(crate) fn up2_source_rows(y0: usize, rows: usize, h: usize) -> (usize, usize) {
    ((y0 / 2).saturating_sub(1), ((y0 + rows).div_ceil(2) + 1).min(h / 2))
}

/// Elements of the `tmp` of [`Numeric::mono_input`] for bands of `rows` rows of the 1/4 map
/// (`c8` channels at 1/8, `w` the 1/4 width): the 1/8 source rows and their up-sampling.
pub(crate) const fn mono_input_tmp(c8: usize, rows: usize, h: usize, w: usize) -> usize {
    let n8 = if rows / 2 + 4 < h / 2 { rows / 2 + 4 } else { h / 2 };
    c8.saturating_mul(n8).saturating_mul(w / 2 + 2 * w)
}
