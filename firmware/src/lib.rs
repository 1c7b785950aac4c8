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

/// The QVGA frame (issue #12): the 320×240 procedural pair in `data/qvga/`, run by the
/// firmware built with `--features qvga` (on thumbv7em the mps2 map of
/// `link/mps2-memory.x`; on riscv32 the usual one).
pub mod qvga {
    pub const WIDTH: usize = 320;
    pub const HEIGHT: usize = 240;
    pub const PIXELS: usize = WIDTH * HEIGHT;

    /// The arena budget of the issue: the banded schedule must keep a QVGA int8 frame in a
    /// 512 KiB SRAM.
    pub const ARENA_LIMIT: usize = 512 * 1024;

    /// Arena bytes for the default config at QVGA (int8), fixed at compile time.
    pub const ARENA_BYTES: usize =
        urs_core::engine::arena_size(&urs_core::Config::DEFAULT, WIDTH, HEIGHT, urs_core::engine::Precision::Int8);

    const _: () = assert!(ARENA_BYTES <= ARENA_LIMIT, "the QVGA int8 arena no longer fits 512 KiB");
}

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
    run_frame_sized(WIDTH, HEIGHT, blob, left, right, arena, disparity, uncertainty, probe)
}

/// [`run_frame`] at any frame size (`width`×`height`; the buffers sized for it).
#[allow(clippy::too_many_arguments)]
pub fn run_frame_sized<C: CycleCounter, P: embedded_hal::digital::OutputPin>(
    width: usize,
    height: usize,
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
    let mut engine = Int8Engine::new(blob, width, height, arena).map_err(FrameError::Engine)?;
    probe::urs_insn_mark(probe::MARK_RUN_BEGIN);
    engine.run_observed(left, right, disparity, uncertainty, probe).map_err(FrameError::Engine)?;
    probe::urs_insn_mark(probe::MARK_RUN_END);
    Ok(digest(disparity, uncertainty))
}
