//! host-sim: the std side of URS-Stereo.
pub mod model;
pub mod reference;
