//! Typed errors of the core. Every failure on input is one of these; nothing panics.

/// A `Config` field out of range.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ConfigError {
    InputChannels(u8),
    Dmax(u16),
    Width(u16),
    Groups { feat: u16, groups: u16 },
    Kernel(u8),
    Iterations(u8),
    Radius(u8),
    Delta,
    OffsetBound,
    Threshold,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::InputChannels(c) => write!(f, "input channels must be 1 or 3, got {c}"),
            ConfigError::Dmax(d) => write!(f, "dmax must be a multiple of 16 in 16..=1024, got {d}"),
            ConfigError::Width(w) => write!(f, "channel width {w} out of range 1..=512"),
            ConfigError::Groups { feat, groups } => {
                write!(f, "{feat} feature channels cannot be split into {groups} correlation groups")
            }
            ConfigError::Kernel(k) => write!(f, "motion-encoder kernel must be 1 or 3, got {k}"),
            ConfigError::Iterations(n) => write!(f, "iteration count {n} out of range"),
            ConfigError::Radius(r) => write!(f, "radius {r} out of range (1..=8, lookup radius <= window radius)"),
            ConfigError::Delta => write!(f, "candidate spacing delta must be in (0, 8]"),
            ConfigError::OffsetBound => write!(f, "offset bound must be in [0, 64]"),
            ConfigError::Threshold => write!(f, "confidence threshold must be in (0, 1]"),
        }
    }
}
