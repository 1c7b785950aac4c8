//! fp16 kernels: `half::f16` storage, f32 arithmetic and accumulation, **one rounding to
//! f16 per output element** (after bias and activation). Disparities, sampling positions
//! and fit results stay in f32: f16 cannot hold 1/16 px above 128 px.
//!
//! The op set mirrors [`crate::kernels::int8`]; shapes and validation are shared
//! ([`crate::kernels::Conv2dShape`], [`crate::kernels::Conv3dShape`]). Transcendentals use
//! [`exp_f32`] (core-only, Cody–Waite range reduction + degree-6 polynomial, ≤ 2e-7 relative
//! error, measured in `core/tests/kernels_fp16.rs`), so nothing depends on libm.

mod activation;
mod align;
mod conv;
mod correlation;
mod dem;
mod elementwise;
mod resample;
mod softmax;

pub use activation::{exp_f32, map, sigmoid, sigmoid_f32, tanh, tanh_f32};
pub use align::{apply_scale_shift, fit_scale_shift, ScaleShiftF32};
pub use conv::{conv2d, conv2d_reference, conv3d};
pub use correlation::{correlation_full, correlation_local, volume_lookup};
pub use dem::dem_expand;
pub use elementwise::{add, gru_update, mul, sub};
pub use resample::{upsample_bilinear, upsample_bilinear_disp, warp_horizontal};
pub use softmax::softmax_regression;

pub use half::f16;

/// Linear-interpolation taps of position `q` in a row of `n`: `(i0, i1, w1)`, `None` outside.
#[inline(always)]
pub(crate) fn taps_f32(q: f32, n: usize) -> (Option<usize>, Option<usize>, f32) {
    if !q.is_finite() {
        return (None, None, 0.0);
    }
    let fl = floor_f32(q);
    let w1 = q - fl;
    let idx = |x: f32| if x >= 0.0 && x < n as f32 { Some(x as usize) } else { None };
    (idx(fl), idx(fl + 1.0), w1)
}

/// `floor` without libm (exact for |x| < 2^31, identity beyond: such values are integers).
#[inline(always)]
pub(crate) fn floor_f32(x: f32) -> f32 {
    if x.is_nan() || x.abs() >= 2147483648.0 {
        return x;
    }
    let t = x as i32 as f32;
    if t > x {
        t - 1.0
    } else {
        t
    }
}
