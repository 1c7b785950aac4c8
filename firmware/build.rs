//! Puts the target's `memory.x` on the linker search path and adds the runtime's linker
//! script (cortex-m-rt's or riscv-rt's `link.x`; riscv-rt needs `-Tmemory.x` first).
use std::path::PathBuf;

fn main() {
    let target = std::env::var("TARGET").unwrap_or_default();
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("OUT_DIR"));
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=link");
    println!("cargo:rustc-env=URS_FIRMWARE_TARGET={target}");
    let memory = if target.starts_with("thumb") {
        "link/arm-memory.x"
    } else if target.starts_with("riscv32") {
        "link/riscv-memory.x"
    } else {
        return; // host: tests only, no linker scripts
    };
    std::fs::copy(memory, out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    if target.starts_with("riscv") {
        println!("cargo:rustc-link-arg-bins=-Tmemory.x");
    }
    println!("cargo:rustc-link-arg-bins=-Tlink.x");
}
