//! int8 kernels: per-output-channel symmetric weights, per-tensor affine activations,
//! int32 bias, Q31 requantisation (TFLite-Micro double rounding, see [`crate::quant`]),
//! fixed-point disparities ([`crate::kernels::Disp`]).
//!
//! Convolutions come in three bit-exact implementations:
//! [`conv2d_reference`] (readable loops), [`conv2d_direct`] (row-vectorised, no scratch) and
//! [`conv2d_im2col`] (im2col + dot product, scratch from [`conv2d_im2col_buffer_size`]);
//! [`conv2d`] dispatches to the best one. Each optimised kernel runs the instruction-set
//! variant [`crate::kernels::simd::active`] names (x86-64: `x86.rs`, AVX2 / AVX-512 VNNI;
//! Armv7E-M: `dsp.rs`); the `*_on` entry points take the variant explicitly.

mod align;
mod conv;
mod conv2d_direct;
mod conv2d_im2col;
mod conv2d_reference;
mod conv3d;
mod correlation;
mod dem;
mod dsp;
mod elementwise;
mod elementwise_lanes;
mod helium;
mod lookup;
mod lut;
mod sample;
mod softmax;
mod upsample;
mod warp;
#[cfg(target_arch = "x86_64")]
mod x86;

pub use align::{apply_scale_shift, fit_scale_shift, FitParams, ScaleShift};
pub use conv::{activation_range, Conv2dShape, Conv3dShape, ConvQuant, Multipliers};
pub(crate) use conv::valid_range_pub;
pub use conv2d_direct::{conv2d_direct, conv2d_direct_on};
pub use conv2d_im2col::{conv2d_im2col, conv2d_im2col_buffer_size, conv2d_im2col_on, COLS as IM2COL_COLS};
pub use conv2d_reference::conv2d_reference;
pub use conv3d::{conv3d_direct, conv3d_direct_on, conv3d_reference};
pub use correlation::{correlation_full, correlation_local, correlation_local_on, CorrQuant, LocalWindow};
pub use dem::{dem_expand, dequantize_to_disp};
pub use elementwise::{add, mul, AddParams, BinaryOp, FastAdd, FastMul, MulParams, PairTable, PreparedAdd, PreparedMul};
pub use elementwise_lanes::{lane_row_a, lane_row_b, lane_row_into, lut_row, AddLanes, LaneRow, MulLanes};
pub use lookup::{volume_lookup, volume_lookup_reference};
pub use lut::{apply_lut, apply_lut_in_place, build_lut, lookup};
pub use softmax::{build_exp_lut, softmax_regression, ExpLut};
pub use upsample::{upsample_bilinear, upsample_bilinear_disp, upsample_bilinear_disp_reference, upsample_bilinear_reference};
pub use warp::{warp_horizontal, warp_horizontal_reference};

use super::simd::{self, Simd};
use super::KernelError;

/// Best implementation for the shape (measured on x86-64, see `core/tests/kernels_timing.rs`):
/// depthwise / channel-multiplier convs (`groups > 1`, one input channel per group) and
/// stride-1 pointwise convs run the row-vectorised direct kernel (no scratch); every other
/// conv uses im2col + dot product, whose `scratch` must hold [`conv2d_im2col_buffer_size`]
/// bytes (a shorter one is [`KernelError::Scratch`], never a silent fallback: the arena plan
/// sizes it). All are bit-exact with [`conv2d_reference`].
pub fn conv2d(
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    scratch: &mut [i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    // SAFETY: `active()` only names variants the process promised through `simd::select`.
    unsafe { conv2d_on(simd::active(), shape, q, input, weights, scratch, output) }
}

/// Input channels (per group) from which [`conv2d_on`] runs a pointwise conv through the
/// im2col kernel on [`Simd::ArmDsp`] (and the portable kernels on RV32).
pub const POINTWISE_IM2COL_MIN_CHANNELS: usize = 8;

/// [`conv2d`] with an explicit variant.
///
/// # Safety
/// The CPU supports `simd` (see [`crate::kernels::simd::select`]).
pub unsafe fn conv2d_on(
    simd: Simd,
    shape: &Conv2dShape,
    q: &ConvQuant<'_>,
    input: &[i8],
    weights: &[i8],
    scratch: &mut [i8],
    output: &mut [i8],
) -> Result<(), KernelError> {
    let cin_g = shape.c_in.checked_div(shape.groups).unwrap_or(0);
    let depthwise = shape.groups > 1 && cin_g == 1;
    let pointwise = shape.kernel == 1 && shape.stride == 1;
    // With the DSP extension a pointwise conv over enough channels is faster as im2col: one
    // gather of each pixel's channel vector, then SMLAD dot products over contiguous bytes
    // (two MACs per instruction) instead of one strided axpy per input channel. Both
    // kernels are exact, so the choice never changes a result; without the scratch the
    // direct kernel runs.
    // The same holds for the portable kernels on targets without vector units (RV32IMAC:
    // the gathered dot product needs no zero-point subtraction and no accumulator traffic
    // per MAC); on x86-64 the portable direct kernel vectorises and stays.
    let dot_friendly = matches!(simd, Simd::ArmDsp | Simd::Helium) || (simd == Simd::Portable && cfg!(target_arch = "riscv32"));
    let im2col_pointwise = dot_friendly && pointwise && cin_g >= POINTWISE_IM2COL_MIN_CHANNELS
        && scratch.len() >= conv2d_im2col_buffer_size(shape);
    // A conv with one output channel per group gathers and widens each pixel's receptive
    // field for a single dot product: on the dot-product targets the direct kernel's row
    // taps are cheaper there (M4 firmware frame: the heads' 1-channel 3×3 outputs).
    let single_output = dot_friendly && !pointwise && shape.c_out == shape.groups;
    // On x86-64 a conv with one input channel (the stem on gray images) takes the row
    // kernel: im2col would gather 9-byte columns and reduce each dot product horizontally.
    let one_input = shape.c_in == 1 && cfg!(target_arch = "x86_64");
    if depthwise || single_output || one_input || (pointwise && !im2col_pointwise) {
        // SAFETY: the caller's contract.
        return unsafe { conv2d_direct_on(simd, shape, q, input, weights, output) };
    }
    let needed = conv2d_im2col_buffer_size(shape);
    if scratch.len() < needed {
        return Err(KernelError::Scratch { needed, actual: scratch.len() });
    }
    // SAFETY: the caller's contract.
    unsafe { conv2d_im2col_on(simd, shape, q, input, weights, scratch, output) }
}
