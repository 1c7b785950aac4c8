//! A short fuzz smoke run of every target in `cargo test` (a fixed seed; every target
//! reached, the blob mutants through whole frames). CI's bounded run, ten times these
//! counts, is a release build of the same runner in `.ci/run`; the long run is
//! `cargo run --release -p urs-fuzz --bin fuzz-run -- --iterations 10000000` (fuzz/README.md).

use std::process::Command;

fn fuzz(target: &str, iterations: u32, seed: u32, run_every: u32, jobs: u32) {
    let out = Command::new(env!("CARGO_BIN_EXE_fuzz-run"))
        .args(["--target", target, "--iterations", &iterations.to_string(), "--seed", &seed.to_string()])
        .args(["--run-every", &run_every.to_string(), "--jobs", &jobs.to_string()])
        .output()
        .expect("runs fuzz-run");
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "fuzz {target} failed:\n{text}\n{err}");
    assert!(text.contains("no panic"), "fuzz {target} printed no summary:\n{text}");
    // the mutator must reach the engines, not only the CRC check
    if target == "blob" {
        assert!(text.contains(" ran"), "{text}");
        let ran: u64 = text.split(", ").find(|s| s.ends_with(" ran")).and_then(|s| s.trim_end_matches(" ran").trim().parse().ok()).unwrap_or(0);
        assert!(ran > 0, "no mutated blob reached a whole frame:\n{text}");
    }
}

#[test]
fn blobs_never_panic() {
    // every mutant through parse and engine creation, one in four also through a frame;
    // two workers (seeds 11 and 12), the largest target
    fuzz("blob", 500, 11, 4, 2);
}

#[test]
fn model_files_and_images_never_panic() {
    fuzz("safetensors", 300, 12, 1, 1);
    fuzz("image", 150, 13, 1, 1);
}

#[test]
fn random_valid_configs_run_or_are_refused() {
    fuzz("config", 4, 14, 1, 1);
}
