//! The module layout of host-sim stays layered (see `src/lib.rs`): each top-level module
//! uses only the modules below it, so no import circle can come back.

use std::collections::BTreeSet;
use std::path::Path;

/// Module → the crate modules it may use.
const ALLOWED: &[(&str, &[&str])] = &[
    ("io", &[]),
    ("data", &["io"]),
    ("model", &["error", "io"]),
    ("reference", &["model"]),
    ("error", &["io", "model"]),
    ("simd", &["error"]),
    ("engine", &["error", "io", "model", "reference"]),
    ("quant", &["data", "engine", "error", "io", "model", "reference"]),
    ("eval", &["data", "engine", "error", "io", "model", "reference", "simd"]),
    ("cli", &["data", "engine", "error", "eval", "io", "model", "quant", "reference", "simd"]),
];

fn sources(p: &Path, out: &mut Vec<std::path::PathBuf>) {
    if p.is_dir() {
        for e in std::fs::read_dir(p).unwrap() {
            sources(&e.unwrap().path(), out);
        }
    } else if p.is_file() && p.extension().is_some_and(|e| e == "rs") {
        out.push(p.to_path_buf());
    }
}

#[test]
fn modules_only_use_the_modules_below_them() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    for (module, allowed) in ALLOWED {
        let mut files = Vec::new();
        sources(&src.join(module), &mut files);
        sources(&src.join(format!("{module}.rs")), &mut files);
        assert!(!files.is_empty(), "module {module} not found");
        let mut used = BTreeSet::new();
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            for part in text.split("crate::").skip(1) {
                let name: String = part.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
                if name != *module && !name.is_empty() {
                    used.insert((name, f.clone()));
                }
            }
        }
        for (name, f) in used {
            assert!(allowed.contains(&name.as_str()), "{} (module {module}) uses crate::{name}", f.display());
        }
    }
}
