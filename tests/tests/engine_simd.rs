//! The int8 engine with every kernel instruction-set variant this CPU supports gives the
//! frame of the reference kernels, bit for bit: on the firmware's frame (whose digests the
//! QEMU runs of `scripts/cross-check.sh` must reproduce) and on the parity fixture model.
//! Its own test binary: the variant is process-wide state (`urs_core::kernels::simd`).

use std::path::PathBuf;

use host_sim::engine::host::AlignedBlob;
use urs_core::blob::{crc32, Blob};
use urs_core::engine::int8::{Int8Engine, KernelSet};
use urs_core::engine::{arena_size, Precision};
use urs_core::kernels::simd::Simd;
use urs_core::kernels::Disp;

fn repo(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join(p)
}

fn frame(blob: &[u8], l: &[u8], r: &[u8], w: usize, h: usize, ks: KernelSet) -> (Vec<Disp>, Vec<u8>) {
    frame_with(blob, l, r, w, h, ks, false)
}

/// `tables`: the gates' element-wise ops as pair tables (`attach_gate_tables`, what host-sim runs).
fn frame_with(blob: &[u8], l: &[u8], r: &[u8], w: usize, h: usize, ks: KernelSet, tables: bool) -> (Vec<Disp>, Vec<u8>) {
    let aligned = AlignedBlob::new(blob);
    let b = Blob::parse(aligned.bytes()).unwrap();
    let mut arena = vec![0u8; arena_size(&b.config(), w, h, Precision::Int8)];
    let mut t = vec![0i8; if tables { urs_core::engine::int8::GATE_TABLE_BYTES } else { 0 }];
    let mut e = Int8Engine::new(b, w, h, &mut arena).unwrap();
    if tables {
        e.attach_gate_tables(&mut t).unwrap();
    }
    e.set_kernels(ks);
    let (mut d, mut u) = (vec![Disp::ZERO; w * h], vec![0u8; w * h]);
    e.run(l, r, &mut d, &mut u).unwrap();
    (d, u)
}

fn digest(f: &(Vec<Disp>, Vec<u8>)) -> String {
    let bytes: Vec<u8> = f.0.iter().flat_map(|d| d.to_bits().to_le_bytes()).collect();
    format!("disp={:08x} unc={:08x}", crc32(&bytes), crc32(&f.1))
}

/// The digest recorded when the model was shipped (`scripts/ship_model.sh` writes it with
/// `host-sim/examples/firmware_digest.rs`); every engine change since must reproduce it.
fn golden_firmware_digest() -> String {
    let text = std::fs::read_to_string(repo("tests/fixtures/golden/firmware_frame_int8.txt")).unwrap();
    let line = text.lines().find(|l| !l.starts_with('#') && !l.trim().is_empty()).expect("no digest line");
    line.trim().to_string()
}

#[test]
fn every_kernel_variant_gives_the_reference_frame() {
    let variants = host_sim::simd::available();
    eprintln!("variants on this CPU: {:?}", variants.iter().map(|v| v.name()).collect::<Vec<_>>());
    assert!(variants.contains(&Simd::Portable));

    // The firmware frame (firmware/src/lib.rs: 96×64) and its digests (docs: the firmware
    // digests every target must print).
    let blob = std::fs::read(repo("models/default.int8.urs")).unwrap();
    let l = std::fs::read(repo("firmware/data/left.raw")).unwrap();
    let r = std::fs::read(repo("firmware/data/right.raw")).unwrap();
    let reference = frame(&blob, &l, &r, 96, 64, KernelSet::Reference);
    assert_eq!(digest(&reference), golden_firmware_digest());

    // A second model and frame size (odd pixel counts at 1/16: 80×48).
    let m = host_sim::model::Model::from_safetensors(&std::fs::read(repo("tests/fixtures/parity/model.safetensors")).unwrap()).unwrap();
    let blob2 = host_sim::quant::quantize_model(&m, host_sim::engine::Precision::Int8, &host_sim::quant::CalibSource::Procedural(1)).unwrap();
    let (l2, r2, _) = host_sim::data::procedural::render_pair(80, 48, 5, 1);
    let reference2 = frame(&blob2, &l2.data, &r2.data, 80, 48, KernelSet::Reference);

    let mut res = Ok(());
    for &v in &variants {
        host_sim::simd::select(v).unwrap();
        let a = frame(&blob, &l, &r, 96, 64, KernelSet::Optimized);
        let b = frame(&blob2, &l2.data, &r2.data, 80, 48, KernelSet::Optimized);
        let at = frame_with(&blob, &l, &r, 96, 64, KernelSet::Optimized, true);
        let bt = frame_with(&blob2, &l2.data, &r2.data, 80, 48, KernelSet::Optimized, true);
        eprintln!("{}: firmware frame {} (gate tables: {})", v.name(), digest(&a), digest(&at));
        if a != reference || b != reference2 || at != reference || bt != reference2 {
            res = Err(format!("kernel variant {} differs from the reference kernels", v.name()));
            break;
        }
    }
    host_sim::simd::select(Simd::Portable).unwrap();
    res.unwrap();
}

/// A gate table buffer shorter than `GATE_TABLE_BYTES` is refused (a typed error) and the
/// engine still runs its own ops.
#[test]
fn short_gate_tables_are_refused() {
    let blob = std::fs::read(repo("models/default.int8.urs")).unwrap();
    let aligned = AlignedBlob::new(&blob);
    let b = Blob::parse(aligned.bytes()).unwrap();
    let mut arena = vec![0u8; arena_size(&b.config(), 96, 64, Precision::Int8)];
    let mut t = vec![0i8; urs_core::engine::int8::GATE_TABLE_BYTES - 1];
    let mut e = Int8Engine::new(b, 96, 64, &mut arena).unwrap();
    assert!(matches!(e.attach_gate_tables(&mut t), Err(urs_core::engine::EngineError::Region { what: "gate tables", .. })));
    let l = std::fs::read(repo("firmware/data/left.raw")).unwrap();
    let r = std::fs::read(repo("firmware/data/right.raw")).unwrap();
    let (mut d, mut u) = (vec![Disp::ZERO; 96 * 64], vec![0u8; 96 * 64]);
    e.run(&l, &r, &mut d, &mut u).unwrap();
    assert_eq!(digest(&(d, u)), golden_firmware_digest());
}
