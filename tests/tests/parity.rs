//! Parity with PyTorch: the fixture in `tests/fixtures/parity/` was exported by
//! `train/make_fixture.py` (a folded model, a procedural pair, and every stage output
//! computed in float64 by the PyTorch `URSStereo`). The float reference must reproduce
//! every stage to 1e-3 px (uncertainties to 1e-3 absolute). No torch is needed here.

use std::collections::HashMap;
use std::path::PathBuf;

use host_sim::model::Model;
use host_sim::reference::{forward, ForwardOptions, Tensor};
use safetensors::SafeTensors;

fn fixture(name: &str) -> Vec<u8> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/parity").join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
}

fn tensors(bytes: &[u8]) -> HashMap<String, (Vec<usize>, Vec<f32>)> {
    let st = SafeTensors::deserialize(bytes).expect("fixture is safetensors");
    st.tensors()
        .into_iter()
        .map(|(n, t)| {
            let v = t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            (n, (t.shape().to_vec(), v))
        })
        .collect()
}

fn image(t: &(Vec<usize>, Vec<f32>)) -> Tensor {
    let (s, v) = t;
    Tensor { c: s[0], h: s[1], w: s[2], data: v.iter().map(|p| (p - 128.0) / 128.0).collect() }
}

#[test]
fn float_reference_reproduces_pytorch_at_every_stage() {
    let model = Model::from_safetensors(&fixture("model.safetensors")).expect("fixture model loads");
    let io = tensors(&fixture("io.safetensors"));
    let out = forward(&model, &image(&io["left"]), &image(&io["right"]), ForwardOptions::default());
    let mut checked = 0;
    let mut report = Vec::new();
    for (name, ours) in &out.stages {
        let Some((shape, want)) = io.get(name) else { panic!("fixture lacks stage {name}") };
        assert_eq!(shape.iter().product::<usize>(), ours.data.len(), "{name}: shape {shape:?}");
        let diff = ours.data.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        report.push(format!("{name}: {diff:.2e}"));
        assert!(diff <= 1e-3, "stage {name}: max abs difference {diff} > 1e-3\n{}", report.join("\n"));
        checked += 1;
    }
    eprintln!("{}", report.join("\n"));
    assert_eq!(checked, io.len() - 2, "every fixture stage is compared");
}
