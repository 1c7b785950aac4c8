//! URS-Stereo firmware support, `#![no_std]` and target-independent so it is tested on the
//! host: a `static` cell lent out once (no `static mut`), the stage observer that counts
//! cycles and toggles an embedded-hal [`OutputPin`] around each stage, a [`DelayNs`] on
//! any cycle counter, the output digest and a `core::fmt` line writer.
//!
//! The binary (`src/main.rs`) adds what is board-specific: the runtime, semihosting, the
//! cycle counter (DWT CYCCNT on Arm, `mcycle` on RISC-V) and the memory map.
#![no_std]

pub mod cell;
pub mod digest;
pub mod hal;
pub mod probe;

pub use cell::StaticCell;
pub use digest::{digest, Digest};
pub use hal::{CountingPin, CycleCounter, CycleDelay};
pub use probe::StageProbe;

/// The example frame: the procedural pair in `data/` (gray, row-major).
pub const WIDTH: usize = 96;
pub const HEIGHT: usize = 64;
pub const PIXELS: usize = WIDTH * HEIGHT;

/// Arena bytes for the default config at the example frame (int8), fixed at compile time.
pub const ARENA_BYTES: usize =
    urs_core::engine::arena_size(&urs_core::Config::DEFAULT, WIDTH, HEIGHT, urs_core::engine::Precision::Int8);

use urs_core::blob::{Blob, BlobError};
use urs_core::engine::int8::Int8Engine;
use urs_core::engine::EngineError;
use urs_core::kernels::Disp;

/// Why a frame did not run.
#[derive(Debug)]
pub enum FrameError {
    Blob(BlobError),
    Engine(EngineError),
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FrameError::Blob(e) => write!(f, "model blob: {e}"),
            FrameError::Engine(e) => write!(f, "engine: {e}"),
        }
    }
}

/// Parses the blob, creates the int8 engine on `arena` and runs one `WIDTH`×`HEIGHT` frame,
/// reporting stage boundaries to `probe`; returns the output digest.
pub fn run_frame<C: CycleCounter, P: embedded_hal::digital::OutputPin>(
    blob: &[u8],
    left: &[u8],
    right: &[u8],
    arena: &mut [u8],
    disparity: &mut [Disp],
    uncertainty: &mut [u8],
    probe: &mut StageProbe<C, P>,
) -> Result<Digest, FrameError> {
    probe::urs_insn_mark(probe::MARK_FRAME_BEGIN);
    let blob = Blob::parse(blob).map_err(FrameError::Blob)?;
    let mut engine = Int8Engine::new(blob, WIDTH, HEIGHT, arena).map_err(FrameError::Engine)?;
    probe::urs_insn_mark(probe::MARK_RUN_BEGIN);
    engine.run_observed(left, right, disparity, uncertainty, probe).map_err(FrameError::Engine)?;
    probe::urs_insn_mark(probe::MARK_RUN_END);
    Ok(digest(disparity, uncertainty))
}
