//! Stable-Rust fuzz driver: seeded structure-aware mutations of valid inputs through every
//! target, each execution under `catch_unwind`. A panic writes the input to
//! `fuzz/artifacts/<target>-<seed>-<i>.bin`, prints it and exits 1.
//!
//!     cargo run --release -p urs-fuzz --bin fuzz-run -- --iterations 10000000   # the long run
//!     cargo run --release -p urs-fuzz --bin fuzz-run -- --target blob --iterations 100000 --seed 7
//!
//! Targets: `blob` (mutated int8 / fp16 blobs, CRC recomputed, through parse → engine → run),
//! `safetensors` (mutated model files), `image` (mutated PNG / PFM files through the image,
//! disparity-PNG and PFM readers), `config` (random valid configs through quantise → engine).
//! `all` splits the iterations: blob 90 %, safetensors 6 %, image 3.9 %, config 0.1 %.
//! `--run-every N`: a blob accepted by engine creation runs a whole frame only on every Nth
//! execution (creation is microseconds, a frame milliseconds); default 1.
//! `--jobs N`: N worker threads share the iterations; worker `k` draws from seed `seed + k`
//! (its own scratch directory, its own artifacts), so a run is reproducible per worker.

use std::panic;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use urs_fuzz::mutate::{mutate, Rng};
use urs_fuzz::targets::{self, Outcome};

struct Corpus {
    blobs: Vec<Vec<u8>>,
    safetensors: Vec<Vec<u8>>,
    images: Vec<Vec<u8>>,
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Valid seeds: the shipped blobs, int8 and fp16 blobs of small seeded models of other configs, the
/// shipped safetensors, a few PNG and PFM files of the repository.
fn corpus() -> Corpus {
    let r = root();
    let read = |p: &str| std::fs::read(r.join(p)).unwrap_or_else(|e| panic!("fuzz corpus {p}: {e}"));
    let mut blobs = vec![read("models/default.int8.urs"), read("models/default.fp16.urs")];
    // small models of other configs, int8 (calibrated on one 32×32 procedural frame) and
    // fp16: mutating a 20 KB blob is 10–30× cheaper than the shipped 300–600 KB ones
    for seed in 1..7u64 {
        let mut rng = Rng::new(seed * 1000);
        let cfg = loop {
            let c = targets::random_config(&mut rng);
            if c.validate().is_ok() {
                break c;
            }
        };
        let m = host_sim::model::Model::seeded(cfg, seed);
        let (left, right, _) = host_sim::data::procedural::render_pair(targets::W, targets::H, seed, cfg.c_in as usize);
        let frames = [host_sim::quant::CalibFrame { left, right, label: format!("seed {seed}") }];
        if let Ok(o) = host_sim::quant::int8_blob_from_frames(&m, &frames, "fuzz corpus".into()) {
            blobs.push(o.blob);
        }
        if let Ok(b) = host_sim::quant::quantize_model(&m, host_sim::engine::Precision::Fp16, &host_sim::quant::CalibSource::Procedural(1)) {
            blobs.push(b);
        }
    }
    let safetensors = vec![read("tests/fixtures/parity/model.safetensors")];
    let mut images = Vec::new();
    for p in ["docs/img/arena_320x240_int8.png", "docs/img/loss_tiny0.png"] {
        images.push(read(p));
    }
    let tmp = std::env::temp_dir().join(format!("urs-fuzz-seed-{}.pfm", std::process::id()));
    let d = host_sim::io::disparity::DispMap::filled(8, 4, 1.5);
    if host_sim::io::disparity::write_pfm(&tmp, &d).is_ok() {
        images.push(std::fs::read(&tmp).unwrap_or_default());
    }
    Corpus { blobs, safetensors, images }
}

fn plain_mutation(rng: &mut Rng, base: &[u8]) -> Vec<u8> {
    // generic byte mutations for formats without a CRC of ours (safetensors, PNG, PFM)
    let mut b = base.to_vec();
    for _ in 0..1 + rng.below(4) {
        if b.is_empty() {
            break;
        }
        let i = if rng.chance(1, 2) { rng.below(b.len().min(256)) } else { rng.below(b.len()) };
        match rng.below(4) {
            0 => b[i] ^= 1 << rng.below(8),
            1 => b[i] = [0u8, 0xFF, 0x7F, 0x80, b'9', b'-'][rng.below(6)],
            2 => b.truncate(i),
            _ => {
                let len = (1 + rng.below(32)).min(b.len() - i);
                b[i..i + len].fill(rng.next() as u8);
            }
        }
    }
    b
}

pub fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let iterations: u64 = arg("--iterations").and_then(|v| v.parse().ok()).unwrap_or(20_000);
    let seed: u64 = arg("--seed").and_then(|v| v.parse().ok()).unwrap_or(1);
    let target = arg("--target").unwrap_or_else(|| "all".into());
    let run_every: u64 = arg("--run-every").and_then(|v| v.parse().ok()).unwrap_or(1).max(1);
    let jobs: u64 = arg("--jobs").and_then(|v| v.parse().ok()).unwrap_or(1).clamp(1, 64);
    match run_jobs(&target, iterations, seed, run_every, jobs) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}

type Stats = std::collections::BTreeMap<&'static str, [u64; 3]>;

/// Runs `iterations` executions split over `jobs` threads (worker `k`: seed `seed + k`);
/// `Err` names the first panicking input (the other workers stop at their next execution).
pub fn run_jobs(target: &str, iterations: u64, seed: u64, run_every: u64, jobs: u64) -> Result<(), String> {
    if !["all", "blob", "safetensors", "image", "config"].contains(&target) {
        return Err(format!("unknown target {target:?} (blob, safetensors, image, config, all)"));
    }
    panic::set_hook(Box::new(|_| {})); // the driver reports panics itself
    let corpus = corpus();
    let (done, stop) = (AtomicU64::new(0), AtomicBool::new(false));
    let t0 = Instant::now();
    let results: Vec<Result<Stats, String>> = std::thread::scope(|sc| {
        let workers: Vec<_> = (0..jobs)
            .map(|k| {
                let share = iterations / jobs + u64::from(k < iterations % jobs);
                let (corpus, done, stop) = (&corpus, &done, &stop);
                sc.spawn(move || {
                    let scratch = std::env::temp_dir().join(format!("urs-fuzz-{}-{k}", std::process::id()));
                    std::fs::create_dir_all(&scratch).map_err(|e| format!("scratch dir: {e}"))?;
                    let r = worker(target, share, seed.wrapping_add(k), run_every, corpus, &scratch, (done, stop, iterations, t0));
                    let _ = std::fs::remove_dir_all(&scratch);
                    r
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().unwrap_or_else(|_| Err("fuzz worker died".into()))).collect()
    });
    let mut stats = Stats::new();
    for r in results {
        for (k, v) in r? {
            let s = stats.entry(k).or_default();
            (0..3).for_each(|i| s[i] += v[i]);
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    for (k, [refused, ran, skipped]) in &stats {
        println!("{k:12} {:>10} executions: {refused} refused, {ran} ran, {skipped} skipped", refused + ran + skipped);
    }
    println!(
        "fuzz: {iterations} executions in {secs:.1} s ({:.0}/s), seed {seed}{}, no panic",
        iterations as f64 / secs.max(1e-9),
        if jobs > 1 { format!("..{} ({jobs} workers)", seed.wrapping_add(jobs - 1)) } else { String::new() }
    );
    Ok(())
}

/// One worker's executions; `progress` is the shared (count, stop flag, total, start).
fn worker(
    target: &str,
    iterations: u64,
    seed: u64,
    run_every: u64,
    corpus: &Corpus,
    scratch: &Path,
    progress: (&AtomicU64, &AtomicBool, u64, Instant),
) -> Result<Stats, String> {
    let (done, stop, total, t0) = progress;
    let mut rng = Rng::new(seed);
    let mut stats = Stats::new();
    for i in 0..iterations {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let pick: &'static str = if target == "all" {
            match rng.below(1000) {
                0 => "config",
                1..=39 => "image",
                40..=99 => "safetensors",
                _ => "blob",
            }
        } else {
            match target {
                "blob" => "blob",
                "safetensors" => "safetensors",
                "image" => "image",
                _ => "config",
            }
        };
        let input: Vec<u8> = match pick {
            "blob" => {
                // the shipped blobs one time in eight, small ones otherwise
                let pick = |rng: &mut Rng| if rng.chance(1, 8) { rng.below(2) } else { 2 + rng.below(corpus.blobs.len() - 2) };
                let (i, j) = (pick(&mut rng), pick(&mut rng));
                mutate(&mut rng, &corpus.blobs[i], &corpus.blobs[j])
            }
            "safetensors" => {
                let k = rng.below(corpus.safetensors.len());
                plain_mutation(&mut rng, &corpus.safetensors[k])
            }
            "image" => {
                let k = rng.below(corpus.images.len());
                plain_mutation(&mut rng, &corpus.images[k])
            }
            _ => rng.next().to_le_bytes().to_vec(),
        };
        let result = panic::catch_unwind(|| match pick {
            "blob" => targets::blob_with(&input, i % run_every == 0),
            "safetensors" => targets::safetensors(&input),
            "image" => targets::image(&input, scratch),
            _ => targets::config(u64::from_le_bytes(input[..8].try_into().unwrap_or([0; 8]))),
        });
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        if n % 100_000 == 0 {
            eprintln!("fuzz: {n} / {total} executions, {:.0} s, no panic so far", t0.elapsed().as_secs_f64());
        }
        match result {
            Ok(o) => {
                let s = stats.entry(pick).or_default();
                s[match o {
                    Outcome::Refused => 0,
                    Outcome::Ran => 1,
                    Outcome::Skipped => 2,
                }] += 1;
            }
            Err(e) => {
                let msg = e.downcast_ref::<String>().cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                let dir = root().join("fuzz/artifacts");
                let _ = std::fs::create_dir_all(&dir);
                let path = dir.join(format!("{pick}-{seed}-{i}.bin"));
                let _ = std::fs::write(&path, &input);
                stop.store(true, Ordering::Relaxed);
                return Err(format!("panic in target {pick} at iteration {i} (seed {seed}): {msg}; input saved to {}", path.display()));
            }
        }
    }
    Ok(stats)
}
