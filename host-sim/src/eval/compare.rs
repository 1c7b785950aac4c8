//! `host-sim compare`: int8 and fp16 (the core engine) against the f32 reference on every
//! scene, disparities compared at full (input) resolution, plus SQNR per stage output.
//!
//! It also reports how far the f32 reference itself moves under ±1 grey level of random
//! input noise (`f32_input_noise`): the model's own sensitivity, a floor that no
//! quantised path can be expected to beat, since its rounding noise is of that size.

use std::collections::BTreeMap;

use serde_json::json;

use crate::error::HostError;
use crate::engine::host::{run_blob_with, SiteCollector};
use crate::engine::pipeline::{finish, prepare, run_prepared, ModelSet};
use crate::engine::Precision;
use crate::reference::ForwardOptions;
use crate::data::scenes;

/// Deviation of one path from the reference on one scene.
#[derive(Clone, Copy, Debug, Default)]
pub struct Deviation {
    pub epe_vs_f32: f64,
    pub bad1_vs_f32: f64,
    pub max_abs_vs_f32: f64,
}

impl Deviation {
    fn json(&self) -> serde_json::Value {
        json!({"epe_vs_f32": self.epe_vs_f32, "bad1_vs_f32": self.bad1_vs_f32, "max_abs_vs_f32": self.max_abs_vs_f32})
    }
}

/// `img` with ±1 grey level of uniform noise on every sample (deterministic per seed).
pub fn with_input_noise(img: &crate::io::image::Image, seed: u64) -> crate::io::image::Image {
    let mut rng = crate::model::SplitMix64(seed);
    let mut out = img.clone();
    for v in out.data.iter_mut() {
        let r = (rng.next_u64() % 3) as i32 - 1;
        *v = (*v as i32 + r).clamp(0, 255) as u8;
    }
    out
}

pub fn deviation_of(a: &[f32], reference: &[f32]) -> Deviation {
    let n = a.len().max(1) as f64;
    let (mut sum, mut bad, mut max) = (0f64, 0usize, 0f64);
    for (&x, &r) in a.iter().zip(reference) {
        let e = (x as f64 - r as f64).abs();
        sum += e;
        max = max.max(e);
        if e > 1.0 {
            bad += 1;
        }
    }
    Deviation { epe_vs_f32: sum / n, bad1_vs_f32: 100.0 * bad as f64 / n, max_abs_vs_f32: max }
}

/// Signal and noise energy per stage, accumulated over scenes.
#[derive(Default)]
struct Sqnr {
    signal: f64,
    noise: [f64; 2],
}

pub fn compare(models: &ModelSet, data: &std::path::Path, max_width: Option<usize>, filter: Option<&str>) -> Result<serde_json::Value, HostError> {
    let mut list = scenes::read_scenes(data)?;
    if let Some(f) = filter {
        list.retain(|s| s.dir.contains(f));
    }
    if list.is_empty() {
        return Err(HostError::Input(format!("no scenes to compare in {}", data.display())));
    }
    let bar = indicatif::ProgressBar::new(list.len() as u64);
    let mut rows = Vec::new();
    let mut sums = [Deviation::default(); 3];
    let mut sqnr: BTreeMap<String, Sqnr> = BTreeMap::new();
    // int8 against fp16 at every quantisation site (the f32 reference has no site hooks;
    // fp16 tracks it at ~70 dB, see `layers`).
    let mut site_sqnr: BTreeMap<String, (f64, f64)> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    for s in &list {
        bar.set_message(s.dir.clone());
        let d = scenes::load_scene(data, s)?;
        let p = prepare(models.config.c_in as usize, &d.left, &d.right, max_width)?;
        let (reference, _) = run_prepared(models, &p, Precision::F32, ForwardOptions::default())?;
        let (ref_full, _) = finish(&p, &reference.disparity, &reference.uncertainty);
        let mut devs = [Deviation::default(); 3];
        // The floor: the same reference on inputs with ±1 grey level of noise.
        let noisy = crate::engine::pipeline::Prepared {
            left: with_input_noise(&p.left, 0x5EED_0001),
            right: with_input_noise(&p.right, 0x5EED_0002),
            ..p
        };
        let (reference_noisy, _) = run_prepared(models, &noisy, Precision::F32, ForwardOptions::default())?;
        devs[2] = deviation_of(&finish(&noisy, &reference_noisy.disparity, &reference_noisy.uncertainty).0.data, &ref_full.data);
        // One engine run per precision gives the output, the stage outputs and every site.
        let mut collected = Vec::new();
        for (k, prec) in [Precision::Int8, Precision::Fp16].into_iter().enumerate() {
            let mut col = SiteCollector::default();
            let (disparity, uncertainty, _) = run_blob_with(models.blob(prec)?, &p.left, &p.right, &mut col)?;
            let (full, _) = finish(&p, &disparity, &uncertainty);
            devs[k] = deviation_of(&full.data, &ref_full.data);
            for (name, r) in &reference.stages {
                let Some(t) = col.sites.get(name).filter(|t| t.len() == r.data.len()) else { continue };
                if !order.contains(name) {
                    order.push(name.clone());
                }
                let e = sqnr.entry(name.clone()).or_default();
                if k == 0 {
                    e.signal += r.data.iter().map(|v| (*v as f64).powi(2)).sum::<f64>();
                }
                e.noise[k] += r.data.iter().zip(t).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum::<f64>();
            }
            collected.push(col);
        }
        let (int8, fp16) = (&collected[0], &collected[1]);
        for (name, q) in &int8.sites {
            if let Some(r) = fp16.sites.get(name).filter(|r| r.len() == q.len()) {
                let e = site_sqnr.entry(name.clone()).or_default();
                e.0 += r.iter().map(|v| (*v as f64).powi(2)).sum::<f64>();
                e.1 += r.iter().zip(q).map(|(x, y)| (*x as f64 - *y as f64).powi(2)).sum::<f64>();
            }
        }
        for k in 0..3 {
            sums[k].epe_vs_f32 += devs[k].epe_vs_f32;
            sums[k].bad1_vs_f32 += devs[k].bad1_vs_f32;
            sums[k].max_abs_vs_f32 = sums[k].max_abs_vs_f32.max(devs[k].max_abs_vs_f32);
        }
        println!(
            "{:<28} int8 EPE {:.4} px, bad-1 {:.3} %, max {:.2} px | fp16 EPE {:.4} px, max {:.2} px | f32 ±1 grey EPE {:.4} px, bad-1 {:.3} %",
            s.dir, devs[0].epe_vs_f32, devs[0].bad1_vs_f32, devs[0].max_abs_vs_f32, devs[1].epe_vs_f32, devs[1].max_abs_vs_f32, devs[2].epe_vs_f32, devs[2].bad1_vs_f32
        );
        rows.push(json!({"scene": s.dir, "int8": devs[0].json(), "fp16": devs[1].json(), "f32_input_noise": devs[2].json()}));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let n = list.len() as f64;
    let mean = |d: Deviation| Deviation { epe_vs_f32: d.epe_vs_f32 / n, bad1_vs_f32: d.bad1_vs_f32 / n, max_abs_vs_f32: d.max_abs_vs_f32 };
    let (m8, m16, mn) = (mean(sums[0]), mean(sums[1]), mean(sums[2]));
    println!(
        "mean over {} scenes: int8 EPE {:.4} px, bad-1 {:.3} % | fp16 EPE {:.4} px, bad-1 {:.3} % | f32 with ±1 grey level of input noise: EPE {:.4} px, bad-1 {:.3} %",
        list.len(),
        m8.epe_vs_f32,
        m8.bad1_vs_f32,
        m16.epe_vs_f32,
        m16.bad1_vs_f32,
        mn.epe_vs_f32,
        mn.bad1_vs_f32
    );
    // Identical outputs are reported as 200 dB (JSON has no infinity).
    let db = |signal: f64, noise: f64| if noise > 0.0 { (10.0 * (signal / noise).log10()).min(200.0) } else { 200.0 };
    let layers: Vec<_> = order
        .iter()
        .map(|name| {
            let e = &sqnr[name];
            json!({"name": name, "sqnr_db_int8": db(e.signal, e.noise[0]), "sqnr_db_fp16": db(e.signal, e.noise[1])})
        })
        .collect();
    let sites: Vec<_> = site_sqnr.iter().map(|(n, (sig, noise))| json!({"name": n, "sqnr_db_int8_vs_fp16": db(*sig, *noise)})).collect();
    Ok(json!({
        "model": models.label,
        "sites": sites,
        "scenes": rows,
        "mean": {"int8": m8.json(), "fp16": m16.json(), "f32_input_noise": mn.json()},
        "layers": layers,
    }))
}
