//! urs-core and every dependency build without std: the `nostd-guard` staticlib has its own
//! `#[panic_handler]` and `panic = "abort"`, so anything that links std fails with E0152.

use std::path::PathBuf;
use std::process::Command;

fn guard_build(features: &[&str]) -> std::process::Output {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(root.join("nostd-guard"))
        .arg("build")
        .arg("--quiet")
        .arg("--target-dir")
        .arg(root.join("target").join("nostd-guard"));
    for f in features {
        cmd.arg("--features").arg(f);
    }
    // The outer cargo's build-script variables must not leak into the inner build.
    cmd.env_remove("CARGO_TARGET_DIR").env_remove("RUSTFLAGS");
    cmd.output().expect("running cargo for the no_std guard")
}

#[test]
fn core_builds_without_std_with_and_without_defmt() {
    for features in [&[][..], &["defmt"][..]] {
        let out = guard_build(features);
        assert!(
            out.status.success(),
            "no_std guard failed with features {features:?}:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn guard_detects_a_std_dependency() {
    let out = guard_build(&["prove-detection"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "linking std into the guard should fail");
    assert!(err.contains("E0152"), "expected E0152 (duplicate panic_impl), got:\n{err}");
}
