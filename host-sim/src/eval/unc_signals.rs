//! Other per-pixel signals an uncertainty could be made of, scored like the network's own
//! (`eval --unc-signals`; issue #9 item 7). Each is computed from what a deployed engine has
//! at the end of a frame — the output disparity and the two input images, no ground truth —
//! and ranked by [`crate::eval::sparsification`] exactly as the shipped uncertainty is:
//!
//! - `edge`: `|∂x d| + |∂y d|` (forward differences) of the output disparity, max-filtered
//!   over a 5×5 window: errors gather at depth edges and their fattened borders;
//! - `photometric`: `|L(x) − R(x − d)|` of the grey inputs (R interpolated linearly), box-
//!   filtered over 5×5: how badly the answer matches;
//! - `rank_mean(…)`: the mean of the candidates' ranks over the frame's pixels (ties share
//!   their mean rank), a combination without parameters to fit;
//! - `edge_confidence(core, u8)`: `edge` as the firmware computes it
//!   (`urs_core::kernels::edge_confidence`: fixed point, a `u8` log code).
//!
//! Chosen on procedural validation pairs (`train/probe_unc_signals.py`), only scored here.

use crate::io::disparity::DispMap;
use crate::io::image::Image;

/// Half-width of the max filter of `edge` and of the box filter of `photometric`.
pub const RADIUS: usize = 2;

/// The grey value of an image (mean of its channels), as f32.
fn grey(img: &Image) -> Vec<f32> {
    let c = img.channels.max(1);
    img.data.chunks_exact(c).map(|p| p.iter().map(|&v| v as f32).sum::<f32>() / c as f32).collect()
}

/// A separable `(2r+1)²` window filter over a `w × h` map: `max` when `take_max`, else the
/// mean over the in-frame pixels of the window.
fn window(v: &[f32], w: usize, h: usize, r: usize, take_max: bool) -> Vec<f32> {
    let pass = |src: &[f32], stride: usize, n: usize, count: usize, step: usize| -> Vec<f32> {
        let mut out = vec![0.0f32; src.len()];
        for line in 0..count {
            let base = line * step;
            for i in 0..n {
                let (lo, hi) = (i.saturating_sub(r), (i + r).min(n - 1));
                let vals = (lo..=hi).map(|j| src[base + j * stride]);
                out[base + i * stride] = if take_max { vals.fold(f32::NEG_INFINITY, f32::max) } else { vals.sum::<f32>() / (hi - lo + 1) as f32 };
            }
        }
        out
    };
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let rows = pass(v, 1, w, h, w);
    pass(&rows, w, h, w, 1)
}

/// `edge` of a disparity map (a non-finite neighbour makes the gradient infinite).
pub fn edge(d: &DispMap) -> DispMap {
    let (w, h) = (d.width, d.height);
    let mut g = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let v = d.data[y * w + x];
            let dx = if x + 1 < w { (d.data[y * w + x + 1] - v).abs() } else { 0.0 };
            let dy = if y + 1 < h { (d.data[(y + 1) * w + x] - v).abs() } else { 0.0 };
            let s = dx + dy;
            g[y * w + x] = if s.is_finite() { s } else { f32::INFINITY };
        }
    }
    DispMap { width: w, height: h, data: window(&g, w, h, RADIUS, true) }
}

/// `photometric` residual of disparity `d` between `left` and `right` (same size as `d`);
/// `None` when the sizes differ.
pub fn photometric(d: &DispMap, left: &Image, right: &Image) -> Option<DispMap> {
    let (w, h) = (d.width, d.height);
    if (left.width, left.height) != (w, h) || (right.width, right.height) != (w, h) || w == 0 {
        return None;
    }
    let (gl, gr) = (grey(left), grey(right));
    let mut res = vec![0.0f32; w * h];
    for y in 0..h {
        let row = &gr[y * w..][..w];
        for x in 0..w {
            let dv = d.data[y * w + x];
            res[y * w + x] = if dv.is_finite() {
                let xs = (x as f32 - dv).clamp(0.0, (w - 1) as f32);
                let x0 = xs.floor() as usize;
                let x1 = (x0 + 1).min(w - 1);
                let t = xs - x0 as f32;
                (gl[y * w + x] - (row[x0] * (1.0 - t) + row[x1] * t)).abs()
            } else {
                f32::INFINITY
            };
        }
    }
    Some(DispMap { width: w, height: h, data: window(&res, w, h, RADIUS, false) })
}

/// Ranks of `v` in `[0, 1]` (ascending; equal values share their mean rank).
fn ranks(v: &[f32]) -> Vec<f32> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut out = vec![0.0f32; v.len()];
    let denom = (v.len().max(2) - 1) as f32;
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j < idx.len() && v[idx[j]].total_cmp(&v[idx[i]]).is_eq() {
            j += 1;
        }
        let r = (i + j - 1) as f32 / 2.0 / denom;
        for &k in &idx[i..j] {
            out[k] = r;
        }
        i = j;
    }
    out
}

/// `rank_mean` of maps of one size.
pub fn rank_mean(maps: &[&DispMap]) -> DispMap {
    let (w, h) = maps.first().map_or((0, 0), |m| (m.width, m.height));
    let mut acc = vec![0.0f32; w * h];
    for m in maps {
        for (a, r) in acc.iter_mut().zip(ranks(&m.data)) {
            *a += r / maps.len() as f32;
        }
    }
    DispMap { width: w, height: h, data: acc }
}

/// The core's integer post-pass (`urs_core::kernels::edge_confidence`, the `edge` signal as
/// a `u8` log code from the fixed-point disparity) over `d`, as a map of codes.
pub fn edge_confidence_core(d: &DispMap) -> Option<DispMap> {
    let fixed: Vec<urs_core::kernels::Disp> = d
        .data
        .iter()
        .map(|&v| urs_core::kernels::Disp::from_bits(if v.is_finite() { (v as f64 * 65536.0).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32 } else { 0 }))
        .collect();
    let mut codes = vec![0u8; fixed.len()];
    urs_core::kernels::edge_confidence(&fixed, d.width, d.height, &mut codes).ok()?;
    Some(DispMap { width: d.width, height: d.height, data: codes.iter().map(|&c| c as f32).collect() })
}

/// The candidates of one frame, named: `edge`, `photometric` (when the images match the
/// disparity's size), their rank means with the network's uncertainty `unc`, and the core's
/// integer `edge_confidence`.
pub fn candidates(d: &DispMap, unc: &DispMap, left: &Image, right: &Image) -> Vec<(&'static str, DispMap)> {
    let e = edge(d);
    let mut out = Vec::new();
    if let Some(p) = photometric(d, left, right) {
        out.push(("rank_mean(photometric+edge)", rank_mean(&[&p, &e])));
        out.push(("rank_mean(unc+photometric+edge)", rank_mean(&[unc, &p, &e])));
        out.push(("photometric", p));
    }
    out.push(("rank_mean(unc+edge)", rank_mean(&[unc, &e])));
    out.push(("edge", e));
    if let Some(c) = edge_confidence_core(d) {
        out.push(("edge_confidence(core, u8)", c));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> DispMap {
        DispMap { width: w, height: h, data: (0..w * h).map(|i| f(i % w, i / w)).collect() }
    }

    #[test]
    fn edge_marks_a_step_and_its_window() {
        // A vertical step between x = 4 and 5: the gradient at x = 4, widened to 2..=6.
        let d = map(10, 6, |x, _| if x < 5 { 10.0 } else { 30.0 });
        let e = edge(&d);
        for y in 0..6 {
            for x in 0..10 {
                let want = if (2..=6).contains(&x) { 20.0 } else { 0.0 };
                assert_eq!(e.data[y * 10 + x], want, "({x}, {y})");
            }
        }
        let mut bad = d.clone();
        bad.data[0] = f32::NAN;
        assert!(edge(&bad).data[0].is_infinite());
    }

    #[test]
    fn photometric_is_zero_at_the_true_shift_and_not_elsewhere() {
        let tex = |x: usize| ((x * 37) % 101) as u8;
        let (w, h) = (40, 8);
        let left = Image { width: w, height: h, channels: 1, data: (0..w * h).map(|i| tex(i % w + 3)).collect() };
        let right = Image { width: w, height: h, channels: 1, data: (0..w * h).map(|i| tex(i % w + 6)).collect() };
        // L(x) = tex(x + 3), R(x) = tex(x + 6): L(x) = R(x − 3).
        let good = photometric(&map(w, h, |_, _| 3.0), &left, &right).unwrap();
        let bad = photometric(&map(w, h, |_, _| 5.0), &left, &right).unwrap();
        let inner = |m: &DispMap| (0..h).flat_map(|y| (8..w - 3).map(move |x| (x, y))).map(|(x, y)| m.data[y * w + x]).collect::<Vec<_>>();
        assert!(inner(&good).iter().all(|&v| v == 0.0));
        assert!(inner(&bad).iter().sum::<f32>() > 100.0);
        assert!(photometric(&map(w - 1, h, |_, _| 0.0), &left, &right).is_none());
    }

    #[test]
    fn ranks_share_ties_and_rank_mean_averages() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![2.5 / 3.0, 0.0, 2.5 / 3.0, 1.0 / 3.0]);
        let a = DispMap { width: 3, height: 1, data: vec![0.0, 1.0, 2.0] };
        let b = DispMap { width: 3, height: 1, data: vec![2.0, 1.0, 0.0] };
        assert_eq!(rank_mean(&[&a, &b]).data, vec![0.5, 0.5, 0.5]);
        assert_eq!(rank_mean(&[&a]).data, vec![0.0, 0.5, 1.0]);
    }
}
