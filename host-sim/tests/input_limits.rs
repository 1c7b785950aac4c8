//! Host input limits and evaluation honesty (issue 11 §6): absurd frames are refused from
//! the PNG header, `--max-width` below what the model resolves is an error, scenes without
//! valid GT are left out (with a warning) instead of averaged as zeros, duplicate scene
//! rows, missing output directories, bad palette indices and 8-bit KITTI GT are errors.
//! Every failure is one `error: …` line and exit 1.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use host_sim::io::disparity::{write_kitti_png, DispMap};
use host_sim::io::image::write_png;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("urs-limits-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn assert_clean_failure(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "expected exit 1, stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.starts_with("note:") && !l.starts_with("warning:")).collect();
    assert_eq!(lines.len(), 1, "expected one error line, got:\n{err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(lines[0].contains(needle), "expected `{needle}` in: {err}");
    assert!(!err.contains("panicked") && !err.contains("internal error"), "{err}");
}

fn pair(dir: &Path, w: usize, h: usize) -> (PathBuf, PathBuf) {
    let (l, r, _) = host_sim::data::procedural::render_pair(w, h, 3, 1);
    let (lp, rp) = (dir.join("l.png"), dir.join("r.png"));
    write_png(&lp, &l).unwrap();
    write_png(&rp, &r).unwrap();
    (lp, rp)
}

fn run(l: &Path, r: &Path, out: &Path, extra: &[&str]) -> Output {
    bin().arg("run").args(extra).arg("--left").arg(l).arg("--right").arg(r).arg("--out").arg(out).output().unwrap()
}

#[test]
fn frames_above_the_pixel_limit_are_refused_before_decoding() {
    let d = tmp("big");
    // 8192×8192 zeros: a ~65 KB file that would decode to 64 Mpx.
    let big = image::GrayImage::new(8192, 8192);
    big.save(d.join("big.png")).unwrap();
    let t0 = std::time::Instant::now();
    let out = run(&d.join("big.png"), &d.join("big.png"), &d.join("o.pfm"), &[]);
    assert_clean_failure(&out, "above the limit of 4194304 (raise it with --max-pixels)");
    assert!(t0.elapsed().as_secs() < 20, "refused from the header, not after decoding");
    // The limit is a flag: a small pair passes by default and fails below its size.
    let (l, r) = pair(&d, 64, 48);
    assert!(run(&l, &r, &d.join("o.pfm"), &[]).status.success());
    assert_clean_failure(&run(&l, &r, &d.join("o.pfm"), &["--max-pixels", "3000"]), "64x48 is 3072 pixels");
    // Rendered frames obey it too.
    let out = bin().args(["demo", "--width", "4096", "--height", "4096", "--out"]).arg(d.join("demo")).output().unwrap();
    assert_clean_failure(&out, "demo frame 4096x4096 is 16777216 pixels, above the limit");
}

#[test]
fn max_width_below_what_the_model_resolves_is_an_error() {
    let d = tmp("mw");
    let (l, r) = pair(&d, 384, 96);
    assert_clean_failure(&run(&l, &r, &d.join("o.pfm"), &["--max-width", "16"]), "--max-width 16 is below 64");
    // 384×96 at 64 wide would be 64×16: allowed; a flatter pair is not.
    assert!(run(&l, &r, &d.join("o.pfm"), &["--max-width", "64"]).status.success());
    let (l, r) = pair(&d, 640, 48);
    assert_clean_failure(&run(&l, &r, &d.join("o.pfm"), &["--max-width", "64"]), "below the 16 rows");
}

#[test]
fn output_in_a_missing_directory_says_so() {
    let d = tmp("out");
    let (l, r) = pair(&d, 64, 48);
    for out in ["o.pfm", "o.png"] {
        let p = d.join("no-such-dir").join(out);
        assert_clean_failure(&run(&l, &r, &p, &[]), "does not exist");
    }
    let p = d.join("no-such-dir").join("m.safetensors");
    let out = bin().arg("init-model").arg("--out").arg(&p).output().unwrap();
    assert_clean_failure(&out, "does not exist");
}

#[test]
fn palette_index_past_the_palette_is_an_error() {
    let d = tmp("pal");
    let write = |name: &str, last_index: u8| {
        let f = std::fs::File::create(d.join(name)).unwrap();
        let mut e = png::Encoder::new(std::io::BufWriter::new(f), 32, 32);
        e.set_color(png::ColorType::Indexed);
        e.set_depth(png::BitDepth::Eight);
        e.set_palette(vec![0, 0, 0, 128, 128, 128, 255, 255, 255]);
        let mut w = e.write_header().unwrap();
        let mut px: Vec<u8> = (0..32 * 32).map(|i| (i % 3) as u8).collect();
        px[32 * 32 - 1] = last_index;
        w.write_image_data(&px).unwrap();
    };
    write("ok.png", 2);
    write("bad.png", 7);
    assert!(run(&d.join("ok.png"), &d.join("ok.png"), &d.join("o.pfm"), &[]).status.success());
    assert_clean_failure(&run(&d.join("bad.png"), &d.join("ok.png"), &d.join("o.pfm"), &[]), "palette index 7 at x = 31 is past the palette's 3 entries");
}

const HDR: &str = "dir,dataset,scene,width,height,gt_file,gt_format,gt_divisor,gt_invalid,mask_file,mask_eval_value,calib_file,disp_min,disp_max,gt_valid_fraction";

/// A scene directory `root/name` with a procedural pair and its GT as KITTI 16-bit PNG
/// (or all-invalid), and its scenes.csv row.
fn scene(root: &Path, name: &str, empty_gt: bool) -> String {
    let (w, h) = (64, 48);
    let (l, r, gt) = host_sim::data::procedural::render_pair(w, h, 7, 1);
    let sd = root.join(name);
    std::fs::create_dir_all(&sd).unwrap();
    write_png(&sd.join("left.png"), &l).unwrap();
    write_png(&sd.join("right.png"), &r).unwrap();
    let gt = if empty_gt { DispMap::filled(w, h, f32::NAN) } else { gt };
    write_kitti_png(&sd.join("disp.png"), &gt).unwrap();
    format!("{name},t,{name},{w},{h},disp.png,png16,256,0,,,,0,1,1\n")
}

fn eval(root: &Path) -> Output {
    let json = root.join("e.json");
    bin().arg("eval").arg("--data").arg(root).arg("--json").arg(&json).output().unwrap()
}

#[test]
fn scenes_without_valid_gt_are_left_out_with_a_warning() {
    let root = tmp("empty-gt");
    let rows = scene(&root, "good", false) + &scene(&root, "empty", true);
    std::fs::write(root.join("scenes.csv"), format!("{HDR}\n{rows}")).unwrap();
    let out = eval(&root);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("warning: empty: the ground truth has no valid pixel"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(root.join("e.json")).unwrap()).unwrap();
    let scenes = v["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 1);
    assert_eq!(scenes[0]["scene"], "good");
    // The mean is the one scene's figure, not halved by a zero.
    assert_eq!(v["mean"]["epe"], scenes[0]["epe"]);
    assert!(v["mean"]["ause_rel"].as_f64().unwrap().is_finite());
    assert!(String::from_utf8_lossy(&out.stdout).contains("mean (1)"));
    // Only empty scenes: an error, not a table of zeros.
    std::fs::write(root.join("scenes.csv"), format!("{HDR}\n{}", scene(&root, "empty", true))).unwrap();
    assert_clean_failure(&eval(&root), "no scene in");
}

#[test]
fn duplicate_scene_rows_are_an_error() {
    let root = tmp("dup");
    let row = scene(&root, "a", false);
    std::fs::write(root.join("scenes.csv"), format!("{HDR}\n{row}{row}")).unwrap();
    assert_clean_failure(&eval(&root), "line 3: scene \"a\" is listed twice (first on line 2)");
}

#[test]
fn eight_bit_gt_where_sixteen_bit_is_expected_is_an_error() {
    let root = tmp("gt8");
    let row = scene(&root, "k", false);
    // Overwrite the 16-bit GT with an 8-bit one.
    let g = host_sim::io::image::Image { width: 64, height: 48, channels: 1, data: vec![40; 64 * 48] };
    write_png(&root.join("k").join("disp.png"), &g).unwrap();
    std::fs::write(root.join("scenes.csv"), format!("{HDR}\n{row}")).unwrap();
    assert_clean_failure(&eval(&root), "must be 16-bit gray here, found 8-bit");
}
