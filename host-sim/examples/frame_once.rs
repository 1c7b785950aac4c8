//! One int8 frame of the firmware's pair with the portable kernels and nothing else, for
//! instruction profiles on the host (the firmware's code path without QEMU):
//!
//! ```text
//! cargo build --release -p host-sim --example frame_once
//! valgrind --tool=callgrind --callgrind-out-file=target/callgrind.out \
//!     target/release/examples/frame_once models/default.int8.urs firmware/data 96 64
//! callgrind_annotate --inclusive=yes target/callgrind.out | head -60
//! ```
use std::path::Path;

use urs_core::blob::Blob;
use urs_core::engine::int8::Int8Engine;
use urs_core::engine::{arena_size, Precision};
use urs_core::kernels::Disp;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() != 4 {
        eprintln!("usage: frame_once BLOB DIR W H");
        std::process::exit(2);
    }
    let (w, h): (usize, usize) = match (args[2].parse(), args[3].parse()) {
        (Ok(w), Ok(h)) => (w, h),
        _ => {
            eprintln!("error: W and H must be integers");
            std::process::exit(2);
        }
    };
    let read = |p: &Path| {
        std::fs::read(p).unwrap_or_else(|e| {
            eprintln!("error: reading {}: {e}", p.display());
            std::process::exit(1)
        })
    };
    let bytes = read(Path::new(&args[0]));
    let dir = Path::new(&args[1]);
    let (l, r) = (read(&dir.join("left.raw")), read(&dir.join("right.raw")));
    let aligned = host_sim::engine::host::AlignedBlob::new(&bytes);
    let fail = |e: &dyn std::fmt::Display| -> ! {
        eprintln!("error: {e}");
        std::process::exit(1)
    };
    let blob = Blob::parse(aligned.bytes()).unwrap_or_else(|e| fail(&e));
    let mut arena = vec![0u8; arena_size(&blob.config(), w, h, Precision::Int8)];
    let mut engine = Int8Engine::new(blob, w, h, &mut arena).unwrap_or_else(|e| fail(&e));
    let (mut d, mut u) = (vec![Disp::ZERO; w * h], vec![0u8; w * h]);
    engine.run(&l, &r, &mut d, &mut u).unwrap_or_else(|e| fail(&e));
    println!("ran one {w}x{h} int8 frame");
}
