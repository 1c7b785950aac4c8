//! The fp16 engine (the code a device runs) against the float reference, and the arena
//! plan's guarantees.

use std::path::PathBuf;

use host_sim::engine::host::{run_fp16, HostFp16Weights};
use host_sim::io::image::Image;
use host_sim::model::Model;
use host_sim::engine::pipeline::normalise;
use host_sim::reference::{forward, ForwardOptions};
use half::f16;
use urs_core::engine::fp16::{Fp16Engine, Fp16Weights};
use urs_core::engine::plan::{plan, Precision, ALIGN};
use urs_core::engine::{arena_size, try_arena_size, EngineError};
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

/// Two runs on one engine (the second on the arena the first left behind), then a fresh
/// engine on the same arena refilled with 0xA5: identical bytes every time.
#[test]
fn fp16_engine_is_deterministic_on_a_dirty_arena() {
    let m = fixture_model();
    let (l, r) = procedural(64, 48);
    let weights = HostFp16Weights::from_model(&m);
    let mut arena = vec![0u8; arena_size(&m.config, 64, 48, Precision::Fp16)];
    let out = || (vec![Disp::ZERO; 64 * 48], vec![0u8; 64 * 48]);
    let (mut a, mut b, mut c) = (out(), out(), out());
    {
        let mut e = Fp16Engine::new(&weights, m.config, 64, 48, &mut arena).unwrap();
        e.run(&l.data, &r.data, &mut a.0, &mut a.1).unwrap();
        e.run(&l.data, &r.data, &mut b.0, &mut b.1).unwrap();
    }
    arena.fill(0xA5);
    let mut e = Fp16Engine::new(&weights, m.config, 64, 48, &mut arena).unwrap();
    e.run(&l.data, &r.data, &mut c.0, &mut c.1).unwrap();
    assert!(a == b, "fp16 output changed on a reused arena");
    assert!(a == c, "fp16 output depends on stale arena bytes (0xA5 fill)");
    let host = run_fp16(&m, &l, &r).unwrap();
    assert_eq!(host.disparity.data, a.0.iter().map(|d| d.to_num::<f32>()).collect::<Vec<_>>());
}

/// The fixture's fp16 weights with one layer replaced.
struct Patched {
    base: HostFp16Weights,
    layer: &'static str,
    w: Vec<f16>,
    b: Vec<f32>,
}

impl Fp16Weights for Patched {
    fn layer(&self, name: &str) -> Option<(&[f16], &[f32])> {
        if name == self.layer {
            Some((&self.w, &self.b))
        } else {
            self.base.layer(name)
        }
    }
}

fn patched(m: &Model, layer: &'static str, f: impl Fn(&mut Vec<f16>, &mut Vec<f32>)) -> Patched {
    let base = HostFp16Weights::from_model(m);
    let (w, b) = base.layer(layer).unwrap();
    let (mut w, mut b) = (w.to_vec(), b.to_vec());
    f(&mut w, &mut b);
    Patched { base, layer, w, b }
}

/// A bias of 1e38 or an infinite weight overflows f16 activations and used to reach
/// `Disp::saturating_from_num` as NaN (a panic in `run`): refused by `new` now.
#[test]
fn fp16_weights_that_overflow_f16_are_refused_at_creation() {
    let m = fixture_model();
    let mut arena = vec![0u8; arena_size(&m.config, 64, 48, Precision::Fp16)];
    let cases: [(&'static str, fn(&mut Vec<f16>, &mut Vec<f32>)); 4] = [
        ("dem.slant", |_, b| b[0] = 1e38),
        ("fnet.stem", |_, b| b[0] = f32::INFINITY),
        ("gru4.head2", |w, _| w[0] = f16::INFINITY),
        ("mono.out", |w, _| w[0] = f16::NAN),
    ];
    for (layer, f) in cases {
        let p = patched(&m, layer, f);
        let r = Fp16Engine::new(&p, m.config, 64, 48, &mut arena);
        assert!(matches!(r, Err(EngineError::ModelTensor { layer: l }) if l == layer), "{layer}: {:?}", r.err());
    }
}

/// Finite weights large enough to overflow f16 activations (inf, then inf − inf = NaN
/// downstream): the frame is refused or saturated, never a panic.
#[test]
fn fp16_activation_overflow_is_an_error_not_a_panic() {
    let m = fixture_model();
    let (l, r) = procedural(64, 48);
    let mut arena = vec![0u8; arena_size(&m.config, 64, 48, Precision::Fp16)];
    for layer in ["fnet.stem", "dem.conv0", "gru16.head2"] {
        let p = patched(&m, layer, |w, b| {
            w.iter_mut().enumerate().for_each(|(i, v)| *v = f16::from_f32(if i % 2 == 0 { 60000.0 } else { -60000.0 }));
            b.iter_mut().for_each(|v| *v = 60000.0);
        });
        let mut e = Fp16Engine::new(&p, m.config, 64, 48, &mut arena).unwrap();
        let mut d = vec![Disp::ZERO; 64 * 48];
        let mut u = vec![0u8; 64 * 48];
        match e.run(&l.data, &r.data, &mut d, &mut u) {
            Ok(()) | Err(EngineError::NonFinite { .. }) => {}
            Err(other) => panic!("{layer}: unexpected {other:?}"),
        }
    }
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
    // The const used for statics is the runtime plan's size, and a static-sized arena runs
    // the embedded default blob at that size.
    assert_eq!(ARENA_320X240_INT8, plan(&Config::DEFAULT, 320, 240, Precision::Int8).arena_bytes + ALIGN - 1);
    assert_eq!(try_arena_size(&Config::DEFAULT, 320, 240, Precision::Int8), Ok(ARENA_320X240_INT8));
    let blob = host_sim::engine::host::AlignedBlob::new(host_sim::model::DEFAULT_INT8_BLOB);
    let mut arena = STATIC_ARENA_PROBE.to_vec();
    let e = urs_core::engine::int8::Int8Engine::new(urs_core::blob::Blob::parse(blob.bytes()).unwrap(), 320, 240, &mut arena);
    assert!(e.is_ok(), "{:?}", e.err());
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

/// An observer that is `finished` after the feature stage ends the frame there: no later
/// stage begins and the outputs are left as they were (the equalisation pass of
/// `host-sim quantize` relies on it).
#[test]
fn a_finished_observer_ends_the_frame_after_its_stage() {
    use urs_core::engine::{Observer, Stage};
    #[derive(Default)]
    struct StopAfterFeatures {
        begun: Vec<Stage>,
        done: bool,
    }
    impl Observer for StopAfterFeatures {
        fn stage_begin(&mut self, s: Stage) {
            self.begun.push(s);
        }
        fn stage_end(&mut self, s: Stage) {
            self.done |= s == Stage::Features;
        }
        fn finished(&self) -> bool {
            self.done
        }
    }
    let m = fixture_model();
    let (l, r) = procedural(64, 48);
    let weights = HostFp16Weights::from_model(&m);
    let mut arena = vec![0u8; arena_size(&m.config, 64, 48, Precision::Fp16)];
    let mut e = Fp16Engine::new(&weights, m.config, 64, 48, &mut arena).unwrap();
    let sentinel = Disp::from_num(-3);
    let (mut d, mut u) = (vec![sentinel; 64 * 48], vec![7u8; 64 * 48]);
    let mut obs = StopAfterFeatures::default();
    e.run_observed(&l.data, &r.data, &mut d, &mut u, &mut obs).unwrap();
    assert_eq!(obs.begun, vec![Stage::Features]);
    assert!(d.iter().all(|&v| v == sentinel) && u.iter().all(|&v| v == 7), "outputs written");
    // the same engine then runs whole frames again
    e.run(&l.data, &r.data, &mut d, &mut u).unwrap();
    assert!(d.iter().any(|&v| v != sentinel));
}
