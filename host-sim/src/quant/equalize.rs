//! Cross-layer equalisation of the feature extractor before int8 calibration.
//!
//! The int8 engine quantises each activation tensor with one scale (spec §3), so a channel
//! whose values span a tenth of the tensor's range keeps only ~25 of the 256 levels. Between
//! a conv and the layers that read its output there is only a ReLU (or nothing), and
//! `relu(x / s) = relu(x) / s` for `s > 0`: dividing output channel `c` of the producer
//! (weights and bias) by `s_c` and multiplying what every consumer reads from channel `c`
//! by `s_c` leaves the float network's function unchanged while giving every channel the
//! same range. A depthwise consumer scales its filter `c`; a dense one its input column `c`.
//! The idea is Nagel et al.'s data-free quantisation (2019), applied to calibrated
//! activation ranges instead of weight ranges, because the weights are already quantised
//! per output channel.
//!
//! Applied to the feature extractor (`fnet.*`, whose noise dominates the int8 error, see
//! `docs/QUANTIZATION.md`): each conv output feeds only the listed consumers, which the
//! layer table and `docs/NETWORK.md` define. The shipped float model is not changed; only
//! the weights that go into the int8 blob are.

use std::collections::BTreeMap;

use urs_core::config::Config;
use urs_core::engine::{Observer, Stage};
use urs_core::engine::Probe;
use urs_core::config::Scale;
use urs_core::engine::sites::SiteId;
use urs_core::network::{context_layers, LayerId};

use crate::error::HostError;
use crate::model::Model;

/// `(producer, consumers)` of the feature extractor, producers in execution order. A
/// consumer that is the full conv of a context block (`cnet4`) reads through its depthwise
/// half where the block is separable in this config.
pub const FEATURE_PAIRS: [(LayerId, &[LayerId]); 13] = {
    use LayerId::*;
    [
        (FnetStem, &[FnetDown4Dw]),
        (FnetDown4Dw, &[FnetDown4Pw]),
        (FnetDown4Pw, &[FnetRes4Dw]),
        (FnetRes4Dw, &[FnetRes4Pw]),
        (FnetRes4Pw, &[FnetHead4, FnetDown8Dw, Cnet4]),
        (FnetDown8Dw, &[FnetDown8Pw]),
        (FnetDown8Pw, &[FnetRes8Dw]),
        (FnetRes8Dw, &[FnetRes8Pw]),
        (FnetRes8Pw, &[FnetHead8, FnetDown16Dw, Cnet8]),
        (FnetDown16Dw, &[FnetDown16Pw]),
        (FnetDown16Pw, &[FnetRes16Dw]),
        (FnetRes16Dw, &[FnetRes16Pw]),
        (FnetRes16Pw, &[FnetHead16, Cnet16]),
    ]
};

/// Channels below this fraction of the largest channel's range are not scaled up beyond
/// it (dead or nearly dead channels would otherwise get huge factors).
pub const FLOOR: f32 = 0.1;
/// How far the ranges are evened out: channel `c` is divided by `(r_c / mean)^ALPHA`, so
/// the spread of the ranges shrinks from `k` to `k^(1 − ALPHA)`. Full equalisation (1.0)
/// over-fits the calibration frames: a channel that is small on them but not on a real
/// scene then saturates the tensor. On the shared scenes (int8 vs f32 EPE, default model,
/// `host-sim/examples/quant_experiment.rs`): none 0.623 px, 0.5 → 0.451, 0.75 → 0.444,
/// 1.0 → 0.746; 0.5 stays well clear of that cliff for 2 % less.
pub const ALPHA: f32 = 0.5;

/// Per-channel maximum of the named conv outputs (channel-planar tensors), over every
/// report. Values are post-activation, as the engine quantises them.
#[derive(Default)]
pub struct ChannelRangeObserver {
    pub channels: BTreeMap<String, usize>,
    pub max: BTreeMap<String, Vec<f32>>,
    /// The frame's feature stage has ended: every producer of [`FEATURE_PAIRS`] has been
    /// reported for both images, so the engine may stop the frame there
    /// ([`Observer::finished`]; the later stages would only report the 1/4 features again,
    /// recomputed to the same values).
    features_done: bool,
}

impl ChannelRangeObserver {
    /// An observer of the per-channel maxima of `channels` (site name → channel count).
    pub fn new(channels: BTreeMap<String, usize>) -> ChannelRangeObserver {
        ChannelRangeObserver { channels, ..Default::default() }
    }

    /// Folds another observer's maxima into this one (element-wise max: the same as one
    /// observer seeing both reports).
    pub fn merge(&mut self, other: ChannelRangeObserver) {
        for (name, m) in other.max {
            match self.max.get_mut(&name) {
                Some(mine) if mine.len() == m.len() => {
                    for (a, b) in mine.iter_mut().zip(m) {
                        if b > *a {
                            *a = b;
                        }
                    }
                }
                Some(_) => {}
                None => {
                    self.max.insert(name, m);
                }
            }
        }
    }

    fn record(&mut self, name: &str, len: usize, chunks: impl FnOnce(&mut dyn FnMut(&[f32]))) {
        let Some(&c) = self.channels.get(name) else { return };
        if c == 0 || len % c != 0 {
            return;
        }
        let px = len / c;
        let m = self.max.entry(name.to_string()).or_insert_with(|| vec![0.0; c]);
        let mut i = 0;
        chunks(&mut |values| {
            for &v in values {
                let a = v.abs();
                if a.is_finite() && a > m[i / px] {
                    m[i / px] = a;
                }
                i += 1;
            }
        });
    }
}

impl Observer for ChannelRangeObserver {
    fn stage_begin(&mut self, stage: Stage) {
        if stage == Stage::Features {
            self.features_done = false;
        }
    }
    fn stage_end(&mut self, stage: Stage) {
        if stage == Stage::Features {
            self.features_done = true;
        }
    }
    fn finished(&self) -> bool {
        self.features_done
    }
    fn tensor(&mut self, name: &str, data: Probe<'_>) {
        match data {
            Probe::F16(d) => self.record(name, d.len(), |f| crate::quant::widen_chunks(d, f)),
            Probe::F32(d) => self.record(name, d.len(), |f| f(d)),
            Probe::I8(..) | Probe::Disp(..) => {}
        }
    }
    fn wants_tensors(&self) -> bool {
        true
    }
}

/// The consumer's layer in this config (`cnet4` → `cnet4.dw` when separable).
fn resolve(cfg: &Config, id: LayerId) -> Result<LayerId, HostError> {
    if id.spec(cfg).is_some() {
        return Ok(id);
    }
    match Scale::ALL.into_iter().map(context_layers).find(|b| b.full == id) {
        Some(b) if b.dw.spec(cfg).is_some() => Ok(b.dw),
        _ => Err(HostError::Input(format!("equalisation: layer {id} is not in this config's layer table"))),
    }
}

/// The site a producer's output is reported at (the feature extractor's convs write sites
/// of their own name).
fn site_name(producer: LayerId) -> Result<&'static str, HostError> {
    SiteId::of_layer(producer).map(SiteId::name).ok_or_else(|| HostError::Input(format!("equalisation: {producer} has no site of its own")))
}

/// One equalised producer: its channel-range spread (max / min over channels, after the
/// floor) before and after.
#[derive(Clone, Debug)]
pub struct Equalised {
    pub producer: String,
    pub spread_before: f32,
    pub spread_after: f32,
    /// Channels whose measured range is at or below the floor (dead or nearly dead): they
    /// pin the spread at `1/FLOOR` before and after, whatever the other channels do.
    pub at_floor: usize,
}

/// The scale of every producer channel: its range (floored at [`FLOOR`] of the largest)
/// to the power [`ALPHA`], over the mean of those (so the tensor's magnitude stays).
pub fn channel_scales(range: &[f32]) -> Vec<f32> {
    let hi = range.iter().fold(0f32, |m, &v| m.max(v));
    if hi <= 0.0 {
        return vec![1.0; range.len()];
    }
    let r: Vec<f32> = range.iter().map(|&v| v.max(hi * FLOOR).powf(ALPHA)).collect();
    let mean = r.iter().sum::<f32>() / r.len() as f32;
    r.iter().map(|&v| v / mean).collect()
}

/// Divides output channel `c` of `producer` by `s[c]` and multiplies what each consumer
/// reads from channel `c` by `s[c]`. The float function is unchanged (up to rounding).
pub fn apply_scales(model: &mut Model, producer: LayerId, consumers: &[LayerId], s: &[f32]) -> Result<(), HostError> {
    let cfg = model.config;
    let p = producer.spec(&cfg).ok_or_else(|| HostError::Input(format!("equalisation: no layer {producer}")))?;
    if p.c_out != s.len() || s.iter().any(|&v| !(v.is_finite() && v > 0.0)) {
        return Err(HostError::Input(format!("equalisation of {producer}: bad channel scales")));
    }
    let per_out = p.weight_len() / p.c_out;
    let w = model.tensors.get_mut(&format!("{producer}.weight")).ok_or_else(|| HostError::Input(format!("no tensor {producer}.weight")))?;
    for (c, row) in w.chunks_mut(per_out).enumerate() {
        row.iter_mut().for_each(|v| *v /= s[c]);
    }
    let b = model.tensors.get_mut(&format!("{producer}.bias")).ok_or_else(|| HostError::Input(format!("no tensor {producer}.bias")))?;
    b.iter_mut().zip(s).for_each(|(v, &sc)| *v /= sc);
    for &name in consumers {
        let l = name.spec(&cfg).ok_or_else(|| HostError::Input(format!("equalisation: no layer {name}")))?;
        if l.c_in != s.len() || l.is_3d {
            return Err(HostError::Input(format!("equalisation: {name} does not read the {} channels of {producer}", s.len())));
        }
        let w = model.tensors.get_mut(&format!("{name}.weight")).ok_or_else(|| HostError::Input(format!("no tensor {name}.weight")))?;
        let taps = l.kernel * l.kernel;
        if l.groups == l.c_in && l.c_out == l.c_in {
            // Depthwise: filter c reads channel c only.
            for (c, f) in w.chunks_mut(taps).enumerate() {
                f.iter_mut().for_each(|v| *v *= s[c]);
            }
        } else if l.groups == 1 {
            // Dense OIHW: column c of every output row.
            for row in w.chunks_mut(l.c_in * taps) {
                for (c, f) in row.chunks_mut(taps).enumerate() {
                    f.iter_mut().for_each(|v| *v *= s[c]);
                }
            }
        } else {
            return Err(HostError::Input(format!("equalisation: grouped consumer {name} is not supported")));
        }
    }
    Ok(())
}

/// Equalises the feature extractor of `model` on the per-channel ranges measured by
/// `measure` (which runs the fp16 engine on the calibration frames with the observer).
pub fn equalize_features(
    model: &Model,
    measure: impl FnOnce(&Model, &mut ChannelRangeObserver) -> Result<(), HostError>,
) -> Result<(Model, Vec<Equalised>), HostError> {
    let cfg = model.config;
    let mut obs = ChannelRangeObserver::default();
    for (p, _) in FEATURE_PAIRS {
        let l = p.spec(&cfg).ok_or_else(|| HostError::Input(format!("equalisation: no layer {p}")))?;
        obs.channels.insert(site_name(p)?.to_string(), l.c_out);
    }
    measure(model, &mut obs)?;
    let mut out = model.clone();
    let mut report = Vec::new();
    for (p, consumers) in FEATURE_PAIRS {
        let consumers: Vec<LayerId> = consumers.iter().map(|&c| resolve(&cfg, c)).collect::<Result<_, _>>()?;
        let range = obs.max.get(site_name(p)?).ok_or_else(|| HostError::Input(format!("equalisation: calibration never reported {p}")))?;
        let s = channel_scales(range);
        let spread = |r: &[f32]| {
            let hi = r.iter().fold(0f32, |m, &v| m.max(v));
            let lo = r.iter().fold(f32::INFINITY, |m, &v| m.min(v.max(hi * FLOOR)));
            if lo > 0.0 { hi / lo } else { 1.0 }
        };
        let after: Vec<f32> = range.iter().zip(&s).map(|(&r, &sc)| r / sc).collect();
        let hi = range.iter().fold(0f32, |m, &v| m.max(v));
        let at_floor = range.iter().filter(|&&v| v <= hi * FLOOR).count();
        report.push(Equalised { producer: p.to_string(), spread_before: spread(range), spread_after: spread(&after), at_floor });
        apply_scales(&mut out, p, &consumers, &s)?;
    }
    Ok((out, report))
}
