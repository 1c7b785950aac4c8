//! How much the predicted uncertainty knows about the error: sparsification curves and
//! AUSE (area under the sparsification error), as in Ilg et al. 2018 / Poggi et al. 2020.
//!
//! Pixels: every valid GT pixel (the protocol of `metrics`; a non-finite prediction has
//! the GT value as its error). For each fraction `f = k / STEPS`, `k = 0 .. STEPS − 1`,
//! the `round(f · n)` pixels ranked highest are removed and the mean EPE of the rest is
//! the curve's value: ranked by predicted uncertainty (descending; a non-finite
//! uncertainty counts as the most uncertain) for the *sparsification* curve, by the true
//! error for the *oracle*. The *random* order's expected curve is the constant mean EPE.
//! Pixels of equal uncertainty (the int8 engine's is quantised) are removed as a group in
//! expectation: a cut through a tie removes that share of the tie's error sum, so the
//! curve does not depend on the pixels' raster order.
//!
//! `AUSE = Σ_k (curve_k − oracle_k) / STEPS` (rectangle rule over the removed fraction),
//! `AUSE_random = Σ_k (mean EPE − oracle_k) / STEPS`, and the reported figure is
//! `ause_rel = AUSE / AUSE_random`: 0 is a perfect ranking, 1 is no better than random,
//! above 1 is worse than random. Also reported: bad-2 (%) among the 10 % most uncertain.

use serde::Serialize;

use crate::io::disparity::DispMap;
use crate::io::error::IoError;

/// Number of removed fractions (0, 0.05, …, 0.95).
pub const STEPS: usize = 20;

/// Sparsification figures of one scene.
#[derive(Clone, Debug, Serialize)]
pub struct Sparsification {
    /// AUSE of the uncertainty ranking relative to a random ranking's.
    pub ause_rel: f64,
    /// AUSE of the uncertainty ranking, px.
    pub ause: f64,
    /// AUSE of a random ranking, px.
    pub ause_random: f64,
    /// bad-2 (%) among the 10 % most uncertain valid pixels.
    pub bad2_top10_unc: f64,
    /// Removed fractions.
    pub fractions: Vec<f64>,
    /// Mean EPE of the remaining pixels, uncertainty ranking.
    pub curve: Vec<f64>,
    /// Mean EPE of the remaining pixels, oracle (true error) ranking.
    pub oracle: Vec<f64>,
}

/// For each `m` in `removed`: the sum of `v` over the `m` entries ranked first by `key`
/// (descending), a tie cut by `m` counting in proportion.
fn top_sums(v: &[f64], key: &[f64], removed: &[usize]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| key[b].total_cmp(&key[a]));
    // Groups of equal keys: (end index in `idx`, error sum of the group).
    let mut groups: Vec<(usize, f64)> = Vec::new();
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        let mut s = 0.0;
        while j < idx.len() && key[idx[j]].total_cmp(&key[idx[i]]).is_eq() {
            s += v[idx[j]];
            j += 1;
        }
        groups.push((j, s));
        i = j;
    }
    removed
        .iter()
        .map(|&m| {
            let (mut sum, mut start) = (0.0, 0);
            for &(end, s) in &groups {
                if end <= m {
                    sum += s;
                } else {
                    if m > start {
                        sum += s * (m - start) as f64 / (end - start) as f64;
                    }
                    break;
                }
                start = end;
            }
            sum
        })
        .collect()
}

/// Sparsification of `pred` / `unc` against `gt` (all the same size). `None` when `gt` has
/// no valid pixel, or when the errors are all equal (a random order is then already the
/// oracle and the ratio is undefined).
pub fn sparsification(pred: &DispMap, unc: &DispMap, gt: &DispMap) -> Result<Option<Sparsification>, IoError> {
    for (what, m) in [("prediction", pred), ("uncertainty", unc)] {
        if (m.width, m.height) != (gt.width, gt.height) || m.data.len() != gt.data.len() {
            return Err(IoError::SizeMismatch { path: Default::default(), what: what.into(), expected: (gt.width, gt.height), got: (m.width, m.height) });
        }
    }
    let (mut err, mut key) = (Vec::new(), Vec::new());
    for ((&p, &u), &g) in pred.data.iter().zip(&unc.data).zip(&gt.data) {
        if !(g.is_finite() && g > 0.0) {
            continue;
        }
        let g = g as f64;
        err.push(if p.is_finite() { (p as f64 - g).abs() } else { g });
        key.push(if u.is_finite() { u as f64 } else { f64::INFINITY });
    }
    let n = err.len();
    if n == 0 {
        return Ok(None);
    }
    let total: f64 = err.iter().sum();
    let mean = total / n as f64;
    let fractions: Vec<f64> = (0..STEPS).map(|k| k as f64 / STEPS as f64).collect();
    let removed: Vec<usize> = fractions.iter().map(|f| (f * n as f64).round() as usize).collect();
    let rest = |sums: Vec<f64>| -> Vec<f64> {
        sums.iter().zip(&removed).map(|(s, &m)| if n > m { (total - s) / (n - m) as f64 } else { 0.0 }).collect()
    };
    let curve = rest(top_sums(&err, &key, &removed));
    let oracle = rest(top_sums(&err, &err, &removed));
    let area = |c: &[f64]| c.iter().zip(&oracle).map(|(a, o)| a - o).sum::<f64>() / STEPS as f64;
    let ause = area(&curve);
    let ause_random = area(&[mean; STEPS]);
    if ause_random <= 1e-12 {
        return Ok(None);
    }
    let bad: Vec<f64> = err.iter().map(|&e| (e > 2.0) as u8 as f64).collect();
    let m10 = ((0.1 * n as f64).round() as usize).max(1);
    let bad_top = top_sums(&bad, &key, &[m10])[0];
    Ok(Some(Sparsification {
        ause_rel: ause / ause_random,
        ause,
        ause_random,
        bad2_top10_unc: 100.0 * bad_top / m10 as f64,
        fractions,
        curve,
        oracle,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(v: &[f32]) -> DispMap {
        DispMap { width: v.len(), height: 1, data: v.to_vec() }
    }

    /// GT 10 everywhere, errors 0..99 px.
    fn scene() -> (DispMap, DispMap) {
        let gt: Vec<f32> = vec![10.0; 100];
        let pred: Vec<f32> = (0..100).map(|i| 10.0 + i as f32).collect();
        (map(&pred), map(&gt))
    }

    #[test]
    fn perfect_random_and_inverted_rankings() {
        let (pred, gt) = scene();
        // Uncertainty = error: the oracle itself.
        let unc = map(&(0..100).map(|i| i as f32).collect::<Vec<_>>());
        let s = sparsification(&pred, &unc, &gt).unwrap().unwrap();
        assert!(s.ause.abs() < 1e-12 && s.ause_rel.abs() < 1e-12);
        assert_eq!(s.curve[0], 49.5);
        assert!(s.curve.windows(2).all(|w| w[1] < w[0]));
        // Top 10 % most uncertain: errors 90..99, all bad-2.
        assert_eq!(s.bad2_top10_unc, 100.0);
        // Constant uncertainty: one tie, removed in expectation = the random curve.
        let s = sparsification(&pred, &map(&[0.5; 100]), &gt).unwrap().unwrap();
        assert!((s.ause_rel - 1.0).abs() < 1e-12, "{}", s.ause_rel);
        assert!(s.curve.iter().all(|&c| (c - 49.5).abs() < 1e-9));
        assert!((s.bad2_top10_unc - 97.0).abs() < 1e-9);
        // Inverted ranking: worse than random.
        let inv = map(&(0..100).map(|i| -(i as f32)).collect::<Vec<_>>());
        let s = sparsification(&pred, &inv, &gt).unwrap().unwrap();
        assert!(s.ause_rel > 1.5, "{}", s.ause_rel);
        assert_eq!(s.bad2_top10_unc, 70.0);
    }

    #[test]
    fn invalid_gt_is_skipped_and_empty_or_flat_is_none() {
        let (pred, mut gt) = scene();
        gt.data[0] = f32::NAN;
        gt.data[1] = 0.0;
        let unc = map(&(0..100).map(|i| i as f32).collect::<Vec<_>>());
        assert!(sparsification(&pred, &unc, &gt).unwrap().unwrap().ause.abs() < 1e-12);
        let none = map(&[f32::NAN; 100]);
        assert!(sparsification(&pred, &unc, &none).unwrap().is_none());
        assert!(sparsification(&map(&[10.0; 100]), &unc, &map(&[10.0; 100])).unwrap().is_none());
        assert!(sparsification(&map(&[1.0]), &unc, &gt).is_err());
    }
}
