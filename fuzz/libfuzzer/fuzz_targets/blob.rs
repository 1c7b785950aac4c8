#![no_main]
// Raw bytes, and the same bytes with their CRC recomputed (so coverage reaches the
// validators behind the checksum).
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = urs_fuzz::targets::blob(data);
    let mut fixed = data.to_vec();
    urs_fuzz::mutate::fix_crc(&mut fixed);
    let _ = urs_fuzz::targets::blob(&fixed);
});
