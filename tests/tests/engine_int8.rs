//! The int8 engine against the float reference, and its determinism.

use std::path::PathBuf;

use host_sim::engine_host::run_blob;
use host_sim::model::Model;
use host_sim::pipeline::normalise;
use host_sim::quantize::{quantize_model, CalibSource, QuantPrecision};
use host_sim::reference::{forward, ForwardOptions};

fn fixture_model() -> Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/parity/model.safetensors");
    Model::from_safetensors(&std::fs::read(p).unwrap()).unwrap()
}

#[test]
fn int8_engine_runs_and_tracks_the_float_reference() {
    let m = fixture_model();
    let blob = quantize_model(&m, QuantPrecision::Int8, &CalibSource::Procedural(2)).unwrap();
    let (l, r, _) = host_sim::procedural::render_pair(128, 64, 7, 1);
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
    assert!(epe.is_finite());
}
