//! Fuzz targets: every decoder of untrusted bytes and both engines, fed inputs that are
//! *almost* valid, which is where parsers and validators break.
//!
//! Each target takes bytes (or a seed) and must return without panicking whatever they are;
//! errors are the expected outcome for most inputs. Two drivers run the same targets:
//! - `cargo run --release -p urs-fuzz --bin fuzz-run -- --iterations N` — stable Rust, a
//!   seeded structure-aware mutator ([`mutate`]), bounded, what CI runs (`tests/`);
//! - `fuzz/libfuzzer/` — `cargo +nightly fuzz run blob` (coverage-guided libFuzzer).

pub mod mutate;
pub mod targets;
