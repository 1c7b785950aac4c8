//! Whole-frame benchmarks of the embedded default model at 320×240, one per precision:
//! the f32 host reference, the fp16 engine and the int8 engine.
//!
//! The engines are created once (blob parsed, validated, arena planned) outside the timing
//! loop; only `run` is timed, as a device would run frame after frame. A frame takes
//! 0.2–1 s on a host core, so the sample count is small.
//!
//! ```text
//! cargo bench -p host-sim --bench frame
//! cargo bench -p host-sim --bench frame -- --sample-size 10 --measurement-time 5
//! ```

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use host_sim::engine::host::AlignedBlob;
use host_sim::model::{default_model, DEFAULT_FP16_BLOB, DEFAULT_INT8_BLOB};
use host_sim::engine::pipeline::normalise;
use host_sim::data::procedural::render_pair;
use host_sim::reference::{forward, ForwardOptions};
use urs_core::blob::Blob;
use urs_core::engine::fp16::Fp16Engine;
use urs_core::engine::int8::Int8Engine;
use urs_core::engine::{arena_size, Precision};
use urs_core::kernels::Disp;

const W: usize = 320;
const H: usize = 240;

fn bench_frame(c: &mut Criterion) {
    let (left, right, _) = render_pair(W, H, 1, 1);
    assert_eq!((left.width, left.height, left.channels), (W, H, 1), "procedural pair shape");

    let mut grp = c.benchmark_group("frame_320x240");
    grp.sample_size(10).measurement_time(Duration::from_secs(10)).warm_up_time(Duration::from_secs(2));

    // f32 host reference (normalisation is part of the frame, as in `predict`).
    let model = default_model().expect("embedded default model");
    grp.bench_function("f32_reference", |b| {
        b.iter(|| {
            let (l, r) = (normalise(black_box(&left)), normalise(black_box(&right)));
            forward(&model, &l, &r, ForwardOptions::default())
        })
    });

    let mut disp = vec![Disp::ZERO; W * H];
    let mut unc = vec![0u8; W * H];

    // fp16 engine on the embedded fp16 blob.
    let fp16_blob = AlignedBlob::new(DEFAULT_FP16_BLOB);
    let blob = Blob::parse(fp16_blob.bytes()).expect("fp16 blob");
    let cfg = blob.config();
    let mut arena = vec![0u8; arena_size(&cfg, W, H, Precision::Fp16)];
    let mut engine = Fp16Engine::new(&blob, cfg, W, H, &mut arena).expect("fp16 engine");
    grp.bench_function("fp16_engine", |b| b.iter(|| engine.run(black_box(&left.data), &right.data, &mut disp, &mut unc).unwrap()));
    drop(engine);

    // int8 engine on the embedded int8 blob.
    let int8_blob = AlignedBlob::new(DEFAULT_INT8_BLOB);
    let blob = Blob::parse(int8_blob.bytes()).expect("int8 blob");
    let cfg = blob.config();
    let mut arena = vec![0u8; arena_size(&cfg, W, H, Precision::Int8)];
    let mut engine = Int8Engine::new(blob, W, H, &mut arena).expect("int8 engine");
    grp.bench_function("int8_engine", |b| b.iter(|| engine.run(black_box(&left.data), &right.data, &mut disp, &mut unc).unwrap()));

    grp.finish();
}

criterion_group!(benches, bench_frame);
criterion_main!(benches);
