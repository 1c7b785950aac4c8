//! False-colour pictures for people: disparity, error and uncertainty maps,
//! all as 3-channel [`Image`]s ready for [`crate::io::image::write_png`].
//!
//! The ramps are small hand-picked control-point tables interpolated linearly
//! in sRGB. They were chosen for this project: a rainbow-like ramp with a dark
//! blue low end and a dark red high end whose lightness rises to the middle
//! and falls again (turbo-like), and a black-purple-orange-yellow ramp with
//! monotonically rising lightness (inferno-like).

use crate::io::disparity::DispMap;
use crate::io::image::Image;

/// Disparity ramp, low (far) to high (near).
const DISP_RAMP: [[u8; 3]; 11] = [
    [40, 20, 70],
    [60, 80, 200],
    [40, 150, 240],
    [25, 205, 215],
    [45, 240, 150],
    [120, 250, 70],
    [190, 235, 50],
    [245, 190, 45],
    [250, 125, 25],
    [215, 55, 10],
    [125, 15, 5],
];

/// Uncertainty ramp, certain (dark) to uncertain (bright).
const UNC_RAMP: [[u8; 3]; 9] = [
    [0, 0, 4],
    [30, 10, 70],
    [80, 15, 110],
    [130, 35, 105],
    [180, 55, 80],
    [220, 90, 45],
    [245, 140, 20],
    [250, 200, 50],
    [252, 250, 165],
];

/// Error bands on the normalised error `n = min(e / 3, e / (0.05 gt))`
/// (so `n > 1` exactly when the pixel is a D1 outlier). Band edges double from
/// 1/16 up: log-spaced, blue for tiny errors to red for huge ones.
const ERR_BANDS: [(f32, [u8; 3]); 10] = [
    (0.0625, [50, 55, 150]),
    (0.125, [70, 115, 185]),
    (0.25, [115, 175, 210]),
    (0.5, [170, 215, 235]),
    (1.0, [225, 245, 250]),
    (2.0, [255, 235, 150]),
    (4.0, [250, 175, 95]),
    (8.0, [240, 110, 65]),
    (16.0, [210, 45, 40]),
    (f32::INFINITY, [160, 0, 35]),
];

/// Colour of the NaN/missing entries of an uncertainty map (not on the ramp).
pub const UNKNOWN_GRAY: [u8; 3] = [128, 128, 128];

/// Piecewise-linear lookup in a ramp, `t` clamped to [0, 1].
fn ramp(table: &[[u8; 3]], t: f32) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let f = t * (table.len() - 1) as f32;
    let i = (f.floor() as usize).min(table.len() - 2);
    let u = f - i as f32;
    let (a, b) = (table[i], table[i + 1]);
    let mut o = [0u8; 3];
    for c in 0..3 {
        o[c] = (a[c] as f32 + (b[c] as f32 - a[c] as f32) * u).round() as u8;
    }
    o
}

/// The disparity ramp at `t` in [0, 1].
pub fn turbo_like(t: f32) -> [u8; 3] {
    ramp(&DISP_RAMP, t)
}

/// The uncertainty ramp at `t` in [0, 1].
pub fn inferno_like(t: f32) -> [u8; 3] {
    ramp(&UNC_RAMP, t)
}

/// Colour-codes `d / max` on the turbo-like ramp; invalid pixels are black.
/// A `max` that is not finite and positive is replaced by the map's largest
/// finite value.
pub fn disparity_to_rgb(d: &DispMap, max: f32) -> Image {
    let max = if max.is_finite() && max > 0.0 {
        max
    } else {
        d.finite_range().map(|r| r.1).filter(|&m| m > 0.0).unwrap_or(1.0)
    };
    let mut out = Image::new(d.width, d.height, 3);
    for (px, &v) in out.data.chunks_exact_mut(3).zip(&d.data) {
        if v.is_finite() {
            px.copy_from_slice(&turbo_like(v / max));
        }
    }
    out
}

/// Band colour for absolute error `e` at ground truth `g`.
pub fn error_color(e: f32, g: f32) -> [u8; 3] {
    let n = (e / 3.0).min(e / (0.05 * g));
    ERR_BANDS.iter().find(|b| n <= b.0).map(|b| b.1).unwrap_or(ERR_BANDS[9].1)
}

/// KITTI-style error picture at the GT's size: log-spaced error bands from
/// blue (small) to red (large) where GT is valid (finite, > 0), black where it
/// is not. A non-finite prediction scores as error = GT (as in the metrics); a
/// prediction smaller than the GT is read only where both overlap.
pub fn error_to_rgb(pred: &DispMap, gt: &DispMap) -> Image {
    let mut out = Image::new(gt.width, gt.height, 3);
    for y in 0..gt.height {
        for x in 0..gt.width {
            let g = gt.at(x, y);
            if !(g.is_finite() && g > 0.0) {
                continue;
            }
            let p = if x < pred.width && y < pred.height { pred.at(x, y) } else { f32::NAN };
            let e = if p.is_finite() { (p - g).abs() } else { g };
            let i = (y * gt.width + x) * 3;
            out.data[i..i + 3].copy_from_slice(&error_color(e, g));
        }
    }
    out
}

/// Uncertainty in [0, 1] (clamped) on the inferno-like ramp: dark = certain,
/// bright = uncertain. NaN or missing entries (slice shorter than `w*h`) are
/// mid gray.
pub fn uncertainty_to_rgb(u: &[f32], w: usize, h: usize) -> Image {
    let mut out = Image::new(w, h, 3);
    for (i, px) in out.data.chunks_exact_mut(3).enumerate() {
        let c = match u.get(i) {
            Some(v) if !v.is_nan() => inferno_like(*v),
            _ => UNKNOWN_GRAY,
        };
        px.copy_from_slice(&c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn luma(c: [u8; 3]) -> u32 {
        77 * c[0] as u32 + 150 * c[1] as u32 + 29 * c[2] as u32
    }

    #[test]
    fn ramp_endpoints_and_interpolation() {
        assert_eq!(turbo_like(0.0), DISP_RAMP[0]);
        assert_eq!(turbo_like(1.0), DISP_RAMP[10]);
        assert_eq!(turbo_like(7.0), DISP_RAMP[10]);
        assert_eq!(turbo_like(-1.0), DISP_RAMP[0]);
        assert_eq!(turbo_like(0.05), [50, 50, 135]); // halfway between the first two
        assert_eq!(inferno_like(0.0), [0, 0, 4]);
        // Turbo-like: low end blue-dominant, high end red-dominant, bright middle.
        let (lo, mid, hi) = (turbo_like(0.1), turbo_like(0.5), turbo_like(0.95));
        assert!(lo[2] > lo[0] && hi[0] > hi[2]);
        assert!(luma(mid) > luma(lo) && luma(mid) > luma(hi));
        // Inferno-like lightness rises monotonically.
        let mut prev = 0;
        for i in 0..=100 {
            let l = luma(inferno_like(i as f32 / 100.0));
            assert!(l >= prev, "{i}");
            prev = l;
        }
    }

    #[test]
    fn disparity_picture() {
        let d = DispMap { width: 3, height: 1, data: vec![0.0, f32::NAN, 10.0] };
        let im = disparity_to_rgb(&d, 10.0);
        assert_eq!((im.width, im.height, im.channels), (3, 1, 3));
        assert_eq!(&im.data[0..3], &DISP_RAMP[0]);
        assert_eq!(&im.data[3..6], &[0, 0, 0]);
        assert_eq!(&im.data[6..9], &DISP_RAMP[10]);
        // Auto max.
        assert_eq!(disparity_to_rgb(&d, 0.0), im);
    }

    #[test]
    fn error_picture_bands() {
        let gt = DispMap { width: 5, height: 1, data: vec![10.0, 10.0, 10.0, f32::NAN, 40.0] };
        let pr = DispMap { width: 5, height: 1, data: vec![10.0, 10.1, 60.0, 5.0, f32::NAN] };
        let im = error_to_rgb(&pr, &gt);
        assert_eq!(&im.data[0..3], &ERR_BANDS[0].1); // e = 0
        // e = 0.1: n = min(0.033, 0.2) = 0.033 -> first band too.
        assert_eq!(&im.data[3..6], &ERR_BANDS[0].1);
        // e = 50 at gt 10: n = min(16.7, 100) > 16 -> last (red) band.
        assert_eq!(&im.data[6..9], &ERR_BANDS[9].1);
        assert_eq!(&im.data[9..12], &[0, 0, 0]); // invalid GT
        // NaN prediction: e = gt = 40 -> n = min(13.3, 20) -> (8, 16] band.
        assert_eq!(&im.data[12..15], &ERR_BANDS[8].1);
        // Outlier boundary: e = 3 at gt 10 is n = 1 (last non-outlier band).
        assert_eq!(error_color(3.0, 10.0), ERR_BANDS[4].1);
        assert_eq!(error_color(3.01, 10.0), ERR_BANDS[5].1);
        // Blue for small, red for large.
        assert!(ERR_BANDS[0].1[2] > ERR_BANDS[0].1[0] && ERR_BANDS[9].1[0] > ERR_BANDS[9].1[2]);
    }

    #[test]
    fn uncertainty_picture() {
        let im = uncertainty_to_rgb(&[0.0, 1.0, f32::NAN], 2, 2);
        assert_eq!(&im.data[0..3], &UNC_RAMP[0]);
        assert_eq!(&im.data[3..6], &UNC_RAMP[8]);
        assert_eq!(&im.data[6..9], &UNKNOWN_GRAY);
        assert_eq!(&im.data[9..12], &UNKNOWN_GRAY); // missing
        assert!(luma(UNC_RAMP[8]) > luma(UNC_RAMP[0]));
    }
}
