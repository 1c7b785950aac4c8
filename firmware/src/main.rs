//! URS-Stereo on a microcontroller: the int8 default model and a 96×64 gray pair (320×240
//! with `--features qvga`: the mps2 boards, `link/mps2-memory.x`, and virt) embedded in
//! flash, the arena and outputs in `static`s, one frame through the engine, then the output
//! digest and the cycles per stage over semihosting, and exit code 0.
//!
//! Targets (see `scripts/cross-check.sh`): `thumbv7em-none-eabihf` (QEMU mps2-an386, M4F,
//! and mps2-an500, M7), `thumbv8m.main-none-eabihf` (mps3-an547, M55) and
//! `riscv32imac-unknown-none-elf` (QEMU virt). On the host this binary is empty.
#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!("urs-firmware is bare-metal only: build it for a thumbv7em/thumbv8m.main/riscv32 target (scripts/cross-check.sh)");
}

#[cfg(target_os = "none")]
mod semihosting;

#[cfg(target_os = "none")]
mod firmware {
    use core::fmt::Write;

    use urs_core::engine::Stage;
    use urs_core::kernels::Disp;
    use urs_firmware::cell::Aligned;
    use urs_firmware::probe::stage_index;
    use urs_firmware::{run_frame_sized, CountingPin, CycleCounter, CycleDelay, StageProbe, StaticCell};
    // The frame: 96×64 by default; 320×240 with `--features qvga` (its own memory map).
    #[cfg(not(feature = "qvga"))]
    use urs_firmware::{ARENA_BYTES, HEIGHT, PIXELS, WIDTH};
    #[cfg(feature = "qvga")]
    use urs_firmware::qvga::{ARENA_BYTES, HEIGHT, PIXELS, WIDTH};

    use crate::semihosting::{self, Console};

    #[cfg(not(urs_model_qspi))]
    static MODEL: &[u8] = urs_core::include_blob!("../../models/default.int8.urs");
    #[cfg(urs_model_qspi)]
    static MODEL: &[u8] = urs_core::include_blob!("../../models/default.int8.urs", link_section = ".urs_model");
    #[cfg(not(feature = "qvga"))]
    static LEFT: &[u8; PIXELS] = include_bytes!("../data/left.raw");
    #[cfg(not(feature = "qvga"))]
    static RIGHT: &[u8; PIXELS] = include_bytes!("../data/right.raw");
    #[cfg(feature = "qvga")]
    static LEFT: &[u8; PIXELS] = include_bytes!("../data/qvga/left.raw");
    #[cfg(feature = "qvga")]
    static RIGHT: &[u8; PIXELS] = include_bytes!("../data/qvga/right.raw");

    static ARENA: StaticCell<Aligned<ARENA_BYTES>> = StaticCell::new(Aligned::zeroed());
    static DISPARITY: StaticCell<[Disp; PIXELS]> = StaticCell::new([Disp::ZERO; PIXELS]);
    static UNCERTAINTY: StaticCell<[u8; PIXELS]> = StaticCell::new([0; PIXELS]);

    #[cfg(target_arch = "arm")]
    pub mod board {
        use core::sync::atomic::{AtomicU32, Ordering};
        use cortex_m::peripheral::syst::SystClkSource;
        use cortex_m::peripheral::{DWT, SYST};
        use urs_firmware::CycleCounter;

        pub const ARCH: &str = env!("URS_FIRMWARE_TARGET");
        /// Nominal core clock for `DelayNs` (the mps2 FPGA images run at 25 MHz).
        pub const HZ: u32 = 25_000_000;

        /// SysTick wraps (every 2^24 core clocks), counted by the SysTick exception.
        pub static SYSTICK_WRAPS: AtomicU32 = AtomicU32::new(0);

        /// DWT CYCCNT where it counts (real M4/M7/M55); else SysTick on the core clock with
        /// its wraps counted (QEMU has no DWT cycle counter; its SysTick follows QEMU's
        /// virtual clock, so those counts are time × clock, not retired cycles).
        pub enum Cycles {
            Dwt,
            SysTick,
        }
        impl Cycles {
            pub fn init() -> Cycles {
                // SAFETY: called once, at the start of `main`, before anything else touches
                // the core peripherals; the SysTick handler touches only `SYSTICK_WRAPS`.
                let mut cp = unsafe { cortex_m::Peripherals::steal() };
                cp.DCB.enable_trace();
                DWT::unlock();
                cp.DWT.set_cycle_count(0);
                cp.DWT.enable_cycle_counter();
                let a = DWT::cycle_count();
                cortex_m::asm::delay(64);
                if DWT::cycle_count() != a {
                    return Cycles::Dwt;
                }
                cp.SYST.set_clock_source(SystClkSource::Core);
                cp.SYST.set_reload(0x00FF_FFFF);
                cp.SYST.clear_current();
                cp.SYST.enable_interrupt();
                cp.SYST.enable_counter();
                Cycles::SysTick
            }
            pub fn name(&self) -> &'static str {
                match self {
                    Cycles::Dwt => "DWT CYCCNT",
                    Cycles::SysTick => "SysTick core clock (no DWT CYCCNT here)",
                }
            }
        }
        impl CycleCounter for Cycles {
            fn cycles(&mut self) -> u32 {
                match self {
                    Cycles::Dwt => DWT::cycle_count(),
                    Cycles::SysTick => loop {
                        let w = SYSTICK_WRAPS.load(Ordering::Acquire);
                        let down = SYST::get_current();
                        if SYSTICK_WRAPS.load(Ordering::Acquire) == w {
                            break (w << 24).wrapping_add(0x00FF_FFFF - down);
                        }
                    },
                }
            }
        }
    }

    #[cfg(target_arch = "riscv32")]
    pub mod board {
        use urs_firmware::CycleCounter;

        pub const ARCH: &str = env!("URS_FIRMWARE_TARGET");
        /// Nominal clock for `DelayNs` (QEMU virt's timebase is 10 MHz).
        pub const HZ: u32 = 10_000_000;

        pub struct Cycles;
        impl Cycles {
            pub fn init() -> Cycles {
                Cycles
            }
            pub fn name(&self) -> &'static str {
                "mcycle"
            }
        }
        impl CycleCounter for Cycles {
            fn cycles(&mut self) -> u32 {
                riscv::register::mcycle::read() as u32
            }
        }
    }

    pub fn main() -> ! {
        let painted = stack::paint();
        let mut out = Console::open();
        let mut cycles = board::Cycles::init();
        let _ = writeln!(
            out,
            "urs-firmware {} {}x{} int8: model {} bytes at {:p}, arena {} bytes",
            board::ARCH,
            WIDTH,
            HEIGHT,
            MODEL.len(),
            MODEL.as_ptr(),
            ARENA_BYTES
        );
        let (Some(arena), Some(disparity), Some(uncertainty)) = (ARENA.take(), DISPARITY.take(), UNCERTAINTY.take()) else {
            let _ = writeln!(out, "error: static buffers already taken");
            semihosting::exit(1);
        };

        let _ = writeln!(out, "counter: {}", cycles.name());
        // The counter must advance before a cycle-based delay can be trusted.
        let a = cycles.cycles();
        let counting = (0..100_000).any(|_| cycles.cycles() != a);
        if counting {
            use embedded_hal::delay::DelayNs;
            let mut delay = CycleDelay::new(&mut cycles, board::HZ);
            let t0 = delay_counter(&mut delay);
            delay.delay_us(100);
            let t1 = delay_counter(&mut delay);
            let _ = writeln!(out, "delay 100us ({} Hz nominal): {} cycles, wanted >= {}", board::HZ, t1.wrapping_sub(t0), delay.cycles_for(100_000));
        } else {
            let _ = writeln!(out, "note: {} does not advance here; cycle counts read 0 and the delay is skipped", cycles.name());
        }

        let mut probe = StageProbe::new(&mut cycles, CountingPin::default());
        match run_frame_sized(WIDTH, HEIGHT, MODEL, LEFT, RIGHT, &mut arena.0, disparity, uncertainty, &mut probe) {
            Ok(d) => {
                let _ = writeln!(out, "digest {d} w={WIDTH} h={HEIGHT}");
            }
            Err(e) => {
                let _ = writeln!(out, "error: {e}");
                semihosting::exit(1);
            }
        }
        for s in Stage::ALL {
            let _ = writeln!(out, "cycles {:<9} {:>12}", s.name(), probe.cycles[stage_index(s)]);
        }
        let _ = writeln!(out, "cycles {:<9} {:>12} ({})", "total", probe.total(), probe.counter.name());
        let _ = writeln!(out, "pin edges {} (high during each stage), errors {}", probe.pin.edges, probe.pin_errors);
        let _ = writeln!(out, "stack peak {} bytes (of {} free below {:#x})", stack::used(), painted, stack::top());
        let _ = writeln!(out, "ok");
        semihosting::exit(0)
    }

    /// Stack high-water mark: paint the free RAM between the end of `.uninit` and the live
    /// stack with a pattern, and later find the lowest word the stack overwrote.
    mod stack {
        const PAINT: u32 = 0xA5A5_A5A5;
        extern "C" {
            static __euninit: u32;
            static _stack_start: u32;
        }

        // Taking the address of a linker symbol (never reading it) needs no `unsafe`.
        fn bottom() -> usize {
            (core::ptr::addr_of!(__euninit) as usize + 3) & !3
        }

        pub fn top() -> usize {
            core::ptr::addr_of!(_stack_start) as usize
        }

        #[inline(always)]
        fn sp() -> usize {
            let sp: usize;
            // SAFETY: reads the stack pointer only.
            #[cfg(target_arch = "arm")]
            unsafe {
                core::arch::asm!("mov {}, sp", out(reg) sp, options(nomem, nostack, preserves_flags))
            };
            #[cfg(target_arch = "riscv32")]
            unsafe {
                core::arch::asm!("mv {}, sp", out(reg) sp, options(nomem, nostack, preserves_flags))
            };
            sp
        }

        /// Paints `[end of .uninit, sp - 256)`; returns the free bytes painted.
        pub fn paint() -> usize {
            let (lo, hi) = (bottom(), (sp() - 256) & !3);
            let mut p = lo;
            while p < hi {
                // SAFETY: between the end of the statics and below the live stack frame:
                // RAM that no Rust object occupies (the runtime reserves it for the stack).
                unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
                p += 4;
            }
            hi.saturating_sub(lo)
        }

        /// Bytes of stack used so far (from its top to the lowest overwritten word).
        pub fn used() -> usize {
            let mut p = bottom();
            // SAFETY: reads the painted area (see `paint`).
            while p < top() && unsafe { core::ptr::read_volatile(p as *const u32) } == PAINT {
                p += 4;
            }
            top() - p
        }
    }

    fn delay_counter<C: CycleCounter>(d: &mut CycleDelay<&mut C>) -> u32 {
        // CycleDelay owns the `&mut`; read through it without releasing it.
        d.with_counter(|c| c.cycles())
    }

    #[panic_handler]
    fn panic(info: &core::panic::PanicInfo) -> ! {
        let mut out = Console::open();
        let _ = writeln!(out, "panic: {info}");
        semihosting::exit(101)
    }
}

#[cfg(all(target_os = "none", target_arch = "arm"))]
#[cortex_m_rt::entry]
fn main() -> ! {
    firmware::main()
}

#[cfg(all(target_os = "none", target_arch = "arm"))]
#[cortex_m_rt::exception]
fn SysTick() {
    firmware::board::SYSTICK_WRAPS.fetch_add(1, core::sync::atomic::Ordering::AcqRel);
}

#[cfg(all(target_os = "none", target_arch = "riscv32"))]
#[riscv_rt::entry]
fn main() -> ! {
    firmware::main()
}
