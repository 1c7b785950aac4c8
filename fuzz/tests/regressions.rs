//! Every input the fuzzer ever crashed on, run again through its target (`fuzz/regressions/`,
//! named `<target>-<what it broke>.bin`). Each one was malformed, so each must be refused
//! with a typed error — neither a panic nor a frame computed from it.
//!
//! - `blob-fp16-nan-into-fixed.bin` (fuzz-run, seed 5, iteration 1050, before engine v2):
//!   an fp16 blob whose weights make the DEM output NaN; `Disp::saturating_from_num`
//!   panicked on it ("NaN"). Now `Fp16Engine::new` refuses it.

use urs_fuzz::targets::{self, Outcome};

#[test]
fn inputs_that_once_panicked_are_handled() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("regressions");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).expect("fuzz/regressions") {
        let path = entry.expect("dir entry").path();
        let name = path.file_name().and_then(|s| s.to_str()).unwrap_or_default().to_string();
        let bytes = std::fs::read(&path).expect("regression input");
        let outcome = if name.starts_with("blob-") {
            targets::blob(&bytes)
        } else if name.starts_with("safetensors-") {
            targets::safetensors(&bytes)
        } else {
            panic!("regression input {name} names no target");
        };
        assert_eq!(outcome, Outcome::Refused, "{name}: a malformed input was not refused");
        n += 1;
    }
    assert!(n > 0, "no regression inputs in {}", dir.display());
}
