//! `host-sim eval`: every scene of a `scenes.csv` directory against its ground truth; the
//! table (EPE, bad-x, D1, uncertainty AUSE), `--stages` (every f32 stage output) and the
//! JSON report.

use super::*;

pub struct EvalArgs {
    pub data: PathBuf,
    pub model: Option<PathBuf>,
    pub precision: String,
    pub max_width: Option<usize>,
    pub json: Option<PathBuf>,
    pub pictures: Option<PathBuf>,
    pub filter: Option<String>,
    /// Also score every disparity stage output of the f32 reference (`crate::eval::stages`).
    pub stages: bool,
    /// Also score other uncertainty signals (`crate::eval::unc_signals`) like the shipped one.
    pub unc_signals: bool,
    /// Scenes evaluated at once (default: the available cores).
    pub jobs: Option<usize>,
}

/// EPE and bad-2 of one stage output on one scene.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StageResult {
    pub stage: String,
    pub epe: f64,
    pub bad2: f64,
    /// For the centres of the 1/8 and 1/4 local volumes (`*.pred`, `*.center`): % of the
    /// valid GT pixels inside the volume's window ([`crate::eval::stages::window_half_width`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub in_window: Option<f64>,
}

/// One scene's result as it appears in the JSON report.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SceneResult {
    pub scene: String,
    pub epe: f64,
    pub bad1: f64,
    pub bad2: f64,
    pub bad3: f64,
    pub d1: f64,
    pub valid_px: usize,
    pub ms: f64,
    /// Sparsification AUSE of EPE relative to a random order (`eval::sparsification`).
    pub ause_rel: f64,
    /// bad-2 (%) among the 10 % most uncertain valid pixels.
    pub bad2_top10_unc: f64,
    /// The sparsification curve and its oracle (fractions 0, 0.05, …, 0.95).
    pub sparsification: serde_json::Value,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stages: Option<Vec<StageResult>>,
    /// `(signal, AUSE/random)` of the `--unc-signals` candidates.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unc_signals: Option<Vec<(String, f64)>>,
}

fn metrics_json(m: &Metrics) -> serde_json::Value {
    json!({"epe": m.epe, "bad1": m.bad1, "bad2": m.bad2, "bad3": m.bad3, "d1": m.d1})
}

/// `host-sim eval`: evaluates every scene, prints the table(s), writes `--json`.
pub fn eval(a: &EvalArgs) -> Result<(), HostError> {
    let report = eval_report(a)?;
    if let Some(j) = &a.json {
        write_file(j, &serde_json::to_string_pretty(&report).unwrap_or_default())?;
        // On stderr: stdout ends with the (mean) table.
        eprintln!("wrote {}", j.display());
    }
    Ok(())
}

/// Evaluates every scene and prints the tables; returns the JSON report.
pub fn eval_report(a: &EvalArgs) -> Result<serde_json::Value, HostError> {
    let precision = Precision::parse(&a.precision)?;
    if a.stages && precision != Precision::F32 {
        return Err(HostError::Input(format!("--stages scores the f32 reference's stage outputs: use --precision f32, not {}", precision.name())));
    }
    let models = load_models(a.model.as_deref(), precision)?;
    let label = models.label.clone();
    let mut list = scenes::read_scenes(&a.data)?;
    if let Some(f) = &a.filter {
        list.retain(|s| s.dir.contains(f.as_str()));
    }
    if list.is_empty() {
        return Err(HostError::Input(format!("no scenes to evaluate in {}", a.data.display())));
    }
    if let Some(p) = &a.pictures {
        create_dir(p)?;
    }
    let bar = ProgressBar::new(list.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed_precise}]").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let jobs = a.jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).clamp(1, list.len());
    // Scenes are independent: `jobs` workers take them in turn; results keep the list's order.
    let next = std::sync::atomic::AtomicUsize::new(0);
    let slots: Vec<std::sync::Mutex<Option<Result<Option<(SceneResult, Metrics)>, HostError>>>> =
        list.iter().map(|_| std::sync::Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(s) = list.get(k) else { break };
                bar.set_message(s.dir.clone());
                let r = eval_scene(a, &models, precision, s, &bar);
                let failed = r.is_err();
                if let Ok(mut slot) = slots[k].lock() {
                    *slot = Some(r);
                }
                bar.inc(1);
                if failed {
                    // Stop handing out scenes; the first error in list order is reported.
                    next.store(list.len(), std::sync::atomic::Ordering::Relaxed);
                }
            });
        }
    });
    let mut results = Vec::new();
    let mut all = Vec::new();
    for slot in slots {
        match slot.into_inner().ok().flatten() {
            Some(Ok(Some((r, m)))) => {
                results.push(r);
                all.push(m);
            }
            Some(Ok(None)) | None => {}
            Some(Err(e)) => return Err(e),
        }
    }
    bar.finish_and_clear();
    if results.is_empty() {
        return Err(HostError::Input(format!("no scene in {} has a valid ground-truth pixel: nothing to evaluate", a.data.display())));
    }
    let mean = metrics::mean(&all);
    let (mean_ause, mean_top) = (finite_mean(&results, |r| r.ause_rel), finite_mean(&results, |r| r.bad2_top10_unc));
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "model {label}, precision {}", precision.name());
    let _ = writeln!(
        out,
        "{:<28} {:>8} {:>7} {:>7} {:>7} {:>7} {:>9} {:>8} {:>8} {:>9}",
        "scene", "EPE px", "bad1%", "bad2%", "bad3%", "D1%", "valid px", "ms", "AUSE/rnd", "bad2@U10%"
    );
    for r in &results {
        let _ = writeln!(
            out,
            "{:<28} {:>8.3} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>9} {:>8.0} {:>8.3} {:>9.2}",
            r.scene, r.epe, r.bad1, r.bad2, r.bad3, r.d1, r.valid_px, r.ms, r.ause_rel, r.bad2_top10_unc
        );
    }
    let _ = writeln!(
        out,
        "{:<28} {:>8.3} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>9} {:>8} {:>8.3} {:>9.2}",
        format!("mean ({})", results.len()),
        mean.epe,
        mean.bad1,
        mean.bad2,
        mean.bad3,
        mean.d1,
        "",
        "",
        mean_ause,
        mean_top
    );
    let mut mean_json = metrics_json(&mean);
    mean_json["ause_rel"] = json!(mean_ause);
    mean_json["bad2_top10_unc"] = json!(mean_top);
    // Σ AUSE / Σ AUSE_random over scenes: weighs scenes by their error (jadeplant dominates).
    let pooled = |k: &str| results.iter().filter_map(|r| r.sparsification[k].as_f64()).sum::<f64>();
    mean_json["ause_rel_pooled"] = json!(pooled("ause") / pooled("ause_random"));
    let mut report = json!({
        "model": label,
        "precision": precision.name(),
        "scenes": results,
        "mean": mean_json,
        "sparsification_protocol": "valid GT pixels ranked by predicted uncertainty (descending), fractions 0..0.95 in 20 steps removed, mean EPE of the rest; oracle ranks by true error; ause_rel = area(curve - oracle) / area(mean EPE - oracle); bad2_top10_unc = bad-2 % among the 10 % most uncertain",
    });
    if a.stages {
        let mean_stages = stage_means(&results);
        print_stage_tables(&mut out, &results, &mean_stages);
        report["stages_mean"] = serde_json::to_value(&mean_stages).unwrap_or_default();
        report["stages_protocol"] = json!("each stage output bilinearly up-sampled to the padded full resolution and multiplied by its scale factor, cropped and resized to the input size like the final output, scored on every valid GT pixel at GT resolution; bad2 in percent");
    }
    if a.unc_signals {
        let mean_signals = print_unc_signals(&mut out, &results);
        report["unc_signals_mean"] = json!(mean_signals.into_iter().collect::<serde_json::Map<_, _>>());
        report["unc_signals_protocol"] = json!("AUSE/random of each candidate ranking (host-sim/src/eval/unc_signals.rs), same pixels and protocol as ause_rel; mean over scenes with a finite figure");
    }
    Ok(report)
}

/// Mean of `f` over the scenes where it is finite (NaN when none is).
fn finite_mean(results: &[SceneResult], f: impl Fn(&SceneResult) -> f64) -> f64 {
    let v: Vec<f64> = results.iter().map(f).filter(|x| x.is_finite()).collect();
    if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
}

/// The `--unc-signals` table: AUSE/random of the shipped uncertainty and of each candidate,
/// per scene and in the mean; returns the means.
fn print_unc_signals(out: &mut impl Write, results: &[SceneResult]) -> Vec<(String, serde_json::Value)> {
    let names: Vec<String> = results.iter().find_map(|r| r.unc_signals.as_ref()).map_or(Vec::new(), |v| v.iter().map(|(n, _)| n.clone()).collect());
    let _ = writeln!(out, "\nuncertainty signals, AUSE / random (lower is better; `unc` is the shipped output)");
    let _ = write!(out, "{:<28} {:>8}", "scene", "unc");
    for n in &names {
        let _ = write!(out, " {n:>31}");
    }
    let _ = writeln!(out);
    let value = |r: &SceneResult, n: &str| r.unc_signals.as_ref().and_then(|v| v.iter().find(|(k, _)| k == n)).map_or(f64::NAN, |x| x.1);
    for r in results {
        let _ = write!(out, "{:<28} {:>8.3}", r.scene, r.ause_rel);
        for n in &names {
            let _ = write!(out, " {:>31.3}", value(r, n));
        }
        let _ = writeln!(out);
    }
    let unc = finite_mean(results, |r| r.ause_rel);
    let mut means = vec![("unc".to_string(), json!(unc))];
    let _ = write!(out, "{:<28} {:>8.3}", format!("mean ({})", results.len()), unc);
    for n in &names {
        let m = finite_mean(results, |r| value(r, n));
        let _ = write!(out, " {m:>31.3}");
        means.push((n.clone(), json!(m)));
    }
    let _ = writeln!(out);
    means
}

/// One scene: its row of the report and its metrics; `None` (with a warning) when its
/// ground truth has no valid pixel.
fn eval_scene(a: &EvalArgs, models: &ModelSet, precision: Precision, s: &scenes::Scene, bar: &ProgressBar) -> Result<Option<(SceneResult, Metrics)>, HostError> {
    let data = scenes::load_scene(&a.data, s)?;
    let prep = pipeline::prepare(models.config.c_in as usize, &data.left, &data.right, a.max_width)?;
    let (out, ms) = pipeline::run_prepared(models, &prep, precision, Default::default())?;
    let (disparity, uncertainty) = pipeline::finish(&prep, &out.disparity, &out.uncertainty);
    let p = pipeline::Prediction { disparity, uncertainty, ms };
    let m = metrics::evaluate(&p.disparity, &data.gt)?;
    if m.valid_px == 0 {
        bar.suspend(|| eprintln!("warning: {}: the ground truth has no valid pixel; scene left out of the results and the mean", s.dir));
        return Ok(None);
    }
    let sp = crate::eval::sparsification::sparsification(&p.disparity, &p.uncertainty, &data.gt)?;
    let stages = if a.stages {
        let mut v = Vec::new();
        // The window in pixels of the input: the stage maps come back at input size, their
        // disparities scaled by input/run width as the final output's are.
        let to_input = prep.width as f64 / prep.run_width.max(1) as f64;
        for (name, d) in crate::eval::stages::stage_maps(&prep, &out) {
            let sm = metrics::evaluate(&d, &data.gt)?;
            let in_window = crate::eval::stages::window_half_width(&models.config, &name).map(|r| crate::eval::stages::within(&d, &data.gt, r * to_input));
            v.push(StageResult { stage: name, epe: sm.epe, bad2: sm.bad2, in_window });
        }
        Some(v)
    } else {
        None
    };
    let unc_signals = if a.unc_signals {
        let mut v = Vec::new();
        for (name, map) in crate::eval::unc_signals::candidates(&p.disparity, &p.uncertainty, &data.left, &data.right) {
            let s = crate::eval::sparsification::sparsification(&p.disparity, &map, &data.gt)?;
            v.push((name.to_string(), s.map_or(f64::NAN, |x| x.ause_rel)));
        }
        Some(v)
    } else {
        None
    };
    if let Some(dir) = &a.pictures {
        let max = colour_max(&p.disparity, Some(&data.gt));
        image_io::write_png(&dir.join(format!("{}_disparity.png", s.dir)), &colormap::disparity_to_rgb(&p.disparity, max))?;
        image_io::write_png(&dir.join(format!("{}_gt.png", s.dir)), &colormap::disparity_to_rgb(&data.gt, max))?;
        image_io::write_png(&dir.join(format!("{}_error.png", s.dir)), &colormap::error_to_rgb(&p.disparity, &data.gt))?;
        image_io::write_png(
            &dir.join(format!("{}_uncertainty.png", s.dir)),
            &colormap::uncertainty_to_rgb(&p.uncertainty.data, p.uncertainty.width, p.uncertainty.height),
        )?;
    }
    let r = SceneResult {
        scene: s.dir.clone(),
        epe: m.epe,
        bad1: m.bad1,
        bad2: m.bad2,
        bad3: m.bad3,
        d1: m.d1,
        valid_px: m.valid_px,
        ms: p.ms,
        ause_rel: sp.as_ref().map_or(f64::NAN, |x| x.ause_rel),
        bad2_top10_unc: sp.as_ref().map_or(f64::NAN, |x| x.bad2_top10_unc),
        sparsification: sp.as_ref().map_or(serde_json::Value::Null, |x| {
            json!({"fractions": x.fractions, "curve": x.curve, "oracle": x.oracle, "ause": x.ause, "ause_random": x.ause_random, "mean_epe": m.epe})
        }),
        stages,
        unc_signals,
    };
    Ok(Some((r, m)))
}

/// Mean over scenes of each stage's EPE / bad-2, in pipeline order (scenes without valid
/// GT pixels are not in `results`).
pub fn stage_means(results: &[SceneResult]) -> Vec<StageResult> {
    let mut order: Vec<StageResult> = Vec::new();
    let mut counts: Vec<usize> = Vec::new();
    for r in results {
        for st in r.stages.iter().flatten() {
            let i = match order.iter().position(|o| o.stage == st.stage) {
                Some(i) => i,
                None => {
                    order.push(StageResult { stage: st.stage.clone(), epe: 0.0, bad2: 0.0, in_window: st.in_window.map(|_| 0.0) });
                    counts.push(0);
                    order.len() - 1
                }
            };
            order[i].epe += st.epe;
            order[i].bad2 += st.bad2;
            if let (Some(sum), Some(v)) = (order[i].in_window.as_mut(), st.in_window) {
                *sum += v;
            }
            counts[i] += 1;
        }
    }
    for (o, &n) in order.iter_mut().zip(&counts) {
        o.epe /= n.max(1) as f64;
        o.bad2 /= n.max(1) as f64;
        if let Some(w) = o.in_window.as_mut() {
            *w /= n.max(1) as f64;
        }
    }
    order
}

/// Per-scene bad-2 of every stage (rows scenes, columns stages), then the mean table
/// (rows stages, columns EPE / bad-2): the mean table is the last thing printed.
fn print_stage_tables(out: &mut impl Write, results: &[SceneResult], mean: &[StageResult]) {
    let _ = writeln!(out);
    let _ = writeln!(out, "bad-2 % per stage output (f32 reference, each up-sampled to full resolution)");
    let _ = write!(out, "{:<28}", "scene");
    for m in mean {
        let _ = write!(out, " {:>14}", m.stage);
    }
    let _ = writeln!(out);
    for r in results {
        let _ = write!(out, "{:<28}", r.scene);
        for m in mean {
            match r.stages.iter().flatten().find(|s| s.stage == m.stage) {
                Some(s) => {
                    let _ = write!(out, " {:>14.2}", s.bad2);
                }
                None => {
                    let _ = write!(out, " {:>14}", "-");
                }
            }
        }
        let _ = writeln!(out);
    }
    let _ = writeln!(out);
    let _ = writeln!(out, "stage outputs, mean over {} scenes (up-sampled to full resolution, all valid GT pixels)", results.len());
    let _ = writeln!(out, "in-window%: valid GT pixels within the local volume centred on this map (±r·δ pixels of its scale), what the UGRSM centre shift is for");
    let _ = writeln!(out, "{:<16} {:>8} {:>8} {:>10}", "stage", "EPE px", "bad2%", "in-window%");
    for m in mean {
        match m.in_window {
            Some(w) => {
                let _ = writeln!(out, "{:<16} {:>8.3} {:>8.2} {:>10.2}", m.stage, m.epe, m.bad2, w);
            }
            None => {
                let _ = writeln!(out, "{:<16} {:>8.3} {:>8.2}", m.stage, m.epe, m.bad2);
            }
        }
    }
}

