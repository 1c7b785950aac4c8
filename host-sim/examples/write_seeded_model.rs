//! Writes the documented seeded model of the default config:
//! `cargo run -p host-sim --example write_seeded_model -- OUT.safetensors [SEED]`.
use host_sim::model::{Model, DEFAULT_SEED};
use urs_core::Config;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let Some(out) = args.get(1) else {
        eprintln!("usage: write_seeded_model OUT.safetensors [SEED]");
        std::process::exit(2);
    };
    let seed = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(DEFAULT_SEED);
    let m = Model::seeded(Config::DEFAULT, seed);
    if let Err(e) = std::fs::write(out, m.to_safetensors()) {
        eprintln!("error: cannot write {out}: {e}");
        std::process::exit(1);
    }
}
