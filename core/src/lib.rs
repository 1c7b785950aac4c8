//! URS-Stereo core: `#![no_std]`, no heap, no `alloc`.
//!
//! - [`config`]: the `Config` (spec §2), single source of truth for every shape;
//! - [`network`]: the layer table (tensor names, shapes, parameter and MAC counts).
#![no_std]
#![forbid(unsafe_op_in_unsafe_fn)]

pub mod blob;
pub mod config;
pub mod engine;
pub mod error;
pub mod kernels;
pub mod network;
pub mod quant;

pub use config::{Config, FrameShape, Scale, StageConfig};
pub use error::ConfigError;
