//! The banded ConvGRU schedule (issue #12) against the whole-frame one: bit-identical
//! disparity and uncertainty, int8 and fp16, for several frame sizes (heights that are not
//! multiples of the band), band heights and configs, each run on a dirty arena.

use host_sim::data::procedural::render_pair;
use host_sim::engine::host::{AlignedBlob, HostFp16Weights};
use host_sim::engine::Precision as HostPrecision;
use host_sim::model::Model;
use host_sim::quant::{quantize_model, CalibSource};
use urs_core::blob::Blob;
use urs_core::config::Scale;
use urs_core::engine::fp16::Fp16Engine;
use urs_core::engine::int8::Int8Engine;
use urs_core::engine::{arena_size_banded, plan_banded, Precision};
use urs_core::kernels::Disp;
use urs_core::Config;

const WHOLE: usize = usize::MAX;

fn configs() -> Vec<(&'static str, Config)> {
    let mut wide_motion = Config::DEFAULT;
    wide_motion.stages[2].motion_kernel = 3;
    wide_motion.stages[2].iters = 3;
    let mut full4 = Config::DEFAULT;
    full4.stages[2].separable = false;
    full4.stages[1].separable = true;
    full4.stages[1].hidden = 24;
    let mut rgb = Config::DEFAULT;
    rgb.c_in = 3;
    rgb.stages[1].iters = 1;
    rgb.stages[2].hidden = 8;
    rgb.head = 8;
    vec![("default", Config::DEFAULT), ("motion3x3", wide_motion), ("full1/4+sep1/8", full4), ("rgb", rgb)]
}

type Out = (Vec<Disp>, Vec<u8>);

fn run_int8(blob: &[u8], w: usize, h: usize, band: usize, l: &[u8], r: &[u8]) -> Out {
    let blob = Blob::parse(blob).unwrap();
    let cfg = blob.config();
    let mut arena = vec![0xA5u8; arena_size_banded(&cfg, w, h, Precision::Int8, band)];
    let mut e = Int8Engine::with_band_rows(blob, w, h, Some(band), &mut arena).unwrap();
    let (mut d, mut u) = (vec![Disp::ZERO; w * h], vec![0u8; w * h]);
    e.run(l, r, &mut d, &mut u).unwrap();
    (d, u)
}

fn run_fp16(m: &Model, w: usize, h: usize, band: usize, l: &[u8], r: &[u8]) -> Out {
    let weights = HostFp16Weights::from_model(m);
    let mut arena = vec![0x5Au8; arena_size_banded(&m.config, w, h, Precision::Fp16, band)];
    let mut e = Fp16Engine::with_band_rows(&weights, m.config, w, h, Some(band), &mut arena).unwrap();
    let (mut d, mut u) = (vec![Disp::ZERO; w * h], vec![0u8; w * h]);
    e.run(l, r, &mut d, &mut u).unwrap();
    (d, u)
}

fn same(what: &str, a: &Out, b: &Out) {
    let bad = a.0.iter().zip(&b.0).filter(|(x, y)| x != y).count();
    assert_eq!(bad, 0, "{what}: {bad} disparities differ");
    assert!(a.1 == b.1, "{what}: uncertainty differs");
}

/// One config of [`configs`] (its own test, so the configs run on all test threads).
fn banded_matches_whole_frame(k: usize) {
    let (name, cfg) = configs().swap_remove(k);
    cfg.validate().unwrap();
    let m = Model::seeded(cfg, 11 + k as u64);
    let blob = quantize_model(&m, HostPrecision::Int8, &CalibSource::Procedural(1)).unwrap();
    let blob = AlignedBlob::new(&blob);
    for (w, h) in [(64, 48), (96, 80), (48, 112)] {
        let (l, r, _) = render_pair(w, h, 3 + k as u64, cfg.c_in as usize);
        let whole8 = run_int8(blob.bytes(), w, h, WHOLE, &l.data, &r.data);
        let whole16 = run_fp16(&m, w, h, WHOLE, &l.data, &r.data);
        assert!(plan_banded(&cfg, w, h, Precision::Int8, WHOLE).gru_band_at(Scale::S4).is_none());
        for band in [2, 3, 5, 8] {
            assert!(plan_banded(&cfg, w, h, Precision::Int8, band).gru_band_at(Scale::S4).is_some(), "{name} {w}x{h} band {band}");
            same(&format!("{name} int8 {w}x{h} band {band}"), &whole8, &run_int8(blob.bytes(), w, h, band, &l.data, &r.data));
            same(&format!("{name} fp16 {w}x{h} band {band}"), &whole16, &run_fp16(&m, w, h, band, &l.data, &r.data));
        }
    }
}

#[test]
fn banded_gru_is_bit_identical_to_the_whole_frame_schedule_default() {
    banded_matches_whole_frame(0);
}

#[test]
fn banded_gru_is_bit_identical_to_the_whole_frame_schedule_motion3x3() {
    banded_matches_whole_frame(1);
}

#[test]
fn banded_gru_is_bit_identical_to_the_whole_frame_schedule_full4_sep8() {
    banded_matches_whole_frame(2);
}

#[test]
fn banded_gru_is_bit_identical_to_the_whole_frame_schedule_rgb() {
    banded_matches_whole_frame(3);
}

#[test]
fn every_config_has_a_test() {
    assert_eq!(configs().len(), 4, "add a test function for the new config");
}
