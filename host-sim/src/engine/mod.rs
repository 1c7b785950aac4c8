//! Running one frame: the precision it runs at, preparing a pair (channels, `--max-width`,
//! padding), the f32 reference or the core engine (`host`), and bringing the outputs back
//! to the input size (`pipeline`). `float_buffers` plans the reference's memory.
pub mod float_buffers;
pub mod host;
pub mod pipeline;
pub mod precision;

pub use precision::Precision;
