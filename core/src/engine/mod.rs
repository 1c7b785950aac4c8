//! The engine: runs a whole URS-Stereo frame from a model and one caller-owned arena.
//!
//! - [`plan`]: buffers, lifetimes and offsets (`const fn`, so `arena_size` sizes statics;
//!   [`try_arena_size`] for run-time sizes);
//! - [`arena`]: disjoint typed regions of the arena;
//! - [`band`]: row bands of separable blocks (the banded ConvGRU and the line-buffer conv
//!   chains live in `stages::gru` and `blocks`; `plan::plan_banded` picks their band rows);
//! - [`sites`]: the int8 quantisation sites and LUTs (what a blob holds);
//! - [`int8`]: the int8 executor (integer-only at run time, parameters prepared at creation);
//! - [`fp16`]: the fp16 executor (f16 storage, f32 accumulation);
//! - `run_frame` (here): the one stage order both executors follow.
//!
//! Creation validates everything once (config, frame size, model tensors, parameters,
//! arena size); `run` then executes the fixed schedule of `plan` and cannot run out of
//! memory.

pub mod arena;
pub mod band;
mod blocks;
mod stages;
pub mod fp16;
pub mod int8;
pub mod plan;
pub mod sites;

use crate::config::{Config, FrameShape, Scale};
use crate::kernels::Disp;
use arena::Arena;
use crate::kernels::KernelError;

pub use plan::{arena_size, arena_size_banded, default_band_rows, plan_banded, try_arena_size, try_arena_size_banded, Plan, Precision};

/// A stage boundary, reported to an [`Observer`] (logging, cycle counters, logic-analyser
/// pins). The stages are the modules of the layer table, so per-stage times line up with the
/// per-module MACs.
pub type Stage = crate::network::Module;

/// A view of an intermediate tensor handed to an [`Observer`].
pub enum Probe<'a> {
    F16(&'a [half::f16]),
    F32(&'a [f32]),
    /// int8 values with their site's parameters.
    I8(&'a [i8], crate::quant::QParams),
    Disp(&'a [crate::kernels::Disp]),
}

/// Hooks at stage boundaries and at the named stage outputs of `docs/NETWORK.md`.
/// Every method has an empty default; pass [`NoObserver`] when nothing is wanted.
pub trait Observer {
    fn stage_begin(&mut self, _stage: Stage) {}
    fn stage_end(&mut self, _stage: Stage) {}
    fn tensor(&mut self, _name: &str, _data: Probe<'_>) {}
    /// Whether `tensor` should also receive every quantisation site (calibration), not
    /// only the stage outputs; off by default because it costs time.
    fn wants_tensors(&self) -> bool {
        false
    }
    /// Whether the observer has seen all it needs, asked after every stage: `true` ends
    /// the frame there (`run` returns `Ok` without writing the outputs). For measurements
    /// of the early stages only, such as the calibration pass of the cross-layer
    /// equalisation, which needs the feature extractor alone.
    fn finished(&self) -> bool {
        false
    }
}

/// Conv multiply-accumulates an engine executed during its last frame, per module of the
/// layer table ([`crate::network::Module::ALL`] order): what the recomputed halos of the
/// banded schedule cost shows as the difference to the whole-frame schedule.
#[derive(Default)]
pub struct MacCount([core::cell::Cell<u64>; 11]);

impl MacCount {
    pub(crate) fn add(&self, module: crate::network::Module, macs: u64) {
        if let Some(i) = crate::network::Module::ALL.iter().position(|&m| m == module) {
            let c = &self.0[i];
            c.set(c.get().saturating_add(macs));
        }
    }
    pub(crate) fn reset(&self) {
        for c in &self.0 {
            c.set(0);
        }
    }
    /// Per module, in [`crate::network::Module::ALL`] order.
    pub fn get(&self) -> [u64; 11] {
        core::array::from_fn(|i| self.0[i].get())
    }
}

pub struct NoObserver;
impl Observer for NoObserver {}

/// Why the engine refused to be created or to run.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EngineError {
    Config(crate::error::ConfigError),
    /// The frame size is zero, not a multiple of 16, or larger than the engine supports.
    FrameSize { width: usize, height: usize },
    ArenaTooSmall { needed: usize, provided: usize },
    /// The arena plan of this frame overflows the address space (an absurd frame size).
    PlanOverflow { width: usize, height: usize },
    /// An input or output slice has the wrong length.
    Io { what: &'static str, expected: usize, actual: usize },
    /// The model lacks a tensor or has one of the wrong size.
    ModelTensor { layer: &'static str },
    /// An int8 conv layer's tensors fail `check` (missing, sizes, zero points, multipliers,
    /// accumulator headroom, output site): the blob is refused at creation.
    ConvParams { layer: crate::network::LayerId, check: &'static str },
    /// A quantisation site's `q.S` entry fails `check`.
    SiteParams { site: crate::engine::sites::SiteId, check: &'static str },
    /// A LUT entry `lut.T` fails `check`.
    LutTable { lut: crate::engine::sites::LutId, check: &'static str },
    /// The model was made for another precision.
    WrongPrecision,
    /// A region of the arena is not aligned for its element type (a bug, never input).
    Misaligned { what: &'static str },
    /// A region or an input of a layer is shorter than the schedule needs (a bug).
    Region { what: &'static str, needed: usize, available: usize },
    /// Channels `[from, from + n)` asked of a buffer or layer with `available` (a bug).
    Channels { from: usize, n: usize, available: usize },
    /// The schedule named a layer the table does not have (a bug).
    UnknownLayer,
    /// An int8 parameter of `op` cannot run (a multiplier too large, a scale not positive):
    /// the blob is refused at creation.
    Param { op: &'static str },
    /// A kernel refused a layer's call.
    Layer { layer: &'static str, error: KernelError },
    /// An fp16 tensor became NaN (weights that overflow f16 on this input).
    NonFinite { tensor: &'static str },
    /// The schedule asked for a buffer the plan does not have (a bug, never input).
    MissingBuffer(plan::BufId),
    /// Two buffers in use together share bytes (a bug, never input).
    PlanConflict(plan::BufId, plan::BufId),
    /// Debug builds: buffer `id` was asked for in a stage running at plan steps
    /// `first..=last`, outside the buffer's planned lifetime (a bug, never input).
    BufferLifetime { id: plan::BufId, first: u16, last: u16 },
    Kernel(KernelError),
    /// The model blob was refused by the parser.
    Blob(crate::blob::BlobError),
}

impl From<crate::blob::BlobError> for EngineError {
    fn from(e: crate::blob::BlobError) -> Self {
        EngineError::Blob(e)
    }
}

impl From<KernelError> for EngineError {
    fn from(e: KernelError) -> Self {
        EngineError::Kernel(e)
    }
}

impl core::fmt::Display for EngineError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EngineError::Config(e) => write!(f, "invalid config: {e}"),
            EngineError::FrameSize { width, height } => {
                write!(f, "frame {width}x{height} unsupported: both sides must be positive multiples of 16, at most 4096")
            }
            EngineError::ArenaTooSmall { needed, provided } => {
                write!(f, "arena of {provided} bytes is too small: this frame needs {needed}")
            }
            EngineError::PlanOverflow { width, height } => write!(f, "the arena plan of a {width}x{height} frame overflows the address space"),
            EngineError::Io { what, expected, actual } => write!(f, "{what} has {actual} elements, expected {expected}"),
            EngineError::ModelTensor { layer } => write!(f, "model tensor for layer `{layer}` is missing or misshapen"),
            EngineError::ConvParams { layer, check } => write!(f, "int8 layer `{layer}`: {check}"),
            EngineError::SiteParams { site, check } => write!(f, "quantisation site `q.{site}`: {check}"),
            EngineError::LutTable { lut, check } => write!(f, "LUT `lut.{lut}`: {check}"),
            EngineError::WrongPrecision => write!(f, "model blob is for another precision"),
            EngineError::Misaligned { what } => write!(f, "{what}: arena region misaligned (engine bug)"),
            EngineError::Region { what, needed, available } => write!(f, "{what}: needs {needed} elements, the region has {available} (engine bug)"),
            EngineError::Channels { from, n, available } => write!(f, "channels {from}..{} of {available} (engine bug)", from + n),
            EngineError::UnknownLayer => write!(f, "the schedule named a layer the table lacks (engine bug)"),
            EngineError::Param { op } => write!(f, "model parameters of {op} cannot run (multiplier out of range)"),
            EngineError::Layer { layer, error } => write!(f, "layer `{layer}`: {error}"),
            EngineError::NonFinite { tensor } => write!(f, "fp16 tensor `{tensor}` is not finite (weights overflow f16)"),
            EngineError::MissingBuffer(id) => write!(f, "plan has no buffer {id} (engine bug)"),
            EngineError::PlanConflict(a, b) => write!(f, "buffers {a} and {b} overlap while both in use (engine bug)"),
            EngineError::BufferLifetime { id, first, last } => write!(f, "buffer {id} used at steps {first}..={last}, outside its planned lifetime (engine bug)"),
            EngineError::Kernel(e) => write!(f, "kernel: {e}"),
            EngineError::Blob(e) => write!(f, "model blob: {e}"),
        }
    }
}

/// Checks a frame size for the engine (the host pads to multiples of 16 before).
pub fn check_frame(width: usize, height: usize) -> Result<FrameShape, EngineError> {
    if width == 0 || height == 0 || width % 16 != 0 || height % 16 != 0 || width > 4096 || height > 4096 {
        return Err(EngineError::FrameSize { width, height });
    }
    Ok(FrameShape::new(width, height))
}

/// Validates a config for the engine.
pub fn check_config(cfg: &Config) -> Result<(), EngineError> {
    cfg.validate().map_err(EngineError::Config)
}

/// The stages of one frame that have numerics of their own; each executor (fp16, int8)
/// implements them over the same plan, and [`run_frame`] is the one schedule both follow.
/// The stage order and dataflow live in [`stages`]; this trait is the GRU's numerics.
pub(crate) trait Steps: blocks::Numeric {
    /// h = h0 = tanh(c[0:h]) of scale `s` at the hx site (from context part 0).
    #[allow(clippy::too_many_arguments)]
    fn gru_h0(&self, obs: &mut dyn Observer, s: Scale, ctx: &[Self::E], band: &mut [Self::E], scratch: &mut [i8], hx: &mut [Self::E]) -> Result<(), EngineError>;
    /// Local-volume sampling positions `(D − centre)/δ + r`.
    fn lookup_positions(&self, s: Scale, disp: &[Self::D], center: &[Self::D], pos: &mut [Self::D]);
    /// +0 the geometry feature looked up at `pos`, and `D/norm` as its last channel, over
    /// `rows` rows; rows `keep = (first, n)` of them are reported (the others are a band's halo).
    #[allow(clippy::too_many_arguments)]
    fn geometry(&self, obs: &mut dyn Observer, s: Scale, rows: usize, keep: (usize, usize), vol: &[Self::E], pos: &[Self::D], disp: &[Self::D], geodn: &mut [Self::E]) -> Result<(), EngineError>;
    /// +1 `D/norm` as hx's last channel (at the hx site); `geo_dn` is geometry's last channel.
    fn dn_hx(&self, s: Scale, disp: &[Self::D], geo_dn: &[Self::E], hx_dn: &mut [Self::E]) -> Result<(), EngineError>;
    /// Banded gates (every slice a packed band `hidden × rows × w`): `zc` (convz's output)
    /// plus `cz` becomes what [`Steps::band_update`] reads as z, in place.
    fn band_z(&self, obs: &mut dyn Observer, s: Scale, zc: &mut [Self::E], cz: &[Self::E]);
    /// `rc` (convr's output, `len` values per channel) becomes `r ⊙ h`; h's value `j` is
    /// `h[j / len · h_plane + h_at + j % len]`. Values `keep = (from, n)` of each channel
    /// are the band's own (reported), the others its halo.
    #[allow(clippy::too_many_arguments)]
    fn band_rh(&self, obs: &mut dyn Observer, s: Scale, len: usize, keep: (usize, usize), rc: &mut [Self::E], cr: &[Self::E], h: &[Self::E], h_plane: usize, h_at: usize);
    /// `out = (1 − z) ⊙ h + z ⊙ tanh(qc + cq)`, h indexed as in [`Steps::band_rh`].
    #[allow(clippy::too_many_arguments)]
    fn band_update(&self, obs: &mut dyn Observer, s: Scale, qc: &[Self::E], cq: &[Self::E], z: &[Self::E], h: &[Self::E], h_plane: usize, h_at: usize, out: &mut [Self::E]);
    /// +2 … +5 the gates and the update of iteration `it` (precision-specific buffers).
    fn gru_gates(&self, arena: &mut Arena<'_>, g: &GruScale, it: usize, obs: &mut dyn Observer) -> Result<(), EngineError>;
    /// +6 `D += ΔD`.
    fn head_update(&self, s: Scale, dd: &[Self::E], disp: &mut [Self::D]);
}

pub(crate) use stages::gru::GruScale;

/// Checks the caller's slices, then runs every stage in order, reporting stage boundaries.
pub(crate) fn run_frame(
    steps: &impl Steps,
    arena: &mut Arena<'_>,
    left: &[u8],
    right: &[u8],
    disparity: &mut [Disp],
    uncertainty: &mut [u8],
    obs: &mut dyn Observer,
) -> Result<(), EngineError> {
    use stages::{gru_stage, FeaturesStage, HeadStages, UgrsmStage, Volume16Stage};
    // A stage ends; an observer that has seen all it needs ends the frame there.
    macro_rules! end_stage {
        ($stage:expr) => {
            obs.stage_end($stage);
            if obs.finished() {
                return Ok(());
            }
        };
    }
    steps.macs().reset();
    let (cfg, shape) = (steps.cfg(), steps.shape());
    let npx = shape.pixels_at(1);
    let img_len = npx * cfg.c_in as usize;
    for (what, len) in [("left image", left.len()), ("right image", right.len())] {
        if len != img_len {
            return Err(EngineError::Io { what, expected: img_len, actual: len });
        }
    }
    for (what, len) in [("disparity output", disparity.len()), ("uncertainty output", uncertainty.len())] {
        if len != npx {
            return Err(EngineError::Io { what, expected: npx, actual: len });
        }
    }
    use plan::*;
    obs.stage_begin(Stage::Features);
    arena.enter(STEP_FEAT_R, STEP_FEAT_L + 7);
    steps.features_pass(arena, right, false, obs)?;
    steps.features_pass(arena, left, true, obs)?;
    end_stage!(Stage::Features);
    obs.stage_begin(Stage::Volume16);
    arena.enter(STEP_VOL, STEP_SOFTMAX);
    steps.volume16_stage(arena, obs)?;
    end_stage!(Stage::Volume16);
    for s in Scale::ALL {
        if s == Scale::S4 {
            // The 1/4 features and context, computed again from the images. Each part is
            // timed under the stage whose MACs it executes (features, context), so the
            // per-stage instructions per MAC are true; observers add up repeated stages.
            obs.stage_begin(Stage::Features);
            arena.enter(STEP_F4_L, STEP_F4_L);
            steps.features4_pass(arena, left, true, obs)?;
            end_stage!(Stage::Features);
            obs.stage_begin(Stage::Context);
            steps.context_stage(arena, Scale::S4, obs)?;
            end_stage!(Stage::Context);
            // The mono head needs only features: run it while the 1/4 stage's buffers are
            // not yet live (the mono stage is reported twice, head and fit).
            obs.stage_begin(Stage::Mono);
            arena.enter(STEP_MONO_HEAD, STEP_MONO_HEAD);
            steps.mono_head_stage(arena, obs)?;
            end_stage!(Stage::Mono);
        }
        if s != Scale::S16 {
            let st = if s == Scale::S8 { Stage::Ugrsm8 } else { Stage::Ugrsm4 };
            if s == Scale::S4 {
                obs.stage_begin(Stage::Features);
                arena.enter(STEP_F4_R, STEP_F4_R);
                steps.features4_pass(arena, right, false, obs)?;
                end_stage!(Stage::Features);
            }
            obs.stage_begin(st);
            arena.enter(step_ugrsm(s), step_ugrsm(s) + 4);
            steps.ugrsm_stage(arena, s, obs)?;
            end_stage!(st);
        }
        if s != Scale::S4 {
            // The context stage runs once per scale (observers add up repeated stages).
            obs.stage_begin(Stage::Context);
            arena.enter(step_context(s), step_context(s));
            steps.context_stage(arena, s, obs)?;
            end_stage!(Stage::Context);
        }
        let st = match s {
            Scale::S16 => Stage::Gru16,
            Scale::S8 => Stage::Gru8,
            Scale::S4 => Stage::Gru4,
        };
        obs.stage_begin(st);
        arena.enter(step_gru(s), step_gru(s) + 6);
        gru_stage(steps, arena, s, obs)?;
        end_stage!(st);
    }
    obs.stage_begin(Stage::Mono);
    arena.enter(STEP_MONO + 5, STEP_MONO + 5);
    steps.mono_stage(arena, obs)?;
    end_stage!(Stage::Mono);
    obs.stage_begin(Stage::Mutual);
    arena.enter(STEP_MUTUAL, STEP_MUTUAL + 2);
    steps.mutual_stage(arena, obs)?;
    end_stage!(Stage::Mutual);
    obs.stage_begin(Stage::Dem);
    arena.enter(STEP_DEM, STEP_DEM + 3);
    steps.dem_stage(arena, disparity, uncertainty, obs)?;
    obs.stage_end(Stage::Dem);
    Ok(())
}
