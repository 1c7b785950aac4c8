#![no_main]
libfuzzer_sys::fuzz_target!(|seed: u64| {
    let _ = urs_fuzz::targets::config(seed);
});
