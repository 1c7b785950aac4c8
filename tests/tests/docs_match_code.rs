//! The documents that carry generated tables must agree with the code that generates them.

use std::path::PathBuf;

use host_sim::engine::float_buffers;
use host_sim::model::tensor_table_markdown;
use urs_core::{Config, FrameShape};

fn read(rel: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
}

/// The text between `<!-- BEGIN name -->` and `<!-- END name -->`.
fn section(doc: &str, name: &str) -> String {
    let begin = format!("<!-- BEGIN {name} -->\n");
    let end = format!("<!-- END {name} -->");
    let a = doc.find(&begin).unwrap_or_else(|| panic!("no BEGIN {name} marker")) + begin.len();
    let b = doc[a..].find(&end).unwrap_or_else(|| panic!("no END {name} marker")) + a;
    doc[a..b].to_string()
}

#[test]
fn memory_layout_float_buffers_match_the_plan() {
    let doc = read("memory-layout.md");
    let want = float_buffers::markdown_table(&float_buffers::plan(&Config::DEFAULT, &FrameShape::new(320, 240)));
    assert_eq!(
        section(&doc, "float-buffers-320x240"),
        want,
        "memory-layout.md is stale: regenerate with `host-sim info --buffers --width 320 --height 240`"
    );
}

#[test]
fn tensor_table_matches_the_layer_table() {
    let doc = read("docs/MODEL-FILES.md");
    assert_eq!(
        section(&doc, "tensor-table"),
        tensor_table_markdown(&Config::DEFAULT),
        "docs/MODEL-FILES.md is stale: regenerate with `host-sim info --tensors`"
    );
}

#[test]
fn memory_layout_arena_tables_match_the_engine_plan() {
    use urs_core::engine::plan::Precision;
    let doc = read("memory-layout.md");
    assert_eq!(
        section(&doc, "arena-budget"),
        host_sim::eval::audit::budget_table(&Config::DEFAULT),
        "memory-layout.md is stale: regenerate with `host-sim memory --budget`"
    );
    assert_eq!(
        section(&doc, "arena-plan-320x240-int8"),
        host_sim::eval::audit::buffers_table(&Config::DEFAULT, 320, 240, Precision::Int8),
        "memory-layout.md is stale: regenerate with `host-sim memory --width 320 --height 240 --precision int8`"
    );
}
