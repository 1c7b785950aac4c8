//! Offline model conversion for the firmware: a float [`Model`] → an fp16 or int8 blob
//! (`urs_core::blob`), the entries being exactly those of `urs_core::engine::sites`.
//!
//! # fp16
//!
//! Per layer `L` of `for_each_layer`: `L.w` f16 (round to nearest even, `half`), `L.b` f32.
//!
//! # int8 (post-training quantisation)
//!
//! 1. **Calibration.** The fp16 engine (the same schedule as the int8 executor) runs on the
//!    calibration frames with an [`Observer`] that asks for every quantisation site
//!    (`wants_tensors`) and keeps, per reported name, the running min and max of the finite
//!    values. Components of a concatenated site are reported separately under one name; the
//!    running min/max is their union. Calibration frames: `procedural[:N]` renders N pairs
//!    `render_pair(w, h, seed, c_in)` with `(w, h)` taken in turn from [`CALIB_SIZES`]
//!    (320×240, 640×480, 1216×368), seeds `100 .. 100 + N` (never the evaluation data), or
//!    every `*/left.png` + `*/right.png` pair below a directory (converted to `c_in`
//!    channels, down-scaled to [`CALIB_MAX_WIDTH`] (1280 px) wide when wider, padded to
//!    multiples of 16).
//! 2. **Range estimator: min/max** over all frames (no percentile clipping — the network is
//!    small and its outputs are bounded by the activations it has seen). The range is
//!    widened to contain 0 (zero exactly representable; padding is real 0) and to at least
//!    [`MIN_RANGE`] wide. `scale = (max − min)/255`, `zp = round(−128 − min/scale)` clamped
//!    to `[−128, 127]` (`QParams::from_range`). Sites of kind `Input` get `1/128, 0`.
//! 3. **Weights**: symmetric per output channel, `s_w[o] = max|w[o]|/127` (1 if all zero),
//!    `w_q = round(w/s_w)` clamped to ±127; `b_q[o] = round(b[o]/(s_in·s_w[o]))` (i32, an
//!    overflow is an error); `L.m` / `L.s` = `quantize_multiplier(s_in·s_w[o]/s_out)`;
//!    `L.z = [zp_in, zp_out]` from `layer_sites`. Every channel's worst-case accumulator is
//!    checked with `check_accumulator_headroom` (the same check the firmware does at load).
//!    Scales enter the multipliers as the f32 values stored in `q.S`, so the device and the
//!    host agree on them exactly.
//! 4. `q.S` = f32 `[scale, zp]` per site; `lut.T` = `build_lut(q(input), fixed output, f)`
//!    per LUT of `for_each_lut`; `exp.reg16` = `build_exp_lut(scale of reg16.cls, exp)` as
//!    `i32[256]` (Q16).
//!
//! Host float → integer conversions round to nearest, ties away from zero (`round_f64`).

pub mod blob_writer;
pub mod equalize;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use half::f16;
use urs_core::blob::{Blob, BlobPrecision};
use urs_core::engine::fp16::Fp16Engine;
use urs_core::engine::sites::{
    for_each_lut, for_each_site, layer_key, layer_sites, lut_key, site_key, LayerTensor, LutFn, SiteId, SiteKind, EXP_KEY,
    SIGMOID_SCALE, SIGMOID_ZP, TANH_SCALE, TANH_ZP,
};
use urs_core::engine::{arena_size, Observer, Precision as EnginePrecision, Probe};
use urs_core::kernels::int8::{build_exp_lut, build_lut};
use urs_core::kernels::Disp;
use urs_core::network::for_each_layer;
use urs_core::quant::{check_accumulator_headroom, quantize_multiplier, round_f64, QParams, QuantError};
use urs_core::{Config, FrameShape};

use crate::quant::blob_writer::{BlobWriteError, BlobWriter};
use crate::engine::host::HostFp16Weights;
use crate::error::HostError;
use crate::io::image::{read_image, Image};
use crate::io::error::IoError;
use crate::model::Model;
use crate::engine::Precision;
use crate::engine::pipeline::{check_pair, to_channels};
use crate::data::procedural;

/// Smallest width of a calibrated range (a constant or all-zero site still gets a usable
/// scale of `MIN_RANGE / 255`).
pub const MIN_RANGE: f32 = 1e-3;
/// First seed of procedural calibration pairs (evaluation and demos use small seeds).
pub const CALIB_SEED0: u64 = 100;
/// Default number of procedural calibration pairs.
pub const DEFAULT_CALIB_FRAMES: usize = 8;
/// Sizes of the procedural calibration pairs, used in turn (pair `i` has size
/// `CALIB_SIZES[i % 3]`). The renderer's disparities scale with the width (4–48 px at 320),
/// so the three sizes cover 4–182 px of the 192 px search range: calibrating at 320×240
/// alone left the refinement residuals of real scenes with large disparities clipped.
pub const CALIB_SIZES: [(usize, usize); 3] = [(320, 240), (640, 480), (1216, 368)];
/// Calibration pairs wider than this are down-scaled first (area average).
pub const CALIB_MAX_WIDTH: usize = 1280;
/// Scale and zero point of the normalised input `(p − 128)/128`.
pub const INPUT_QPARAMS: QParams = QParams::new(1.0 / 128.0, 0);

/// Where calibration frames come from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CalibSource {
    /// `n` procedural pairs, seeds `CALIB_SEED0 .. CALIB_SEED0 + n`, sizes [`CALIB_SIZES`].
    Procedural(usize),
    /// Every `left.png` + `right.png` pair in the directories below this one.
    Dir(PathBuf),
}

impl Default for CalibSource {
    fn default() -> Self {
        CalibSource::Procedural(DEFAULT_CALIB_FRAMES)
    }
}

impl CalibSource {
    /// `procedural`, `procedural:N` (N ≥ 1) or a directory path.
    pub fn parse(s: &str) -> Result<CalibSource, HostError> {
        if s == "procedural" {
            return Ok(CalibSource::Procedural(DEFAULT_CALIB_FRAMES));
        }
        if let Some(n) = s.strip_prefix("procedural:") {
            return match n.parse::<usize>() {
                Ok(n) if (1..=10_000).contains(&n) => Ok(CalibSource::Procedural(n)),
                _ => Err(HostError::Input(format!("--calib {s}: N in procedural:N must be a whole number from 1 to 10000"))),
            };
        }
        if s.is_empty() {
            return Err(HostError::Input("--calib is empty (expected a directory, procedural or procedural:N)".into()));
        }
        Ok(CalibSource::Dir(PathBuf::from(s)))
    }

    pub fn describe(&self) -> String {
        match self {
            CalibSource::Procedural(n) => {
                let sizes: Vec<String> = CALIB_SIZES.iter().take(*n).map(|(w, h)| format!("{w}x{h}")).collect();
                format!("procedural {}, seeds {}..{}", sizes.join(" / "), CALIB_SEED0, CALIB_SEED0 + *n as u64 - 1)
            }
            CalibSource::Dir(d) => format!("pairs below {}", d.display()),
        }
    }
}

/// One calibration pair at the engine's size (multiples of 16, `c_in` channels).
#[derive(Clone, Debug)]
pub struct CalibFrame {
    pub left: Image,
    pub right: Image,
    /// Where it came from (seed or directory), for messages.
    pub label: String,
}

/// Every directory at or below `dir` holding both `left.png` and `right.png`, sorted.
fn find_pairs(dir: &Path) -> Result<Vec<PathBuf>, HostError> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>, depth: usize) -> Result<(), HostError> {
        if d.join("left.png").is_file() && d.join("right.png").is_file() {
            out.push(d.to_path_buf());
        }
        if depth >= 8 {
            return Ok(());
        }
        let rd = std::fs::read_dir(d).map_err(|e| HostError::Io(IoError::from_io(d, e)))?;
        let mut subs: Vec<PathBuf> = rd.filter_map(|e| e.ok()).map(|e| e.path()).filter(|p| p.is_dir()).collect();
        subs.sort();
        for s in subs {
            walk(&s, out, depth + 1)?;
        }
        Ok(())
    }
    if !dir.exists() {
        return Err(HostError::Input(format!("calibration directory {} does not exist", dir.display())));
    }
    if !dir.is_dir() {
        return Err(HostError::Input(format!("--calib {} is not a directory (expected a directory, procedural or procedural:N)", dir.display())));
    }
    let mut out = Vec::new();
    walk(dir, &mut out, 0)?;
    if out.is_empty() {
        return Err(HostError::Input(format!(
            "calibration directory {} holds no pairs (expected */left.png + */right.png below it)",
            dir.display()
        )));
    }
    Ok(out)
}

/// Converts a pair to `c_in` channels, down-scales it above [`CALIB_MAX_WIDTH`] and pads it
/// to multiples of 16.
pub fn prepare_pair(left: &Image, right: &Image, c_in: usize) -> Result<(Image, Image), HostError> {
    check_pair(left, right)?;
    let (mut l, mut r) = (to_channels(left, c_in), to_channels(right, c_in));
    if l.width > CALIB_MAX_WIDTH {
        let h = ((l.height as f64 * CALIB_MAX_WIDTH as f64 / l.width as f64).round() as usize).max(16);
        l = l.resize_area(CALIB_MAX_WIDTH, h);
        r = r.resize_area(CALIB_MAX_WIDTH, h);
    }
    let shape = FrameShape::new(l.width, l.height);
    Ok((l.pad_replicate(shape.padded_width, shape.padded_height), r.pad_replicate(shape.padded_width, shape.padded_height)))
}

/// Loads (or renders) the calibration frames of `source` for a model with `c_in` channels.
pub fn load_calib_frames(source: &CalibSource, c_in: usize) -> Result<Vec<CalibFrame>, HostError> {
    match source {
        CalibSource::Procedural(n) => {
            if *n == 0 {
                return Err(HostError::Input("procedural calibration needs at least one frame".into()));
            }
            Ok((0..*n as u64)
                .map(|i| {
                    let seed = CALIB_SEED0 + i;
                    let (w, h) = CALIB_SIZES[i as usize % CALIB_SIZES.len()];
                    let (left, right, _) = procedural::render_pair(w, h, seed, c_in);
                    CalibFrame { left, right, label: format!("procedural seed {seed}") }
                })
                .collect())
        }
        CalibSource::Dir(dir) => {
            let mut frames = Vec::new();
            for d in find_pairs(dir)? {
                let left = read_image(&d.join("left.png"))?;
                let right = read_image(&d.join("right.png"))?;
                let (left, right) = prepare_pair(&left, &right, c_in)
                    .map_err(|e| HostError::Input(format!("calibration pair {}: {e}", d.display())))?;
                frames.push(CalibFrame { left, right, label: d.display().to_string() });
            }
            Ok(frames)
        }
    }
}

/// Hands `d` to `f` as f32 chunks (one bulk conversion per chunk, F16C where the CPU has it).
pub fn widen_chunks(d: &[f16], f: &mut dyn FnMut(&[f32])) {
    use half::slice::HalfFloatSliceExt;
    let mut buf = [0f32; 1024];
    for c in d.chunks(buf.len()) {
        c.convert_to_f32_slice(&mut buf[..c.len()]);
        f(&buf[..c.len()]);
    }
}

/// Records the running min / max of every tensor the engine reports (finite values only).
#[derive(Default, Debug)]
pub struct RangeObserver {
    pub ranges: BTreeMap<String, (f32, f32)>,
    /// NaN / ±∞ values seen (f16 overflow in the fp16 engine), per name.
    pub non_finite: BTreeMap<String, u64>,
}

impl RangeObserver {
    /// Folds another observer's ranges and non-finite counts into this one.
    pub fn merge(&mut self, other: RangeObserver) {
        for (name, (lo, hi)) in other.ranges {
            let e = self.ranges.entry(name).or_insert((lo, hi));
            e.0 = e.0.min(lo);
            e.1 = e.1.max(hi);
        }
        for (name, n) in other.non_finite {
            *self.non_finite.entry(name).or_default() += n;
        }
    }

    fn record(&mut self, name: &str, chunks: impl FnOnce(&mut dyn FnMut(&[f32]))) {
        let (mut lo, mut hi, mut bad) = (f32::INFINITY, f32::NEG_INFINITY, 0u64);
        chunks(&mut |values| {
            for &v in values {
                // branch-free, so it vectorises; NaN and ±∞ fail `ok`
                let ok = v.abs() < f32::INFINITY;
                lo = if ok && v < lo { v } else { lo };
                hi = if ok && v > hi { v } else { hi };
                bad += u64::from(!ok);
            }
        });
        if bad > 0 {
            *self.non_finite.entry(name.to_string()).or_default() += bad;
        }
        if lo <= hi {
            let e = self.ranges.entry(name.to_string()).or_insert((lo, hi));
            e.0 = e.0.min(lo);
            e.1 = e.1.max(hi);
        }
    }
}

impl Observer for RangeObserver {
    fn tensor(&mut self, name: &str, data: Probe<'_>) {
        match data {
            Probe::F16(d) => self.record(name, |f| widen_chunks(d, f)),
            Probe::F32(d) => self.record(name, |f| f(d)),
            // Only the fp16 engine is calibrated; int8 probes carry nothing new.
            Probe::I8(..) | Probe::Disp(..) => {}
        }
    }
    fn wants_tensors(&self) -> bool {
        true
    }
}

/// Runs the fp16 engine on every frame; returns the (min, max) of every reported name
/// (the quantisation sites and the stage outputs), over all frames.
pub fn calibrate(model: &Model, frames: &[CalibFrame]) -> Result<BTreeMap<String, (f32, f32)>, HostError> {
    Ok(calibrate_observed(model, frames)?.ranges)
}

pub fn calibrate_observed(model: &Model, frames: &[CalibFrame]) -> Result<RangeObserver, HostError> {
    observe_frames_parallel(model, frames, RangeObserver::default, RangeObserver::merge)
}

/// Runs the fp16 engine on every frame, on all cores: each thread reports the frames it
/// takes to its own observer from `make`, and the observers are folded with `merge`. The observers used here keep
/// minima, maxima and counts, so the result is that of one pass in any order.
pub fn observe_frames_parallel<O: Observer + Send>(
    model: &Model,
    frames: &[CalibFrame],
    make: impl Fn() -> O + Sync,
    merge: impl Fn(&mut O, O),
) -> Result<O, HostError> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(frames.len()).max(1);
    if threads == 1 {
        let mut obs = make();
        run_fp16_frames(model, frames, &mut obs)?;
        return Ok(obs);
    }
    // each thread takes the next frame when it is free (the sizes differ up to 6×)
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (make, next) = (&make, &next);
    let results: Vec<Result<O, HostError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(move || {
                    let mut obs = make();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(f) = frames.get(i) else { return Ok(obs) };
                        run_fp16_frames(model, std::slice::from_ref(f), &mut obs)?;
                    }
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))).collect()
    });
    let mut all = make();
    for r in results {
        merge(&mut all, r?);
    }
    Ok(all)
}

/// Runs the fp16 engine (the int8 engine's schedule) on every frame, reporting to `obs`.
pub fn run_fp16_frames(model: &Model, frames: &[CalibFrame], obs: &mut dyn Observer) -> Result<(), HostError> {
    if frames.is_empty() {
        return Err(HostError::Input("calibration needs at least one frame".into()));
    }
    let weights = HostFp16Weights::from_model(model);
    let mut arena: Vec<u8> = Vec::new();
    for f in frames {
        let (w, h) = (f.left.width, f.left.height);
        let size = arena_size(&model.config, w, h, EnginePrecision::Fp16);
        if arena.len() < size {
            arena = vec![0u8; size];
        }
        let mut engine = Fp16Engine::new(&weights, model.config, w, h, &mut arena[..size])
            .map_err(|e| HostError::Input(format!("calibration frame {}: engine: {e}", f.label)))?;
        let mut disp = vec![Disp::ZERO; w * h];
        let mut unc = vec![0u8; w * h];
        engine
            .run_observed(&f.left.data, &f.right.data, &mut disp, &mut unc, obs)
            .map_err(|e| HostError::Input(format!("calibration frame {}: engine: {e}", f.label)))?;
    }
    Ok(())
}

/// Affine parameters of a calibrated range: widened to contain 0 and to [`MIN_RANGE`].
pub fn qparams_for_range(min: f32, max: f32) -> Result<QParams, QuantError> {
    if !min.is_finite() || !max.is_finite() {
        return Err(QuantError::NotFinite);
    }
    let mut lo = min.min(0.0);
    let mut hi = max.max(0.0);
    if hi - lo < MIN_RANGE {
        // Grow on the side that has values (both sides for a symmetric zero-width range).
        if lo < 0.0 && hi == 0.0 {
            lo = hi - MIN_RANGE;
        } else {
            hi = lo + MIN_RANGE;
        }
    }
    let q = QParams::from_range(lo, hi)?;
    q.validate()?;
    Ok(q)
}

/// The sites of a config in `for_each_site` order.
pub fn sites(cfg: &Config) -> Vec<(String, SiteKind)> {
    let mut v = Vec::new();
    for_each_site(cfg, |n, k| v.push((n.name().to_string(), k)));
    v
}

/// The LUTs `(name, input site, function)` in `for_each_lut` order.
pub fn luts() -> Vec<(String, String, LutFn)> {
    let mut v = Vec::new();
    for_each_lut(|l| v.push((l.name().to_string(), l.input().name().to_string(), l.function())));
    v
}

/// Output parameters of a LUT function (fixed by `sites`).
pub fn lut_output_qparams(f: LutFn) -> QParams {
    match f {
        LutFn::Sigmoid | LutFn::SigmoidNeg => QParams::new(SIGMOID_SCALE, SIGMOID_ZP),
        LutFn::Tanh => QParams::new(TANH_SCALE, TANH_ZP),
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

fn sigmoid_neg(x: f32) -> f32 {
    1.0 / (1.0 + x.exp())
}

fn tanh(x: f32) -> f32 {
    x.tanh()
}

fn lut_fn(f: LutFn) -> fn(f32) -> f32 {
    match f {
        LutFn::Sigmoid => sigmoid,
        LutFn::SigmoidNeg => sigmoid_neg,
        LutFn::Tanh => tanh,
    }
}

fn exp(x: f32) -> f32 {
    x.exp()
}

/// A site's calibrated parameters, for the summary.
#[derive(Clone, Debug, PartialEq)]
pub struct SiteRange {
    pub name: String,
    pub kind: SiteKind,
    /// Observed (min, max) before widening; `None` for fixed sites.
    pub observed: Option<(f32, f32)>,
    pub qparams: QParams,
}

/// Per-output-channel symmetric int8 quantisation of one layer.
#[derive(Clone, Debug, PartialEq)]
pub struct QuantLayer {
    pub weights: Vec<i8>,
    pub scales: Vec<f32>,
    pub bias: Vec<i32>,
    pub multiplier: Vec<i32>,
    pub shift: Vec<i32>,
}

/// Symmetric per-channel weights, i32 biases and Q31 multipliers of one conv (OIHW / OIDHW,
/// output channel first) for the given input / output parameters.
pub fn quantize_layer(name: &str, w: &[f32], b: &[f32], input: QParams, output: QParams) -> Result<QuantLayer, HostError> {
    let c_out = b.len();
    if c_out == 0 || w.is_empty() || !w.len().is_multiple_of(c_out) {
        return Err(HostError::Input(format!("layer {name}: {} weights do not split into {c_out} output channels", w.len())));
    }
    let fan_in = w.len() / c_out;
    let (s_in, s_out) = (input.scale as f64, output.scale as f64);
    let mut q = QuantLayer {
        weights: Vec::with_capacity(w.len()),
        scales: Vec::with_capacity(c_out),
        bias: Vec::with_capacity(c_out),
        multiplier: Vec::with_capacity(c_out),
        shift: Vec::with_capacity(c_out),
    };
    for (o, (wo, &bo)) in w.chunks_exact(fan_in).zip(b).enumerate() {
        let max = wo.iter().fold(0f32, |m, v| m.max(v.abs()));
        let s_w = if max > 0.0 { max / 127.0 } else { 1.0 };
        q.scales.push(s_w);
        q.weights.extend(wo.iter().map(|&v| round_f64(v as f64 / s_w as f64).clamp(-127, 127) as i8));
        let bq = round_f64(bo as f64 / (s_in * s_w as f64));
        let bq = i32::try_from(bq).map_err(|_| {
            HostError::Input(format!(
                "layer {name}: bias of output channel {o} ({bo}) is {bq} in units of s_in·s_w and overflows i32"
            ))
        })?;
        q.bias.push(bq);
        let real = s_in * s_w as f64 / s_out;
        let m = quantize_multiplier(real)
            .map_err(|e| HostError::Input(format!("layer {name}: output channel {o}: multiplier {real:e}: {e}")))?;
        q.multiplier.push(m.multiplier);
        q.shift.push(m.shift);
    }
    check_accumulator_headroom(&q.weights, &q.bias, input.zero_point).map_err(|e| {
        HostError::Input(format!("layer {name}: {e} (input zero point {}); the int8 model would be unsafe", input.zero_point))
    })?;
    Ok(q)
}

/// A finished blob and what went into it.
#[derive(Clone, Debug)]
pub struct QuantizeOutput {
    pub blob: Vec<u8>,
    pub precision: Precision,
    /// Calibration source and number of frames (`None` for fp16).
    pub calib: Option<(String, usize)>,
    /// Site parameters (int8 only), in `for_each_site` order.
    pub sites: Vec<SiteRange>,
    /// Sites with NaN / ∞ values during calibration (f16 overflow), with their count.
    pub non_finite: Vec<(String, u64)>,
    pub tensors: usize,
    /// Bytes of the `L.w` tensors.
    pub weight_bytes: usize,
    /// Feature-extractor layers equalised before calibration (int8 only).
    pub equalised: Vec<crate::quant::equalize::Equalised>,
}

fn write_err(e: BlobWriteError) -> HostError {
    HostError::Input(format!("writing the blob: {e}"))
}

fn check_layers(model: &Model) -> Result<(), HostError> {
    model.config.validate().map_err(|e| HostError::Input(format!("model config: {e}")))?;
    let mut missing = None;
    for_each_layer(&model.config, |l| {
        let ok = model.tensors.get(&format!("{}.weight", l.name)).is_some_and(|w| w.len() == l.weight_len())
            && model.tensors.get(&format!("{}.bias", l.name)).is_some_and(|b| b.len() == l.c_out);
        if !ok && missing.is_none() {
            missing = Some(l.name);
        }
    });
    match missing {
        Some(n) => Err(HostError::Input(format!("model lacks the tensors of layer {n} or they are misshapen"))),
        None => Ok(()),
    }
}

/// fp16 or int8 blob of `model` (int8 calibrated on `calib`); the bytes only.
pub fn quantize_model(model: &Model, precision: Precision, calib: &CalibSource) -> Result<Vec<u8>, HostError> {
    Ok(quantize_model_report(model, precision, calib, true)?.blob)
}

/// Like [`quantize_model`], with what the summary prints; `equalize` (int8) runs the
/// cross-layer equalisation of the feature extractor first (`crate::quant::equalize`).
pub fn quantize_model_report(model: &Model, precision: Precision, calib: &CalibSource, equalize: bool) -> Result<QuantizeOutput, HostError> {
    check_layers(model)?;
    if model.trained_with_zero_uncertainty() && precision != Precision::F32 {
        // Its uncertainty heads never learned; the firmware engines always run them.
        return Err(HostError::Unsupported(format!(
            "{}: trained with U forced to 0 (the UGRSM ablation); the int8/fp16 engines have no U ≡ 0 switch, so it runs in f32 only (--precision f32)",
            model.name
        )));
    }
    match precision {
        Precision::Fp16 => fp16_blob(model),
        Precision::Int8 => {
            let frames = load_calib_frames(calib, model.config.c_in as usize)?;
            int8_blob_with(model, &frames, calib.describe(), equalize)
        }
        Precision::F32 => Err(HostError::Input("a firmware blob is int8 or fp16, not f32".into())),
    }
}

fn fp16_blob(model: &Model) -> Result<QuantizeOutput, HostError> {
    let mut bw = BlobWriter::new(BlobPrecision::Fp16, &model.config);
    let (mut tensors, mut weight_bytes) = (0, 0);
    let mut res = Ok(());
    for_each_layer(&model.config, |l| {
        if res.is_err() {
            return;
        }
        let w: Vec<f16> = model.weight(l.name).iter().map(|&v| f16::from_f32(v)).collect();
        if let Some(i) = w.iter().position(|v| !v.is_finite()) {
            res = Err(HostError::Input(format!(
                "layer {}: weight {} ({}) does not fit in f16",
                l.name,
                i,
                model.weight(l.name)[i]
            )));
            return;
        }
        weight_bytes += 2 * w.len();
        tensors += 2;
        res = bw
            .add_f16(&layer_key(l.id, LayerTensor::Weights), &w)
            .and_then(|bw| bw.add_f32(&layer_key(l.id, LayerTensor::Bias), model.bias(l.name)))
            .map(|_| ())
            .map_err(write_err);
    });
    res?;
    Ok(QuantizeOutput {
        blob: bw.finish(),
        precision: Precision::Fp16,
        calib: None,
        sites: Vec::new(),
        non_finite: Vec::new(),
        tensors,
        weight_bytes,
        equalised: Vec::new(),
    })
}

/// int8 blob from already prepared calibration frames (`source` names them in the report).
pub fn int8_blob_from_frames(model: &Model, frames: &[CalibFrame], source: String) -> Result<QuantizeOutput, HostError> {
    int8_blob_with(model, frames, source, true)
}

/// As [`int8_blob_from_frames`]; `equalize = false` skips the cross-layer equalisation of
/// the feature extractor (for comparisons).
pub fn int8_blob_with(model: &Model, frames: &[CalibFrame], source: String, equalize: bool) -> Result<QuantizeOutput, HostError> {
    let (model, equalised) = if equalize {
        crate::quant::equalize::equalize_features(model, |m, obs| {
            let channels = obs.channels.clone();
            let make = || crate::quant::equalize::ChannelRangeObserver::new(channels.clone());
            *obs = observe_frames_parallel(m, frames, make, crate::quant::equalize::ChannelRangeObserver::merge)?;
            Ok(())
        })?
    } else {
        (model.clone(), Vec::new())
    };
    let obs = calibrate_observed(&model, frames)?;
    let mut out = int8_blob_from_ranges(&model, &obs.ranges, obs.non_finite.into_iter().collect(), (source, frames.len()))?;
    out.equalised = equalised;
    Ok(out)
}

/// The int8 blob for given site ranges (`calib` = the calibration source and frame count,
/// for the summary).
pub fn int8_blob_from_ranges(
    model: &Model,
    ranges: &BTreeMap<String, (f32, f32)>,
    non_finite: Vec<(String, u64)>,
    calib: (String, usize),
) -> Result<QuantizeOutput, HostError> {
    check_layers(model)?;
    let cfg = model.config;

    // Sites.
    let mut site_params: BTreeMap<SiteId, QParams> = BTreeMap::new();
    let mut site_list = Vec::new();
    let mut site_ids = Vec::new();
    let mut unobserved = Vec::new();
    let mut ids = Vec::new();
    for_each_site(&cfg, |n, k| ids.push((n, k)));
    for (id, kind) in ids {
        let name = id.name().to_string();
        let (observed, qp) = match kind {
            SiteKind::Input => (None, INPUT_QPARAMS),
            SiteKind::Calibrated => match ranges.get(&name) {
                Some(&(lo, hi)) => {
                    let qp = qparams_for_range(lo, hi).map_err(|e| HostError::Input(format!("site {name} [{lo}, {hi}]: {e}")))?;
                    (Some((lo, hi)), qp)
                }
                None => {
                    unobserved.push(name);
                    continue;
                }
            },
        };
        site_params.insert(id, qp);
        site_ids.push(id);
        site_list.push(SiteRange { name, kind, observed, qparams: qp });
    }
    if !unobserved.is_empty() {
        let n = unobserved.len();
        let shown: Vec<&str> = unobserved.iter().take(6).map(|s| s.as_str()).collect();
        return Err(HostError::Input(format!(
            "calibration saw no values for {n} site(s) ({}{}): the fp16 engine does not report them to the observer",
            shown.join(", "),
            if n > shown.len() { ", …" } else { "" }
        )));
    }
    let qp = |site: SiteId| -> Result<QParams, HostError> {
        site_params.get(&site).copied().ok_or_else(|| HostError::Input(format!("site {site} is used but not defined by sites.rs")))
    };

    let mut bw = BlobWriter::new(BlobPrecision::Int8, &cfg);
    let (mut tensors, mut weight_bytes) = (0usize, 0usize);

    // Layers.
    let mut layers = Vec::new();
    for_each_layer(&cfg, |l| layers.push(l.id));
    for id in layers {
        let name = id.name();
        let (si, so) = layer_sites(id);
        let (pin, pout) = (qp(si)?, qp(so)?);
        let q = quantize_layer(name, model.weight(name), model.bias(name), pin, pout)?;
        bw.add_i8(&layer_key(id, LayerTensor::Weights), &q.weights).map_err(write_err)?;
        bw.add_i32(&layer_key(id, LayerTensor::Bias), &q.bias).map_err(write_err)?;
        bw.add_i32(&layer_key(id, LayerTensor::Multiplier), &q.multiplier).map_err(write_err)?;
        bw.add_i32(&layer_key(id, LayerTensor::Shift), &q.shift).map_err(write_err)?;
        bw.add_i32(&layer_key(id, LayerTensor::ZeroPoints), &[pin.zero_point, pout.zero_point]).map_err(write_err)?;
        tensors += 5;
        weight_bytes += q.weights.len();
    }

    // Sites.
    for (id, s) in site_ids.iter().zip(&site_list) {
        bw.add_f32(&site_key(*id), &[s.qparams.scale, s.qparams.zero_point as f32]).map_err(write_err)?;
        tensors += 1;
    }

    // LUTs.
    let mut lut_ids = Vec::new();
    for_each_lut(|l| lut_ids.push(l));
    for l in lut_ids {
        let f = l.function();
        let lut = build_lut(qp(l.input())?, lut_output_qparams(f), lut_fn(f));
        bw.add_i8(&lut_key(l), &lut).map_err(write_err)?;
        tensors += 1;
    }
    let cls = qp(SiteId::Reg16Cls)?;
    let e = build_exp_lut(cls.scale, exp);
    let table: Vec<i32> = e.q16.iter().map(|&v| v as i32).collect();
    bw.add_i32(EXP_KEY, &table).map_err(write_err)?;
    tensors += 1;

    let blob = bw.finish();
    Blob::parse(&blob).map_err(|e| HostError::Input(format!("the written blob does not parse back: {e}")))?;
    Ok(QuantizeOutput {
        blob,
        precision: Precision::Int8,
        calib: Some(calib),
        sites: site_list,
        non_finite,
        tensors,
        weight_bytes,
        equalised: Vec::new(),
    })
}

/// The summary the CLI prints (several lines, no trailing newline).
pub fn summary(out: &QuantizeOutput, model_label: &str, path: &Path) -> String {
    let mut s = String::new();
    s.push_str(&format!("wrote {} ({} blob of {model_label})\n", path.display(), out.precision.name()));
    match &out.calib {
        Some((src, n)) => s.push_str(&format!("  calibration: {src}, {n} frame(s), min/max range estimator\n")),
        None => s.push_str("  calibration: none (fp16)\n"),
    }
    s.push_str(&format!(
        "  {} tensors, blob {} bytes, weights {} bytes ({:.1} % of the blob)",
        out.tensors,
        out.blob.len(),
        out.weight_bytes,
        100.0 * out.weight_bytes as f64 / out.blob.len().max(1) as f64
    ));
    let mut cal: Vec<&SiteRange> = out.sites.iter().filter(|r| r.observed.is_some()).collect();
    if !cal.is_empty() {
        cal.sort_by(|a, b| (b.qparams.scale).total_cmp(&a.qparams.scale).then(a.name.cmp(&b.name)));
        let line = |r: &SiteRange| {
            let (lo, hi) = r.observed.unwrap_or((0.0, 0.0));
            format!("    {:<16} [{lo:>10.4}, {hi:>10.4}]  scale {:.3e}  zp {:>4}\n", r.name, r.qparams.scale, r.qparams.zero_point)
        };
        s.push_str(&format!("\n  {} sites; widest ranges:\n", out.sites.len()));
        for r in cal.iter().take(5) {
            s.push_str(&line(r));
        }
        s.push_str("  narrowest ranges:\n");
        for r in cal.iter().rev().take(5) {
            s.push_str(&line(r));
        }
        s.pop();
    }
    if !out.equalised.is_empty() {
        let worst = out.equalised.iter().fold(0f32, |m, e| m.max(e.spread_before));
        s.push_str(&format!(
            "\n  cross-layer equalisation: {} feature layers, largest channel-range spread {:.1}x before, {:.2}x after",
            out.equalised.len(),
            worst,
            out.equalised.iter().fold(0f32, |m, e| m.max(e.spread_after))
        ));
    }
    for (n, c) in &out.non_finite {
        s.push_str(&format!("\n  warning: {c} non-finite value(s) at {n} during calibration (ignored)"));
    }
    s
}

#[cfg(test)]
mod zero_uncertainty_tests {
    use super::*;
    use crate::model::ZERO_UNCERTAINTY_MARK;

    /// A model trained with U ≡ 0 gets no int8/fp16 blob: the engines have no U ≡ 0 switch
    /// and would run its untrained uncertainty heads.
    #[test]
    fn zero_uncertainty_models_are_not_quantised() {
        let plain = Model::seeded(urs_core::Config::DEFAULT, 11);
        let ablation = Model { origin: format!("{}, {ZERO_UNCERTAINTY_MARK}", plain.origin), ..plain };
        for prec in [Precision::Int8, Precision::Fp16] {
            assert!(matches!(quantize_model_report(&ablation, prec, &CalibSource::Procedural(1), false), Err(HostError::Unsupported(_))), "{prec:?}");
        }
    }
}
