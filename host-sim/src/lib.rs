//! host-sim: the std side of URS-Stereo.
pub mod model;
pub mod reference;
pub mod image_io;
pub mod disparity_io;
pub mod scenes;
pub mod metrics;
pub mod colormap;
pub mod procedural;
pub mod io_error;
pub mod commands;
pub mod error;
pub mod float_buffers;
pub mod pipeline;
pub mod engine_host;
pub mod blob_writer;
pub mod quantize;
pub mod audit;
