//! embedded-hal 1.0 pieces: a [`DelayNs`] on any free-running cycle counter and an
//! [`OutputPin`] that counts its edges (the stand-in for a logic-analyser GPIO on QEMU).

use embedded_hal::delay::DelayNs;
use embedded_hal::digital::{ErrorType, OutputPin};

/// A free-running, wrapping 32-bit cycle counter (DWT CYCCNT, `mcycle`, a timer).
pub trait CycleCounter {
    fn cycles(&mut self) -> u32;
}

impl<C: CycleCounter + ?Sized> CycleCounter for &mut C {
    fn cycles(&mut self) -> u32 {
        (**self).cycles()
    }
}

/// Busy-wait delays from a cycle counter running at `hz`.
pub struct CycleDelay<C> {
    counter: C,
    hz: u32,
}

impl<C: CycleCounter> CycleDelay<C> {
    pub fn new(counter: C, hz: u32) -> CycleDelay<C> {
        CycleDelay { counter, hz }
    }

    /// Cycles in `ns` nanoseconds, rounded up.
    pub fn cycles_for(&self, ns: u32) -> u64 {
        (ns as u64 * self.hz as u64).div_ceil(1_000_000_000)
    }

    /// Lends the counter (e.g. to time the delay itself).
    pub fn with_counter<R>(&mut self, f: impl FnOnce(&mut C) -> R) -> R {
        f(&mut self.counter)
    }

    pub fn release(self) -> C {
        self.counter
    }

    fn wait(&mut self, mut cycles: u64) {
        // In chunks below 2^31, so the wrapping difference is never ambiguous.
        const CHUNK: u64 = 1 << 30;
        while cycles > 0 {
            let step = cycles.min(CHUNK) as u32;
            let start = self.counter.cycles();
            while self.counter.cycles().wrapping_sub(start) < step {}
            cycles -= step as u64;
        }
    }
}

impl<C: CycleCounter> DelayNs for CycleDelay<C> {
    fn delay_ns(&mut self, ns: u32) {
        let c = self.cycles_for(ns);
        self.wait(c);
    }
}

/// An output pin that only counts: `edges` rising plus falling transitions, `level` now.
#[derive(Default, Debug)]
pub struct CountingPin {
    pub high: bool,
    pub edges: u32,
}

impl ErrorType for CountingPin {
    type Error = core::convert::Infallible;
}

impl OutputPin for CountingPin {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        if self.high {
            self.edges += 1;
        }
        self.high = false;
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        if !self.high {
            self.edges += 1;
        }
        self.high = true;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    /// A counter that advances by `step` on every read, starting near the wrap.
    pub struct MockCounter {
        pub now: u32,
        pub step: u32,
        pub reads: u32,
    }
    impl CycleCounter for MockCounter {
        fn cycles(&mut self) -> u32 {
            self.reads += 1;
            self.now = self.now.wrapping_add(self.step);
            self.now
        }
    }

    #[test]
    fn delay_waits_at_least_the_cycles_across_the_wrap() {
        let mut d = CycleDelay::new(MockCounter { now: u32::MAX - 5, step: 3, reads: 0 }, 25_000_000);
        assert_eq!(d.cycles_for(1_000), 25);
        assert_eq!(d.cycles_for(1), 1);
        let start = d.counter.now;
        d.delay_us(2); // 50 cycles
        let waited = d.counter.now.wrapping_sub(start);
        assert!((50..50 + 2 * 3).contains(&waited), "waited {waited}");
        d.delay_ns(0);
        let c = d.release();
        assert!(c.reads >= 17);
    }

    #[test]
    fn long_delay_in_chunks() {
        let mut d = CycleDelay::new(MockCounter { now: 0, step: 1 << 24, reads: 0 }, 4_000_000_000);
        d.delay_ms(1_000); // 4e9 cycles: more than 2^31, so several chunks
        assert!(d.counter.now != 0 || d.counter.reads > 200);
        assert!(d.counter.reads as u64 * (1 << 24) >= 4_000_000_000);
    }

    #[test]
    fn counting_pin_counts_edges_not_writes() {
        let mut p = CountingPin::default();
        p.set_low().unwrap();
        p.set_high().unwrap();
        p.set_high().unwrap();
        p.set_low().unwrap();
        assert_eq!(p.edges, 2);
        assert!(!p.high);
        p.set_state(embedded_hal::digital::PinState::High).unwrap();
        assert_eq!(p.edges, 3);
    }
}
