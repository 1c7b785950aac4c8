//! Rewrites the generated sections of `memory-layout.md` and `docs/MODEL-FILES.md` (between
//! `<!-- BEGIN name -->` and `<!-- END name -->`) from the code, with the same functions
//! `tests/tests/docs_match_code.rs` compares them with. `docs/PERFORMANCE.md`'s table needs
//! QEMU: `scripts/cross-check.sh insn-count`.
//!
//!     cargo run --release -p host-sim --example regen_docs [--check]
//!
//! `--check` only reports which sections are stale (exit 1 if any).

use std::path::PathBuf;

use host_sim::engine::float_buffers;
use urs_core::engine::plan::Precision;
use urs_core::{Config, FrameShape};

fn replace_section(doc: &str, name: &str, body: &str) -> Result<String, String> {
    let begin = format!("<!-- BEGIN {name} -->\n");
    let end = format!("<!-- END {name} -->");
    let a = doc.find(&begin).ok_or(format!("no BEGIN {name} marker"))? + begin.len();
    let b = doc[a..].find(&end).ok_or(format!("no END {name} marker"))? + a;
    Ok(format!("{}{}{}", &doc[..a], body, &doc[b..]))
}

fn main() {
    let check = std::env::args().any(|a| a == "--check");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let cfg = Config::DEFAULT;
    let docs: [(&str, Vec<(&str, String)>); 2] = [
        (
            "memory-layout.md",
            vec![
                ("float-buffers-320x240", float_buffers::markdown_table(&float_buffers::plan(&cfg, &FrameShape::new(320, 240)))),
                ("arena-budget", host_sim::eval::audit::budget_table(&cfg)),
                ("arena-plan-320x240-int8", host_sim::eval::audit::buffers_table(&cfg, 320, 240, Precision::Int8)),
            ],
        ),
        ("docs/MODEL-FILES.md", vec![("tensor-table", host_sim::model::tensor_table_markdown(&cfg))]),
    ];
    let mut stale = 0;
    for (rel, sections) in docs {
        let path = root.join(rel);
        let old = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: reading {}: {e}", path.display());
                std::process::exit(2);
            }
        };
        let mut new = old.clone();
        for (name, body) in &sections {
            new = match replace_section(&new, name, body) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("error: {rel}: {e}");
                    std::process::exit(2);
                }
            };
        }
        if new == old {
            println!("{rel}: up to date");
            continue;
        }
        stale += 1;
        if check {
            println!("{rel}: stale");
        } else if let Err(e) = std::fs::write(&path, new) {
            eprintln!("error: writing {}: {e}", path.display());
            std::process::exit(2);
        } else {
            println!("{rel}: regenerated");
        }
    }
    if check && stale > 0 {
        std::process::exit(1);
    }
}
