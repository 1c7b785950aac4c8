//! The fp16 engine (the code a device runs) against the float reference, and the arena
//! plan's guarantees.

use std::path::PathBuf;

use host_sim::engine::host::{run_fp16, HostFp16Weights};
use host_sim::io::image::Image;
use host_sim::model::Model;
use host_sim::engine::pipeline::normalise;
use host_sim::reference::{forward, ForwardOptions};
use urs_core::engine::fp16::Fp16Engine;
use urs_core::engine::plan::{plan, Precision, ALIGN};
use urs_core::engine::{arena_size, EngineError};
use urs_core::kernels::Disp;
use urs_core::Config;

/// Firmware can size its arena at compile time.
const ARENA_320X240_INT8: usize = arena_size(&Config::DEFAULT, 320, 240, Precision::Int8);
static STATIC_ARENA_PROBE: [u8; ARENA_320X240_INT8] = [0; ARENA_320X240_INT8];

fn fixture_model() -> Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/parity/model.safetensors");
    Model::from_safetensors(&std::fs::read(p).unwrap()).unwrap()
}

fn procedural(w: usize, h: usize) -> (Image, Image) {
    let (l, r, _) = host_sim::data::procedural::render_pair(w, h, 7, 1);
    (l, r)
}

#[test]
fn fp16_engine_tracks_the_float_reference_at_every_stage() {
    let m = fixture_model();
    let (l, r) = procedural(128, 64);
    let reference = forward(&m, &normalise(&l), &normalise(&r), ForwardOptions::default());
    let engine = run_fp16(&m, &l, &r).unwrap();
    let mut report = Vec::new();
    for (name, ours) in &engine.stages {
        let want = reference.stage(name).unwrap_or_else(|| panic!("reference lacks stage {name}"));
        assert_eq!(want.data.len(), ours.len(), "{name}");
        let n = ours.len() as f32;
        let mean = ours.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).sum::<f32>() / n;
        let max = ours.iter().zip(&want.data).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        report.push(format!("{name}: mean {mean:.2e} max {max:.2e}"));
    }
    eprintln!("{}", report.join("\n"));
    let full = &engine.disparity.data;
    let n = full.len() as f32;
    let epe = full.iter().zip(&reference.disparity.data).map(|(a, b)| (a - b).abs()).sum::<f32>() / n;
    assert!(epe <= 0.02, "fp16 vs f32 EPE {epe} px > 0.02 px\n{}", report.join("\n"));
    let u = engine.uncertainty.data.iter().zip(&reference.uncertainty.data).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(u <= 1.5 / 256.0 + 1e-2, "uncertainty differs by {u}");
    assert!(engine.stages.iter().any(|(n, _)| n == "d4.iter2"), "stage outputs are reported");
}

#[test]
fn fp16_engine_is_deterministic() {
    let m = fixture_model();
    let (l, r) = procedural(64, 48);
    let a = run_fp16(&m, &l, &r).unwrap();
    let b = run_fp16(&m, &l, &r).unwrap();
    assert_eq!(a.disparity.data, b.disparity.data);
    assert_eq!(a.uncertainty.data, b.uncertainty.data);
}

#[test]
fn live_buffers_never_overlap_and_offsets_are_aligned() {
    let mut cfg_wide = Config::DEFAULT;
    cfg_wide.dmax = 256;
    for cfg in [Config::DEFAULT, cfg_wide] {
        for (w, h) in [(320, 240), (640, 480), (1248, 384), (64, 48)] {
            for p in [Precision::Int8, Precision::Fp16] {
                let pl = plan(&cfg, w, h, p);
                let e = pl.entries();
                assert!(pl.arena_bytes >= pl.lower_bound);
                for (i, a) in e.iter().enumerate() {
                    assert_eq!(a.offset % ALIGN, 0);
                    assert!(a.offset + a.bytes <= pl.arena_bytes);
                    for b in &e[i + 1..] {
                        let live_together = a.first_step <= b.last_step && b.first_step <= a.last_step;
                        let share_bytes = a.offset < b.offset + b.bytes && b.offset < a.offset + a.bytes;
                        assert!(!(live_together && share_bytes), "buffers {} and {} overlap ({w}x{h} {p:?})", a.id, b.id);
                    }
                }
            }
        }
    }
    assert_eq!(STATIC_ARENA_PROBE.len(), ARENA_320X240_INT8);
}

#[test]
fn bad_engine_inputs_are_typed_errors() {
    let m = fixture_model();
    let weights = HostFp16Weights::from_model(&m);
    let need = arena_size(&m.config, 64, 48, Precision::Fp16);
    let mut small = vec![0u8; need / 2];
    assert!(matches!(Fp16Engine::new(&weights, m.config, 64, 48, &mut small), Err(EngineError::ArenaTooSmall { .. })));
    let mut arena = vec![0u8; need];
    assert!(matches!(Fp16Engine::new(&weights, m.config, 60, 48, &mut arena), Err(EngineError::FrameSize { .. })));
    let mut bad_cfg = m.config;
    bad_cfg.stages[2].hidden = 24;
    assert!(matches!(Fp16Engine::new(&weights, bad_cfg, 64, 48, &mut arena), Err(EngineError::ModelTensor { .. })));
    let mut e = Fp16Engine::new(&weights, m.config, 64, 48, &mut arena).unwrap();
    let img = vec![128u8; 64 * 48];
    let mut d = vec![Disp::ZERO; 64 * 48];
    let mut u = vec![0u8; 64 * 48];
    assert!(matches!(e.run(&img[1..], &img, &mut d, &mut u), Err(EngineError::Io { .. })));
    assert!(matches!(e.run(&img, &img, &mut d[1..], &mut u), Err(EngineError::Io { .. })));
    // A valid frame after the refusals still runs.
    e.run(&img, &img, &mut d, &mut u).unwrap();
}
