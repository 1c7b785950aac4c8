//! The host side of `scripts/cross-check.sh`: writes the firmware's stereo pair and prints
//! the digests the firmware must reproduce bit-exactly.
//!
//! ```text
//! cargo run --release -p host-sim --example firmware_digest -- gen firmware/data 96 64 7
//! cargo run --release -p host-sim --example firmware_digest -- digest models/default.int8.urs firmware/data 96 64
//! ```
//! `gen` writes `left.raw` and `right.raw` (gray, row-major, `W*H` bytes each) with the
//! procedural scene of `host_sim::data::procedural`. `digest` runs the int8 engine on them and
//! prints the same `digest` line as the firmware: CRC-32 (IEEE) of the disparity
//! (I16F16 bits, little-endian, row-major) and of the uncertainty bytes, and the arena size;
//! then the digests with every other kernel variant the CPU supports (exit 1 if any differs).
use std::path::Path;

use urs_core::blob::{crc32, Blob};
use urs_core::engine::int8::Int8Engine;
use urs_core::engine::{arena_size, Precision};
use urs_core::kernels::Disp;

fn usage() -> ! {
    eprintln!("usage: firmware_digest gen DIR W H SEED | digest BLOB DIR W H");
    std::process::exit(2)
}

fn num(s: Option<&String>) -> usize {
    s.and_then(|s| s.parse().ok()).unwrap_or_else(|| usage())
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("gen") => {
            let dir = Path::new(args.get(1).unwrap_or_else(|| usage()));
            let (w, h, seed) = (num(args.get(2)), num(args.get(3)), num(args.get(4)) as u64);
            let (l, r, _) = host_sim::data::procedural::render_pair(w, h, seed, 1);
            std::fs::create_dir_all(dir).expect("create dir");
            std::fs::write(dir.join("left.raw"), &l.data).expect("write left.raw");
            std::fs::write(dir.join("right.raw"), &r.data).expect("write right.raw");
            println!("wrote {w}x{h} gray pair (seed {seed}) to {}", dir.display());
        }
        Some("digest") => {
            let blob_bytes = std::fs::read(args.get(1).unwrap_or_else(|| usage())).expect("read blob");
            let dir = Path::new(args.get(2).unwrap_or_else(|| usage()));
            let (w, h) = (num(args.get(3)), num(args.get(4)));
            let left = std::fs::read(dir.join("left.raw")).expect("read left.raw");
            let right = std::fs::read(dir.join("right.raw")).expect("read right.raw");
            let aligned = host_sim::engine::host::AlignedBlob::new(&blob_bytes);
            let blob = Blob::parse(aligned.bytes()).expect("parse blob");
            let cfg = blob.config();
            let size = arena_size(&cfg, w, h, Precision::Int8);
            // Once per kernel variant this CPU supports (portable first): all must agree.
            let mut digests = Vec::new();
            for v in host_sim::simd::available() {
                host_sim::simd::select(v).expect("supported variant");
                let mut arena = vec![0u8; size];
                let mut disp = vec![Disp::ZERO; w * h];
                let mut unc = vec![0u8; w * h];
                let blob = Blob::parse(aligned.bytes()).expect("parse blob");
                let mut e = Int8Engine::new(blob, w, h, &mut arena).expect("engine");
                e.run(&left, &right, &mut disp, &mut unc).expect("run");
                let bytes: Vec<u8> = disp.iter().flat_map(|d| d.to_bits().to_le_bytes()).collect();
                digests.push((v, crc32(&bytes), crc32(&unc)));
            }
            let (_, d0, u0) = digests[0];
            let default_cfg = cfg == urs_core::Config::DEFAULT;
            println!("digest disp={d0:08x} unc={u0:08x} w={w} h={h} arena={size} default_config={default_cfg}");
            for &(v, d, u) in &digests[1..] {
                println!("kernels {}: disp={d:08x} unc={u:08x}", v.name());
                if (d, u) != (d0, u0) {
                    eprintln!("kernel variant {} gives a different frame than portable", v.name());
                    std::process::exit(1);
                }
            }
        }
        _ => usage(),
    }
}
