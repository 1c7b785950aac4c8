//! host-sim: the std side of URS-Stereo.
//!
//! Layout (dependencies point downwards only):
//!
//! | module | what |
//! |---|---|
//! | [`cli`] | the commands of the `host-sim` binary, as library functions |
//! | [`eval`] | metrics, `eval --stages`, uncertainty sparsification, `compare`, `bench`, memory audit |
//! | [`quant`] | float model → fp16 / int8 firmware blob (calibration, equalisation, blob writer) |
//! | [`engine`] | one frame end to end: [`engine::Precision`], input preparation, the f32 reference or the core engine, output finishing |
//! | [`simd`] | run-time choice of the int8 kernels' instruction-set variant (CPU feature detection) |
//! | [`reference`](mod@reference) | the f32 reference network (the oracle) |
//! | [`model`] | float models: safetensors, config JSON, the embedded default |
//! | [`data`] | real scenes (`scenes.csv`) and the procedural renderer |
//! | [`io`] | images, disparity maps, pictures, file errors |
pub mod cli;
pub mod data;
pub mod engine;
pub mod error;
pub mod eval;
pub mod io;
pub mod model;
pub mod quant;
pub mod reference;
pub mod simd;
