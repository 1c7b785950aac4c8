//! From two images to a full-resolution disparity and uncertainty: channel conversion,
//! optional down-scaling (`--max-width`), padding to a multiple of 16, the network, and
//! cropping / rescaling back to the input resolution.

use std::time::Instant;

use urs_core::FrameShape;

use crate::io::disparity::DispMap;
use crate::error::HostError;
use crate::io::image::Image;
use crate::model::Model;
use super::Precision;
use crate::reference::{self, ForwardOptions, Tensor};

#[derive(Clone, Copy, Debug)]
pub struct PredictOptions {
    pub precision: Precision,
    /// Down-scale pairs wider than this before running; the disparity is scaled back.
    pub max_width: Option<usize>,
    pub forward: ForwardOptions,
}

impl Default for PredictOptions {
    fn default() -> Self {
        PredictOptions { precision: Precision::F32, max_width: None, forward: ForwardOptions::default() }
    }
}

/// A dense prediction at the input resolution.
pub struct Prediction {
    pub disparity: DispMap,
    /// Uncertainty in [0, 1], same layout as `disparity`.
    pub uncertainty: DispMap,
    /// Wall time of the network alone.
    pub ms: f64,
}

/// Converts an image to the network's channel count.
pub fn to_channels(img: &Image, c_in: usize) -> Image {
    match (img.channels, c_in) {
        (1, 1) | (3, 3) => img.clone(),
        (_, 1) => img.to_gray(),
        _ => img.to_rgb(),
    }
}

/// `x = (p − 128) / 128`, HWC bytes → `[C, H, W]`.
pub fn normalise(img: &Image) -> Tensor {
    Tensor::from_fn(img.channels, img.height, img.width, |c, y, x| (img.at(x, y, c) as f32 - 128.0) / 128.0)
}

pub fn check_pair(left: &Image, right: &Image) -> Result<(), HostError> {
    if left.width == 0 || left.height == 0 {
        return Err(HostError::Input("the left image is empty".into()));
    }
    if (left.width, left.height) != (right.width, right.height) {
        return Err(HostError::Input(format!(
            "left image is {}x{} but right image is {}x{}: a rectified pair must have one size",
            left.width, left.height, right.width, right.height
        )));
    }
    if left.width < 16 || left.height < 16 {
        return Err(HostError::Input(format!("images of {}x{} are too small (at least 16x16)", left.width, left.height)));
    }
    Ok(())
}

/// A pair prepared for the network: channel-converted, optionally down-scaled, padded.
pub struct Prepared {
    pub left: Image,
    pub right: Image,
    /// Size the network sees before padding (after `--max-width`).
    pub run_width: usize,
    pub run_height: usize,
    /// Input size, which the outputs are brought back to.
    pub width: usize,
    pub height: usize,
}

/// Smallest width `--max-width` may ask for: 64 px gives the 1/16 level 4 columns. Below
/// that the coarse search has almost nothing to match and the disparities, multiplied back
/// by the down-scaling factor, are nonsense (`--max-width 16` on a 384 px pair gave
/// 1131–1216 px). An input narrower than this is run as it is (never up-scaled).
pub const MIN_RUN_WIDTH: usize = 64;
/// Smallest height a `--max-width` down-scaling may produce (one 1/16 row).
pub const MIN_RUN_HEIGHT: usize = 16;

pub fn prepare(c_in: usize, left: &Image, right: &Image, max_width: Option<usize>) -> Result<Prepared, HostError> {
    check_pair(left, right)?;
    let (mut l, mut r) = (to_channels(left, c_in), to_channels(right, c_in));
    let (w0, h0) = (left.width, left.height);
    if let Some(mw) = max_width {
        if mw < MIN_RUN_WIDTH {
            return Err(HostError::Input(format!(
                "--max-width {mw} is below {MIN_RUN_WIDTH}: the 1/16 level would have fewer than {} columns, too few to resolve any disparity (the output would be noise scaled by the down-scaling factor)",
                MIN_RUN_WIDTH / 16
            )));
        }
        if w0 > mw {
            let h = (h0 as f64 * mw as f64 / w0 as f64).round() as usize;
            if h < MIN_RUN_HEIGHT {
                return Err(HostError::Input(format!(
                    "--max-width {mw} shrinks the {w0}x{h0} pair to {mw}x{h}: below the {MIN_RUN_HEIGHT} rows the network needs; use a larger --max-width"
                )));
            }
            l = l.resize_area(mw, h);
            r = r.resize_area(mw, h);
        }
    }
    let shape = FrameShape::new(l.width, l.height);
    Ok(Prepared {
        run_width: l.width,
        run_height: l.height,
        left: l.pad_replicate(shape.padded_width, shape.padded_height),
        right: r.pad_replicate(shape.padded_width, shape.padded_height),
        width: w0,
        height: h0,
    })
}

fn as_map(t: &Tensor) -> DispMap {
    DispMap { width: t.w, height: t.h, data: t.data.clone() }
}

/// Crops a padded full-resolution disparity and brings it back to the input resolution
/// (values scaled with the width when `--max-width` down-scaled the pair).
pub fn finish_disparity(p: &Prepared, disparity: &Tensor) -> DispMap {
    let d = as_map(disparity).crop(p.run_width, p.run_height);
    if (p.run_width, p.run_height) != (p.width, p.height) {
        d.resize_bilinear_scaled(p.width, p.height)
    } else {
        d
    }
}

/// Crops padded outputs and brings them back to the input resolution.
pub fn finish(p: &Prepared, disparity: &Tensor, uncertainty: &Tensor) -> (DispMap, DispMap) {
    let d = finish_disparity(p, disparity);
    let mut u = as_map(uncertainty).crop(p.run_width, p.run_height);
    if (p.run_width, p.run_height) != (p.width, p.height) {
        // Uncertainty is a probability-like map: resample without scaling the values.
        let s = u.width as f32 / p.width as f32;
        u = u.resize_bilinear_scaled(p.width, p.height);
        u.data.iter_mut().for_each(|v| *v = (*v * s).clamp(0.0, 1.0));
    }
    (d, u)
}

/// The float model and/or the firmware blobs that run it on the engine.
pub struct ModelSet {
    pub config: urs_core::Config,
    pub label: String,
    pub float: Option<Model>,
    pub int8: Option<Vec<u8>>,
    pub fp16: Option<Vec<u8>>,
}

impl ModelSet {
    /// The float model, or why this set has none.
    pub fn float(&self) -> Result<&Model, HostError> {
        self.float.as_ref().ok_or_else(|| HostError::Input(format!("{} is a firmware blob: precision f32 needs a safetensors model", self.label)))
    }
    /// The blob of an engine precision, or why this set has none.
    pub fn blob(&self, p: Precision) -> Result<&[u8], HostError> {
        let b = match p {
            Precision::F32 => None,
            Precision::Int8 => self.int8.as_deref(),
            Precision::Fp16 => self.fp16.as_deref(),
        };
        b.ok_or_else(|| HostError::Input(format!("{} has no {} form: quantize it with `host-sim quantize --precision {}`", self.label, p.name(), p.name())))
    }
}

/// Runs a prepared pair on one path; returns padded disparity / uncertainty and the stages.
pub fn run_prepared(models: &ModelSet, p: &Prepared, precision: Precision, forward_opt: ForwardOptions) -> Result<(reference::Outputs, f64), HostError> {
    let t0 = Instant::now();
    let out = match precision {
        Precision::F32 => {
            let m = models.float()?;
            // A model trained with U ≡ 0 runs as it was trained.
            let opt = ForwardOptions { zero_uncertainty: forward_opt.zero_uncertainty || m.trained_with_zero_uncertainty() };
            reference::forward(m, &normalise(&p.left), &normalise(&p.right), opt)
        }
        _ => {
            let blob = models.blob(precision)?;
            let f = crate::engine::host::run_blob(blob, &p.left, &p.right)?;
            let stages = f.stages.into_iter().map(|(n, v)| {
                let t = Tensor { c: 1, h: 1, w: v.len(), data: v };
                (n, t)
            });
            reference::Outputs { stages: stages.collect(), disparity: f.disparity, uncertainty: f.uncertainty }
        }
    };
    Ok((out, t0.elapsed().as_secs_f64() * 1e3))
}

pub fn predict(models: &ModelSet, left: &Image, right: &Image, opt: &PredictOptions) -> Result<Prediction, HostError> {
    let p = prepare(models.config.c_in as usize, left, right, opt.max_width)?;
    let (out, ms) = run_prepared(models, &p, opt.precision, opt.forward)?;
    let (disparity, uncertainty) = finish(&p, &out.disparity, &out.uncertainty);
    Ok(Prediction { disparity, uncertainty, ms })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Model, ZERO_UNCERTAINTY_MARK};

    fn pair(w: usize, h: usize) -> (Image, Image) {
        let img = |shift: usize| Image { width: w, height: h, channels: 1, data: (0..w * h).map(|i| ((i % w + shift) * 37 % 251 + i / w * 3) as u8).collect() };
        (img(3), img(0))
    }

    /// A model whose origin says it was trained with U ≡ 0 runs the f32 path with U ≡ 0 (its
    /// untrained uncertainty heads must not move the centres); the same weights without the
    /// mark run the heads. (The quantiser's refusal is tested in `quant`.)
    #[test]
    fn zero_uncertainty_models_run_as_trained() {
        let plain = Model::seeded(urs_core::Config::DEFAULT, 11);
        let ablation = Model { origin: format!("{}, {ZERO_UNCERTAINTY_MARK}", plain.origin), ..plain.clone() };
        let set = |m: &Model| ModelSet { config: m.config, label: "t".into(), float: Some(m.clone()), int8: None, fp16: None };
        let (l, r) = pair(64, 48);
        let p = prepare(1, &l, &r, None).unwrap();
        let (a, _) = run_prepared(&set(&ablation), &p, Precision::F32, ForwardOptions::default()).unwrap();
        let (b, _) = run_prepared(&set(&plain), &p, Precision::F32, ForwardOptions::default()).unwrap();
        let (c, _) = run_prepared(&set(&plain), &p, Precision::F32, ForwardOptions { zero_uncertainty: true }).unwrap();
        assert_eq!(a.disparity.data, c.disparity.data);
        assert!(a.uncertainty.data.iter().all(|&u| u == 0.0));
        assert_ne!(a.uncertainty.data, b.uncertainty.data);
    }
}
