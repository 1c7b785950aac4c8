//! Running the core engine from host-sim: the same code a device runs, fed from a float
//! model converted in memory (fp16) or from a firmware blob.

use std::collections::HashMap;

use half::f16;
use urs_core::engine::fp16::{Fp16Engine, Fp16Weights};
use std::time::Instant;

use urs_core::engine::{arena_size, Observer, Precision as EnginePrecision, Probe, Stage};
use urs_core::kernels::Disp;
use urs_core::network::for_each_layer;

use crate::error::HostError;
use crate::io::image::Image;
use crate::model::Model;
use crate::reference::Tensor;

/// f16 weights and f32 biases of every layer, converted from a float model.
pub struct HostFp16Weights {
    layers: HashMap<&'static str, (Vec<f16>, Vec<f32>)>,
}

impl HostFp16Weights {
    pub fn from_model(m: &Model) -> HostFp16Weights {
        let mut layers = HashMap::new();
        for_each_layer(&m.config, |l| {
            let w = m.weight(l.name).iter().map(|&v| f16::from_f32(v)).collect();
            layers.insert(l.name, (w, m.bias(l.name).to_vec()));
        });
        HostFp16Weights { layers }
    }
}

impl Fp16Weights for HostFp16Weights {
    fn layer(&self, name: &str) -> Option<(&[f16], &[f32])> {
        self.layers.get(name).map(|(w, b)| (w.as_slice(), b.as_slice()))
    }
}

/// Collects the engine's named stage outputs as f32 tensors.
#[derive(Default)]
pub struct StageCollector {
    pub stages: Vec<(String, Vec<f32>)>,
}

impl Observer for StageCollector {
    fn tensor(&mut self, name: &str, data: Probe<'_>) {
        let v = match data {
            Probe::F16(d) => d.iter().map(|x| x.to_f32()).collect(),
            Probe::F32(d) => d.to_vec(),
            Probe::I8(d, q) => d.iter().map(|&v| q.dequantize(v)).collect(),
            Probe::Disp(d) => d.iter().map(|v| v.to_num::<f32>()).collect(),
        };
        self.stages.push((name.to_string(), v));
    }
}

/// Output of one engine frame at the padded size.
pub struct EngineFrame {
    pub disparity: Tensor,
    pub uncertainty: Tensor,
    pub stages: Vec<(String, Vec<f32>)>,
    pub arena_bytes: usize,
}

/// Runs the fp16 engine on padded images (multiples of 16, `c_in` channels).
pub fn run_fp16(model: &Model, left: &Image, right: &Image) -> Result<EngineFrame, HostError> {
    let weights = HostFp16Weights::from_model(model);
    let (w, h) = (left.width, left.height);
    let size = arena_size(&model.config, w, h, EnginePrecision::Fp16);
    let mut arena = vec![0u8; size];
    let mut engine = Fp16Engine::new(&weights, model.config, w, h, &mut arena).map_err(|e| HostError::Input(format!("engine: {e}")))?;
    let mut disp = vec![Disp::ZERO; w * h];
    let mut unc = vec![0u8; w * h];
    let mut obs = StageCollector::default();
    engine
        .run_observed(&left.data, &right.data, &mut disp, &mut unc, &mut obs)
        .map_err(|e| HostError::Input(format!("engine: {e}")))?;
    Ok(EngineFrame {
        disparity: Tensor { c: 1, h, w, data: disp.iter().map(|d| d.to_num::<f32>()).collect() },
        uncertainty: Tensor { c: 1, h, w, data: unc.iter().map(|&u| u as f32 / 256.0).collect() },
        stages: obs.stages,
        arena_bytes: size,
    })
}

/// A copy of a blob in 16-byte aligned memory (the blob's typed views need it).
pub struct AlignedBlob {
    words: Vec<u128>,
    len: usize,
}

impl AlignedBlob {
    pub fn new(bytes: &[u8]) -> AlignedBlob {
        let mut words = vec![0u128; bytes.len().div_ceil(16)];
        let dst: &mut [u8] = bytemuck::cast_slice_mut(&mut words);
        dst[..bytes.len()].copy_from_slice(bytes);
        AlignedBlob { words, len: bytes.len() }
    }
    pub fn bytes(&self) -> &[u8] {
        let all: &[u8] = bytemuck::cast_slice(&self.words);
        &all[..self.len]
    }
}

fn engine_err(e: urs_core::engine::EngineError) -> HostError {
    HostError::Input(format!("engine: {e}"))
}

/// Runs a firmware blob (int8 or fp16) on padded images, reporting to `obs`; returns the
/// disparity, the uncertainty and the arena size.
pub fn run_blob_with(blob_bytes: &[u8], left: &Image, right: &Image, obs: &mut dyn Observer) -> Result<(Tensor, Tensor, usize), HostError> {
    let aligned;
    // Parse in place when already aligned (bench loops), else from an aligned copy.
    let bytes = if blob_bytes.as_ptr().align_offset(16) == 0 {
        blob_bytes
    } else {
        aligned = AlignedBlob::new(blob_bytes);
        aligned.bytes()
    };
    let blob = urs_core::blob::Blob::parse(bytes).map_err(|e| HostError::Input(format!("model blob: {e}")))?;
    let (w, h) = (left.width, left.height);
    let cfg = blob.config();
    let mut disp = vec![Disp::ZERO; w * h];
    let mut unc = vec![0u8; w * h];
    let size;
    match blob.precision() {
        urs_core::blob::BlobPrecision::Int8 => {
            size = arena_size(&cfg, w, h, EnginePrecision::Int8);
            let mut arena = vec![0u8; size];
            // The gates' element-wise ops as tables (host memory; bit-identical outputs).
            let mut tables = vec![0i8; urs_core::engine::int8::GATE_TABLE_BYTES];
            let mut e = urs_core::engine::int8::Int8Engine::new(blob, w, h, &mut arena).map_err(engine_err)?;
            e.attach_gate_tables(&mut tables).map_err(engine_err)?;
            e.run_observed(&left.data, &right.data, &mut disp, &mut unc, obs).map_err(engine_err)?;
        }
        urs_core::blob::BlobPrecision::Fp16 => {
            size = arena_size(&cfg, w, h, EnginePrecision::Fp16);
            let mut arena = vec![0u8; size];
            let mut e = Fp16Engine::new(&blob, cfg, w, h, &mut arena).map_err(engine_err)?;
            e.run_observed(&left.data, &right.data, &mut disp, &mut unc, obs).map_err(engine_err)?;
        }
    }
    Ok((
        Tensor { c: 1, h, w, data: disp.iter().map(|d| d.to_num::<f32>()).collect() },
        Tensor { c: 1, h, w, data: unc.iter().map(|&u| u as f32 / 256.0).collect() },
        size,
    ))
}

/// Runs a blob and collects its stage outputs.
pub fn run_blob(blob_bytes: &[u8], left: &Image, right: &Image) -> Result<EngineFrame, HostError> {
    let mut obs = StageCollector::default();
    let (disparity, uncertainty, arena_bytes) = run_blob_with(blob_bytes, left, right, &mut obs)?;
    Ok(EngineFrame { disparity, uncertainty, stages: obs.stages, arena_bytes })
}

/// Runs a blob once, timing the frame and its stages.
pub fn run_blob_timed(blob_bytes: &[u8], left: &Image, right: &Image) -> Result<(f64, StageTimer), HostError> {
    let mut timer = StageTimer::default();
    run_blob_with(blob_bytes, left, right, &mut timer)?;
    // The frame is the sum of its stages: engine creation (validation) is not timed.
    let ms = timer.ms.iter().sum();
    Ok((ms, timer))
}

/// Wall time per stage of one frame.
#[derive(Default)]
pub struct StageTimer {
    started: Vec<(Stage, Instant)>,
    pub ms: [f64; 11],
}

impl Observer for StageTimer {
    fn stage_begin(&mut self, stage: Stage) {
        self.started.push((stage, Instant::now()));
    }
    fn stage_end(&mut self, stage: Stage) {
        if let Some(pos) = self.started.iter().rposition(|(s, _)| *s == stage) {
            let (_, t0) = self.started.remove(pos);
            let i = Stage::ALL.iter().position(|s| *s == stage).unwrap_or(0);
            self.ms[i] += t0.elapsed().as_secs_f64() * 1e3;
        }
    }
}

/// Collects every quantisation site an engine reports (calibration-level detail), as f32,
/// concatenated per name in report order.
#[derive(Default)]
pub struct SiteCollector {
    pub sites: std::collections::BTreeMap<String, Vec<f32>>,
}

impl Observer for SiteCollector {
    fn wants_tensors(&self) -> bool {
        true
    }
    fn tensor(&mut self, name: &str, data: Probe<'_>) {
        let v = self.sites.entry(name.to_string()).or_default();
        match data {
            Probe::F16(d) => v.extend(d.iter().map(|x| x.to_f32())),
            Probe::F32(d) => v.extend_from_slice(d),
            Probe::I8(d, q) => v.extend(d.iter().map(|&x| q.dequantize(x))),
            Probe::Disp(d) => v.extend(d.iter().map(|x| x.to_num::<f32>())),
        }
    }
}
