//! `host-sim bench`: median time per frame and per stage for the f32 reference and the
//! core engine (fp16, int8), measured side by side in one run, with MACs and GMAC/s.
//! Times are for comparison on the machine that runs it; nothing asserts them.

use std::time::Instant;

use serde_json::json;
use urs_core::engine::Stage;
use urs_core::kernels::simd::Simd;
use urs_core::network::ModuleCost;
use urs_core::{Config, FrameShape};

use crate::engine::host::{run_blob_timed, AlignedBlob};
use crate::error::HostError;
use crate::model::Model;
use crate::engine::pipeline::normalise;
use crate::reference::{forward, ForwardOptions};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        0.0
    } else {
        v[v.len() / 2]
    }
}

pub struct PrecisionBench {
    pub precision: &'static str,
    pub frame_ms: f64,
    /// Median ms per stage (engine paths only).
    pub stage_ms: Option<[f64; 11]>,
}

/// Which paths a bench times.
#[derive(Clone, Copy, Debug)]
pub struct Paths {
    pub f32: bool,
    pub fp16: bool,
    pub int8: bool,
}

/// Runs `repeats` frames per path on a procedural pair of the given size.
#[allow(clippy::too_many_arguments)]
/// `model` (the f32 reference) is needed only for `paths.f32`, each blob only for its path.
pub fn bench(cfg: &Config, model: Option<&Model>, int8: &[u8], fp16: &[u8], width: usize, height: usize, repeats: usize, paths: Paths) -> Result<Vec<PrecisionBench>, HostError> {
    let shape = FrameShape::new(width, height);
    let (l, r, _) = crate::data::procedural::render_pair(shape.padded_width, shape.padded_height, 1, cfg.c_in as usize);
    let mut out = Vec::new();
    let (ln, rn) = (normalise(&l), normalise(&r));
    if let (true, Some(model)) = (paths.f32, model) {
        let mut times = Vec::new();
        for _ in 0..repeats {
            let t0 = Instant::now();
            let _ = forward(model, &ln, &rn, ForwardOptions::default());
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        out.push(PrecisionBench { precision: "f32", frame_ms: median(&mut times), stage_ms: None });
    }
    for (name, blob, on) in [("fp16", fp16, paths.fp16), ("int8", int8, paths.int8)] {
        if !on {
            continue;
        }
        let aligned = AlignedBlob::new(blob);
        let mut frames = Vec::new();
        let mut per_stage: Vec<[f64; 11]> = Vec::new();
        for _ in 0..repeats {
            let (ms, timer) = run_blob_timed(aligned.bytes(), &l, &r)?;
            frames.push(ms);
            per_stage.push(timer.ms);
        }
        let mut st = [0.0; 11];
        for (i, v) in st.iter_mut().enumerate() {
            let mut col: Vec<f64> = per_stage.iter().map(|s| s[i]).collect();
            *v = median(&mut col);
        }
        out.push(PrecisionBench { precision: name, frame_ms: median(&mut frames), stage_ms: Some(st) });
    }
    Ok(out)
}

/// The int8 engine once per kernel variant in `variants` (each supported by the CPU),
/// interleaved frame by frame so that machine noise hits all alike; `restore` is selected
/// again at the end. Rows are named `int8:<variant>`.
pub fn bench_int8_kernels(cfg: &Config, int8: &[u8], width: usize, height: usize, repeats: usize, variants: &[Simd], restore: Simd) -> Result<Vec<PrecisionBench>, HostError> {
    let shape = FrameShape::new(width, height);
    let (l, r, _) = crate::data::procedural::render_pair(shape.padded_width, shape.padded_height, 1, cfg.c_in as usize);
    let aligned = AlignedBlob::new(int8);
    let mut frames = vec![Vec::new(); variants.len()];
    let mut per_stage: Vec<Vec<[f64; 11]>> = vec![Vec::new(); variants.len()];
    let mut run = || -> Result<(), HostError> {
        for _ in 0..repeats {
            for (i, &v) in variants.iter().enumerate() {
                crate::simd::select(v)?;
                let (ms, timer) = run_blob_timed(aligned.bytes(), &l, &r)?;
                frames[i].push(ms);
                per_stage[i].push(timer.ms);
            }
        }
        Ok(())
    };
    let res = run();
    crate::simd::select(restore)?;
    res?;
    Ok(variants
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let mut st = [0.0; 11];
            for (k, x) in st.iter_mut().enumerate() {
                let mut col: Vec<f64> = per_stage[i].iter().map(|s| s[k]).collect();
                *x = median(&mut col);
            }
            PrecisionBench { precision: int8_row_name(v), frame_ms: median(&mut frames[i]), stage_ms: Some(st) }
        })
        .collect())
}

fn int8_row_name(v: Simd) -> &'static str {
    match v {
        Simd::Portable => "int8:portable",
        Simd::Avx2 => "int8:avx2",
        Simd::Avx512Vnni => "int8:avx512vnni",
        Simd::ArmDsp => "int8:arm-dsp",
        Simd::Helium => "int8:helium",
    }
}

/// Table and JSON of a bench run.
/// `costs`: the executed MACs per stage ([`crate::eval::audit::executed_module_costs`]:
/// recomputation counted in the stage that runs it), so GMAC/s per stage is work per time
/// of that stage.
pub fn report(costs: &[ModuleCost; 11], width: usize, height: usize, repeats: usize, rows: &[PrecisionBench]) -> (String, serde_json::Value) {
    let shape = FrameShape::new(width, height);
    let total_macs: u64 = costs.iter().map(|c| c.macs).sum();
    let mut t = format!(
        "bench {}x{} (padded {}x{}), median of {repeats} frames, one thread\n{:<15} {:<10} {:>10} {:>10} {:>8}\n",
        width, height, shape.padded_width, shape.padded_height, "precision", "stage", "ms", "exec MMAC", "GMAC/s"
    );
    let mut js = Vec::new();
    for r in rows {
        let mut stages = Vec::new();
        if let Some(st) = r.stage_ms {
            for (i, s) in Stage::ALL.iter().enumerate() {
                let macs = costs[i].macs;
                let g = if st[i] > 0.0 { macs as f64 / (st[i] * 1e6) } else { 0.0 };
                t.push_str(&format!("{:<15} {:<10} {:>10.2} {:>10.2} {:>8.2}\n", r.precision, s.name(), st[i], macs as f64 / 1e6, g));
                stages.push(json!({"stage": s.name(), "ms": st[i], "macs": macs, "gmacs": g}));
            }
        }
        let g = total_macs as f64 / (r.frame_ms * 1e6);
        t.push_str(&format!("{:<15} {:<10} {:>10.2} {:>10.2} {:>8.2}\n", r.precision, "frame", r.frame_ms, total_macs as f64 / 1e6, g));
        js.push(json!({"precision": r.precision, "frame_ms": r.frame_ms, "macs": total_macs, "gmacs": g, "stages": stages}));
    }
    let f32_ms = rows.iter().find(|r| r.precision == "f32").map(|r| r.frame_ms).unwrap_or(0.0);
    for r in rows.iter().filter(|r| r.precision != "f32" && f32_ms > 0.0) {
        t.push_str(&format!("speed-up of {} over the f32 reference: {:.2}x\n", r.precision, f32_ms / r.frame_ms));
    }
    // `int8` runs the selected kernels; `int8:<variant>` rows (bench --all-kernels) the others.
    if let Some(int8) = rows.iter().find(|r| r.precision == "int8") {
        for r in rows.iter().filter(|r| r.precision.starts_with("int8:")) {
            t.push_str(&format!("speed-up of int8 over {}: {:.2}x\n", r.precision, r.frame_ms / int8.frame_ms));
        }
    }
    (t, json!({"width": width, "height": height, "repeats": repeats, "results": js}))
}
