//! Which instruction-set variant of the int8 kernels runs.
//!
//! - **x86-64** (host simulator): the variant is chosen at run time. Core has no `std`, so it
//!   cannot ask the CPU what it supports; the caller that can (`host-sim`, through
//!   `is_x86_feature_detected!`) promises it with [`select`]. Until then every kernel runs
//!   the portable code. The chosen variant is a process-wide [`AtomicU8`], read once per
//!   kernel call (not per inner loop).
//! - **Arm** (`thumbv7em` with the DSP extension): chosen at compile time by
//!   `target_feature = "dsp"` (Helium on top of it with `--cfg urs_mve`, the Cortex-M55
//!   build); [`active`] reports it, [`select`] cannot change it.
//!
//! Every variant is bit-exact with the portable reference kernels (`core/tests/kernels_simd.rs`
//! runs each variant the machine supports against them).

use core::sync::atomic::{AtomicU8, Ordering};

/// An instruction-set variant of the int8 kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum Simd {
    /// Plain Rust, auto-vectorised for the compilation target's baseline.
    Portable = 0,
    /// x86-64 AVX2 (`vpmaddwd` dot products, 8-lane requantisation).
    Avx2 = 1,
    /// x86-64 AVX-512 F/BW + VNNI (`vpdpbusd` dot products); AVX2 for the rest.
    Avx512Vnni = 2,
    /// Armv7E-M DSP extension (`SXTB16` + `SMLAD` dual 16-bit MACs), compile-time.
    ArmDsp = 3,
    /// Armv8.1-M Helium / MVE (`VMLADAVA.S8`: 16 int8 MACs per instruction) for the im2col
    /// dot products, the DSP/portable kernels for the rest; compile-time (Cortex-M55 builds
    /// with `-C target-cpu=cortex-m55 --cfg urs_mve`).
    Helium = 4,
}

impl Simd {
    /// Every variant, in order of preference (best last).
    pub const ALL: [Simd; 5] = [Simd::Portable, Simd::ArmDsp, Simd::Helium, Simd::Avx2, Simd::Avx512Vnni];

    /// Short name (`bench` prints it).
    pub fn name(self) -> &'static str {
        match self {
            Simd::Portable => "portable",
            Simd::Avx2 => "avx2",
            Simd::Avx512Vnni => "avx512vnni",
            Simd::ArmDsp => "arm-dsp",
            Simd::Helium => "helium",
        }
    }

    /// Parses [`Simd::name`].
    pub fn from_name(s: &str) -> Option<Simd> {
        Simd::ALL.into_iter().find(|v| v.name() == s)
    }

    /// Whether this build contains code for the variant (the CPU may still lack it).
    pub const fn compiled(self) -> bool {
        match self {
            Simd::Portable => true,
            Simd::Avx2 | Simd::Avx512Vnni => cfg!(target_arch = "x86_64"),
            Simd::ArmDsp => cfg!(all(target_arch = "arm", target_feature = "dsp")),
            Simd::Helium => cfg!(all(target_arch = "arm", target_feature = "dsp", urs_mve)),
        }
    }

    /// The CPU features `is_x86_feature_detected!` must report for the variant (empty for
    /// the variants that need no run-time check).
    pub const fn x86_features(self) -> &'static [&'static str] {
        match self {
            Simd::Avx2 => &["avx2"],
            Simd::Avx512Vnni => &["avx2", "avx512f", "avx512bw", "avx512vnni"],
            Simd::Portable | Simd::ArmDsp | Simd::Helium => &[],
        }
    }
}

static SELECTED: AtomicU8 = AtomicU8::new(Simd::Portable as u8);

/// Selects the run-time variant (x86-64). A variant this build has no code for
/// ([`Simd::compiled`] false) selects [`Simd::Portable`].
///
/// # Safety
/// The CPU running this process must support every feature of
/// [`Simd::x86_features`] of `simd` (otherwise kernels execute illegal instructions).
pub unsafe fn select(simd: Simd) {
    let v = match simd {
        Simd::Avx2 | Simd::Avx512Vnni if simd.compiled() => simd,
        _ => Simd::Portable,
    };
    SELECTED.store(v as u8, Ordering::Relaxed);
}

/// The variant the kernels run: the compile-time one on Arm, the selected one on x86-64.
/// `--cfg urs_portable_kernels` (RUSTFLAGS) keeps an Arm build on the portable kernels, for
/// before/after measurements of the same firmware.
pub fn active() -> Simd {
    if Simd::Helium.compiled() && !cfg!(urs_portable_kernels) {
        return Simd::Helium;
    }
    if Simd::ArmDsp.compiled() && !cfg!(urs_portable_kernels) {
        return Simd::ArmDsp;
    }
    match SELECTED.load(Ordering::Relaxed) {
        1 => Simd::Avx2,
        2 => Simd::Avx512Vnni,
        _ => Simd::Portable,
    }
}
