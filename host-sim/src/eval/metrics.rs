//! Disparity accuracy metrics against ground truth.
//!
//! Evaluated pixels: every pixel whose GT is finite and > 0 (no masks; this is
//! how the OpenCV SGBM figures in BASELINE-SGBM.md are computed). The
//! prediction must be dense: a non-finite (`NaN`/`inf`) prediction is scored
//! as if it had predicted 0, i.e. its error is the GT value itself, so holes
//! are penalised rather than skipped.

use serde::Serialize;

use crate::io::disparity::DispMap;
use crate::io::error::IoError;

/// End-point error and outlier rates; `bad*` and `d1` are in percent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// Mean |pred - gt| in px.
    pub epe: f64,
    /// % of pixels with |e| > 1 px.
    pub bad1: f64,
    /// % of pixels with |e| > 2 px.
    pub bad2: f64,
    /// % of pixels with |e| > 3 px.
    pub bad3: f64,
    /// KITTI D1: % of pixels with |e| > 3 px and |e| > 5 % of GT.
    pub d1: f64,
    /// Number of evaluated pixels.
    pub valid_px: usize,
}

/// Scores `pred` against `gt` (same size required). With no valid GT pixel
/// the result is all zeros with `valid_px == 0`.
pub fn evaluate(pred: &DispMap, gt: &DispMap) -> Result<Metrics, IoError> {
    if (pred.width, pred.height) != (gt.width, gt.height) || pred.data.len() != gt.data.len() {
        return Err(IoError::SizeMismatch {
            path: Default::default(),
            what: "prediction".into(),
            expected: (gt.width, gt.height),
            got: (pred.width, pred.height),
        });
    }
    let (mut sum, mut b1, mut b2, mut b3, mut d1, mut n) = (0f64, 0usize, 0usize, 0usize, 0usize, 0usize);
    for (&p, &g) in pred.data.iter().zip(&gt.data) {
        if !(g.is_finite() && g > 0.0) {
            continue;
        }
        let g = g as f64;
        let e = if p.is_finite() { (p as f64 - g).abs() } else { g };
        n += 1;
        sum += e;
        b1 += (e > 1.0) as usize;
        b2 += (e > 2.0) as usize;
        b3 += (e > 3.0) as usize;
        d1 += (e > 3.0 && e > 0.05 * g) as usize;
    }
    if n == 0 {
        return Ok(Metrics::default());
    }
    let pct = |k: usize| 100.0 * k as f64 / n as f64;
    Ok(Metrics { epe: sum / n as f64, bad1: pct(b1), bad2: pct(b2), bad3: pct(b3), d1: pct(d1), valid_px: n })
}

/// Unweighted mean over scenes of every rate/EPE, `valid_px` summed. Entries
/// with `valid_px == 0` (nothing evaluated) are left out of the mean; with no
/// usable entry the result is all zeros.
pub fn mean(ms: &[Metrics]) -> Metrics {
    let used: Vec<&Metrics> = ms.iter().filter(|m| m.valid_px > 0).collect();
    if used.is_empty() {
        return Metrics::default();
    }
    let k = used.len() as f64;
    let avg = |f: fn(&Metrics) -> f64| used.iter().map(|m| f(m)).sum::<f64>() / k;
    Metrics {
        epe: avg(|m| m.epe),
        bad1: avg(|m| m.bad1),
        bad2: avg(|m| m.bad2),
        bad3: avg(|m| m.bad3),
        d1: avg(|m| m.d1),
        valid_px: used.iter().map(|m| m.valid_px).sum(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(v: &[f32]) -> DispMap {
        DispMap { width: v.len(), height: 1, data: v.to_vec() }
    }

    #[test]
    fn known_answers() {
        // GT:   10   10   100  100   NaN  0    50
        // pred: 10.5 12.5 104  96    1    1    NaN
        // e:    0.5  2.5  4    4     -    -    50
        let gt = map(&[10.0, 10.0, 100.0, 100.0, f32::NAN, 0.0, 50.0]);
        let pr = map(&[10.5, 12.5, 104.0, 96.0, 1.0, 1.0, f32::NAN]);
        let m = evaluate(&pr, &gt).unwrap();
        assert_eq!(m.valid_px, 5);
        assert!((m.epe - (0.5 + 2.5 + 4.0 + 4.0 + 50.0) / 5.0).abs() < 1e-12);
        assert!((m.bad1 - 80.0).abs() < 1e-9);
        assert!((m.bad2 - 80.0).abs() < 1e-9);
        assert!((m.bad3 - 60.0).abs() < 1e-9);
        // D1: e=4 at gt=100 is < 5 %, not an outlier; NaN prediction (e=50) is.
        assert!((m.d1 - 20.0).abs() < 1e-9);
        // Exact thresholds are not outliers (strictly greater).
        let m = evaluate(&map(&[11.0, 12.0, 13.0]), &map(&[10.0, 10.0, 10.0])).unwrap();
        assert!((m.bad1 - 200.0 / 3.0).abs() < 1e-9 && (m.bad2 - 100.0 / 3.0).abs() < 1e-9);
        assert_eq!(m.bad3, 0.0);
    }

    #[test]
    fn perfect_empty_and_mismatch() {
        let g = map(&[3.0, 4.0]);
        assert_eq!(evaluate(&g, &g).unwrap(), Metrics { valid_px: 2, ..Default::default() });
        assert_eq!(evaluate(&g, &map(&[f32::NAN, 0.0])).unwrap(), Metrics::default());
        let e = evaluate(&map(&[1.0]), &g).unwrap_err();
        assert!(matches!(e, IoError::SizeMismatch { got: (1, 1), expected: (2, 1), .. }));
    }

    #[test]
    fn mean_is_unweighted_and_serializes() {
        let a = Metrics { epe: 1.0, bad1: 10.0, bad2: 5.0, bad3: 2.0, d1: 1.0, valid_px: 100 };
        let b = Metrics { epe: 3.0, bad1: 30.0, bad2: 15.0, bad3: 4.0, d1: 3.0, valid_px: 900 };
        let m = mean(&[a, b, Metrics::default()]);
        assert_eq!(m, Metrics { epe: 2.0, bad1: 20.0, bad2: 10.0, bad3: 3.0, d1: 2.0, valid_px: 1000 });
        assert_eq!(mean(&[]), Metrics::default());
        let j = serde_json::to_string(&a).unwrap();
        assert!(j.contains("\"epe\":1.0") && j.contains("\"valid_px\":100") && j.contains("\"d1\""));
    }
}
