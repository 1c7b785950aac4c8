//! The firmware blob format: round trips, every single-byte corruption, every truncation,
//! each validation rule on its own (CRC re-sealed so the field check is what fires), and
//! fuzzing that nothing panics. The real writer lives in host-sim (which depends on this
//! crate), so this file carries a tiny raw writer that can also produce malformed blobs.

use proptest::prelude::*;
use urs_core::blob::{
    crc32, decode_config, encode_config, Blob, BlobError, BlobPrecision, Dtype, TensorName, CONFIG_LEN, CRC_START,
    ENTRY_LEN, HEADER_LEN, VERSION,
};
use urs_core::{Config, ConfigError};

// ---------------------------------------------------------------- test-only writer

struct RawTensor {
    name: [u8; 32],
    dtype: u8,
    /// Elements (written to the directory as is).
    len: u32,
    data: Vec<u8>,
}

fn tensor(name: &str, dtype: Dtype, data: Vec<u8>) -> RawTensor {
    let mut n = [0u8; 32];
    n[..name.len()].copy_from_slice(name.as_bytes());
    let len = (data.len() / dtype.size()) as u32;
    RawTensor { name: n, dtype: dtype.code(), len, data }
}

fn up16(x: usize) -> usize {
    x.div_ceil(16) * 16
}

fn put32(b: &mut [u8], off: usize, v: u32) {
    b[off..off + 4].copy_from_slice(&v.to_le_bytes());
}

/// `put32` with the offset and value evaluated before `b` is borrowed mutably.
macro_rules! p32 {
    ($b:expr, $off:expr, $v:expr) => {{
        let (o, v) = ($off, $v);
        put32($b, o, v)
    }};
}

fn get32(b: &[u8], off: usize) -> u32 {
    u32::from_le_bytes(b[off..off + 4].try_into().unwrap())
}

/// Same layout as host-sim's `BlobWriter`, tensors in the given order (not sorted).
fn build(precision: u8, config: &[u8; CONFIG_LEN], tensors: &[RawTensor]) -> Vec<u8> {
    let config_off = HEADER_LEN;
    let dir_off = up16(config_off + CONFIG_LEN);
    let data_off = up16(dir_off + tensors.len() * ENTRY_LEN);
    let mut offs = vec![];
    let mut cur = data_off;
    for t in tensors {
        cur = up16(cur);
        offs.push(cur);
        cur += t.data.len();
    }
    let total = up16(cur);
    let mut b = vec![0u8; total];
    b[0..4].copy_from_slice(b"URSB");
    b[4..6].copy_from_slice(&VERSION.to_le_bytes());
    b[6] = precision;
    put32(&mut b, 8, total as u32);
    put32(&mut b, 16, config_off as u32);
    put32(&mut b, 20, CONFIG_LEN as u32);
    put32(&mut b, 24, dir_off as u32);
    put32(&mut b, 28, tensors.len() as u32);
    put32(&mut b, 32, data_off as u32);
    b[config_off..config_off + CONFIG_LEN].copy_from_slice(config);
    for (i, (t, &o)) in tensors.iter().zip(&offs).enumerate() {
        let e = dir_off + i * ENTRY_LEN;
        b[e..e + 32].copy_from_slice(&t.name);
        b[e + 32] = t.dtype;
        p32!(&mut b, e + 36, o as u32);
        p32!(&mut b, e + 40, t.len);
        b[o..o + t.data.len()].copy_from_slice(&t.data);
    }
    reseal(&mut b);
    b
}

/// Recomputes the CRC over `[16, total_len)` (clamped to the buffer).
fn reseal(b: &mut [u8]) {
    let total = (get32(b, 8) as usize).min(b.len()).max(CRC_START);
    let c = crc32(&b[CRC_START..total]);
    p32!(b, 12, c);
}

fn dir_entry(b: &[u8], i: usize) -> usize {
    get32(b, 24) as usize + i * ENTRY_LEN
}

/// A copy of `bytes` at `shift` bytes past a 16-byte boundary (`Vec<u8>` guarantees only align 1).
struct Placed {
    buf: Vec<u8>,
    start: usize,
    len: usize,
}

impl Placed {
    fn new(bytes: &[u8], shift: usize) -> Placed {
        let mut buf = vec![0u8; bytes.len() + 32];
        let start = buf.as_ptr().align_offset(16) + shift;
        buf[start..start + bytes.len()].copy_from_slice(bytes);
        Placed { buf, start, len: bytes.len() }
    }
    fn bytes(&self) -> &[u8] {
        &self.buf[self.start..self.start + self.len]
    }
}

fn le<T: Copy, const N: usize>(v: &[T], f: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    v.iter().flat_map(|&x| f(x)).collect()
}

const I8S: [i8; 7] = [-128, -1, 0, 1, 2, 3, 127];
const U8S: [u8; 5] = [0, 1, 128, 254, 255];
const I32S: [i32; 5] = [i32::MIN, -7, 0, 9, i32::MAX];
const F32S: [f32; 4] = [-0.0, 1.5, f32::MAX, -f32::MIN_POSITIVE];
const F16_BITS: [u16; 6] = [0x0000, 0x8000, 0x3c00, 0x7bff, 0x0001, 0xfbff];

/// A config unlike the default in every stage, to catch swapped fields.
fn other_config() -> Config {
    let mut c = Config::DEFAULT;
    c.c_in = 3;
    c.dmax = 192;
    c.stem = 24;
    c.reg3d = 12;
    c.head = 20;
    c.unc = 8;
    c.mono = [32, 24, 4];
    c.mutual = 12;
    c.mutual_iters = 3;
    c.conf_threshold = 0.375;
    c.dem = 10;
    for (i, st) in c.stages.iter_mut().enumerate() {
        let i16 = i as u16;
        st.trunk = 40 + i16;
        st.feat = 32 * (i16 + 1);
        st.groups = 4 << i;
        st.hidden = 20 + i16;
        st.motion = 28 - i16;
        st.motion_kernel = if i == 1 { 1 } else { 3 };
        st.iters = 3 + i as u8;
        st.separable = i != 1;
        st.lookup_radius = 1 + i as u8;
        st.radius = if i == 0 { 0 } else { 4 + i as u8 };
        st.delta = 0.5 * (i as f32 + 1.0);
        st.offset_max = if i == 0 { -2.5 } else { 3.0 * i as f32 };
    }
    c.validate().unwrap();
    c
}

fn sample_tensors() -> Vec<RawTensor> {
    vec![
        tensor("a.bias", Dtype::I32, le(&I32S, i32::to_le_bytes)),
        tensor("a.weight", Dtype::I8, I8S.iter().map(|&v| v as u8).collect()),
        tensor("b.weight", Dtype::F16, le(&F16_BITS, u16::to_le_bytes)),
        tensor("lut", Dtype::U8, U8S.to_vec()),
        tensor("scale", Dtype::F32, le(&F32S, |v: f32| v.to_bits().to_le_bytes())),
    ]
}

fn sample_blob() -> Vec<u8> {
    build(1, &encode_config(&other_config()), &sample_tensors())
}

fn parse_err(b: &[u8]) -> BlobError {
    Blob::parse(b).expect_err("parse must fail")
}

/// After `f` edits a valid blob (CRC re-sealed), parsing fails with exactly `want`.
fn refuse(f: impl FnOnce(&mut Vec<u8>), want: BlobError) {
    let mut b = sample_blob();
    f(&mut b);
    reseal(&mut b);
    assert_eq!(parse_err(&b), want);
}

// ---------------------------------------------------------------- round trips

#[test]
fn crc32_is_ieee() {
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    assert_eq!(crc32(b""), 0);
    assert_eq!(crc32(b"The quick brown fox jumps over the lazy dog"), 0x414F_A339);
}

#[test]
fn round_trip_every_dtype_and_config() {
    let b = sample_blob();
    let p = Placed::new(&b, 0);
    let blob = Blob::parse(p.bytes()).unwrap();
    assert_eq!(blob.precision(), BlobPrecision::Int8);
    let cfg = blob.config();
    assert_eq!(cfg, other_config());
    assert_eq!(encode_config(&cfg), encode_config(&other_config()), "bit-exact");
    assert_eq!(blob.i8("a.weight").unwrap(), &I8S);
    assert_eq!(blob.u8("lut").unwrap(), &U8S);
    assert_eq!(blob.i32("a.bias").unwrap(), &I32S);
    let f: Vec<u32> = blob.f32("scale").unwrap().iter().map(|v| v.to_bits()).collect();
    assert_eq!(f, F32S.map(f32::to_bits));
    let h: Vec<u16> = blob.f16("b.weight").unwrap().iter().map(|v| v.to_bits()).collect();
    assert_eq!(h, F16_BITS);
    let entries: Vec<_> = blob.entries().map(|e| (e.name, e.dtype, e.len)).collect();
    assert_eq!(
        entries,
        [
            ("a.bias", Dtype::I32, 5),
            ("a.weight", Dtype::I8, 7),
            ("b.weight", Dtype::F16, 6),
            ("lut", Dtype::U8, 5),
            ("scale", Dtype::F32, 4),
        ]
    );
    assert_eq!(blob.len(), 5);
    assert_eq!(blob.as_bytes().len(), b.len());
    assert_eq!(blob.entry("lut").unwrap().offset % 16, 0);
}

#[test]
fn default_config_and_fp16_precision() {
    let b = build(2, &encode_config(&Config::DEFAULT), &[]);
    let blob = Blob::parse(&b).unwrap();
    assert_eq!(blob.precision(), BlobPrecision::Fp16);
    assert_eq!(blob.config(), Config::DEFAULT);
    assert!(blob.is_empty());
}

#[test]
fn bytes_past_total_len_are_ignored() {
    let mut b = sample_blob();
    b.extend_from_slice(&[0xAB; 37]);
    let p = Placed::new(&b, 0);
    let blob = Blob::parse(p.bytes()).unwrap();
    assert_eq!(blob.as_bytes().len(), b.len() - 37);
    assert_eq!(blob.i32("a.bias").unwrap(), &I32S);
}

#[test]
fn lookup_finds_every_name_and_misses_cleanly() {
    let names: Vec<String> = (0..40).map(|i| format!("t{:03}", i * 7)).collect();
    let ts: Vec<_> = names.iter().map(|n| tensor(n, Dtype::U8, n.as_bytes().to_vec())).collect();
    let b = build(1, &encode_config(&Config::DEFAULT), &ts);
    let blob = Blob::parse(&b).unwrap();
    for n in &names {
        assert_eq!(blob.u8(n).unwrap(), n.as_bytes());
    }
    for miss in ["", "t", "t000x", "t001", "u", "t274", "s"] {
        assert_eq!(blob.u8(miss).unwrap_err(), BlobError::Missing(TensorName::new(miss)));
    }
}

#[test]
fn wrong_dtype_and_missing_tensor_name_it() {
    let b = sample_blob();
    let p = Placed::new(&b, 0);
    let blob = Blob::parse(p.bytes()).unwrap();
    let e = blob.f32("a.bias").unwrap_err();
    assert_eq!(
        e,
        BlobError::WrongDtype { name: TensorName::new("a.bias"), found: Dtype::I32, requested: Dtype::F32 }
    );
    assert_eq!(e.to_string(), "tensor `a.bias` is i32, requested as f32");
    for e in [blob.i8("nope").unwrap_err(), blob.u8("nope").unwrap_err(), blob.f16("nope").unwrap_err()] {
        assert_eq!(e.to_string(), "blob has no tensor `nope`");
    }
    let long = "x".repeat(40);
    let e = blob.i32(&long).unwrap_err();
    assert_eq!(e.to_string(), format!("blob has no tensor `{}…`", "x".repeat(31)));
}

// ---------------------------------------------------------------- corruption and truncation

#[test]
fn every_bit_flip_and_byte_inversion_of_header_config_directory_is_detected() {
    let b = sample_blob();
    let data_off = get32(&b, 32) as usize;
    for pos in 0..data_off {
        for mask in [0x01u8, 0x02, 0x04, 0x08, 0x10, 0x20, 0x40, 0x80, 0xFF] {
            let mut c = b.clone();
            c[pos] ^= mask;
            assert!(Blob::parse(&c).is_err(), "flip {mask:#04x} at byte {pos} accepted");
        }
    }
}

#[test]
fn every_byte_flip_of_the_data_fails_the_crc() {
    let b = sample_blob();
    let data_off = get32(&b, 32) as usize;
    for pos in data_off..b.len() {
        let mut c = b.clone();
        c[pos] ^= 0x5A;
        assert!(matches!(parse_err(&c), BlobError::Crc { .. }), "byte {pos}");
    }
}

#[test]
fn every_truncation_is_refused() {
    let b = sample_blob();
    for n in 0..b.len() {
        let e = parse_err(&b[..n]);
        let needed = if n < HEADER_LEN { HEADER_LEN } else { b.len() };
        assert_eq!(e, BlobError::Truncated { needed, actual: n }, "length {n}");
    }
}

// ---------------------------------------------------------------- header rules

#[test]
fn header_fields() {
    let mut b = sample_blob();
    b[0] = b'X';
    assert_eq!(parse_err(&b), BlobError::BadMagic(*b"XRSB"));

    let mut b = sample_blob();
    b[4..6].copy_from_slice(&2u16.to_le_bytes());
    let e = parse_err(&b);
    assert_eq!(e, BlobError::UnsupportedVersion { found: 2, supported: 1 });
    let msg = e.to_string();
    assert!(msg.contains('2') && msg.contains('1'), "{msg}");

    let mut b = sample_blob();
    b[6] = 3;
    assert_eq!(parse_err(&b), BlobError::Precision(3));
    b[6] = 0;
    assert_eq!(parse_err(&b), BlobError::Precision(0));

    let mut b = sample_blob();
    b[7] = 0x80;
    assert_eq!(parse_err(&b), BlobError::Flags(0x80));

    let mut b = sample_blob();
    p32!(&mut b, 8, 63);
    assert_eq!(parse_err(&b), BlobError::TotalLen(63));
    p32!(&mut b, 8, u32::MAX);
    assert_eq!(parse_err(&b), BlobError::Truncated { needed: u32::MAX as usize, actual: b.len() });

    let mut b = sample_blob();
    p32!(&mut b, 12, get32(&b, 12) ^ 1);
    assert!(matches!(parse_err(&b), BlobError::Crc { .. }));

    refuse(|b| b[63] = 1, BlobError::HeaderReserved);
    refuse(|b| b[36] = 1, BlobError::HeaderReserved);
}

#[test]
fn section_rules() {
    refuse(|b| p32!(b, 20, 99), BlobError::ConfigLen(99));
    refuse(|b| p32!(b, 16, 48), BlobError::Section("config"));
    refuse(|b| p32!(b, 16, 72), BlobError::Section("config"));
    refuse(|b| p32!(b, 16, u32::MAX - 15), BlobError::Section("config"));
    // Directory overlapping the config, beyond the blob, or with a huge count.
    refuse(|b| p32!(b, 24, 160), BlobError::Section("directory"));
    refuse(|b| p32!(b, 24, 168), BlobError::Section("directory"));
    refuse(|b| p32!(b, 28, u32::MAX), BlobError::Section("directory"));
    refuse(|b| p32!(b, 24, !15u32), BlobError::Section("directory"));
    // Data starting inside the directory, misaligned, or past the end.
    refuse(|b| p32!(b, 32, get32(b, 24) + 16), BlobError::Section("data"));
    refuse(|b| p32!(b, 32, get32(b, 32) + 1), BlobError::Section("data"));
    refuse(
        |b| {
            let t = get32(b, 8);
            p32!(b, 32, t + 16)
        },
        BlobError::Section("data"),
    );
}

// ---------------------------------------------------------------- config rules

#[test]
fn config_is_validated() {
    let mut c = Config::DEFAULT;
    c.c_in = 2;
    let b = build(1, &encode_config(&c), &[]);
    assert_eq!(parse_err(&b), BlobError::Config(ConfigError::InputChannels(2)));

    let mut c = Config::DEFAULT;
    c.stages[1].radius = 1; // lookup radius 2 > radius 1
    let b = build(1, &encode_config(&c), &[]);
    assert_eq!(parse_err(&b), BlobError::Config(ConfigError::Radius(1)));

    let mut c = Config::DEFAULT;
    c.stages[0].delta = f32::NAN; // unused at 1/16, but no Config encodes a NaN
    assert_eq!(decode_config(&encode_config(&c)), Err(BlobError::ConfigField("stages[0].delta")));
    c.stages[0].delta = f32::INFINITY;
    assert_eq!(decode_config(&encode_config(&c)), Err(BlobError::ConfigField("stages[0].delta")));

    let mut e = encode_config(&Config::DEFAULT);
    e[28 + 24 * 2 + 12] = 2; // stages[2].separable
    assert_eq!(decode_config(&e), Err(BlobError::ConfigField("stages[2].separable")));
    let mut e = encode_config(&Config::DEFAULT);
    e[28 + 24 + 15] = 1;
    assert_eq!(decode_config(&e), Err(BlobError::ConfigField("stages[1] reserved byte")));
    let mut e = encode_config(&Config::DEFAULT);
    e[23] = 1;
    assert_eq!(decode_config(&e), Err(BlobError::ConfigField("reserved bytes 22..24")));
    assert_eq!(decode_config(&e[..99]), Err(BlobError::ConfigLen(99)));
}

prop_compose! {
    fn any_stage()(
        trunk in 0u16..600, feat in 0u16..600, groups in 0u16..40, hidden in 0u16..600,
        motion in 0u16..600, motion_kernel in 0u8..5, iters in 0u8..20, separable: bool,
        lookup_radius in 0u8..10, radius in 0u8..10, delta in -1.0f32..10.0, offset_max in -1.0f32..70.0,
    ) -> urs_core::StageConfig {
        urs_core::StageConfig {
            trunk, feat, groups, hidden, motion, motion_kernel, iters, separable,
            lookup_radius, radius, delta, offset_max,
        }
    }
}

prop_compose! {
    fn any_config()(
        c_in in 0u8..5, dmax in 0u16..1100, stem in 0u16..600, stages in [any_stage(), any_stage(), any_stage()],
        reg3d in 0u16..600, head in 1u16..600, unc in 1u16..600, mono in [1u16..600, 1u16..600, 1u16..600],
        mutual in 1u16..600, mutual_iters in 0u8..10, conf_threshold in -0.5f32..1.5, dem in 1u16..600,
    ) -> Config {
        Config { c_in, dmax, stem, stages, reg3d, head, unc, mono, mutual, mutual_iters, conf_threshold, dem }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Encoding then decoding gives the config back exactly, or exactly `validate`'s error.
    #[test]
    fn config_codec_round_trips(cfg in any_config()) {
        let enc = encode_config(&cfg);
        match cfg.validate() {
            Ok(()) => {
                let back = decode_config(&enc).unwrap();
                prop_assert_eq!(back, cfg);
                prop_assert_eq!(encode_config(&back), enc);
            }
            Err(e) => prop_assert_eq!(decode_config(&enc), Err(BlobError::Config(e))),
        }
    }
}

// ---------------------------------------------------------------- directory rules

#[test]
fn duplicate_and_unsorted_names() {
    let cfg = encode_config(&Config::DEFAULT);
    let b = build(1, &cfg, &[tensor("x", Dtype::U8, vec![1]), tensor("x", Dtype::U8, vec![2])]);
    let e = parse_err(&b);
    assert_eq!(e, BlobError::DuplicateName(TensorName::new("x")));
    assert_eq!(e.to_string(), "blob has two tensors named `x`");
    let b = build(1, &cfg, &[tensor("b", Dtype::U8, vec![1]), tensor("a", Dtype::U8, vec![2])]);
    assert_eq!(parse_err(&b), BlobError::Unsorted { index: 1 });
    // "ab" < "b" and "a" < "ab" (prefix first): accepted.
    let b = build(
        1,
        &cfg,
        &[tensor("a", Dtype::U8, vec![1]), tensor("ab", Dtype::U8, vec![2]), tensor("b", Dtype::U8, vec![3])],
    );
    assert_eq!(Blob::parse(&b).unwrap().u8("ab").unwrap(), &[2]);
}

#[test]
fn malformed_names() {
    let set_name = |i: usize, name: [u8; 32]| {
        move |b: &mut Vec<u8>| {
            let e = dir_entry(b, i);
            b[e..e + 32].copy_from_slice(&name);
        }
    };
    let mut n = [0u8; 32];
    refuse(set_name(0, n), BlobError::Name { index: 0 }); // empty
    n = [b'a'; 32];
    refuse(set_name(1, n), BlobError::Name { index: 1 }); // no NUL
    n = [0; 32];
    n[..3].copy_from_slice(b"a b");
    refuse(set_name(0, n), BlobError::Name { index: 0 }); // space
    n[..3].copy_from_slice(b"a\x7fb");
    refuse(set_name(0, n), BlobError::Name { index: 0 }); // DEL
    n[..3].copy_from_slice(b"a\xc3b");
    refuse(set_name(0, n), BlobError::Name { index: 0 }); // non-ASCII
    n[..3].copy_from_slice(b"a\0b");
    refuse(set_name(0, n), BlobError::Name { index: 0 }); // junk after NUL
    n = [0; 32];
    n[..31].copy_from_slice(&[b'a'; 31]);
    refuse(set_name(0, n), BlobError::Unsorted { index: 1 }); // 31 chars is well-formed
}

#[test]
fn unknown_dtype_and_reserved_bytes() {
    for code in [0u8, 6, 9, 255] {
        refuse(|b| { let i = dir_entry(b, 2) + 32; b[i] = code }, BlobError::UnknownDtype { index: 2, code });
    }
    for k in [33, 34, 35, 44, 45, 46, 47] {
        refuse(|b| { let i = dir_entry(b, 3) + k; b[i] = 1 }, BlobError::EntryReserved { index: 3 });
    }
}

#[test]
fn tensor_offsets_and_lengths() {
    let off = |i: usize| move |b: &Vec<u8>| get32(b, dir_entry(b, i) + 36);
    // Misaligned.
    let mut b = sample_blob();
    let o = off(0)(&b) + 4;
    p32!(&mut b, dir_entry(&b, 0) + 36, o);
    reseal(&mut b);
    assert_eq!(parse_err(&b), BlobError::TensorAlign { index: 0, offset: o });
    // Before the data section (pointing into the directory / header).
    refuse(|b| p32!(b, dir_entry(b, 0) + 36, get32(b, 24)), BlobError::TensorBounds { index: 0 });
    refuse(|b| p32!(b, dir_entry(b, 0) + 36, 0), BlobError::TensorBounds { index: 0 });
    // Past the end.
    refuse(|b| p32!(b, dir_entry(b, 4) + 36, get32(b, 8)), BlobError::TensorBounds { index: 4 });
    refuse(|b| p32!(b, dir_entry(b, 4) + 36, !15u32), BlobError::TensorBounds { index: 4 });
    // Length running past the end, with and without u32 overflow of len · size.
    refuse(|b| p32!(b, dir_entry(b, 4) + 40, 5), BlobError::TensorBounds { index: 4 });
    refuse(|b| p32!(b, dir_entry(b, 4) + 40, u32::MAX), BlobError::TensorBounds { index: 4 });
    // Overlapping the previous tensor.
    refuse(|b| p32!(b, dir_entry(b, 1) + 36, off(0)(b)), BlobError::TensorOverlap { index: 1 });
    // a.bias (5 × i32 = 20 bytes) is followed by a.weight 32 bytes after it: 8 elements
    // abut the next tensor (accepted), 9 overlap it.
    refuse(|b| p32!(b, dir_entry(b, 0) + 40, 9), BlobError::TensorOverlap { index: 1 });
    let mut b = sample_blob();
    p32!(&mut b, dir_entry(&b, 0) + 40, 8);
    reseal(&mut b);
    let p = Placed::new(&b, 0);
    assert_eq!(Blob::parse(p.bytes()).unwrap().i32("a.bias").unwrap().len(), 8);
}

// ---------------------------------------------------------------- alignment in memory

#[test]
fn misaligned_buffer_refuses_multibyte_tensors_without_copying() {
    let b = sample_blob();
    for shift in 1..16 {
        let p = Placed::new(&b, shift);
        let blob = Blob::parse(p.bytes()).unwrap();
        assert_eq!(blob.i8("a.weight").unwrap(), &I8S);
        assert_eq!(blob.u8("lut").unwrap(), &U8S);
        let f16 = blob.f16("b.weight");
        if shift % 2 == 0 {
            assert_eq!(f16.unwrap().as_ptr() as usize, p.bytes().as_ptr() as usize + blob.entry("b.weight").unwrap().offset);
        } else {
            assert_eq!(f16.unwrap_err(), BlobError::Misaligned { required: 2 });
        }
        for r in [blob.i32("a.bias").map(|_| ()), blob.f32("scale").map(|_| ())] {
            if shift % 4 == 0 {
                r.unwrap();
            } else {
                assert_eq!(r.unwrap_err(), BlobError::Misaligned { required: 4 });
            }
        }
    }
}

#[test]
fn accessors_are_zero_copy() {
    let b = sample_blob();
    let p = Placed::new(&b, 0);
    let blob = Blob::parse(p.bytes()).unwrap();
    let base = p.bytes().as_ptr() as usize;
    assert_eq!(blob.f32("scale").unwrap().as_ptr() as usize, base + blob.entry("scale").unwrap().offset);
    assert_eq!(blob.i8("a.weight").unwrap().as_ptr() as usize, base + blob.entry("a.weight").unwrap().offset);
}

#[test]
fn include_blob_is_16_byte_aligned() {
    let embedded: &'static [u8] = urs_core::include_blob!("blob_format.rs");
    assert_eq!(embedded, include_bytes!("blob_format.rs"));
    assert_eq!(embedded.as_ptr() as usize % 16, 0);
    static A: urs_core::blob::Aligned16<[u8; 3]> = urs_core::blob::Aligned16([1, 2, 3]);
    assert_eq!(core::mem::align_of_val(&A), 16);
}

// ---------------------------------------------------------------- messages

#[test]
fn messages_are_one_line() {
    let n = TensorName::new("t");
    let all = [
        BlobError::BigEndian,
        BlobError::Truncated { needed: 64, actual: 3 },
        BlobError::BadMagic(*b"\0\x01ab"),
        BlobError::UnsupportedVersion { found: 7, supported: 1 },
        BlobError::Precision(9),
        BlobError::Flags(1),
        BlobError::TotalLen(3),
        BlobError::Crc { stored: 1, computed: 2 },
        BlobError::HeaderReserved,
        BlobError::Section("data"),
        BlobError::ConfigLen(3),
        BlobError::ConfigField("dmax"),
        BlobError::Config(ConfigError::Dmax(7)),
        BlobError::Name { index: 1 },
        BlobError::DuplicateName(n),
        BlobError::Unsorted { index: 1 },
        BlobError::UnknownDtype { index: 1, code: 9 },
        BlobError::EntryReserved { index: 1 },
        BlobError::TensorAlign { index: 1, offset: 3 },
        BlobError::TensorBounds { index: 1 },
        BlobError::TensorOverlap { index: 1 },
        BlobError::Missing(n),
        BlobError::WrongDtype { name: n, found: Dtype::I8, requested: Dtype::F32 },
        BlobError::Misaligned { required: 4 },
    ];
    for e in all {
        let m = e.to_string();
        assert!(!m.is_empty() && !m.contains('\n'), "{e:?}: {m:?}");
    }
}

// ---------------------------------------------------------------- fuzz

/// Parses and, if that succeeds, touches every tensor through every accessor.
fn exercise(b: &[u8]) {
    if let Ok(blob) = Blob::parse(b) {
        let _ = blob.config();
        for e in blob.entries() {
            let _ = (blob.i8(e.name), blob.u8(e.name), blob.f16(e.name), blob.i32(e.name), blob.f32(e.name));
            let got = match e.dtype {
                Dtype::I8 => blob.i8(e.name).map(<[i8]>::len),
                Dtype::U8 => blob.u8(e.name).map(<[u8]>::len),
                Dtype::F16 => blob.f16(e.name).map(<[half::f16]>::len),
                Dtype::I32 => blob.i32(e.name).map(<[i32]>::len),
                Dtype::F32 => blob.f32(e.name).map(<[f32]>::len),
            };
            if let Ok(n) = got {
                assert_eq!(n, e.len);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        exercise(&bytes);
    }

    /// Random bytes behind a plausible header, so the CRC and field checks are reached.
    #[test]
    fn random_bodies_with_valid_header_never_panic(
        body in proptest::collection::vec(any::<u8>(), 0..600),
        words in proptest::collection::vec(0u32..1024, 5),
    ) {
        let mut b = sample_blob()[..HEADER_LEN].to_vec();
        b.extend_from_slice(&body);
        let total = b.len() as u32;
        put32(&mut b, 8, total);
        for (k, w) in words.iter().enumerate() {
            p32!(&mut b, 16 + 4 * k, *w);
        }
        b[36..64].fill(0);
        reseal(&mut b);
        exercise(&b);
    }

    /// Random edits of a valid blob, CRC re-sealed so the field checks (not the CRC) decide.
    #[test]
    fn resealed_mutations_never_panic(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        shift in 0usize..4,
    ) {
        let mut b = sample_blob();
        let n = b.len();
        for (i, v) in &edits {
            b[i.index(n)] = *v;
        }
        reseal(&mut b);
        let p = Placed::new(&b, shift);
        exercise(p.bytes());
    }
}

/// The `crc` crate's CRC-32/ISO-HDLC is the blob format's CRC bit for bit: a bitwise
/// reference (the definition) over random data, whole and split into incremental updates.
#[test]
fn crc32_matches_the_bitwise_definition() {
    fn reference(data: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in data {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    for len in [0usize, 1, 3, 15, 16, 17, 255, 256, 1000, 4097] {
        let data: Vec<u8> = (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x as u8
            })
            .collect();
        assert_eq!(crc32(&data), reference(&data), "len {len}");
        let mut inc = urs_core::blob::Crc32::new();
        let (a, b) = data.split_at(len / 3);
        inc.update(a);
        inc.update(b);
        assert_eq!(inc.finish(), reference(&data), "incremental, len {len}");
    }
}
