//! The float reference: the mathematical definition of URS-Stereo in f32, naive and
//! readable, independent of the core's kernels. It is the oracle for every other path.

pub mod network;
pub mod ops;
pub mod tensor;

pub use network::{forward, ForwardOptions, Outputs};
pub use tensor::{Tensor, Volume};
