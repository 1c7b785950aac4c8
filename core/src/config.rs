//! `Config`: the single source of truth for every width, radius and iteration count of
//! the network (spec §2). It is serialised into both model file formats; the float
//! reference, the trainer and the engine all derive their shapes from it.

use crate::error::ConfigError;

/// The three refinement scales, coarse to fine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Scale {
    S16 = 0,
    S8 = 1,
    S4 = 2,
}

impl Scale {
    pub const ALL: [Scale; 3] = [Scale::S16, Scale::S8, Scale::S4];
    /// Down-sampling factor of the scale.
    pub const fn factor(self) -> usize {
        match self {
            Scale::S16 => 16,
            Scale::S8 => 8,
            Scale::S4 => 4,
        }
    }
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Per-scale settings: features, context, ConvGRU and (at 1/8, 1/4) the UGRSM window.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StageConfig {
    /// Channels of the feature trunk at this scale (also the context input).
    pub trunk: u16,
    /// Channels of the linear matching features `F^(s)`.
    pub feat: u16,
    /// Correlation groups `G` of the cost volume used at this scale.
    pub groups: u16,
    /// ConvGRU hidden width.
    pub hidden: u16,
    /// Motion-encoder output channels.
    pub motion: u16,
    /// Motion-encoder kernel size (1 or 3).
    pub motion_kernel: u8,
    /// ConvGRU iterations `N_s`.
    pub iters: u8,
    /// Context, gates and head use depthwise-separable 3×3 blocks instead of full 3×3.
    pub separable: bool,
    /// Lookup radius of the geometry feature `G_i` (in volume samples).
    pub lookup_radius: u8,
    /// Local volume radius `r` (candidates `k ∈ [-r, r]`); unused at 1/16.
    pub radius: u8,
    /// Candidate spacing `δ_s` in pixels of this scale; unused at 1/16.
    pub delta: f32,
    /// Offset bound `O_max` of `ΔO_init = O_max · tanh(·)`; unused at 1/16.
    pub offset_max: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Config {
    /// Input channels: 1 (gray) or 3 (RGB).
    pub c_in: u8,
    /// Maximum disparity in full-resolution pixels (multiple of 16).
    pub dmax: u16,
    /// Stem channels at 1/2 (never stored whole by the engine).
    pub stem: u16,
    /// Stages in the order 1/16, 1/8, 1/4.
    pub stages: [StageConfig; 3],
    /// Channels of the light 3D regularisation at 1/16.
    pub reg3d: u16,
    /// Hidden channels of the disparity heads (`ΔD`).
    pub head: u16,
    /// Hidden channels of the uncertainty / offset head of the UGRSM.
    pub unc: u16,
    /// Mono head widths (input is `F^(4)` ⊕ up2(`F^(8)`)).
    pub mono: [u16; 3],
    /// Hidden channels of each mutual-refinement branch.
    pub mutual: u16,
    /// Mutual refinement iterations.
    pub mutual_iters: u8,
    /// Pixels with `U < conf_threshold` take part in the mono scale/shift fit.
    pub conf_threshold: f32,
    /// Hidden channels of the DEM slant head.
    pub dem: u16,
}

/// The largest channel count a layer width of a valid config may have (a context conv has
/// `4·hidden`, up to 2048); keeps every size of the arena plan bounded.
pub const MAX_CHANNELS: u16 = 512;

impl Config {
    /// URS-Tiny, the default configuration (0.494 GMAC at 320×240, gray, Dmax 160: `host-sim info`).
    pub const DEFAULT: Config = Config {
        c_in: 1,
        dmax: 160,
        stem: 16,
        stages: [
            StageConfig {
                trunk: 48,
                feat: 32,
                groups: 8,
                hidden: 32,
                motion: 24,
                motion_kernel: 3,
                iters: 1,
                separable: false,
                lookup_radius: 2,
                radius: 0,
                delta: 1.0,
                offset_max: 0.0,
            },
            StageConfig {
                trunk: 32,
                feat: 32,
                groups: 4,
                hidden: 32,
                motion: 24,
                motion_kernel: 3,
                iters: 2,
                separable: false,
                lookup_radius: 2,
                radius: 3,
                delta: 1.0,
                offset_max: 4.0,
            },
            StageConfig {
                trunk: 24,
                feat: 16,
                groups: 4,
                hidden: 16,
                motion: 16,
                motion_kernel: 1,
                iters: 2,
                separable: true,
                lookup_radius: 2,
                radius: 3,
                delta: 1.0,
                offset_max: 4.0,
            },
        ],
        reg3d: 8,
        head: 16,
        unc: 16,
        mono: [16, 16, 8],
        mutual: 16,
        mutual_iters: 1,
        conf_threshold: 0.5,
        dem: 16,
    };

    pub const fn stage(&self, s: Scale) -> &StageConfig {
        &self.stages[s.index()]
    }

    /// Disparity candidates of the 1/16 full volume: `d = 0 … Dmax/16 − 1`.
    pub const fn d16(&self) -> usize {
        self.dmax as usize / 16
    }

    /// Disparities fed into convolutions are divided by this (the scale's disparity range),
    /// so every conv input stays O(1) whatever `Dmax` is.
    pub fn disp_norm(&self, s: Scale) -> f32 {
        self.dmax as f32 / s.factor() as f32
    }

    /// Local-volume candidates `2r + 1` at a UGRSM scale.
    pub const fn candidates(&self, s: Scale) -> usize {
        2 * self.stages[s.index()].radius as usize + 1
    }

    /// Channels of the geometry feature `G_i` at scale `s`.
    pub const fn geo_channels(&self, s: Scale) -> usize {
        let st = &self.stages[s.index()];
        st.groups as usize * (2 * st.lookup_radius as usize + 1)
    }

    /// Input channels of the mono head.
    pub const fn mono_in(&self) -> usize {
        self.stages[2].feat as usize + self.stages[1].feat as usize
    }

    /// Checks every field; a model file's config goes through this before anything is sized.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.c_in != 1 && self.c_in != 3 {
            return Err(ConfigError::InputChannels(self.c_in));
        }
        if self.dmax < 16 || self.dmax % 16 != 0 || self.dmax > 1024 {
            return Err(ConfigError::Dmax(self.dmax));
        }
        let widths = [
            self.stem,
            self.reg3d,
            self.head,
            self.unc,
            self.mono[0],
            self.mono[1],
            self.mono[2],
            self.mutual,
            self.dem,
        ];
        for w in widths {
            if w == 0 || w > MAX_CHANNELS {
                return Err(ConfigError::Width(w));
            }
        }
        if self.mutual_iters > 8 {
            return Err(ConfigError::Iterations(self.mutual_iters));
        }
        if !in_range(self.conf_threshold, 0.0, false, 1.0) {
            return Err(ConfigError::Threshold);
        }
        for (i, st) in self.stages.iter().enumerate() {
            for w in [st.trunk, st.feat, st.hidden, st.motion] {
                if w == 0 || w > MAX_CHANNELS {
                    return Err(ConfigError::Width(w));
                }
            }
            if st.groups == 0 || st.feat % st.groups != 0 {
                return Err(ConfigError::Groups { feat: st.feat, groups: st.groups });
            }
            if st.motion_kernel != 1 && st.motion_kernel != 3 {
                return Err(ConfigError::Kernel(st.motion_kernel));
            }
            if st.iters == 0 || st.iters > 16 {
                return Err(ConfigError::Iterations(st.iters));
            }
            if st.lookup_radius > 8 {
                return Err(ConfigError::Radius(st.lookup_radius));
            }
            if i > 0 {
                if st.radius == 0 || st.radius > 8 || st.lookup_radius > st.radius {
                    return Err(ConfigError::Radius(st.radius));
                }
                if !in_range(st.delta, 0.0, false, 8.0) {
                    return Err(ConfigError::Delta);
                }
                if !in_range(st.offset_max, 0.0, true, 64.0) {
                    return Err(ConfigError::OffsetBound);
                }
            }
            let geo = self.geo_channels(Scale::ALL[i]);
            if geo > MAX_CHANNELS as usize {
                return Err(ConfigError::Width(geo as u16));
            }
        }
        Ok(())
    }
}

impl Default for Config {
    fn default() -> Self {
        Config::DEFAULT
    }
}

/// Shapes of one frame: the input padded to a multiple of 16 and every scale below it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrameShape {
    /// Input size as given.
    pub width: usize,
    pub height: usize,
    /// Padded size (multiples of 16) the network runs on.
    pub padded_width: usize,
    pub padded_height: usize,
}

impl FrameShape {
    pub const fn new(width: usize, height: usize) -> FrameShape {
        FrameShape {
            width,
            height,
            padded_width: (width + 15) / 16 * 16,
            padded_height: (height + 15) / 16 * 16,
        }
    }
    /// `(width, height)` at down-sampling factor `f` (1, 2, 4, 8 or 16).
    pub const fn at(&self, f: usize) -> (usize, usize) {
        (self.padded_width / f, self.padded_height / f)
    }
    pub const fn pixels_at(&self, f: usize) -> usize {
        (self.padded_width / f) * (self.padded_height / f)
    }
}

/// `lo < x <= hi` (`lo <= x <= hi` with `incl_lo`) for finite non-negative bounds, on the
/// bits: non-negative floats order like their bit patterns, and every negative value and
/// NaN fails, exactly as the float comparison. No floating point, so validating a config
/// needs no FPU and links no soft-float helper on targets without one.
fn in_range(x: f32, lo: f32, incl_lo: bool, hi: f32) -> bool {
    let mut b = x.to_bits();
    if b == 0x8000_0000 {
        b = 0; // -0.0 == 0.0
    }
    if b >> 31 != 0 {
        return false;
    }
    let (l, h) = (lo.to_bits(), hi.to_bits());
    (if incl_lo { b >= l } else { b > l }) && b <= h
}
