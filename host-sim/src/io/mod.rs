//! Files: PNG images, disparity maps (PFM, PNG), colour-mapped pictures, and the file
//! error type every loader returns.
pub mod colormap;
pub mod disparity;
pub mod error;
pub mod image;
