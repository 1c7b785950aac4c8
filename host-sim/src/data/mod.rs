//! Stereo data: the real scenes of `scenes.csv` and the procedural pair renderer.
pub mod procedural;
pub mod scenes;
