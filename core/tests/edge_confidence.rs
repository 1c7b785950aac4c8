//! `kernels::edge_confidence` against a plain float reference of its definition (gradient,
//! 5×5 window maximum, log code), and its errors.

use fixed::types::I16F16;
use proptest::prelude::*;
use urs_core::kernels::edge_confidence::{edge_code, EDGE_RADIUS};
use urs_core::kernels::{edge_confidence, KernelError};

/// The definition in f64: max over the clipped window of `|∂x d| + |∂y d|`, in 1/16 px
/// (each difference truncated to whole sixteenths first, as the kernel's fixed point does).
fn reference(d: &[I16F16], w: usize, h: usize) -> Vec<u8> {
    let px = |x: usize, y: usize| d[y * w + x].to_num::<f64>();
    let six = |v: f64| (v.abs() * 16.0).floor() as u32;
    let g = |x: usize, y: usize| {
        let dx = if x + 1 < w { six(px(x + 1, y) - px(x, y)) } else { 0 };
        let dy = if y + 1 < h { six(px(x, y + 1) - px(x, y)) } else { 0 };
        dx + dy
    };
    let mut out = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut best = 0;
            for yy in y.saturating_sub(EDGE_RADIUS)..=(y + EDGE_RADIUS).min(h - 1) {
                for xx in x.saturating_sub(EDGE_RADIUS)..=(x + EDGE_RADIUS).min(w - 1) {
                    best = best.max(g(xx, yy));
                }
            }
            out[y * w + x] = edge_code(best);
        }
    }
    out
}

#[test]
fn a_step_is_marked_across_its_window_and_flat_is_zero() {
    let (w, h) = (12, 7);
    // A 3 px step between columns 5 and 6: gradient 48 sixteenths at x = 5, widened to 3..=7.
    let d: Vec<I16F16> = (0..w * h).map(|i| I16F16::from_num(if i % w < 6 { 10.0 } else { 13.0 })).collect();
    let mut out = vec![0u8; w * h];
    edge_confidence(&d, w, h, &mut out).unwrap();
    for (i, &c) in out.iter().enumerate() {
        let want = if (3..=7).contains(&(i % w)) { edge_code(48) } else { 0 };
        assert_eq!(c, want, "pixel {i}");
    }
    assert_eq!(out, reference(&d, w, h));
}

#[test]
fn bad_sizes_are_typed_errors() {
    let d = vec![I16F16::ZERO; 12];
    let mut out = vec![0u8; 12];
    assert_eq!(edge_confidence(&d, 0, 12, &mut out), Err(KernelError::Shape));
    assert_eq!(edge_confidence(&d, usize::MAX, 2, &mut out), Err(KernelError::Shape));
    assert_eq!(edge_confidence(&d, 4, 4, &mut out), Err(KernelError::Length { arg: "disparity", expected: 16, actual: 12 }));
    assert_eq!(edge_confidence(&d, 4, 3, &mut out[..11]), Err(KernelError::Length { arg: "out", expected: 12, actual: 11 }));
}

proptest! {
    /// Any map, including extreme fixed-point values: the kernel equals the reference.
    #[test]
    fn equals_the_reference(w in 1usize..20, h in 1usize..14, seed in any::<u64>(), wild in any::<bool>()) {
        let mut s = seed | 1;
        let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
        let d: Vec<I16F16> = (0..w * h)
            .map(|_| if wild { I16F16::from_bits(next() as i32) } else { I16F16::from_bits((next() % (200 << 16)) as i32) })
            .collect();
        let mut out = vec![0u8; w * h];
        edge_confidence(&d, w, h, &mut out).unwrap();
        prop_assert_eq!(out, reference(&d, w, h));
    }
}
