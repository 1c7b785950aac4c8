//! Compute kernels of the int8 and fp16 paths (spec §3).
//!
//! Discipline (CMSIS-NN / TFLite-Micro):
//! - caller-owned memory only: inputs, outputs and scratch are slices the caller passes;
//!   ops that need scratch have a `*_buffer_size` query; nothing allocates;
//! - every public entry point validates shapes and slice lengths first and returns
//!   [`KernelError`] (prepare), then runs loops that rely on the validated shapes (eval);
//! - int8 ops come as a readable `*_reference` kernel and, where it pays, optimised
//!   kernels that are bit-exact with it (tested by property tests);
//! - fixed-point quantities (disparities, sampling positions) use [`Disp`] = `I16F16`.
//!
//! Layouts: feature maps are CHW (batch 1), volumes `[G, D, H, W]`, weights OIHW / OIDHW.
//! Channel concatenation is done by the caller through layout (CHW tensors placed next to
//! each other in the arena *are* their concatenation).
//!
//! # Number formats of the int8 path
//!
//! | quantity | format |
//! | --- | --- |
//! | activations | int8, per-tensor affine [`crate::quant::QParams`] |
//! | weights | int8, symmetric per output channel (zero point 0) |
//! | bias | i32 in units of `s_in·s_w[o]` |
//! | requantisation | [`crate::quant::QuantMultiplier`] (Q31 mantissa + shift), TFLM double rounding |
//! | accumulators | i32 (headroom proven at load: [`crate::quant::check_accumulator_headroom`]) |
//! | disparities, sampling positions, slants | [`Disp`] = `I16F16` |
//! | interpolation weights | Q16 = the fraction bits of the `I16F16` position (exact) |
//! | bilinear ×f weights | exact multiples of `1/2f`, one division by `(2f)²` |
//! | softmax `exp` | 256-entry Q16 table ([`int8::ExpLut`]), u64 sums |
//! | scale/shift fit | i64 sums, i128 normal equations, `I32F32` results |
//!
//! Every integer rounding other than requantisation is round-to-nearest, ties away from
//! zero (see [`crate::quant`]). The int8 path is integer-only and therefore bit-exact
//! across platforms.
//!
//! # Instruction-set variants
//!
//! The hot int8 kernels (im2col dot product, direct/pointwise/depthwise conv, 3D conv,
//! requantisation) come in variants chosen inside this module, so the engine's calls are the
//! same for all: portable Rust, x86-64 AVX2 and AVX-512 VNNI (run-time, [`simd::select`],
//! detected by `host-sim`), Armv7E-M DSP (compile time). All are bit-exact with the
//! `*_reference` kernels; `docs/KERNELS.md` lists them and how they are tested.
//!
//! # Vectorisation of the portable code (x86-64, `cargo rustc --release -p urs-core -- --emit asm`)
//!
//! - [`int8::conv2d_im2col`]'s dot product (`i8 → i16` operands, i32 accumulator) becomes
//!   SSE2 lanes on baseline x86-64 (the AVX2 variant writes `vpmaddwd` explicitly);
//! - [`int8::conv2d_direct`] / [`int8::conv3d_direct`]'s row axpy forms its products in
//!   16-bit lanes (`pmullw` / `vpmullw`, 16 per iteration) and widens into i32
//!   accumulators (`vpmovsxwd` + `vpaddd`). Written as one i32 loop LLVM emulated a 32-bit
//!   multiply with `pmuludq` on SSE2; the explicit i16 stage made the pointwise and
//!   depthwise layers about 1.5× faster.
//! - `core/tests/kernels_timing.rs` (ignored test) times reference / direct / im2col per
//!   variant on the URS-Tiny layer shapes; [`int8::conv2d`] dispatches accordingly.

pub mod edge_confidence;
pub mod fp16;
pub mod int8;
pub mod simd;

pub use edge_confidence::edge_confidence;

pub use int8::{Conv2dShape, Conv3dShape};

use fixed::types::I16F16;

/// Fixed-point disparity / sampling position: 16 integer bits, 16 fraction bits
/// (1/65536 px resolution, range ±32768 px).
pub type Disp = I16F16;

/// Failures of kernel entry points. Nothing in `kernels` panics on bad input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum KernelError {
    /// A slice argument has the wrong length.
    Length { arg: &'static str, expected: usize, actual: usize },
    /// A dimension is zero or the sizes overflow `usize`.
    Shape,
    /// Channels not divisible by the groups (or groups zero).
    Groups,
    /// Stride zero (or out of the supported range).
    Stride,
    /// Kernel size zero or unsupported.
    Kernel,
    /// Resampling factor unsupported.
    Factor,
    /// A scalar parameter out of range (zero point, activation range, radius, ...).
    Param(&'static str),
    /// Scratch buffer smaller than `*_buffer_size` asked for.
    Scratch { needed: usize, actual: usize },
}

impl core::fmt::Display for KernelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            KernelError::Length { arg, expected, actual } => {
                write!(f, "`{arg}` has length {actual}, expected {expected}")
            }
            KernelError::Shape => write!(f, "zero or overflowing dimension"),
            KernelError::Groups => write!(f, "channels not divisible by groups"),
            KernelError::Stride => write!(f, "unsupported stride"),
            KernelError::Kernel => write!(f, "unsupported kernel size"),
            KernelError::Factor => write!(f, "unsupported resampling factor"),
            KernelError::Param(p) => write!(f, "parameter `{p}` out of range"),
            KernelError::Scratch { needed, actual } => {
                write!(f, "scratch of {actual} elements, {needed} needed")
            }
        }
    }
}

/// Checked product of dimensions; any zero or overflow is [`KernelError::Shape`].
pub(crate) fn dims(d: &[usize]) -> Result<usize, KernelError> {
    let mut n: usize = 1;
    for &x in d {
        if x == 0 {
            return Err(KernelError::Shape);
        }
        n = n.checked_mul(x).ok_or(KernelError::Shape)?;
    }
    // Keep every index representable in i32/i64 arithmetic of the kernels.
    if n > (i32::MAX as usize) {
        return Err(KernelError::Shape);
    }
    Ok(n)
}

/// `len == expected` or a [`KernelError::Length`].
#[inline]
pub(crate) fn check_len(arg: &'static str, actual: usize, expected: usize) -> Result<(), KernelError> {
    if actual == expected {
        Ok(())
    } else {
        Err(KernelError::Length { arg, expected, actual })
    }
}

/// Zero point within int8.
#[inline]
pub(crate) fn check_zp(arg: &'static str, zp: i32) -> Result<(), KernelError> {
    if (-128..=127).contains(&zp) {
        Ok(())
    } else {
        Err(KernelError::Param(arg))
    }
}

/// Output size of a convolution with zero padding `k/2`: `(n + 2·(k/2) − k)/s + 1`
/// (saturating, so it never panics; `plan()` rejects the shapes where it would matter).
#[inline]
pub(crate) fn conv_out(n: usize, k: usize, s: usize) -> usize {
    if s == 0 {
        return 0;
    }
    n.saturating_add(2 * (k / 2)).saturating_sub(k) / s + 1
}
