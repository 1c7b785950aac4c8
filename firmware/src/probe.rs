//! The engine [`Observer`] of the firmware: cycles per stage from a [`CycleCounter`], and
//! an [`OutputPin`] high for the length of each stage (for a logic analyser), and the
//! instruction-count marks that the QEMU plugin of `scripts/cross-check.sh insn-count` sees.

use core::sync::atomic::{AtomicU32, Ordering};

use embedded_hal::digital::OutputPin;
use urs_core::engine::{Observer, Stage};

use crate::hal::CycleCounter;

pub const STAGES: usize = Stage::ALL.len();

pub fn stage_index(s: Stage) -> usize {
    Stage::ALL.iter().position(|&x| x == s).unwrap_or(0)
}

/// Mark codes of [`insn_mark`] (the plugin, `scripts/qemu-insn-count/insn_count.c`, reads
/// the same numbers): frame begin, engine created (run begins), run end, and stage `i` of
/// [`Stage::ALL`] beginning / ending.
pub const MARK_FRAME_BEGIN: u32 = 1;
pub const MARK_RUN_BEGIN: u32 = 2;
pub const MARK_RUN_END: u32 = 3;
pub const fn mark_stage_begin(i: usize) -> u32 {
    0x100 + i as u32
}
pub const fn mark_stage_end(i: usize) -> u32 {
    0x200 + i as u32
}

/// The last mark, so that the marks have an observable effect (and for host tests).
static LAST_MARK: AtomicU32 = AtomicU32::new(0);

/// A boundary the instruction-count plugin measures between: it watches this function's
/// first instruction (its address from the ELF symbol table, hence `no_mangle`) and reads
/// `code` from the first argument register, hence never inlined and `extern "C"`. Outside
/// QEMU it costs a call and a store.
#[no_mangle]
#[inline(never)]
pub extern "C" fn urs_insn_mark(code: u32) {
    // SAFETY: a valid, aligned pointer to a static atomic; volatile so that neither the
    // store nor the call can be optimised away (the plugin needs the call to happen).
    unsafe { core::ptr::write_volatile(LAST_MARK.as_ptr(), code) };
}

/// The last code passed to [`urs_insn_mark`].
pub fn last_insn_mark() -> u32 {
    LAST_MARK.load(Ordering::Relaxed)
}

pub struct StageProbe<C, P> {
    pub counter: C,
    pub pin: P,
    /// Cycles spent in each stage of [`Stage::ALL`] (wrapping 32-bit differences).
    pub cycles: [u32; STAGES],
    /// Pin writes that failed (the run goes on: the pin is only for measurement).
    pub pin_errors: u32,
    begin: u32,
}

impl<C: CycleCounter, P: OutputPin> StageProbe<C, P> {
    pub fn new(counter: C, pin: P) -> StageProbe<C, P> {
        StageProbe { counter, pin, cycles: [0; STAGES], pin_errors: 0, begin: 0 }
    }

    pub fn total(&self) -> u64 {
        self.cycles.iter().map(|&c| c as u64).sum()
    }
}

impl<C: CycleCounter, P: OutputPin> Observer for StageProbe<C, P> {
    fn stage_begin(&mut self, stage: Stage) {
        if self.pin.set_high().is_err() {
            self.pin_errors += 1;
        }
        self.begin = self.counter.cycles();
        // Last, and first in `stage_end`: the probe's own work stays outside the span.
        urs_insn_mark(mark_stage_begin(stage_index(stage)));
    }
    fn stage_end(&mut self, stage: Stage) {
        let i = stage_index(stage);
        urs_insn_mark(mark_stage_end(i));
        let now = self.counter.cycles();
        self.cycles[i] = self.cycles[i].wrapping_add(now.wrapping_sub(self.begin));
        if self.pin.set_low().is_err() {
            self.pin_errors += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use embedded_hal::digital::{ErrorKind, ErrorType};
    use std::vec::Vec;

    /// A pin that records every write, optionally failing them.
    #[derive(Default)]
    struct RecordingPin {
        log: Vec<bool>,
        fail: bool,
    }
    #[derive(Debug)]
    struct PinFault;
    impl embedded_hal::digital::Error for PinFault {
        fn kind(&self) -> ErrorKind {
            ErrorKind::Other
        }
    }
    impl ErrorType for RecordingPin {
        type Error = PinFault;
    }
    impl OutputPin for RecordingPin {
        fn set_low(&mut self) -> Result<(), PinFault> {
            self.log.push(false);
            if self.fail { Err(PinFault) } else { Ok(()) }
        }
        fn set_high(&mut self) -> Result<(), PinFault> {
            self.log.push(true);
            if self.fail { Err(PinFault) } else { Ok(()) }
        }
    }

    /// Advances 10 cycles per read.
    struct Ticks(u32);
    impl CycleCounter for Ticks {
        fn cycles(&mut self) -> u32 {
            self.0 = self.0.wrapping_add(10);
            self.0
        }
    }

    #[test]
    fn pin_high_exactly_during_each_stage_and_cycles_per_stage() {
        let mut p = StageProbe::new(Ticks(u32::MAX - 15), RecordingPin::default());
        for s in Stage::ALL {
            p.stage_begin(s);
            p.stage_end(s);
        }
        // The Gru stages run once each in the engine; a repeated stage accumulates.
        p.stage_begin(Stage::Dem);
        p.stage_end(Stage::Dem);
        let expect: Vec<bool> = (0..STAGES + 1).flat_map(|_| [true, false]).collect();
        assert_eq!(p.pin.log, expect);
        assert_eq!(&p.cycles[..STAGES - 1], &[10; STAGES - 1][..]);
        assert_eq!(p.cycles[stage_index(Stage::Dem)], 20);
        assert_eq!(p.total(), 10 * (STAGES as u64 + 1));
        assert_eq!(p.pin_errors, 0);
    }

    #[test]
    fn pin_errors_are_counted_not_fatal() {
        let mut p = StageProbe::new(Ticks(0), RecordingPin { fail: true, ..Default::default() });
        p.stage_begin(Stage::Features);
        p.stage_end(Stage::Features);
        assert_eq!(p.pin_errors, 2);
        assert_eq!(p.cycles[0], 10);
    }
}
