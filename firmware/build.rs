//! Puts the target's `memory.x` on the linker search path and adds the runtime's linker
//! script (cortex-m-rt's or riscv-rt's `link.x`; riscv-rt needs `-Tmemory.x` first).
use std::path::PathBuf;

fn main() {
    let target = std::env::var("TARGET").unwrap_or_default();
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("OUT_DIR"));
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=link");
    println!("cargo::rustc-check-cfg=cfg(urs_model_qspi)");
    println!("cargo:rustc-env=URS_FIRMWARE_TARGET={target}");
    let qvga = std::env::var_os("CARGO_FEATURE_QVGA").is_some();
    let memory = if target.starts_with("thumbv7em") {
        // mps2-an386 / an500: 4 MiB of code memory (the 96x64 and the QVGA frame)
        "link/mps2-memory.x"
    } else if qvga && target.starts_with("thumb") {
        // The an547 (thumbv8m.main) has the RAM but no QVGA map here yet: its 512 KiB ITCM
        // cannot hold the code, the model and the 150 KiB pair.
        panic!("--features qvga: no memory map for {target} (link/mps2-memory.x is for the mps2 boards, thumbv7em)");
    } else if target.starts_with("thumb") {
        // The model goes to the an547's QSPI flash (`.urs_model`): the ITCM holds the code.
        println!("cargo:rustc-cfg=urs_model_qspi");
        "link/arm-memory.x"
    } else if target.starts_with("riscv32") {
        // (QVGA too: its 16 MiB hold the QVGA frame as well.)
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
