//! Calibration experiments: int8 against f32 on the shared scenes for several calibration
//! sources, with the f32 references computed once (`host-sim compare` gives the full
//! report for one blob; this answers "which calibration is better" in one run).
//!
//! `cargo run --release -p host-sim --example quant_experiment -- DATA SOURCE...`
//! SOURCE: `procedural:N` or a directory of pairs (as `host-sim quantize --calib`).
//! Env: `MODEL=F.safetensors` (default: the embedded model); `VERBOSE` per-scene rows;
//! `RANGES` every site's calibrated range; `INTRINSIC` every site's own rounding + clipping
//! SQNR on the fp16 engine's values of the first 6 scenes (which sites lose the most).
use host_sim::eval::compare::deviation_of;
use host_sim::engine::host::run_blob_with;
use host_sim::engine::pipeline::{finish, prepare, run_prepared, ModelSet};
use host_sim::engine::Precision;
use host_sim::quant::{int8_blob_with, load_calib_frames, CalibSource};
use host_sim::reference::ForwardOptions;
use host_sim::{data::scenes, model};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::PathBuf::from(&args[1]);
    // MODEL=path.safetensors evaluates another float model (default: the embedded one).
    let m = match std::env::var("MODEL") {
        Ok(p) => model::Model::from_safetensors(&std::fs::read(p).unwrap()).unwrap(),
        Err(_) => model::default_model().unwrap(),
    };
    let list = scenes::read_scenes(&data).unwrap();
    let mut refs = Vec::new();
    let set = ModelSet { config: m.config, label: "x".into(), float: Some(m.clone()), int8: None, fp16: None };
    for s in &list {
        let d = scenes::load_scene(&data, s).unwrap();
        let p = prepare(m.config.c_in as usize, &d.left, &d.right, None).unwrap();
        let (r, _) = run_prepared(&set, &p, Precision::F32, ForwardOptions::default()).unwrap();
        let (full, _) = finish(&p, &r.disparity, &r.uncertainty);
        refs.push((s.dir.clone(), p, full));
    }
    for v in &args[2..] {
        // `noeq:SOURCE` skips the cross-layer equalisation.
        let (v, eq) = match v.strip_prefix("noeq:") { Some(r) => (r.to_string(), false), None => (v.clone(), true) };
        let src = CalibSource::parse(&v).unwrap();
        let frames = load_calib_frames(&src, m.config.c_in as usize).unwrap();
        let out = int8_blob_with(&m, &frames, v.clone(), eq).unwrap();
        if std::env::var("RANGES").is_ok() {
            for sr in &out.sites {
                println!("  range {:<22} {:?} scale {:.5} zp {}", sr.name, sr.observed, sr.qparams.scale, sr.qparams.zero_point);
            }
        }
        if std::env::var("INTRINSIC").is_ok() {
            // Each site's own rounding + clipping noise on the fp16 engine's values.
            let mut acc: std::collections::BTreeMap<String, (f64, f64, f64, usize)> = Default::default();
            for (_, p, _) in refs.iter().take(6) {
                let mut col = host_sim::engine::host::SiteCollector::default();
                run_blob_with(model::DEFAULT_FP16_BLOB, &p.left, &p.right, &mut col).unwrap();
                for sr in &out.sites {
                    let Some(vals) = col.sites.get(&sr.name) else { continue };
                    let q = sr.qparams;
                    let e = acc.entry(sr.name.clone()).or_default();
                    for &v in vals {
                        let qi = q.quantize(v);
                        let d = q.dequantize(qi);
                        e.0 += (v as f64).powi(2);
                        e.1 += ((v - d) as f64).powi(2);
                        if qi == 127 || qi == -128 { e.2 += 1.0; }
                        e.3 += 1;
                    }
                }
            }
            for (n, (s, no, sat, c)) in &acc {
                println!("  {n:<22} intrinsic {:6.2} dB  saturated {:.4} %", 10.0 * (s / no.max(1e-30)).log10(), 100.0 * sat / *c as f64);
            }
        }
        let (mut epe, mut bad) = (0.0, 0.0);
        for (name, p, full) in &refs {
            let mut obs = host_sim::engine::host::StageCollector::default();
            let (d, u, _) = run_blob_with(&out.blob, &p.left, &p.right, &mut obs).unwrap();
            let (f, _) = finish(p, &d, &u);
            let dev = deviation_of(&f.data, &full.data);
            epe += dev.epe_vs_f32;
            bad += dev.bad1_vs_f32;
            if std::env::var("VERBOSE").is_ok() {
                println!("  {name:<28} EPE {:.4} bad1 {:.2}", dev.epe_vs_f32, dev.bad1_vs_f32);
            }
        }
        let n = refs.len() as f64;
        println!("{:<40} int8 vs f32: EPE {:.4} px, bad-1 {:.3} %", if eq { v.clone() } else { format!("{v} (no equalisation)") }, epe / n, bad / n);
    }
}
