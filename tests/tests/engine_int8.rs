//! The int8 engine against the float reference, and its determinism.

use std::path::PathBuf;
use std::sync::OnceLock;

use host_sim::engine::host::run_blob;
use host_sim::model::Model;
use host_sim::engine::pipeline::normalise;
use host_sim::engine::Precision;
use host_sim::quant::{quantize_model, CalibSource};
use host_sim::reference::{forward, ForwardOptions};

fn fixture_model() -> Model {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/parity/model.safetensors");
    Model::from_safetensors(&std::fs::read(p).unwrap()).unwrap()
}

/// The fixture quantised with one procedural calibration frame, once per test binary.
fn fixture_blob(p: Precision) -> &'static [u8] {
    static INT8: OnceLock<Vec<u8>> = OnceLock::new();
    static FP16: OnceLock<Vec<u8>> = OnceLock::new();
    let cell = if p == Precision::Int8 { &INT8 } else { &FP16 };
    cell.get_or_init(|| quantize_model(&fixture_model(), p, &CalibSource::Procedural(1)).unwrap())
}

/// Runs `blob` through one int8 engine twice (the second run on the arena the first left
/// behind), then through a fresh engine on the same arena refilled with 0xA5: stale or
/// uninitialised arena bytes must never reach the output.
fn int8_frames_on_a_dirty_arena(blob: &[u8], l: &[u8], r: &[u8], w: usize, h: usize) -> [(Vec<urs_core::kernels::Disp>, Vec<u8>); 3] {
    use host_sim::engine::host::AlignedBlob;
    use urs_core::blob::Blob;
    use urs_core::engine::int8::Int8Engine;
    use urs_core::engine::{arena_size, Precision};
    use urs_core::kernels::Disp;
    let aligned = AlignedBlob::new(blob);
    let cfg = Blob::parse(aligned.bytes()).unwrap().config();
    let mut arena = vec![0u8; arena_size(&cfg, w, h, Precision::Int8)];
    let out = || (vec![Disp::ZERO; w * h], vec![0u8; w * h]);
    let (mut a, mut b, mut c) = (out(), out(), out());
    {
        let mut e = Int8Engine::new(Blob::parse(aligned.bytes()).unwrap(), w, h, &mut arena).unwrap();
        e.run(l, r, &mut a.0, &mut a.1).unwrap();
        e.run(l, r, &mut b.0, &mut b.1).unwrap();
    }
    arena.fill(0xA5);
    let mut e = Int8Engine::new(Blob::parse(aligned.bytes()).unwrap(), w, h, &mut arena).unwrap();
    e.run(l, r, &mut c.0, &mut c.1).unwrap();
    [a, b, c]
}

#[test]
fn int8_engine_runs_and_tracks_the_float_reference() {
    let m = fixture_model();
    let blob = quantize_model(&m, Precision::Int8, &CalibSource::Procedural(2)).unwrap();
    let (l, r, _) = host_sim::data::procedural::render_pair(128, 64, 7, 1);
    let reference = forward(&m, &normalise(&l), &normalise(&r), ForwardOptions::default());
    let a = run_blob(&blob, &l, &r).unwrap();
    let n = a.disparity.data.len() as f32;
    let epe = a.disparity.data.iter().zip(&reference.disparity.data).map(|(x, y)| (x - y).abs()).sum::<f32>() / n;
    let rng = reference.disparity.data.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    eprintln!("int8 vs f32: EPE {epe:.4} px (reference disparities up to {rng:.2} px)");
    for (name, ours) in &a.stages {
        if let Some(want) = reference.stage(name) {
            let n = ours.len() as f32;
            let mean = ours.iter().zip(&want.data).map(|(x, y)| (x - y).abs()).sum::<f32>() / n;
            eprintln!("{name}: mean abs diff {mean:.4}");
        }
    }
    let [first, reused, dirty] = int8_frames_on_a_dirty_arena(&blob, &l.data, &r.data, l.width, l.height);
    assert!(first == reused, "int8 output must be bit-identical on a reused arena");
    assert!(first == dirty, "int8 output must not depend on stale arena bytes (0xA5 fill)");
    assert_eq!(first.0.iter().map(|d| d.to_num::<f32>()).collect::<Vec<_>>(), a.disparity.data);
    // Regression guard on this small seeded model (measured 0.44 px when written); the
    // product targets are measured by `host-sim compare` on the shared scenes.
    assert!(epe.is_finite() && epe < 0.6, "int8 vs f32 EPE {epe}");
}

#[test]
fn optimized_and_reference_kernel_sets_give_identical_frames() {
    use host_sim::engine::host::AlignedBlob;
    use urs_core::blob::Blob;
    use urs_core::engine::int8::{Int8Engine, KernelSet};
    use urs_core::engine::arena_size;
    use urs_core::kernels::Disp;

    let aligned = AlignedBlob::new(fixture_blob(Precision::Int8));
    let (l, r, _) = host_sim::data::procedural::render_pair(96, 64, 11, 1);
    let mut outputs = Vec::new();
    for ks in [KernelSet::Optimized, KernelSet::Reference] {
        let blob = Blob::parse(aligned.bytes()).unwrap();
        let mut arena = vec![0u8; arena_size(&blob.config(), 96, 64, urs_core::engine::Precision::Int8)];
        let mut e = Int8Engine::new(blob, 96, 64, &mut arena).unwrap();
        e.set_kernels(ks);
        let mut d = vec![Disp::ZERO; 96 * 64];
        let mut u = vec![0u8; 96 * 64];
        e.run(&l.data, &r.data, &mut d, &mut u).unwrap();
        outputs.push((d, u));
    }
    assert!(outputs[0] == outputs[1], "optimised and reference int8 kernels disagree on a whole frame");
}

#[test]
fn int8_engine_refuses_bad_blobs_and_arenas() {
    use host_sim::engine::host::AlignedBlob;
    use urs_core::blob::Blob;
    use urs_core::engine::int8::Int8Engine;
    use urs_core::engine::{arena_size, EngineError, Precision as CorePrecision};

    let m = fixture_model();
    let a16 = AlignedBlob::new(fixture_blob(Precision::Fp16));
    let mut arena = vec![0u8; 1 << 20];
    assert!(matches!(Int8Engine::new(Blob::parse(a16.bytes()).unwrap(), 64, 48, &mut arena), Err(EngineError::WrongPrecision)));
    let a8 = AlignedBlob::new(fixture_blob(Precision::Int8));
    let need = arena_size(&m.config, 64, 48, CorePrecision::Int8);
    let mut small = vec![0u8; need - 64];
    assert!(matches!(Int8Engine::new(Blob::parse(a8.bytes()).unwrap(), 64, 48, &mut small), Err(EngineError::ArenaTooSmall { .. })));
    assert!(matches!(Int8Engine::new(Blob::parse(a8.bytes()).unwrap(), 65, 48, &mut arena), Err(EngineError::FrameSize { .. })));
    // A truncated or corrupted blob never reaches the engine.
    assert!(Blob::parse(&a8.bytes()[..a8.bytes().len() / 2]).is_err());
    let mut bad = a8.bytes().to_vec();
    let n = bad.len();
    bad[n - 100] ^= 0x40;
    assert!(Blob::parse(AlignedBlob::new(&bad).bytes()).is_err());
}

#[test]
fn frames_whose_scales_have_odd_pixel_counts_run_on_both_engines() {
    // 80×48: 15 pixels at 1/16, 60 at 1/8 — region lengths are not multiples of 16 bytes.
    // (Every output is finite by construction, I16F16: compare the two engines instead.)
    let (l, r, _) = host_sim::data::procedural::render_pair(80, 48, 5, 1);
    let [q, f] = [Precision::Int8, Precision::Fp16].map(|p| run_blob(fixture_blob(p), &l, &r).unwrap());
    let n = q.disparity.data.len() as f32;
    let diff = q.disparity.data.iter().zip(&f.disparity.data).map(|(a, b)| (a - b).abs()).sum::<f32>() / n;
    let spread = f.disparity.data.iter().fold(f32::MIN, |m, &v| m.max(v)) - f.disparity.data.iter().fold(f32::MAX, |m, &v| m.min(v));
    eprintln!("80x48: int8 vs fp16 mean |diff| {diff:.3} px, fp16 spread {spread:.2} px");
    assert!(diff < 1.0, "int8 and fp16 disagree by {diff} px on average at 80x48");
    assert!(spread > 0.5, "a flat disparity map ({spread} px spread) says nothing");
}

/// Every int8 quantisation site against the fp16 engine's value of it, on the embedded
/// default blobs. The GRU's convq reads r ⊙ h, so it is where a wrong gate shows: the reset
/// gate once read its sigmoid table at code + 128 instead of the table's `q as u8` order,
/// and gru4.convq fell to 2 dB (it is ~20 dB with the right lookup).
#[test]
fn int8_sites_track_the_fp16_engine() {
    use host_sim::engine::host::{run_blob_with, SiteCollector};
    let (l, r, _) = host_sim::data::procedural::render_pair(320, 240, 3, 1);
    let mut sites = Vec::new();
    for blob in [host_sim::model::DEFAULT_INT8_BLOB, host_sim::model::DEFAULT_FP16_BLOB] {
        let mut col = SiteCollector::default();
        run_blob_with(blob, &l, &r, &mut col).unwrap();
        sites.push(col.sites);
    }
    let sqnr = |name: &str| {
        let (q, f) = (&sites[0][name], &sites[1][name]);
        assert_eq!(q.len(), f.len(), "{name}");
        let signal: f64 = f.iter().map(|v| (*v as f64).powi(2)).sum();
        let noise: f64 = q.iter().zip(f).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum();
        10.0 * (signal / noise.max(1e-30)).log10()
    };
    for s in ["gru16", "gru8", "gru4"] {
        for gate in ["convz", "convr", "convq"] {
            let db = sqnr(&format!("{s}.{gate}"));
            eprintln!("{s}.{gate}: {db:.1} dB");
            assert!(db > 12.0, "{s}.{gate}: int8 vs fp16 SQNR {db:.1} dB");
        }
    }
}

/// A context conv of 4·hidden = 640 output channels at 1/16 (above the old engine's
/// 512-entry multiplier array): the config is valid, and the engine used to accept it and
/// then panic in `run` ("range end index 640 out of range for slice of length 512").
#[test]
fn context_convs_wider_than_512_channels_run() {
    let mut cfg = fixture_model().config;
    cfg.stages[0].hidden = 160;
    cfg.validate().unwrap();
    let m = Model::seeded(cfg, 5);
    let blob = quantize_model(&m, Precision::Int8, &CalibSource::Procedural(1)).unwrap();
    let (l, r, _) = host_sim::data::procedural::render_pair(64, 48, 7, 1);
    run_blob(&blob, &l, &r).unwrap();
}

/// A CRC-valid blob whose site scales make an element-wise multiplier ≥ 2^31 (as 202
/// fuzzed blobs did): refused by `Int8Engine::new`, not by `run` mid-frame.
#[test]
fn blobs_whose_parameters_cannot_run_are_refused_at_creation() {
    use host_sim::engine::host::AlignedBlob;
    use urs_core::blob::{crc32, Blob, CRC_START};
    use urs_core::engine::int8::Int8Engine;
    use urs_core::engine::{arena_size, EngineError, Precision};
    let good = AlignedBlob::new(fixture_blob(host_sim::engine::Precision::Int8));
    let cfg = Blob::parse(good.bytes()).unwrap().config();
    let mut arena = vec![0u8; arena_size(&cfg, 64, 48, Precision::Int8)];
    for site in ["q.gru8.upd_a", "q.mutual.in", "q.dem.slant"] {
        let mut bytes = good.bytes().to_vec();
        let off = {
            let b = Blob::parse(good.bytes()).unwrap();
            b.f32(site).unwrap().as_ptr() as usize - good.bytes().as_ptr() as usize
        };
        // A tiny output scale (or, for the slant, a huge one): the multiplier overflows Q31.
        let v: f32 = if site == "q.dem.slant" { 1e30 } else { 1e-30 };
        bytes[off..off + 4].copy_from_slice(&v.to_le_bytes());
        let total = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize;
        let c = crc32(&bytes[CRC_START..total]);
        bytes[12..16].copy_from_slice(&c.to_le_bytes());
        let bad = AlignedBlob::new(&bytes);
        let r = Int8Engine::new(Blob::parse(bad.bytes()).unwrap(), 64, 48, &mut arena);
        assert!(matches!(r, Err(EngineError::Param { .. })), "{site}: {:?}", r.as_ref().err());
    }
}

/// Random site parameters (`q.*` scale and zero-point bits, CRC recomputed, as a fuzzer
/// mutates them): `Int8Engine::new` refuses the blob or `run` completes. Before engine-v2,
/// 202 fuzzed blobs passed `new` and failed in `run` with `Kernel(Param(..))`.
#[test]
fn mutated_site_parameters_are_refused_at_creation_or_run() {
    use host_sim::engine::host::AlignedBlob;
    use urs_core::blob::{crc32, Blob, CRC_START};
    use urs_core::engine::int8::Int8Engine;
    use urs_core::engine::{arena_size, Precision};
    use urs_core::kernels::Disp;
    let good = AlignedBlob::new(fixture_blob(host_sim::engine::Precision::Int8));
    let sites: Vec<(usize, usize)> = {
        let b = Blob::parse(good.bytes()).unwrap();
        b.entries().filter(|e| e.name.starts_with("q.")).map(|e| (e.offset, e.len)).collect()
    };
    assert!(sites.len() > 50, "{} sites", sites.len());
    let cfg = Blob::parse(good.bytes()).unwrap().config();
    let (w, h) = (32, 32);
    let need = arena_size(&cfg, w, h, Precision::Int8);
    let img: Vec<u8> = (0..w * h).map(|i| (i * 37 % 251) as u8).collect();
    let (mut d, mut u) = (vec![Disp::ZERO; w * h], vec![0u8; w * h]);
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let (mut refused, mut ran) = (0, 0);
    for _ in 0..300 {
        let mut bytes = good.bytes().to_vec();
        for _ in 0..1 + next() % 3 {
            let (off, n) = sites[(next() % sites.len() as u64) as usize];
            let at = off + 4 * (next() % n as u64) as usize;
            let v: u32 = match next() % 4 {
                0 => next() as u32,                                                   // any bits
                1 => (f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) * 2f32.powi((next() % 160) as i32 - 80)).to_bits(),
                2 => ((next() % 400) as f32 - 200.0).to_bits(),                      // zero points
                _ => [0f32, -0.0, f32::MIN_POSITIVE, 1e-45, f32::MAX, f32::INFINITY, f32::NAN][(next() % 7) as usize].to_bits(),
            };
            bytes[at..at + 4].copy_from_slice(&v.to_le_bytes());
        }
        let total = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize;
        let c = crc32(&bytes[CRC_START..total]);
        bytes[12..16].copy_from_slice(&c.to_le_bytes());
        let blob = AlignedBlob::new(&bytes);
        let mut arena = vec![0u8; need];
        match Int8Engine::new(Blob::parse(blob.bytes()).unwrap(), w, h, &mut arena) {
            Err(_) => refused += 1,
            Ok(mut e) => {
                e.run(&img, &img, &mut d, &mut u).unwrap_or_else(|err| panic!("accepted by new, failed in run: {err:?}"));
                ran += 1;
            }
        };
    }
    eprintln!("mutated site parameters: {refused} refused by new, {ran} ran");
    assert!(refused > 0 && ran > 0, "refused {refused}, ran {ran}");
}

/// A refused blob names what failed: the layer or site and the check (issue #11,
/// errors with context). One entry of the fixture blob is corrupted at a time (CRC recomputed).
#[test]
fn refusals_name_the_layer_or_site_and_the_check() {
    use host_sim::engine::host::AlignedBlob;
    use urs_core::blob::{crc32, Blob, CRC_START};
    use urs_core::engine::int8::Int8Engine;
    use urs_core::engine::{arena_size, EngineError, Precision};
    let good = AlignedBlob::new(fixture_blob(host_sim::engine::Precision::Int8));
    let cfg = Blob::parse(good.bytes()).unwrap().config();
    let mut arena = vec![0u8; arena_size(&cfg, 64, 48, Precision::Int8)];
    // (entry, byte offset in it, new bytes) → the error the engine must give.
    let mut corrupt = |entry: &str, at: usize, v: [u8; 4]| -> Result<(), EngineError> {
        let mut bytes = good.bytes().to_vec();
        let off = {
            let b = Blob::parse(good.bytes()).unwrap();
            let e = b.entries().find(|e| e.name == entry).unwrap_or_else(|| panic!("no entry {entry}"));
            e.offset
        };
        bytes[off + at..off + at + 4].copy_from_slice(&v);
        let total = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize;
        let c = crc32(&bytes[CRC_START..total]);
        bytes[12..16].copy_from_slice(&c.to_le_bytes());
        let bad = AlignedBlob::new(&bytes);
        Int8Engine::new(Blob::parse(bad.bytes()).unwrap(), 64, 48, &mut arena).map(|_| ())
    };
    // A zero point of 300 in a conv's `.z`.
    let e = corrupt("fnet.head4.z", 4, 300i32.to_le_bytes()).unwrap_err();
    assert!(matches!(e, EngineError::ConvParams { layer, check } if layer.to_string() == "fnet.head4" && check.contains("zero point")), "{e:?}");
    assert_eq!(e.to_string(), "int8 layer `fnet.head4`: zero points outside [-128, 127]");
    // A shift of 99 in a conv's `.s`.
    let e = corrupt("gru8.convz.s", 0, 99i32.to_le_bytes()).unwrap_err();
    assert!(matches!(e, EngineError::ConvParams { layer, check } if layer.to_string() == "gru8.convz" && check.contains("multiplier")), "{e:?}");
    // A negative scale at a site.
    let e = corrupt("q.mono.in", 0, (-1.0f32).to_le_bytes()).unwrap_err();
    assert!(matches!(e, EngineError::SiteParams { site, check } if site.to_string() == "mono.in" && check.contains("scale")), "{e:?}");
    assert_eq!(e.to_string(), "quantisation site `q.mono.in`: scale not positive and finite");
    // A fractional zero point at a site.
    let e = corrupt("q.mono.in", 4, 0.5f32.to_le_bytes()).unwrap_err();
    assert!(matches!(e, EngineError::SiteParams { check, .. } if check.contains("zero point")), "{e:?}");
}
