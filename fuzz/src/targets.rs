//! The targets. Each returns `Ok` or `Err(reason)` for the statistics; only a panic (or a
//! non-finite output) is a failure.

use std::io::Write;

use host_sim::engine::host::AlignedBlob;
use host_sim::model::Model;
use urs_core::blob::{Blob, BlobPrecision};
use urs_core::engine::fp16::Fp16Engine;
use urs_core::engine::int8::Int8Engine;
use urs_core::engine::{arena_size, Precision};
use urs_core::kernels::Disp;
use urs_core::{Config, StageConfig};

use crate::mutate::Rng;

/// Frame the engines run fuzzed models on: the smallest with every scale present twice.
pub const W: usize = 32;
pub const H: usize = 32;
/// Arenas above this are not allocated (a mutated config can ask for gigabytes legitimately).
const MAX_ARENA: usize = 64 << 20;

/// What a target made of its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Refused with a typed error (the common case).
    Refused,
    /// Accepted and ran a whole frame.
    Ran,
    /// Accepted and created, but no frame run (its arena is larger than the fuzzer
    /// allocates, or this execution was not one of the 1-in-N that run a frame).
    Skipped,
}

fn pattern(w: usize, h: usize, c: usize, shift: usize) -> Vec<u8> {
    (0..w * h * c).map(|i| {
        let x = (i / c) % w + shift;
        let y = (i / c) / w;
        ((x * 37 + y * 11 + (x * y) % 7 * 29) & 0xFF) as u8
    }).collect()
}

/// Parses a blob and, if it is accepted, creates the engine of its precision on a 32×32
/// frame and runs it; every disparity must be finite (fixed point: always) and the
/// uncertainty any byte.
pub fn blob(bytes: &[u8]) -> Outcome {
    blob_with(bytes, true)
}

/// [`blob`], with `run = false` stopping after engine creation (creation validates the
/// whole blob; a frame costs milliseconds, so long runs execute one in N).
pub fn blob_with(bytes: &[u8], run: bool) -> Outcome {
    // blobs live 16-aligned in flash and the parser checks it
    let aligned = AlignedBlob::new(bytes);
    let Ok(blob) = Blob::parse(aligned.bytes()) else { return Outcome::Refused };
    let cfg = blob.config();
    engine(blob, &cfg, W, H, run)
}

/// Runs an accepted blob through its engine (shared by [`blob`] and [`config`]).
pub fn run_engine(blob: Blob<'_>, cfg: &Config, w: usize, h: usize) -> Outcome {
    engine(blob, cfg, w, h, true)
}

fn engine(blob: Blob<'_>, cfg: &Config, w: usize, h: usize, run: bool) -> Outcome {
    let c = cfg.c_in as usize;
    let (left, right) = (pattern(w, h, c, 0), pattern(w, h, c, 3));
    let mut disp = vec![Disp::ZERO; w * h];
    let mut unc = vec![0u8; w * h];
    let prec = match blob.precision() {
        BlobPrecision::Int8 => Precision::Int8,
        BlobPrecision::Fp16 => Precision::Fp16,
    };
    let size = arena_size(cfg, w, h, prec);
    if size > MAX_ARENA {
        return Outcome::Skipped;
    }
    let mut arena = vec![0xA5u8; size];
    let ran = match prec {
        Precision::Int8 => Int8Engine::new(blob, w, h, &mut arena)
            .and_then(|mut e| if run { e.run(&left, &right, &mut disp, &mut unc) } else { Ok(()) }),
        Precision::Fp16 => Fp16Engine::new(&blob, *cfg, w, h, &mut arena)
            .and_then(|mut e| if run { e.run(&left, &right, &mut disp, &mut unc) } else { Ok(()) }),
    };
    match ran {
        Ok(()) if run => Outcome::Ran,
        Ok(()) => Outcome::Skipped,
        Err(_) => Outcome::Refused,
    }
}

/// Decodes a safetensors model (the interchange format users bring).
pub fn safetensors(bytes: &[u8]) -> Outcome {
    match Model::from_safetensors(bytes) {
        Ok(_) => Outcome::Ran,
        Err(_) => Outcome::Refused,
    }
}

/// Decodes an image file through the host's reader (PNG of every colour type).
pub fn image(bytes: &[u8], scratch: &std::path::Path) -> Outcome {
    let p = scratch.join("fuzz-input.png");
    if std::fs::File::create(&p).and_then(|mut f| f.write_all(bytes)).is_err() {
        return Outcome::Skipped;
    }
    let r = host_sim::io::image::read_image(&p).is_ok() as u8
        + host_sim::io::disparity::read_png_disparity(&p, 256.0).is_ok() as u8
        + host_sim::io::disparity::read_pfm(&p).is_ok() as u8;
    if r > 0 { Outcome::Ran } else { Outcome::Refused }
}

/// A random config, biased towards the edges of what `Config::validate` accepts.
pub fn random_config(rng: &mut Rng) -> Config {
    let mut c = Config::DEFAULT;
    let small = |rng: &mut Rng, hi: u16| -> u16 { [1, 2, 4, 8, 16, 24, 32, hi][rng.below(8)] };
    c.c_in = if rng.chance(1, 4) { 3 } else { 1 };
    c.dmax = 16 * (1 + rng.below(12)) as u16;
    c.stem = small(rng, 48);
    c.reg3d = small(rng, 16);
    c.head = small(rng, 32);
    c.unc = small(rng, 32);
    c.mono = [small(rng, 32), small(rng, 32), small(rng, 16)];
    c.mutual = small(rng, 32);
    c.mutual_iters = rng.below(3) as u8;
    c.dem = small(rng, 32);
    for st in c.stages.iter_mut() {
        let groups = [1u16, 2, 4, 8][rng.below(4)];
        *st = StageConfig {
            trunk: small(rng, 64),
            feat: groups * (1 + rng.below(4)) as u16,
            groups,
            hidden: [4u16, 8, 16, 32, 160][rng.below(5)],
            motion: small(rng, 32),
            motion_kernel: if rng.chance(1, 2) { 1 } else { 3 },
            iters: rng.below(4) as u8,
            separable: rng.chance(1, 2),
            lookup_radius: rng.below(4) as u8,
            radius: 1 + rng.below(4) as u8,
            delta: [0.5f32, 1.0, 2.0][rng.below(3)],
            offset_max: [0.0f32, 1.0, 4.0][rng.below(3)],
        };
    }
    c
}

/// A random *valid* config: seeded weights → int8 (calibrated on one procedural frame) and
/// fp16 blobs → both engines on a 32×32 frame. Invalid configs must be refused by
/// `Config::validate`, never by a panic further down.
pub fn config(seed: u64) -> Outcome {
    let mut rng = Rng::new(seed);
    let cfg = random_config(&mut rng);
    if cfg.validate().is_err() {
        return Outcome::Refused;
    }
    let model = Model::seeded(cfg, seed);
    let mut outcome = Outcome::Refused;
    let (left, right, _) = host_sim::data::procedural::render_pair(W, H, seed, cfg.c_in as usize);
    let frames = [host_sim::quant::CalibFrame { left, right, label: format!("fuzz seed {seed}") }];
    let int8 = host_sim::quant::int8_blob_from_frames(&model, &frames, "fuzz".into()).map(|o| o.blob);
    let fp16 = host_sim::quant::quantize_model(&model, host_sim::engine::Precision::Fp16, &host_sim::quant::CalibSource::Procedural(1));
    for bytes in [int8, fp16].into_iter().flatten() {
        let aligned = AlignedBlob::new(&bytes);
        if let Ok(blob) = Blob::parse(aligned.bytes()) {
            if run_engine(blob, &cfg, W, H) == Outcome::Ran {
                outcome = Outcome::Ran;
            }
        }
    }
    outcome
}
