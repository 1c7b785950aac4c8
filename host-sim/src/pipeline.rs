//! From two images to a full-resolution disparity and uncertainty: channel conversion,
//! optional down-scaling (`--max-width`), padding to a multiple of 16, the network, and
//! cropping / rescaling back to the input resolution.

use std::time::Instant;

use urs_core::FrameShape;

use crate::disparity_io::DispMap;
use crate::error::HostError;
use crate::image_io::Image;
use crate::model::Model;
use crate::reference::{self, ForwardOptions, Tensor};

/// Numeric path a frame runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// The float reference (host-sim).
    F32,
    /// The core engine, f16 storage.
    Fp16,
    /// The core engine, int8.
    Int8,
}

impl Precision {
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Fp16 => "fp16",
            Precision::Int8 => "int8",
        }
    }
    pub fn parse(s: &str) -> Result<Precision, HostError> {
        match s {
            "f32" => Ok(Precision::F32),
            "fp16" => Ok(Precision::Fp16),
            "int8" => Ok(Precision::Int8),
            _ => Err(HostError::Input(format!("unknown precision `{s}` (expected f32, fp16 or int8)"))),
        }
    }
}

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

pub fn predict(model: &Model, left: &Image, right: &Image, opt: &PredictOptions) -> Result<Prediction, HostError> {
    check_pair(left, right)?;
    let c_in = model.config.c_in as usize;
    let (mut l, mut r) = (to_channels(left, c_in), to_channels(right, c_in));
    let (w0, h0) = (left.width, left.height);
    if let Some(mw) = opt.max_width {
        if mw < 16 {
            return Err(HostError::Input(format!("--max-width {mw} is below 16")));
        }
        if w0 > mw {
            let h = ((h0 as f64 * mw as f64 / w0 as f64).round() as usize).max(16);
            l = l.resize_area(mw, h);
            r = r.resize_area(mw, h);
        }
    }
    let shape = FrameShape::new(l.width, l.height);
    let (lp, rp) = (l.pad_replicate(shape.padded_width, shape.padded_height), r.pad_replicate(shape.padded_width, shape.padded_height));
    let t0 = Instant::now();
    let out = match opt.precision {
        Precision::F32 => reference::forward(model, &normalise(&lp), &normalise(&rp), opt.forward),
        Precision::Fp16 => {
            let f = crate::engine_host::run_fp16(model, &lp, &rp)?;
            reference::Outputs { stages: Vec::new(), disparity: f.disparity, uncertainty: f.uncertainty }
        }
        Precision::Int8 => {
            return Err(HostError::Unsupported(
                "precision int8 needs the quantized engine, which this build does not have yet; use --precision f32 or fp16".into(),
            ))
        }
    };
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let as_map = |t: &Tensor| DispMap { width: t.w, height: t.h, data: t.data.clone() };
    let mut disparity = as_map(&out.disparity).crop(l.width, l.height);
    let mut uncertainty = as_map(&out.uncertainty).crop(l.width, l.height);
    if (l.width, l.height) != (w0, h0) {
        disparity = disparity.resize_bilinear_scaled(w0, h0);
        // Uncertainty is a probability-like map: resample without scaling the values.
        let s = uncertainty.width as f32 / w0 as f32;
        uncertainty = uncertainty.resize_bilinear_scaled(w0, h0);
        uncertainty.data.iter_mut().for_each(|v| *v = (*v * s).clamp(0.0, 1.0));
    }
    Ok(Prediction { disparity, uncertainty, ms })
}
