//! The CLI's commands, as library functions so integration tests can call them. `eval`
//! (with `--stages` and the uncertainty figures) is in `cli/eval.rs`; the others are here.

mod eval;
pub use eval::{eval, eval_report, stage_means, EvalArgs, SceneResult, StageResult};

use std::io::Write;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use urs_core::network::{for_each_layer, module_costs, total_macs, total_params, Module};
use urs_core::FrameShape;

use crate::io::colormap;
use crate::io::disparity::{self as disparity_io, DispMap};
use crate::error::HostError;
use crate::engine::float_buffers;
use crate::io::image::{self as image_io, Image};
use crate::io::error::IoError;
use crate::eval::metrics::{self, Metrics};
use crate::model::{self, config_to_json, Model, DEFAULT_SEED};
use crate::engine::pipeline::{self, ModelSet, PredictOptions};
use crate::engine::Precision;
use crate::data::procedural;
use crate::data::scenes;

/// Budget of the default config (spec §2).
pub const MAC_BUDGET: u64 = 600_000_000;

/// Loads `--model`, or the embedded default; returns the model and a label naming it.
pub fn load_model(path: Option<&Path>) -> Result<(Model, String), HostError> {
    let (m, label) = match path {
        Some(p) => {
            let bytes = std::fs::read(p).map_err(|e| HostError::Io(IoError::from_io(p, e)))?;
            let m = Model::from_safetensors(&bytes).map_err(|err| HostError::Model { path: p.display().to_string(), err })?;
            let label = format!("{} ({})", m.name, p.display());
            (m, label)
        }
        None => {
            let m = model::default_model().map_err(|err| HostError::Model { path: "<embedded default>".into(), err })?;
            let label = format!("{} (embedded default)", m.name);
            (m, label)
        }
    };
    if !m.is_trained() {
        eprintln!("note: model {} is not trained — {}", m.name, m.origin);
    }
    Ok((m, label))
}

/// Loads what a precision needs: the float model and/or a firmware blob. Without `--model`,
/// the embedded default and its embedded blobs; a `.urs` file is a blob; a safetensors file
/// is quantised on the fly for int8 / fp16 (procedural calibration, said on stderr).
pub fn load_models(path: Option<&Path>, precision: Precision) -> Result<ModelSet, HostError> {
    load_models_for(path, &[precision])
}

/// [`load_models`] for several precisions at once.
pub fn load_models_for(path: Option<&Path>, precisions: &[Precision]) -> Result<ModelSet, HostError> {
    if let Some(p) = path.filter(|p| p.extension().is_some_and(|e| e == "urs")) {
        let bytes = std::fs::read(p).map_err(|e| HostError::Io(IoError::from_io(p, e)))?;
        let aligned = crate::engine::host::AlignedBlob::new(&bytes);
        let blob = urs_core::blob::Blob::parse(aligned.bytes()).map_err(|e| HostError::Input(format!("model blob {}: {e}", p.display())))?;
        let precision = Precision::from_blob(blob.precision());
        let label = format!("{} ({} blob)", p.display(), precision.name());
        let config = blob.config();
        let (int8, fp16) = match precision {
            Precision::Int8 => (Some(bytes), None),
            _ => (None, Some(bytes)),
        };
        return Ok(ModelSet { config, label, float: None, int8, fp16 });
    }
    let (m, label) = load_model(path)?;
    let (mut int8, mut fp16) = (None, None);
    if path.is_none() {
        int8 = Some(model::DEFAULT_INT8_BLOB.to_vec());
        fp16 = Some(model::DEFAULT_FP16_BLOB.to_vec());
    } else {
        use crate::quant::{quantize_model, CalibSource};
        for precision in precisions {
            match precision {
                Precision::Int8 => {
                    eprintln!("note: quantising {label} to int8 with procedural calibration (8 frames); `host-sim quantize` makes a reusable blob");
                    int8 = Some(quantize_model(&m, Precision::Int8, &CalibSource::default())?);
                }
                Precision::Fp16 => fp16 = Some(quantize_model(&m, Precision::Fp16, &CalibSource::default())?),
                Precision::F32 => {}
            }
        }
    }
    Ok(ModelSet { config: m.config, label, float: Some(m), int8, fp16 })
}

pub struct RunArgs {
    pub left: PathBuf,
    pub right: PathBuf,
    pub model: Option<PathBuf>,
    pub precision: String,
    pub out: PathBuf,
    pub png: Option<PathBuf>,
    pub uncertainty: Option<PathBuf>,
    pub max_width: Option<usize>,
}

/// Writes a disparity map by extension: `.pfm`, or `.png` as KITTI 16-bit.
pub fn write_disparity(path: &Path, d: &DispMap) -> Result<(), HostError> {
    match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()) {
        Some(e) if e == "pfm" => Ok(disparity_io::write_pfm(path, d)?),
        Some(e) if e == "png" => Ok(disparity_io::write_kitti_png(path, d)?),
        _ => Err(HostError::Input(format!("{}: disparity output must end in .pfm or .png (KITTI 16-bit)", path.display()))),
    }
}

pub(crate) fn colour_max(d: &DispMap, gt: Option<&DispMap>) -> f32 {
    let src = gt.unwrap_or(d);
    src.finite_range().map(|(_, hi)| hi).unwrap_or(1.0).max(1.0)
}

pub fn run(a: &RunArgs) -> Result<(), HostError> {
    let precision = Precision::parse(&a.precision)?;
    let models = load_models(a.model.as_deref(), precision)?;
    let label = models.label.clone();
    let left = image_io::read_image(&a.left)?;
    let right = image_io::read_image(&a.right)?;
    let opt = PredictOptions { precision, max_width: a.max_width, ..Default::default() };
    let p = pipeline::predict(&models, &left, &right, &opt)?;
    write_disparity(&a.out, &p.disparity)?;
    if let Some(png) = &a.png {
        image_io::write_png(png, &colormap::disparity_to_rgb(&p.disparity, colour_max(&p.disparity, None)))?;
    }
    if let Some(u) = &a.uncertainty {
        image_io::write_png(u, &colormap::uncertainty_to_rgb(&p.uncertainty.data, p.uncertainty.width, p.uncertainty.height))?;
    }
    let (lo, hi) = p.disparity.finite_range().unwrap_or((0.0, 0.0));
    println!(
        "model {label}, precision {}: {}x{} in {:.0} ms, disparity {lo:.2}..{hi:.2} px -> {}",
        precision.name(),
        left.width,
        left.height,
        p.ms,
        a.out.display()
    );
    Ok(())
}

pub(crate) fn write_file(path: &Path, text: &str) -> Result<(), HostError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| HostError::Io(IoError::from_io(dir, e)))?;
    }
    std::fs::write(path, text).map_err(|e| HostError::Io(IoError::from_write(path, e)))
}

pub(crate) fn create_dir(dir: &Path) -> Result<(), HostError> {
    std::fs::create_dir_all(dir).map_err(|e| HostError::Io(IoError::from_io(dir, e)))
}

pub struct InfoArgs {
    pub model: Option<PathBuf>,
    pub width: usize,
    pub height: usize,
    pub tensors: bool,
    pub buffers: bool,
    pub json: bool,
}

pub fn info(a: &InfoArgs) -> Result<(), HostError> {
    if a.width == 0 || a.height == 0 {
        return Err(HostError::Input("--width and --height must be positive".into()));
    }
    // A `.urs` firmware blob has a config but no float tensors; `info` needs only the config.
    let (cfg, label, origin) = match a.model.as_deref() {
        Some(p) if p.extension().is_some_and(|e| e == "urs") => {
            let set = load_models_for(Some(p), &[])?;
            let bytes = set.int8.as_ref().or(set.fp16.as_ref()).map_or(0, |b| b.len());
            (set.config, set.label, format!("firmware blob, {bytes} bytes"))
        }
        p => {
            let (model, label) = load_model(p)?;
            (model.config, label, model.origin)
        }
    };
    let cfg = &cfg;
    let shape = FrameShape::new(a.width, a.height);
    let costs = module_costs(cfg, &shape);
    let macs = total_macs(cfg, &shape);
    // What the engine executes (recomputation included) beside the model's MACs.
    let executed = crate::eval::audit::executed_module_costs(cfg, a.width, a.height)?;
    let executed_total: u64 = executed.iter().map(|c| c.macs).sum();
    let buffers = float_buffers::plan(cfg, &shape);
    if a.json {
        let modules: Vec<_> = Module::ALL
            .iter()
            .zip(costs)
            .zip(executed)
            .map(|((m, c), e)| json!({"module": m.name(), "params": c.params, "macs": c.macs, "executed_macs": e.macs}))
            .collect();
        let mut tensors = Vec::new();
        for_each_layer(cfg, |l| {
            let (s, n) = l.weight_shape();
            tensors.push(json!({"name": format!("{}.weight", l.name), "shape": &s[..n], "module": l.module.name()}));
            tensors.push(json!({"name": format!("{}.bias", l.name), "shape": [l.c_out], "module": l.module.name()}));
        });
        let v = json!({
            "model": label, "origin": origin, "config": config_to_json(cfg),
            "width": a.width, "height": a.height,
            "padded_width": shape.padded_width, "padded_height": shape.padded_height,
            "params": total_params(cfg), "macs": macs, "executed_macs": executed_total, "modules": modules, "tensors": tensors,
            "float_buffers": float_buffers::to_json(&buffers),
        });
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
        return Ok(());
    }
    println!("model   {label}");
    println!("origin  {origin}");
    println!("config  {}", config_to_json(cfg));
    println!("frame   {}x{} (padded {}x{})", a.width, a.height, shape.padded_width, shape.padded_height);
    println!();
    // The executed column only where the engine recomputes (separable stages).
    let differ = executed_total != macs;
    let exec_col = |v: u64| if differ { format!(" {:>10.2}", v as f64 / 1e6) } else { String::new() };
    println!("{:<10} {:>9} {:>10}{}", "module", "params", "MMAC", if differ { format!(" {:>10}", "exec MMAC") } else { String::new() });
    for ((m, c), e) in Module::ALL.iter().zip(costs).zip(executed) {
        println!("{:<10} {:>9} {:>10.2}{}", m.name(), c.params, c.macs as f64 / 1e6, exec_col(e.macs));
    }
    println!("{:<10} {:>9} {:>10.2}{}", "total", total_params(cfg), macs as f64 / 1e6, exec_col(executed_total));
    if differ {
        println!("exec    MACs the engine executes, recomputation included (a separable context's pointwise conv runs per GRU gate and iteration; banded depthwise convs add halo rows): {:+.1} %", (executed_total as f64 / macs as f64 - 1.0) * 100.0);
    }
    let per_320 = total_macs(cfg, &FrameShape::new(320, 240));
    println!(
        "budget  {:.3} GMAC per 320x240 frame (limit {:.1}): {}",
        per_320 as f64 / 1e9,
        MAC_BUDGET as f64 / 1e9,
        if per_320 <= MAC_BUDGET { "within" } else { "OVER" }
    );
    println!(
        "float reference peak {:.1} KiB of f32 buffers live at once (int8 arena: planned by the core engine)",
        float_buffers::peak_bytes(&buffers) as f64 / 1024.0
    );
    if a.tensors {
        println!();
        print!("{}", model::tensor_table_markdown(cfg));
    }
    if a.buffers {
        println!();
        print!("{}", float_buffers::markdown_table(&buffers));
    }
    Ok(())
}

pub struct DemoArgs {
    pub model: Option<PathBuf>,
    pub precision: String,
    pub out: PathBuf,
    pub seed: u64,
    pub width: usize,
    pub height: usize,
}

/// A rendered frame obeys the same pixel limit as a decoded one (`--max-pixels`).
fn check_frame_pixels(what: &str, w: usize, h: usize) -> Result<(), HostError> {
    let limit = image_io::max_pixels();
    if w.saturating_mul(h) > limit {
        return Err(HostError::Input(format!("{what} frame {w}x{h} is {} pixels, above the limit of {limit} (raise it with --max-pixels)", w * h)));
    }
    Ok(())
}

pub fn demo(a: &DemoArgs) -> Result<(), HostError> {
    if a.width < 32 || a.height < 32 || a.width > 4096 || a.height > 4096 {
        return Err(HostError::Input("demo size must be between 32 and 4096 pixels per side".into()));
    }
    check_frame_pixels("demo", a.width, a.height)?;
    let precision = Precision::parse(&a.precision)?;
    let models = load_models(a.model.as_deref(), precision)?;
    let label = models.label.clone();
    let (left, right, gt) = procedural::render_pair(a.width, a.height, a.seed, models.config.c_in as usize);
    let opt = PredictOptions { precision, ..Default::default() };
    let p = pipeline::predict(&models, &left, &right, &opt)?;
    let m = metrics::evaluate(&p.disparity, &gt)?;
    create_dir(&a.out)?;
    let max = colour_max(&p.disparity, Some(&gt));
    let pictures: [(&str, Image); 6] = [
        ("left.png", left.clone()),
        ("right.png", right.clone()),
        ("gt.png", colormap::disparity_to_rgb(&gt, max)),
        ("disparity.png", colormap::disparity_to_rgb(&p.disparity, max)),
        ("error.png", colormap::error_to_rgb(&p.disparity, &gt)),
        ("uncertainty.png", colormap::uncertainty_to_rgb(&p.uncertainty.data, p.uncertainty.width, p.uncertainty.height)),
    ];
    for (name, img) in &pictures {
        image_io::write_png(&a.out.join(name), img)?;
    }
    disparity_io::write_pfm(&a.out.join("disparity.pfm"), &p.disparity)?;
    disparity_io::write_pfm(&a.out.join("gt.pfm"), &gt)?;
    println!("URS-Stereo demo: procedural pair {}x{} (seed {}), exact ground truth", a.width, a.height, a.seed);
    println!("model {label}, precision {}", precision.name());
    println!("  EPE {:.3} px   bad-1 {:.2} %   bad-2 {:.2} %   bad-3 {:.2} %   D1 {:.2} %   ({} px, {:.0} ms)", m.epe, m.bad1, m.bad2, m.bad3, m.d1, m.valid_px, p.ms);
    let mean_u = p.uncertainty.data.iter().map(|&v| v as f64).sum::<f64>() / p.uncertainty.data.len().max(1) as f64;
    println!("  mean uncertainty {mean_u:.3}");
    println!("pictures in {}: left.png right.png gt.png disparity.png error.png uncertainty.png (+ disparity.pfm, gt.pfm)", a.out.display());
    Ok(())
}

pub fn init_model(out: &Path, seed: Option<u64>) -> Result<(), HostError> {
    let seed = seed.unwrap_or(DEFAULT_SEED);
    let m = Model::seeded(urs_core::Config::DEFAULT, seed);
    std::fs::write(out, m.to_safetensors()).map_err(|e| HostError::Io(IoError::from_write(out, e)))?;
    println!("wrote {} ({}, {})", out.display(), m.name, m.origin);
    Ok(())
}

pub struct QuantizeArgs {
    pub model: Option<PathBuf>,
    /// `procedural`, `procedural:N` or a directory of `*/left.png` + `*/right.png`.
    pub calib: Option<String>,
    pub precision: String,
    pub out: PathBuf,
    /// int8: cross-layer equalisation of the feature extractor (default on).
    pub equalize: bool,
}

/// `host-sim quantize`: writes an fp16 or int8 firmware blob (see `crate::quant`).
pub fn quantize(a: &QuantizeArgs) -> Result<(), HostError> {
    use crate::quant::{quantize_model_report, summary, CalibSource};
    let precision = Precision::parse_blob(&a.precision)?;
    let calib = match &a.calib {
        Some(_) if precision == Precision::Fp16 => {
            eprintln!("note: --calib is ignored for fp16 blobs");
            CalibSource::default()
        }
        Some(c) => CalibSource::parse(c)?,
        None => CalibSource::default(),
    };
    let (model, label) = load_model(a.model.as_deref())?;
    let out = quantize_model_report(&model, precision, &calib, a.equalize)?;
    std::fs::write(&a.out, &out.blob).map_err(|e| HostError::Io(IoError::from_write(&a.out, e)))?;
    println!("{}", summary(&out, &label, &a.out));
    Ok(())
}

pub struct CompareArgs {
    pub data: PathBuf,
    pub model: Option<PathBuf>,
    pub json: Option<PathBuf>,
    pub max_width: Option<usize>,
    pub filter: Option<String>,
}

/// `host-sim compare`: int8 and fp16 against the f32 reference.
pub fn compare(a: &CompareArgs) -> Result<(), HostError> {
    let models = load_models_for(a.model.as_deref(), &[Precision::F32, Precision::Int8, Precision::Fp16])?;
    let report = crate::eval::compare::compare(&models, &a.data, a.max_width, a.filter.as_deref())?;
    if let Some(j) = &a.json {
        write_file(j, &serde_json::to_string_pretty(&report).unwrap_or_default())?;
        println!("wrote {}", j.display());
    }
    Ok(())
}

pub struct MemoryArgs {
    pub width: usize,
    pub height: usize,
    pub precision: String,
    pub model: Option<PathBuf>,
    pub json: bool,
    pub png: Option<PathBuf>,
    pub budget: bool,
    pub band_rows: Option<usize>,
    pub macs: bool,
}

fn engine_precision(p: Precision) -> Result<urs_core::engine::Precision, HostError> {
    p.engine().ok_or_else(|| HostError::Input("memory plans the engine's arena: --precision int8 or fp16 (the f32 reference's buffers: `host-sim info --buffers`)".into()))
}

/// `host-sim memory`: the arena plan of a frame.
pub fn memory(a: &MemoryArgs) -> Result<(), HostError> {
    if a.width == 0 || a.height == 0 || a.width > 4096 || a.height > 4096 {
        return Err(HostError::Input("--width and --height must be between 1 and 4096".into()));
    }
    let p = engine_precision(Precision::parse(&a.precision)?)?;
    let cfg = match &a.model {
        None => model::default_model().map_err(|err| HostError::Model { path: "<embedded default>".into(), err })?.config,
        Some(_) => load_models_for(a.model.as_deref(), &[])?.config,
    };
    if a.budget {
        print!("{}", crate::eval::audit::budget_table(&cfg));
        return Ok(());
    }
    let v = crate::eval::audit::memory_json_banded(&cfg, a.width, a.height, p, a.band_rows);
    if let Some(png) = &a.png {
        image_io::write_png(png, &crate::eval::audit::arena_picture(&cfg, a.width, a.height, p))?;
        eprintln!("arena picture: {} (x: schedule step, y: offset)", png.display());
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
        return Ok(());
    }
    println!(
        "{}x{} {}: arena {} bytes ({:.1} KiB), lower bound {} bytes, arena/bound {:.3}, weights {} bytes",
        a.width,
        a.height,
        p.name(),
        v["arena_bytes"],
        v["arena_bytes"].as_f64().unwrap_or(0.0) / 1024.0,
        v["lower_bound_bytes"],
        v["planned_bytes"].as_f64().unwrap_or(0.0) / v["lower_bound_bytes"].as_f64().unwrap_or(1.0),
        v["weights_bytes"]
    );
    print!("{}", crate::eval::audit::buffers_table_banded(&cfg, a.width, a.height, p, a.band_rows));
    if a.macs {
        print!("{}", crate::eval::audit::halo_macs_table(&cfg, a.width, a.height, a.band_rows)?);
    }
    Ok(())
}

pub struct BenchArgs {
    pub width: usize,
    pub height: usize,
    pub json: Option<PathBuf>,
    pub repeats: usize,
    pub model: Option<PathBuf>,
    /// Paths to time, of `f32`, `fp16`, `int8`.
    pub precisions: Vec<String>,
    /// Also time the int8 engine with every other kernel variant the CPU supports.
    pub all_kernels: bool,
}

/// `host-sim bench`: f32 reference, fp16 and int8 engine side by side.
pub fn bench(a: &BenchArgs) -> Result<(), HostError> {
    if a.width < 16 || a.height < 16 || a.width > 4096 || a.height > 4096 || a.repeats == 0 {
        return Err(HostError::Input("bench needs 16..=4096 pixels per side and --repeats >= 1".into()));
    }
    check_frame_pixels("bench", a.width, a.height)?;
    if let Some(p) = a.precisions.iter().find(|p| !["f32", "fp16", "int8"].contains(&p.as_str())) {
        return Err(HostError::Input(format!("--precisions: unknown path '{p}' (f32, fp16, int8)")));
    }
    if a.precisions.is_empty() {
        return Err(HostError::Input("--precisions: name at least one of f32, fp16, int8".into()));
    }
    let want = |p: &str| a.precisions.iter().any(|x| x == p);
    let paths = crate::eval::bench::Paths { f32: want("f32"), fp16: want("fp16"), int8: want("int8") };
    // Only what is timed is loaded (or quantised): `--precisions int8` takes a `.urs` blob.
    let need: Vec<Precision> = [(paths.f32, Precision::F32), (paths.int8, Precision::Int8), (paths.fp16, Precision::Fp16)]
        .into_iter()
        .filter_map(|(on, p)| on.then_some(p))
        .collect();
    let models = load_models_for(a.model.as_deref(), &need)?;
    let float = if paths.f32 { Some(models.float()?) } else { None };
    let int8 = if paths.int8 { models.blob(Precision::Int8)? } else { &[] };
    let fp16 = if paths.fp16 { models.blob(Precision::Fp16)? } else { &[] };
    let active = urs_core::kernels::simd::active();
    let mut rows = crate::eval::bench::bench(&models.config, float, int8, fp16, a.width, a.height, a.repeats, paths)?;
    if a.all_kernels {
        if !paths.int8 {
            return Err(HostError::Input("--all-kernels times the int8 engine: include int8 in --precisions".into()));
        }
        let others: Vec<_> = crate::simd::available().into_iter().filter(|&v| v != active).collect();
        rows.extend(crate::eval::bench::bench_int8_kernels(&models.config, int8, a.width, a.height, a.repeats, &others, active)?);
    }
    let costs = crate::eval::audit::executed_module_costs(&models.config, a.width, a.height)?;
    let (table, v) = crate::eval::bench::report(&costs, a.width, a.height, a.repeats, &rows);
    println!("model {}", models.label);
    println!(
        "int8 kernels: {} (this CPU supports: {})",
        active.name(),
        crate::simd::available().iter().map(|s| s.name()).collect::<Vec<_>>().join(", ")
    );
    print!("{table}");
    if let Some(j) = &a.json {
        write_file(j, &serde_json::to_string_pretty(&v).unwrap_or_default())?;
        println!("wrote {}", j.display());
    }
    Ok(())
}
