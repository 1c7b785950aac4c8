//! host-sim: the std side of URS-Stereo.
