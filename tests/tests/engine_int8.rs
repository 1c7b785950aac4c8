//! The int8 engine against the float reference, and its determinism.

use std::path::PathBuf;

use host_sim::engine::host::run_blob;
use host_sim::model::Model;
use host_sim::engine::pipeline::normalise;
use host_sim::engine::Precision;
use host_sim::quant::{quantize_model, CalibSource};
use host_sim::reference::{forward, ForwardOptions};

fn fixture_model() -> Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/parity/model.safetensors");
    Model::from_safetensors(&std::fs::read(p).unwrap()).unwrap()
}

#[test]
fn int8_engine_runs_and_tracks_the_float_reference() {
    let m = fixture_model();
    let blob = quantize_model(&m, Precision::Int8, &CalibSource::Procedural(2)).unwrap();
    let (l, r, _) = host_sim::data::procedural::render_pair(128, 64, 7, 1);
    let reference = forward(&m, &normalise(&l), &normalise(&r), ForwardOptions::default());
    let a = run_blob(&blob, &l, &r).unwrap();
    let n = a.disparity.data.len() as f32;
    let epe = a.disparity.data.iter().zip(&reference.disparity.data).map(|(x, y)| (x - y).abs()).sum::<f32>() / n;
    let rng = reference.disparity.data.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    eprintln!("int8 vs f32: EPE {epe:.4} px (reference disparities up to {rng:.2} px)");
    for (name, ours) in &a.stages {
        if let Some(want) = reference.stage(name) {
            let n = ours.len() as f32;
            let mean = ours.iter().zip(&want.data).map(|(x, y)| (x - y).abs()).sum::<f32>() / n;
            eprintln!("{name}: mean abs diff {mean:.4}");
        }
    }
    let b = run_blob(&blob, &l, &r).unwrap();
    assert_eq!(a.disparity.data, b.disparity.data, "int8 output must be bit-identical across runs");
    // Regression guard on this small seeded model (measured 0.44 px when written); the
    // product targets are measured by `host-sim compare` on the shared scenes.
    assert!(epe.is_finite() && epe < 0.6, "int8 vs f32 EPE {epe}");
}

#[test]
fn optimized_and_reference_kernel_sets_give_identical_frames() {
    use host_sim::engine::host::AlignedBlob;
    use urs_core::blob::Blob;
    use urs_core::engine::int8::{Int8Engine, KernelSet};
    use urs_core::engine::arena_size;
    use urs_core::kernels::Disp;

    let m = fixture_model();
    let bytes = quantize_model(&m, Precision::Int8, &CalibSource::Procedural(1)).unwrap();
    let aligned = AlignedBlob::new(&bytes);
    let (l, r, _) = host_sim::data::procedural::render_pair(96, 64, 11, 1);
    let mut outputs = Vec::new();
    for ks in [KernelSet::Optimized, KernelSet::Reference] {
        let blob = Blob::parse(aligned.bytes()).unwrap();
        let mut arena = vec![0u8; arena_size(&blob.config(), 96, 64, urs_core::engine::Precision::Int8)];
        let mut e = Int8Engine::new(blob, 96, 64, &mut arena).unwrap();
        e.set_kernels(ks);
        let mut d = vec![Disp::ZERO; 96 * 64];
        let mut u = vec![0u8; 96 * 64];
        e.run(&l.data, &r.data, &mut d, &mut u).unwrap();
        outputs.push((d, u));
    }
    assert!(outputs[0] == outputs[1], "optimised and reference int8 kernels disagree on a whole frame");
}

#[test]
fn int8_engine_refuses_bad_blobs_and_arenas() {
    use host_sim::engine::host::AlignedBlob;
    use urs_core::blob::Blob;
    use urs_core::engine::int8::Int8Engine;
    use urs_core::engine::{arena_size, EngineError, Precision as CorePrecision};

    let m = fixture_model();
    let fp16 = quantize_model(&m, Precision::Fp16, &CalibSource::Procedural(1)).unwrap();
    let a16 = AlignedBlob::new(&fp16);
    let mut arena = vec![0u8; 1 << 20];
    assert!(matches!(Int8Engine::new(Blob::parse(a16.bytes()).unwrap(), 64, 48, &mut arena), Err(EngineError::WrongPrecision)));
    let int8 = quantize_model(&m, Precision::Int8, &CalibSource::Procedural(1)).unwrap();
    let a8 = AlignedBlob::new(&int8);
    let need = arena_size(&m.config, 64, 48, CorePrecision::Int8);
    let mut small = vec![0u8; need - 64];
    assert!(matches!(Int8Engine::new(Blob::parse(a8.bytes()).unwrap(), 64, 48, &mut small), Err(EngineError::ArenaTooSmall { .. })));
    assert!(matches!(Int8Engine::new(Blob::parse(a8.bytes()).unwrap(), 65, 48, &mut arena), Err(EngineError::FrameSize { .. })));
    // A truncated or corrupted blob never reaches the engine.
    assert!(Blob::parse(&a8.bytes()[..a8.bytes().len() / 2]).is_err());
    let mut bad = a8.bytes().to_vec();
    let n = bad.len();
    bad[n - 100] ^= 0x40;
    assert!(Blob::parse(AlignedBlob::new(&bad).bytes()).is_err());
}

#[test]
fn frames_whose_scales_have_odd_pixel_counts_run_on_both_engines() {
    // 80×48: 15 pixels at 1/16, 60 at 1/8 — region lengths are not multiples of 16 bytes.
    let m = fixture_model();
    let (l, r, _) = host_sim::data::procedural::render_pair(80, 48, 5, 1);
    for p in [Precision::Int8, Precision::Fp16] {
        let blob = quantize_model(&m, p, &CalibSource::Procedural(1)).unwrap();
        let out = run_blob(&blob, &l, &r).unwrap();
        assert!(out.disparity.data.iter().all(|v| v.is_finite()));
    }
}

/// Every int8 quantisation site against the fp16 engine's value of it, on the embedded
/// default blobs. The GRU's convq reads r ⊙ h, so it is where a wrong gate shows: the reset
/// gate once read its sigmoid table at code + 128 instead of the table's `q as u8` order,
/// and gru4.convq fell to 2 dB (it is ~20 dB with the right lookup).
#[test]
fn int8_sites_track_the_fp16_engine() {
    use host_sim::engine::host::{run_blob_with, SiteCollector};
    let (l, r, _) = host_sim::data::procedural::render_pair(320, 240, 3, 1);
    let mut sites = Vec::new();
    for blob in [host_sim::model::DEFAULT_INT8_BLOB, host_sim::model::DEFAULT_FP16_BLOB] {
        let mut col = SiteCollector::default();
        run_blob_with(blob, &l, &r, &mut col).unwrap();
        sites.push(col.sites);
    }
    let sqnr = |name: &str| {
        let (q, f) = (&sites[0][name], &sites[1][name]);
        assert_eq!(q.len(), f.len(), "{name}");
        let signal: f64 = f.iter().map(|v| (*v as f64).powi(2)).sum();
        let noise: f64 = q.iter().zip(f).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum();
        10.0 * (signal / noise.max(1e-30)).log10()
    };
    for s in ["gru16", "gru8", "gru4"] {
        for gate in ["convz", "convr", "convq"] {
            let db = sqnr(&format!("{s}.{gate}"));
            eprintln!("{s}.{gate}: {db:.1} dB");
            assert!(db > 12.0, "{s}.{gate}: int8 vs fp16 SQNR {db:.1} dB");
        }
    }
}
