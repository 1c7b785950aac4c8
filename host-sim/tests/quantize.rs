//! `host-sim quantize`: fp16 and int8 blobs of the seeded default model hold every entry
//! `urs_core::engine::sites` promises, the int8 numbers are the documented ones, and bad
//! calibration input is a one-line CLI error.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use half::f16;
use host_sim::io::image::write_png;
use host_sim::engine::Precision;
use host_sim::model::{Model, DEFAULT_SEED};
use host_sim::quant::{
    self, load_calib_frames, lut_output_qparams, qparams_for_range, quantize_layer, quantize_model,
    CalibSource, QuantizeOutput, MIN_RANGE,
};
use urs_core::blob::{Blob, BlobPrecision};
use urs_core::engine::sites::{conv_sites, LutFn, SiteKind};
use urs_core::kernels::int8::build_lut;
use urs_core::network::for_each_layer;
use urs_core::quant::{check_accumulator_headroom, QParams, QuantMultiplier};
use urs_core::Config;

fn model() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(|| Model::seeded(Config::DEFAULT, DEFAULT_SEED))
}

/// Calibrated once for the whole file (two procedural frames keep it quick). Without the
/// cross-layer equalisation, so the stored numbers can be recomputed from the model's own
/// weights (`equalisation_keeps_the_float_function` covers the equalised weights).
fn int8() -> &'static QuantizeOutput {
    static Q: OnceLock<QuantizeOutput> = OnceLock::new();
    Q.get_or_init(|| {
        let src = CalibSource::Procedural(2);
        let frames = load_calib_frames(&src, model().config.c_in as usize).unwrap();
        quant::int8_blob_with(model(), &frames, src.describe(), false).unwrap_or_else(|e| panic!("{e}"))
    })
}

/// The blob copied to a 16-byte aligned address (a `Vec<u8>` only guarantees 1).
struct Aligned {
    buf: Vec<u8>,
    start: usize,
    len: usize,
}

impl Aligned {
    fn new(bytes: &[u8]) -> Aligned {
        let mut buf = vec![0u8; bytes.len() + 16];
        let start = buf.as_ptr().align_offset(16);
        buf[start..start + bytes.len()].copy_from_slice(bytes);
        Aligned { buf, start, len: bytes.len() }
    }
    fn blob(&self) -> Blob<'_> {
        Blob::parse(&self.buf[self.start..self.start + self.len]).unwrap()
    }
}

fn names(blob: &Blob<'_>) -> BTreeSet<String> {
    blob.entries().map(|e| e.name.to_string()).collect()
}

fn qp(blob: &Blob<'_>, site: &str) -> QParams {
    let v = blob.f32(&format!("q.{site}")).unwrap();
    assert_eq!(v.len(), 2, "q.{site}");
    assert_eq!(v[1], v[1].round(), "q.{site}: zero point {} is not an integer", v[1]);
    QParams::new(v[0], v[1] as i32)
}

#[test]
fn fp16_blob_has_every_layer_and_nothing_else() {
    let bytes = quantize_model(model(), Precision::Fp16, &CalibSource::default()).unwrap();
    let a = Aligned::new(&bytes);
    let blob = a.blob();
    assert_eq!(blob.precision(), BlobPrecision::Fp16);
    assert_eq!(blob.config(), model().config);
    let mut want = BTreeSet::new();
    for_each_layer(&model().config, |l| {
        let w = blob.f16(&format!("{}.w", l.name)).unwrap();
        let b = blob.f32(&format!("{}.b", l.name)).unwrap();
        assert_eq!(w.len(), l.weight_len(), "{}", l.name);
        assert_eq!(b, model().bias(l.name), "{}", l.name);
        for (q, &f) in w.iter().zip(model().weight(l.name)) {
            assert_eq!(q.to_bits(), f16::from_f32(f).to_bits(), "{}", l.name);
        }
        want.insert(format!("{}.w", l.name));
        want.insert(format!("{}.b", l.name));
    });
    assert_eq!(names(&blob), want);
}

#[test]
fn int8_blob_has_every_promised_entry() {
    let out = int8();
    let a = Aligned::new(&out.blob);
    let blob = a.blob();
    assert_eq!(blob.precision(), BlobPrecision::Int8);
    assert_eq!(blob.config(), model().config);
    let cfg = model().config;
    let mut want = BTreeSet::new();
    for_each_layer(&cfg, |l| {
        for s in ["w", "b", "m", "s", "z"] {
            want.insert(format!("{}.{s}", l.name));
        }
        assert_eq!(blob.i8(&format!("{}.w", l.name)).unwrap().len(), l.weight_len());
        for s in ["b", "m", "s"] {
            assert_eq!(blob.i32(&format!("{}.{s}", l.name)).unwrap().len(), l.c_out, "{}.{s}", l.name);
        }
        let (si, so) = conv_sites(&cfg, l.name).unwrap();
        let z = blob.i32(&format!("{}.z", l.name)).unwrap();
        assert_eq!(z, [qp(&blob, &si).zero_point, qp(&blob, &so).zero_point], "{}.z", l.name);
    });
    for (site, kind) in quant::sites(&cfg) {
        want.insert(format!("q.{site}"));
        let p = qp(&blob, &site);
        p.validate().unwrap();
        if kind == SiteKind::Input {
            assert_eq!(p, QParams::new(1.0 / 128.0, 0));
        }
    }
    for (lut, input, func) in quant::luts() {
        want.insert(format!("lut.{lut}"));
        let got = blob.i8(&format!("lut.{lut}")).unwrap();
        let f: fn(f32) -> f32 = match func {
            LutFn::Sigmoid => |x| 1.0 / (1.0 + (-x).exp()),
            LutFn::SigmoidNeg => |x| 1.0 / (1.0 + x.exp()),
            LutFn::Tanh => f32::tanh,
        };
        assert_eq!(got, build_lut(qp(&blob, &input), lut_output_qparams(func), f), "lut.{lut}");
    }
    want.insert("exp.reg16".into());
    let e = blob.i32("exp.reg16").unwrap();
    assert_eq!(e.len(), 256);
    assert_eq!(e[0], 65536);
    assert!(e.windows(2).all(|w| w[1] <= w[0] && w[1] >= 0), "exp table must decrease");
    let s = qp(&blob, "reg16.cls").scale;
    assert!((e[1] as f64 / 65536.0 - (-(s as f64)).exp()).abs() < 1e-4);
    assert_eq!(names(&blob), want, "entries differ from sites.rs");
    assert_eq!(out.tensors, want.len());
    assert_eq!(out.calib.as_ref().unwrap().1, 2);
}

#[test]
fn int8_weights_multipliers_and_headroom() {
    let a = Aligned::new(&int8().blob);
    let blob = a.blob();
    let cfg = model().config;
    for_each_layer(&cfg, |l| {
        let wq = blob.i8(&format!("{}.w", l.name)).unwrap();
        let bq = blob.i32(&format!("{}.b", l.name)).unwrap();
        let m = blob.i32(&format!("{}.m", l.name)).unwrap();
        let sh = blob.i32(&format!("{}.s", l.name)).unwrap();
        let (si, so) = conv_sites(&cfg, l.name).unwrap();
        let (pin, pout) = (qp(&blob, &si), qp(&blob, &so));
        let w = model().weight(l.name);
        let b = model().bias(l.name);
        let fan = l.weight_len() / l.c_out;
        for o in 0..l.c_out {
            let wo = &w[o * fan..(o + 1) * fan];
            let max = wo.iter().fold(0f32, |a, v| a.max(v.abs()));
            let s_w = if max > 0.0 { max / 127.0 } else { 1.0 };
            for (i, (&q, &f)) in wq[o * fan..(o + 1) * fan].iter().zip(wo).enumerate() {
                assert!(q != -128, "{}: -128 in a symmetric weight", l.name);
                let err = (q as f32 * s_w - f).abs();
                assert!(err <= s_w * 0.5 * (1.0 + 1e-5), "{} o{o} i{i}: |{q}·{s_w} − {f}| = {err}", l.name);
            }
            let want_b = (b[o] as f64 / (pin.scale as f64 * s_w as f64)).round();
            assert!((bq[o] as f64 - want_b).abs() <= 1.0, "{} bias {o}", l.name);
            let qm = QuantMultiplier { multiplier: m[o], shift: sh[o] };
            assert!(qm.is_valid(), "{} o{o}: {qm:?}", l.name);
            let real = pin.scale as f64 * s_w as f64 / pout.scale as f64;
            let rel = (qm.to_f64() - real).abs() / real;
            assert!(rel <= 1e-6, "{} o{o}: multiplier {} vs {real} (rel {rel:e})", l.name, qm.to_f64());
        }
        check_accumulator_headroom(wq, bq, pin.zero_point).unwrap();
    });
}

#[test]
fn calibrated_ranges_contain_zero_and_cover_observations() {
    let out = int8();
    for s in &out.sites {
        let q = s.qparams;
        let (lo, hi) = (q.dequantize(-128), q.dequantize(127));
        assert!(lo <= 0.0 && hi >= 0.0, "{}: [{lo}, {hi}]", s.name);
        assert_eq!(q.dequantize(q.quantize(0.0)), 0.0, "{}: zero not exact", s.name);
        if let Some((omin, omax)) = s.observed {
            let tol = q.scale;
            assert!(lo <= omin.min(0.0) + tol && hi >= omax.max(0.0) - tol, "{}: [{lo}, {hi}] vs [{omin}, {omax}]", s.name);
        }
    }
}

#[test]
fn range_estimator_edge_cases() {
    let q = qparams_for_range(0.0, 0.0).unwrap();
    assert!((q.scale - MIN_RANGE / 255.0).abs() < 1e-9 && q.zero_point == -128, "{q:?}");
    let q = qparams_for_range(-2e-4, -1e-4).unwrap();
    assert!((q.scale - MIN_RANGE / 255.0).abs() < 1e-9 && q.zero_point == 127, "{q:?}");
    let q = qparams_for_range(1.0, 3.0).unwrap();
    assert_eq!(q.zero_point, -128);
    assert!((q.scale - 3.0 / 255.0).abs() < 1e-7);
    // round(−128 + 127.5) = round(−0.5) = −1 (ties away from zero).
    let q = qparams_for_range(-1.0, 1.0).unwrap();
    assert_eq!(q.zero_point, -1);
    assert!(qparams_for_range(f32::NAN, 1.0).is_err());
}

#[test]
fn layer_quantisation_refuses_overflow() {
    let input = QParams::new(1.0 / 128.0, 0);
    let output = QParams::new(0.1, 0);
    // Σ|w_q|·128 = 127·140000·128 exceeds i32: the headroom check must refuse it.
    let w = vec![1.0f32; 140_000];
    let e = match quantize_layer("big", &w, &[0.0], input, output) {
        Ok(_) => panic!("headroom overflow accepted"),
        Err(e) => e.to_string(),
    };
    assert!(e.contains("big") && e.contains("accumulator"), "{e}");
    // A bias of 1e12 in units of s_in·s_w overflows i32.
    let e = quantize_layer("bias", &[1e-3, -1e-3], &[1e6], input, output).unwrap_err().to_string();
    assert!(e.contains("bias") && e.contains("overflows i32"), "{e}");
    // Worked example: s_w = 1/127, ties away from zero.
    let q = quantize_layer("ex", &[0.5, -0.25, 1.0, 0.1], &[0.3], input, QParams::new(0.05, 3)).unwrap();
    assert_eq!(q.weights, [64, -32, 127, 13]);
    assert_eq!(q.bias, [4877]);
    let m = QuantMultiplier { multiplier: q.multiplier[0], shift: q.shift[0] }.to_f64();
    let want = (1.0f32 / 128.0) as f64 * (1.0f32 / 127.0) as f64 / 0.05f32 as f64;
    assert!((m - want).abs() / want < 1e-6, "{m} vs {want}");
    // All-zero channel: scale 1, zero weights.
    let q = quantize_layer("zero", &[0.0; 4], &[0.0], input, output).unwrap();
    assert_eq!(q.weights, [0; 4]);
    assert_eq!(q.scales, [1.0]);
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_host-sim"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("urs-quantize-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn assert_clean_failure(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected failure, stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.starts_with("note:")).collect();
    assert_eq!(lines.len(), 1, "expected one error line, got:\n{err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(lines[0].contains(needle), "expected `{needle}` in: {err}");
    assert!(!err.contains("panicked") && !err.contains("internal error"), "{err}");
}

fn quantize_cli(calib: &str, out: &Path) -> Output {
    bin().args(["quantize", "--precision", "int8", "--calib", calib, "--out"]).arg(out).output().unwrap()
}

#[test]
fn cli_bad_calibration_is_one_line() {
    let d = tmp("bad");
    let out = d.join("m.urs");
    assert_clean_failure(&quantize_cli(d.join("nope").to_str().unwrap(), &out), "does not exist");
    // A directory with images but no left.png + right.png pair.
    std::fs::create_dir_all(d.join("empty/scene")).unwrap();
    let (l, _, _) = host_sim::data::procedural::render_pair(32, 32, 1, 1);
    write_png(&d.join("empty/scene/left.png"), &l).unwrap();
    assert_clean_failure(&quantize_cli(d.join("empty").to_str().unwrap(), &out), "no pairs");
    assert_clean_failure(&quantize_cli("procedural:0", &out), "procedural:N");
    assert_clean_failure(&quantize_cli("procedural:x", &out), "procedural:N");
    // A pair of two sizes.
    std::fs::create_dir_all(d.join("mixed/a")).unwrap();
    let (l, _, _) = host_sim::data::procedural::render_pair(64, 48, 1, 1);
    let (_, r, _) = host_sim::data::procedural::render_pair(48, 48, 1, 1);
    write_png(&d.join("mixed/a/left.png"), &l).unwrap();
    write_png(&d.join("mixed/a/right.png"), &r).unwrap();
    assert_clean_failure(&quantize_cli(d.join("mixed").to_str().unwrap(), &out), "one size");
    let o = bin().args(["quantize", "--precision", "int4", "--out"]).arg(&out).output().unwrap();
    assert_clean_failure(&o, "int4");
    assert!(!out.exists());
}

#[test]
fn calibration_directories_are_padded_and_scaled() {
    let d = tmp("dir");
    for (scene, w, h) in [("b/small", 50, 37), ("a", 1400, 600)] {
        std::fs::create_dir_all(d.join(scene)).unwrap();
        let (l, r, _) = host_sim::data::procedural::render_pair(w, h, 5, 3);
        write_png(&d.join(scene).join("left.png"), &l).unwrap();
        write_png(&d.join(scene).join("right.png"), &r).unwrap();
    }
    let frames = load_calib_frames(&CalibSource::Dir(d.clone()), 1).unwrap();
    let sizes: Vec<(usize, usize, usize)> = frames.iter().map(|f| (f.left.width, f.left.height, f.left.channels)).collect();
    // 1400×600 → 1280×549 → padded 1280×560; 50×37 → 64×48; sorted by path; gray.
    assert_eq!(sizes, [(1280, 560, 1), (64, 48, 1)]);
    assert!(frames.iter().all(|f| f.right.width == f.left.width && f.right.height == f.left.height));
}

#[test]
fn cli_writes_an_fp16_blob_and_a_summary() {
    let d = tmp("fp16");
    let out = d.join("m.urs");
    let o = bin().args(["quantize", "--precision", "fp16", "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("fp16") && stdout.contains("tensors") && stdout.contains("bytes"), "{stdout}");
    let bytes = std::fs::read(&out).unwrap();
    let a = Aligned::new(&bytes);
    assert_eq!(a.blob().precision(), BlobPrecision::Fp16);
}

#[test]
fn procedural_source_parses() {
    assert_eq!(CalibSource::parse("procedural").unwrap(), CalibSource::Procedural(8));
    assert_eq!(CalibSource::parse("procedural:3").unwrap(), CalibSource::Procedural(3));
    assert_eq!(CalibSource::parse("some/dir").unwrap(), CalibSource::Dir("some/dir".into()));
    assert!(CalibSource::parse("procedural:0").is_err());
    let f = load_calib_frames(&CalibSource::Procedural(2), 3).unwrap();
    assert_eq!(f.len(), 2);
    assert_eq!((f[0].left.width, f[0].left.height, f[0].left.channels), (320, 240, 3));
    assert_ne!(f[0].left, f[1].left);
}

/// Cross-layer equalisation changes the weights but not the float function, and leaves the
/// feature channels' ranges even.
#[test]
fn equalisation_keeps_the_float_function() {
    use host_sim::quant::equalize::equalize_features;
    use host_sim::engine::pipeline::normalise;
    use host_sim::reference::{forward, ForwardOptions};
    let m = host_sim::model::default_model().unwrap();
    let (l, r, _) = host_sim::data::procedural::render_pair(128, 96, 3, m.config.c_in as usize);
    let frames = vec![quant::CalibFrame { left: l.clone(), right: r.clone(), label: "t".into() }];
    let (eq, report) = equalize_features(&m, |m, obs| quant::run_fp16_frames(m, &frames, obs)).unwrap();
    assert_eq!(report.len(), host_sim::quant::equalize::FEATURE_PAIRS.len());
    // The spread of channel ranges never grows, and shrinks to about its square root
    // (ALPHA = 0.5) where no channel sits at the floor.
    assert!(report.iter().all(|e| e.spread_after <= e.spread_before * 1.0001), "{report:?}");
    assert!(
        report.iter().filter(|e| e.spread_before > 1.5 && e.at_floor == 0).all(|e| e.spread_after < 0.75 * e.spread_before),
        "{report:?}"
    );
    // At least one producer is really evened out (otherwise the check above is vacuous).
    assert!(report.iter().any(|e| e.spread_before > 1.5 && e.at_floor == 0), "{report:?}");
    assert!(m.weight("fnet.stem") != eq.weight("fnet.stem"));
    let (lt, rt) = (normalise(&l), normalise(&r));
    let a = forward(&m, &lt, &rt, ForwardOptions::default());
    let b = forward(&eq, &lt, &rt, ForwardOptions::default());
    for ((name, x), (_, y)) in a.stages.iter().zip(&b.stages) {
        let d = x.data.iter().zip(&y.data).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
        assert!(d < 2e-3, "{name}: max difference {d}");
    }
}
