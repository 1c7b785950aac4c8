//! `eval --stages`: accuracy of every disparity-valued stage output of the f32 reference.
//!
//! Protocol (the same as the final output's): a stage output at 1/f of the padded
//! resolution is up-sampled bilinearly by f (`reference::ops::upsample_bilinear`, the
//! network's own up-sampling) and multiplied by f, so it is in pixels of the padded
//! frame; then it is cropped and brought back to the input size exactly as the final
//! disparity is (`pipeline::finish`, which also undoes `--max-width`), and scored
//! against every valid GT pixel at GT resolution.
//!
//! Left out: `u8`/`u4`/`unc.full` (uncertainties), `dem.slant` (slopes) and `mono.raw`
//! (relative depth with no scale; `mono.aligned` is its metric form).

use crate::io::disparity::DispMap;
use crate::engine::pipeline::{finish_disparity, Prepared};
use crate::reference::{ops, Outputs, Tensor};

/// Stage outputs that are not disparities in pixels of their scale.
pub const NOT_DISPARITY: [&str; 5] = ["u8", "u4", "unc.full", "dem.slant", "mono.raw"];

/// Whether a stage output is scored by `--stages`.
pub fn is_disparity_stage(name: &str, t: &Tensor) -> bool {
    t.c == 1 && !NOT_DISPARITY.contains(&name)
}

/// Every disparity stage of `out`, in pipeline order, at the input resolution.
pub fn stage_maps(p: &Prepared, out: &Outputs) -> Vec<(String, DispMap)> {
    let full_w = out.disparity.w;
    out.stages
        .iter()
        .filter(|(n, t)| is_disparity_stage(n, t))
        .filter(|(_, t)| t.w > 0 && full_w.is_multiple_of(t.w))
        .map(|(n, t)| {
            let f = full_w / t.w;
            let up = if f == 1 { t.clone() } else { ops::upsample_bilinear(t, f).scale(f as f32) };
            (n.clone(), finish_disparity(p, &up))
        })
        .collect()
}

/// The half-width, in pixels of the padded full frame, of the local cost volume a centre
/// stage output is the middle of (`d8.pred`/`d8.center`: the 1/8 volume, `d4.*`: the 1/4
/// one): `r·δ` pixels of the scale times its factor. A GRU iteration can only find the
/// disparity inside that window, so what the UGRSM centre exists for is to put the ground
/// truth within it where the prediction is wrong; `None` for every other stage.
pub fn window_half_width(cfg: &urs_core::Config, stage: &str) -> Option<f64> {
    let s = match stage {
        "d8.pred" | "d8.center" => urs_core::config::Scale::S8,
        "d4.pred" | "d4.center" => urs_core::config::Scale::S4,
        _ => return None,
    };
    let st = cfg.stage(s);
    Some(st.radius as f64 * st.delta as f64 * s.factor() as f64)
}

/// Share (%) of the valid GT pixels within `tol` pixels of `pred` (both at GT size).
pub fn within(pred: &DispMap, gt: &DispMap, tol: f64) -> f64 {
    let (mut n, mut k) = (0usize, 0usize);
    for (&p, &g) in pred.data.iter().zip(&gt.data) {
        if !(g.is_finite() && g > 0.0) {
            continue;
        }
        n += 1;
        k += (p.is_finite() && (p as f64 - g as f64).abs() <= tol) as usize;
    }
    if n == 0 {
        0.0
    } else {
        100.0 * k as f64 / n as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Model;
    use crate::engine::pipeline::{prepare, run_prepared, ModelSet};
    use crate::engine::Precision;
    use crate::reference::ForwardOptions;

    #[test]
    fn every_disparity_stage_comes_back_at_input_size_and_the_last_is_the_output() {
        let m = Model::seeded(urs_core::Config::DEFAULT, 3);
        let (l, r, _) = crate::data::procedural::render_pair(70, 50, 4, 1);
        let models = ModelSet { config: m.config, label: "t".into(), float: Some(m), int8: None, fp16: None };
        let p = prepare(1, &l, &r, None).unwrap();
        let (out, _) = run_prepared(&models, &p, Precision::F32, ForwardOptions::default()).unwrap();
        let maps = stage_maps(&p, &out);
        let names: Vec<&str> = maps.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names.first(), Some(&"d16.init"));
        assert_eq!(names.last(), Some(&"disp.full"));
        for n in ["d8.pred", "d8.center", "d4.iter1", "mono.aligned", "mutual.stereo1", "mutual.mono1"] {
            assert!(names.contains(&n), "{n}");
        }
        for n in NOT_DISPARITY {
            assert!(!names.contains(&n), "{n}");
        }
        for (n, d) in &maps {
            assert_eq!((d.width, d.height), (70, 50), "{n}");
        }
        let (full, _) = finish(&p, &out.disparity, &out.uncertainty);
        assert_eq!(maps.last().unwrap().1, full);
        // d8.pred is d16.iterN up-sampled ×2: both score the same picture at full size.
        let last16 = maps.iter().rev().find(|(n, _)| n.starts_with("d16.")).unwrap();
        let pred8 = maps.iter().find(|(n, _)| n == "d8.pred").unwrap();
        let mean = |d: &DispMap| d.data.iter().map(|&v| v as f64).sum::<f64>() / d.data.len() as f64;
        assert!((mean(&last16.1) - mean(&pred8.1)).abs() < 0.05 * mean(&last16.1).abs().max(1.0));
    }

    use crate::engine::pipeline::finish;

    #[test]
    fn window_is_radius_times_step_times_factor_and_within_counts_valid_pixels() {
        let cfg = urs_core::Config::DEFAULT;
        let (s8, s4) = (cfg.stage(urs_core::config::Scale::S8), cfg.stage(urs_core::config::Scale::S4));
        assert_eq!(window_half_width(&cfg, "d8.center"), Some(s8.radius as f64 * s8.delta as f64 * 8.0));
        assert_eq!(window_half_width(&cfg, "d4.pred"), Some(s4.radius as f64 * s4.delta as f64 * 4.0));
        assert_eq!(window_half_width(&cfg, "d4.iter1"), None);
        let gt = DispMap { width: 4, height: 1, data: vec![10.0, 10.0, 0.0, f32::NAN] };
        let pred = DispMap { width: 4, height: 1, data: vec![12.0, 13.5, 50.0, 50.0] };
        assert_eq!(within(&pred, &gt, 2.0), 50.0);
        assert_eq!(within(&pred, &gt, 4.0), 100.0);
    }
}
