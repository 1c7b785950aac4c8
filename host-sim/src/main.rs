//! `host-sim`: run, evaluate, inspect and demo URS-Stereo on the desktop.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use host_sim::cli::{self as commands, BenchArgs, CompareArgs, DemoArgs, EvalArgs, InfoArgs, MemoryArgs, QuantizeArgs, RunArgs};

#[derive(Parser)]
#[command(name = "host-sim", version, about = "URS-Stereo host simulator: float reference, evaluation, model audits")]
struct Cli {
    /// Refuse any image (input or PNG ground truth) above this many pixels, checked from the
    /// PNG header before decoding (default 4194304 = 2048x2048).
    #[arg(long, global = true, default_value_t = host_sim::io::image::DEFAULT_MAX_PIXELS)]
    max_pixels: usize,
    /// int8 kernel variant: best (default: the best this CPU supports), portable, avx2,
    /// avx512vnni. Every variant gives bit-identical results.
    #[arg(long, global = true, default_value = "best")]
    kernels: String,
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the network on one rectified pair.
    Run {
        #[arg(long)]
        left: PathBuf,
        #[arg(long)]
        right: PathBuf,
        /// Model: safetensors, or a `.urs` firmware blob for int8 / fp16 (default: the embedded model).
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long, default_value = "f32")]
        precision: String,
        /// Disparity output: `.pfm` (float) or `.png` (KITTI 16-bit).
        #[arg(long)]
        out: PathBuf,
        /// Colour-mapped disparity picture.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Colour-mapped uncertainty picture.
        #[arg(long)]
        uncertainty: Option<PathBuf>,
        /// Down-scale pairs wider than N before running; the output keeps the input size.
        #[arg(long)]
        max_width: Option<usize>,
    },
    /// Evaluate on a directory laid out like shared/data/stereo (scenes.csv).
    Eval {
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long, default_value = "f32")]
        precision: String,
        #[arg(long)]
        max_width: Option<usize>,
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write disparity and error pictures per scene into this directory.
        #[arg(long)]
        pictures: Option<PathBuf>,
        /// Only scenes whose directory name contains this text.
        #[arg(long)]
        filter: Option<String>,
        /// Also score every stage output of the f32 reference (up-sampled to full resolution).
        #[arg(long)]
        stages: bool,
        /// Also score other uncertainty signals made from the output disparity and the
        /// images (depth edges, photometric residual, rank means with the shipped one), with
        /// the same sparsification protocol.
        #[arg(long)]
        unc_signals: bool,
        /// Scenes evaluated at once (default: the available cores; `ms` is then per scene
        /// with the CPU shared).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Config, parameters and MACs per module.
    Info {
        /// safetensors model or `.urs` firmware blob (default: the embedded model).
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long, default_value_t = 320)]
        width: usize,
        #[arg(long, default_value_t = 240)]
        height: usize,
        /// Also list every tensor (name and shape).
        #[arg(long)]
        tensors: bool,
        /// Also list the float reference's buffers at this size.
        #[arg(long)]
        buffers: bool,
        /// Print JSON instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// Render the built-in procedural stereo pair, run the network, print metrics, write pictures.
    Demo {
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long, default_value = "f32")]
        precision: String,
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value_t = 320)]
        width: usize,
        #[arg(long, default_value_t = 240)]
        height: usize,
    },
    /// int8 and fp16 (the core engine) against the f32 reference on every scene.
    Compare {
        #[arg(long)]
        data: PathBuf,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        json: Option<PathBuf>,
        #[arg(long)]
        max_width: Option<usize>,
        #[arg(long)]
        filter: Option<String>,
    },
    /// The engine's arena plan for a frame: sizes, lower bound, buffers, picture.
    Memory {
        #[arg(long, default_value_t = 320)]
        width: usize,
        #[arg(long, default_value_t = 240)]
        height: usize,
        #[arg(long, default_value = "int8")]
        precision: String,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        json: bool,
        /// PNG of the arena over time (x: schedule step, y: offset).
        #[arg(long)]
        png: Option<PathBuf>,
        /// Print the budget table of memory-layout.md (three frame sizes × Dmax × precision).
        #[arg(long)]
        budget: bool,
        /// Rows of the 1/4 map per band (default: the plan's choice; ≥ height/4: whole-frame).
        #[arg(long)]
        band_rows: Option<usize>,
        /// Also run the fp16 engine (seeded weights) banded and whole-frame and print the conv
        /// MACs per stage: the cost of the recomputed halos.
        #[arg(long)]
        macs: bool,
    },
    /// Median ms per frame and per stage: f32 reference, fp16 and int8 engine, side by side.
    Bench {
        #[arg(long, default_value_t = 320)]
        width: usize,
        #[arg(long, default_value_t = 240)]
        height: usize,
        #[arg(long)]
        json: Option<PathBuf>,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        #[arg(long)]
        model: Option<PathBuf>,
        /// Which paths to time, comma-separated (`int8` alone for scripts/bench_peer.py).
        #[arg(long, value_delimiter = ',', default_value = "f32,fp16,int8")]
        precisions: Vec<String>,
        /// Also time the int8 engine with every other kernel variant this CPU supports,
        /// interleaved frame by frame with the selected one.
        #[arg(long)]
        all_kernels: bool,
    },
    /// Write the documented seeded initialisation of the default config as safetensors.
    InitModel {
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Convert a float model into a firmware blob (fp16, or int8 calibrated post-training).
    Quantize {
        /// safetensors model to convert (default: the embedded model).
        #[arg(long)]
        model: Option<PathBuf>,
        /// Calibration frames for int8: a directory of `*/left.png` + `*/right.png`, or
        /// `procedural[:N]` (N rendered pairs, seeds 100.., default 8).
        #[arg(long)]
        calib: Option<String>,
        /// `int8` or `fp16`.
        #[arg(long, default_value = "int8")]
        precision: String,
        /// Blob to write (`.urs`).
        #[arg(long)]
        out: PathBuf,
        /// int8: skip the cross-layer equalisation of the feature extractor.
        #[arg(long)]
        no_equalize: bool,
    },
}

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, so a closed stdout (`host-sim info --json | head`) would make
    // the next println! panic; the default action ends the process quietly, as cat does.
    #[cfg(unix)]
    // SAFETY: called first in main, before any thread exists; SIG_DFL is a valid action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    // A bug must still end in one line, not a backtrace.
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown".into());
        let at = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        eprintln!("error: internal error (please report): {msg}{at}");
    }));
    let cli = Cli::parse();
    host_sim::io::image::set_max_pixels(cli.max_pixels);
    if let Err(e) = host_sim::simd::parse(&cli.kernels).and_then(host_sim::simd::select) {
        eprintln!("error: {e}");
        return ExitCode::FAILURE;
    }
    let result = match cli.cmd {
        Cmd::Run { left, right, model, precision, out, png, uncertainty, max_width } => {
            commands::run(&RunArgs { left, right, model, precision, out, png, uncertainty, max_width })
        }
        Cmd::Eval { data, model, precision, max_width, json, pictures, filter, stages, unc_signals, jobs } => {
            commands::eval(&EvalArgs { data, model, precision, max_width, json, pictures, filter, stages, unc_signals, jobs })
        }
        Cmd::Info { model, width, height, tensors, buffers, json } => {
            commands::info(&InfoArgs { model, width, height, tensors, buffers, json })
        }
        Cmd::Demo { model, precision, out, seed, width, height } => {
            commands::demo(&DemoArgs { model, precision, out, seed, width, height })
        }
        Cmd::Compare { data, model, json, max_width, filter } => commands::compare(&CompareArgs { data, model, json, max_width, filter }),
        Cmd::Memory { width, height, precision, model, json, png, budget, band_rows, macs } => {
            commands::memory(&MemoryArgs { width, height, precision, model, json, png, budget, band_rows, macs })
        }
        Cmd::Bench { width, height, json, repeats, model, precisions, all_kernels } => {
            commands::bench(&BenchArgs { width, height, json, repeats, model, precisions, all_kernels })
        }
        Cmd::InitModel { out, seed } => commands::init_model(&out, seed),
        Cmd::Quantize { model, calib, precision, out, no_equalize } => {
            commands::quantize(&QuantizeArgs { model, calib, precision, out, equalize: !no_equalize })
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
