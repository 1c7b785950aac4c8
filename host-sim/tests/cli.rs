//! The CLI end to end: outputs that work, and bad input that ends in one line and a
//! non-zero exit, never a panic or a backtrace.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use host_sim::io::image::{write_png, Image};
use host_sim::model::{config_to_json, expected_tensors, Model};
use urs_core::Config;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("urs-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// One `error: …` line, non-zero exit, nothing that looks like a panic.
fn assert_clean_failure(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.starts_with("note:")).collect();
    assert_eq!(lines.len(), 1, "expected one error line, got:\n{err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(lines[0].contains(needle), "expected `{needle}` in: {err}");
    assert!(!err.contains("panicked") && !err.contains("backtrace") && !err.contains("internal error"), "{err}");
}

fn pair(dir: &Path, w: usize, h: usize) -> (PathBuf, PathBuf) {
    let (l, r, _) = host_sim::data::procedural::render_pair(w, h, 3, 1);
    let (lp, rp) = (dir.join("l.png"), dir.join("r.png"));
    write_png(&lp, &l).unwrap();
    write_png(&rp, &r).unwrap();
    (lp, rp)
}

fn run_cmd(l: &Path, r: &Path, out: &Path, extra: &[&str]) -> Output {
    bin().arg("run").args(extra).arg("--left").arg(l).arg("--right").arg(r).arg("--out").arg(out).output().unwrap()
}

#[test]
fn run_writes_pfm_kitti_png_and_pictures_at_input_size() {
    let d = tmp("run");
    let (l, r) = pair(&d, 100, 70);
    let png = d.join("d.png");
    let unc = d.join("u.png");
    let out = run_cmd(&l, &r, &d.join("d.pfm"), &["--png", png.to_str().unwrap(), "--uncertainty", unc.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("embedded default"), "the output names the model: {stdout}");
    let disp = host_sim::io::disparity::read_pfm(&d.join("d.pfm")).unwrap();
    assert_eq!((disp.width, disp.height), (100, 70), "cropped back from the padded 112x80");
    assert!(disp.data.iter().all(|v| v.is_finite()), "dense output");
    let pic = host_sim::io::image::read_image(&png).unwrap();
    assert_eq!((pic.width, pic.height, pic.channels), (100, 70, 3));
    assert!(unc.is_file());
    // KITTI 16-bit output by extension, with --max-width: still at the input resolution.
    let out = run_cmd(&l, &r, &d.join("d16.png"), &["--max-width", "64"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let k = host_sim::io::disparity::read_png_disparity(&d.join("d16.png"), 256.0).unwrap();
    assert_eq!((k.width, k.height), (100, 70));
}

#[test]
fn missing_and_non_image_inputs_fail_cleanly() {
    let d = tmp("bad-input");
    let (l, _) = pair(&d, 64, 48);
    assert_clean_failure(&run_cmd(&l, Path::new("/nonexistent/r.png"), &d.join("o.pfm"), &[]), "/nonexistent/r.png");
    let txt = d.join("notes.png");
    std::fs::write(&txt, "this is not a png").unwrap();
    assert_clean_failure(&run_cmd(&l, &txt, &d.join("o.pfm"), &[]), "notes.png");
}

#[test]
fn size_mismatch_fails_cleanly() {
    let d = tmp("mismatch");
    let (l, _) = pair(&d, 64, 48);
    let small = d.join("small.png");
    write_png(&small, &Image::new(60, 48, 1)).unwrap();
    assert_clean_failure(&run_cmd(&l, &small, &d.join("o.pfm"), &[]), "64x48");
}

/// Writes a safetensors file with the given tensors of `model` and config metadata.
fn write_model(model: &Model, cfg_json: String, path: &Path) {
    use safetensors::tensor::{Dtype, TensorView};
    let expected = expected_tensors(&Config::DEFAULT);
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = expected
        .iter()
        .filter(|(n, _)| model.tensors.contains_key(*n))
        .map(|(n, s)| (n.clone(), s.clone(), model.tensors[n].iter().flat_map(|v| v.to_le_bytes()).collect()))
        .collect();
    let views: Vec<(String, TensorView)> =
        bytes.iter().map(|(n, s, b)| (n.clone(), TensorView::new(Dtype::F32, s.clone(), b).unwrap())).collect();
    let mut md = std::collections::HashMap::new();
    md.insert("urs_config".to_string(), cfg_json);
    std::fs::write(path, safetensors::tensor::serialize(views, &Some(md)).unwrap()).unwrap();
}

#[test]
fn bad_model_files_fail_cleanly() {
    let d = tmp("bad-model");
    let (l, r) = pair(&d, 64, 48);
    let with_model = |model: &Path| run_cmd(&l, &r, &d.join("o.pfm"), &["--model", model.to_str().unwrap()]);
    let junk = d.join("junk.safetensors");
    std::fs::write(&junk, b"\x10\x00\x00\x00\x00\x00\x00\x00{not json").unwrap();
    assert_clean_failure(&with_model(&junk), "not a safetensors file");

    let m = Model::seeded(Config::DEFAULT, 9);
    let good = m.to_safetensors();
    let cut = d.join("cut.safetensors");
    std::fs::write(&cut, &good[..good.len() / 2]).unwrap();
    assert_clean_failure(&with_model(&cut), "not a safetensors file");

    let mut missing = m.clone();
    missing.tensors.remove("dem.slant.weight");
    let p = d.join("missing.safetensors");
    write_model(&missing, config_to_json(&Config::DEFAULT).to_string(), &p);
    assert_clean_failure(&with_model(&p), "lacks tensor `dem.slant.weight`");

    // A config that disagrees with its tensors: hidden 24 at 1/4, tensors made for 16.
    let mut cfg = Config::DEFAULT;
    cfg.stages[2].hidden = 24;
    let p = d.join("disagree.safetensors");
    write_model(&m, config_to_json(&cfg).to_string(), &p);
    assert_clean_failure(&with_model(&p), "config implies");

    let p = d.join("noconfig.safetensors");
    write_model(&m, "{".into(), &p);
    assert_clean_failure(&with_model(&p), "not JSON");

    let out = bin().args(["info", "--model", "/nonexistent/m.safetensors"]).output().unwrap();
    assert_clean_failure(&out, "/nonexistent/m.safetensors");
}

#[test]
fn unknown_precision_and_output_extension_fail_cleanly() {
    let d = tmp("precision");
    let (l, r) = pair(&d, 64, 48);
    assert_clean_failure(&run_cmd(&l, &r, &d.join("o.pfm"), &["--precision", "int4"]), "unknown precision");
    assert_clean_failure(&run_cmd(&l, &r, &d.join("o.tiff"), &[]), ".pfm or .png");
}

#[test]
fn info_json_reports_budget_and_tensors() {
    let out = bin().args(["info", "--json", "--width", "320", "--height", "240"]).output().unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let macs = v["macs"].as_u64().unwrap();
    assert!(macs <= 600_000_000, "default config over the 0.6 GMAC budget: {macs}");
    let sum: u64 = v["modules"].as_array().unwrap().iter().map(|m| m["macs"].as_u64().unwrap()).sum();
    assert_eq!(sum, macs);
    assert_eq!(v["tensors"].as_array().unwrap().len(), expected_tensors(&Config::DEFAULT).len());
    assert_eq!(v["config"]["dmax"], Config::DEFAULT.dmax);
    // A firmware blob has the same config, so `info` reads it too.
    for blob in ["default.int8.urs", "default.fp16.urs"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models").join(blob);
        let out = bin().args(["info", "--json", "--model"]).arg(&path).output().unwrap();
        assert!(out.status.success(), "{blob}: {}", String::from_utf8_lossy(&out.stderr));
        let b: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(b["config"], v["config"], "{blob}");
        assert_eq!(b["macs"], v["macs"], "{blob}");
        assert!(b["origin"].as_str().unwrap().contains("firmware blob"));
    }
}

#[test]
fn demo_writes_pictures_and_metrics() {
    let d = tmp("demo");
    let out = bin().args(["demo", "--width", "128", "--height", "96", "--out"]).arg(&d).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("EPE") && s.contains("D1") && s.contains("embedded default"), "{s}");
    for f in ["left.png", "right.png", "gt.png", "disparity.png", "error.png", "uncertainty.png", "disparity.pfm"] {
        assert!(d.join(f).is_file(), "demo did not write {f}");
    }
}

#[test]
fn eval_json_has_the_documented_fields() {
    let Some(data) = host_sim::data::scenes::default_data_dir() else {
        eprintln!("skipping: no shared stereo data found");
        return;
    };
    let d = tmp("eval");
    let json = d.join("e.json");
    let out = bin()
        .args(["eval", "--filter", "2001", "--max-width", "160", "--data"])
        .arg(&data)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["precision"], "f32");
    assert!(v["model"].as_str().unwrap().contains("embedded default"));
    let scenes = v["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 2, "tsukuba and venus");
    for s in scenes {
        for k in ["epe", "bad1", "bad2", "bad3", "d1", "ms"] {
            assert!(s[k].as_f64().unwrap().is_finite(), "{k}");
        }
        assert!(s["valid_px"].as_u64().unwrap() > 10_000, "evaluated at GT resolution");
    }
    for k in ["epe", "bad1", "bad2", "bad3", "d1"] {
        assert!(v["mean"][k].as_f64().unwrap().is_finite());
    }
}

/// `host-sim eval` on the middlebury2001 scenes with `extra` flags: its stdout and JSON report.
fn eval_with(data: &std::path::Path, dir: &str, extra: &[&str]) -> (String, serde_json::Value) {
    let json = tmp(dir).join("report.json");
    let out = bin().arg("eval").args(extra).args(["--filter", "2001", "--data"]).arg(data).arg("--json").arg(&json).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    (String::from_utf8_lossy(&out.stdout).into_owned(), v)
}

#[test]
fn eval_stages_scores_every_stage_and_ends_with_the_mean_table() {
    let Some(data) = host_sim::data::scenes::default_data_dir() else {
        eprintln!("skipping: no shared stereo data found");
        return;
    };
    let (stdout, v) = eval_with(&data, "eval-stages", &["--stages", "--max-width", "160"]);
    let last = stdout.lines().last().unwrap();
    assert!(last.starts_with("disp.full"), "the mean table ends the output: {last}");
    let mean = v["stages_mean"].as_array().unwrap();
    let names: Vec<&str> = mean.iter().map(|s| s["stage"].as_str().unwrap()).collect();
    for n in ["d16.init", "d8.pred", "d8.center", "d4.iter1", "mono.aligned", "mutual.stereo1", "mutual.mono1", "disp.full"] {
        assert!(names.contains(&n), "{n} in {names:?}");
    }
    assert!(!names.contains(&"mono.raw") && !names.contains(&"u4"));
    // The volume centres carry their window coverage (a share), the other stages none.
    for s in mean {
        let w = s["in_window"].as_f64();
        match s["stage"].as_str().unwrap() {
            "d8.pred" | "d8.center" | "d4.pred" | "d4.center" => assert!(w.is_some_and(|w| (0.0..=100.0).contains(&w)), "{s}"),
            _ => assert!(w.is_none(), "{s}"),
        }
    }
    // The last stage is the output the normal eval scores.
    let full = mean.last().unwrap();
    assert!((full["bad2"].as_f64().unwrap() - v["mean"]["bad2"].as_f64().unwrap()).abs() < 1e-9);
    for s in v["scenes"].as_array().unwrap() {
        assert_eq!(s["stages"].as_array().unwrap().len(), mean.len());
    }
    let bad = bin().args(["eval", "--stages", "--precision", "int8", "--data"]).arg(&data).output().unwrap();
    assert_clean_failure(&bad, "--stages");
}

#[test]
fn eval_unc_signals_scores_every_candidate_like_the_shipped_uncertainty() {
    let Some(data) = host_sim::data::scenes::default_data_dir() else {
        eprintln!("skipping: no shared stereo data found");
        return;
    };
    let (_, v) = eval_with(&data, "eval-unc-signals", &["--unc-signals", "--max-width", "128"]);
    let mean = v["unc_signals_mean"].as_object().unwrap();
    for k in ["unc", "edge", "photometric", "rank_mean(unc+edge)", "rank_mean(photometric+edge)", "rank_mean(unc+photometric+edge)"] {
        let x = mean[k].as_f64().unwrap_or(f64::NAN);
        assert!(x.is_finite() && (0.0..2.0).contains(&x), "{k}: {x}");
    }
    // The shipped column is the report's own AUSE; depth edges rank errors better than chance.
    assert!((mean["unc"].as_f64().unwrap() - v["mean"]["ause_rel"].as_f64().unwrap()).abs() < 1e-9);
    assert!(mean["edge"].as_f64().unwrap() < 1.0);
    // The core's integer post-pass ranks like the float definition (its log code merges
    // near-equal gradients into ties, so not identically).
    let core = mean["edge_confidence(core, u8)"].as_f64().unwrap();
    assert!((core - mean["edge"].as_f64().unwrap()).abs() < 0.05, "{core}");
    for s in v["scenes"].as_array().unwrap() {
        assert_eq!(s["unc_signals"].as_array().unwrap().len(), 6);
    }
}

#[test]
fn eval_in_parallel_gives_the_same_report_in_the_same_order() {
    let Some(data) = host_sim::data::scenes::default_data_dir() else {
        eprintln!("skipping: no shared stereo data found");
        return;
    };
    let d = tmp("eval-jobs");
    let mut reports = Vec::new();
    for jobs in ["1", "3"] {
        let json = d.join(format!("j{jobs}.json"));
        let out = bin()
            .args(["eval", "--filter", "2001", "--max-width", "128", "--jobs", jobs, "--data"])
            .arg(&data)
            .arg("--json")
            .arg(&json)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        for s in v["scenes"].as_array_mut().unwrap() {
            s.as_object_mut().unwrap().remove("ms");
        }
        reports.push(v);
    }
    assert_eq!(reports[0], reports[1]);
    assert_eq!(reports[0]["scenes"][0]["scene"], "middlebury2001-tsukuba");
}

#[test]
fn memory_json_has_the_documented_fields_and_a_consistent_plan() {
    let d = tmp("memory");
    let png = d.join("arena.png");
    let out = bin().args(["memory", "--width", "320", "--height", "240", "--precision", "int8", "--json", "--png"]).arg(&png).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let arena = v["arena_bytes"].as_u64().unwrap();
    let bound = v["lower_bound_bytes"].as_u64().unwrap();
    assert!(arena >= bound && v["weights_bytes"].as_u64().unwrap() > 100_000);
    for b in v["buffers"].as_array().unwrap() {
        let end = b["offset"].as_u64().unwrap() + b["bytes"].as_u64().unwrap();
        assert!(end <= arena && b["first_step"].as_u64() <= b["last_step"].as_u64() && b["name"].is_string());
    }
    assert!(png.is_file());
    let bad = bin().args(["memory", "--precision", "f32"]).output().unwrap();
    assert_clean_failure(&bad, "int8 or fp16");
}

#[test]
fn bench_and_compare_report_every_precision() {
    let d = tmp("bench");
    let j = d.join("b.json");
    let out = bin().args(["bench", "--width", "64", "--height", "48", "--repeats", "1", "--json"]).arg(&j).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&j).unwrap()).unwrap();
    let names: Vec<&str> = v["results"].as_array().unwrap().iter().map(|r| r["precision"].as_str().unwrap()).collect();
    assert_eq!(names, ["f32", "fp16", "int8"]);
    let Some(data) = host_sim::data::scenes::default_data_dir() else { return };
    let c = d.join("c.json");
    let out = bin().args(["compare", "--filter", "tsukuba", "--max-width", "128", "--data"]).arg(&data).arg("--json").arg(&c).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&c).unwrap()).unwrap();
    for p in ["int8", "fp16", "f32_input_noise"] {
        for k in ["epe_vs_f32", "bad1_vs_f32", "max_abs_vs_f32"] {
            assert!(v["scenes"][0][p][k].as_f64().unwrap().is_finite());
            assert!(v["mean"][p][k].as_f64().unwrap().is_finite());
        }
    }
    let layers = v["layers"].as_array().unwrap();
    assert!(layers.iter().any(|l| l["name"] == "disp.full" && l["sqnr_db_int8"].as_f64().unwrap() > 10.0));
}

#[test]
fn bench_times_only_the_named_paths_and_info_shows_executed_macs() {
    let d = tmp("bench-int8");
    let j = d.join("b.json");
    let blob = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/default.int8.urs");
    // int8 alone runs from a `.urs` blob (no float model needed).
    let out = bin().args(["bench", "--width", "64", "--height", "48", "--repeats", "1", "--precisions", "int8", "--model"]).arg(&blob).arg("--json").arg(&j).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&j).unwrap()).unwrap();
    let r = v["results"].as_array().unwrap();
    assert_eq!(r.len(), 1);
    assert_eq!(r[0]["precision"], "int8");
    // Per-stage MACs are the executed ones and add up to the frame's.
    let stage_sum: u64 = r[0]["stages"].as_array().unwrap().iter().map(|s| s["macs"].as_u64().unwrap()).sum();
    assert_eq!(stage_sum, r[0]["macs"].as_u64().unwrap());
    let info = bin().args(["info", "--json", "--width", "64", "--height", "48"]).output().unwrap();
    let i: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(r[0]["macs"], i["executed_macs"]);
    let exec_sum: u64 = i["modules"].as_array().unwrap().iter().map(|m| m["executed_macs"].as_u64().unwrap()).sum();
    assert_eq!(exec_sum, i["executed_macs"].as_u64().unwrap());
    // The default config's separable 1/4 stage recomputes: executed MACs exceed the model's.
    assert!(i["executed_macs"].as_u64().unwrap() > i["macs"].as_u64().unwrap());
    let text = bin().args(["info", "--width", "64", "--height", "48"]).output().unwrap();
    assert!(String::from_utf8_lossy(&text.stdout).contains("exec MMAC"));
    assert_clean_failure(&bin().args(["bench", "--precisions", "int4"]).output().unwrap(), "unknown path");
    // f32 needs a float model, which a blob is not.
    assert_clean_failure(&bin().args(["bench", "--precisions", "f32", "--model"]).arg(&blob).output().unwrap(), "safetensors");
}
