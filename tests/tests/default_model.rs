//! The embedded default model's firmware blobs are what quantising the embedded float
//! model gives today (regenerate with `host-sim quantize --precision int8|fp16 --out
//! models/default.{int8,fp16}.urs`).

use host_sim::model::{default_model, DEFAULT_FP16_BLOB, DEFAULT_INT8_BLOB};
use host_sim::engine::Precision;
use host_sim::quant::{quantize_model, CalibSource};

#[test]
fn embedded_blobs_match_the_embedded_float_model() {
    let m = default_model().unwrap();
    let fp16 = quantize_model(&m, Precision::Fp16, &CalibSource::default()).unwrap();
    assert!(fp16 == DEFAULT_FP16_BLOB, "models/default.fp16.urs is stale");
    let int8 = quantize_model(&m, Precision::Int8, &CalibSource::default()).unwrap();
    assert!(int8 == DEFAULT_INT8_BLOB, "models/default.int8.urs is stale");
}
