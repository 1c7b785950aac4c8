//! Writes firmware model blobs (layout: `urs_core::blob` docs) that
//! `urs_core::blob::Blob::parse` reads back.
//!
//! Tensors may be added in any order; `finish` sorts the directory by name (the format
//! requires strictly ascending names) and lays the data out in that order, each tensor at a
//! 16-byte aligned offset. Layout: header (64) | config (100) | pad | directory (48·n) |
//! pad | tensors … | pad to a multiple of 16.

use std::collections::BTreeMap;

use urs_core::blob::{
    encode_config, valid_name, BlobPrecision, Dtype, ALIGN, CONFIG_LEN, CRC_START, ENTRY_LEN, HEADER_LEN,
    MAGIC, NAME_LEN, VERSION,
};
use urs_core::Config;

/// Why a tensor was refused by the writer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BlobWriteError {
    /// Empty, longer than 31 bytes, or not graphic ASCII.
    BadName(String),
    Duplicate(String),
    /// The blob would exceed the u32 offsets of the format.
    TooLarge(String),
}

impl std::fmt::Display for BlobWriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BlobWriteError::BadName(n) => {
                write!(f, "tensor name {n:?} cannot be stored (1..=31 graphic ASCII bytes)")
            }
            BlobWriteError::Duplicate(n) => write!(f, "tensor `{n}` added twice"),
            BlobWriteError::TooLarge(n) => write!(f, "adding tensor `{n}` makes the blob exceed 4 GiB"),
        }
    }
}

impl std::error::Error for BlobWriteError {}

#[derive(Debug, Clone)]
struct Tensor {
    dtype: Dtype,
    len: u32,
    bytes: Vec<u8>,
}

/// Builder of one blob.
#[derive(Debug, Clone)]
pub struct BlobWriter {
    precision: BlobPrecision,
    config: Config,
    tensors: BTreeMap<String, Tensor>,
    /// Upper bound of the data bytes so far (each tensor plus its worst-case padding).
    data_bound: u64,
}

const fn align_up(x: usize) -> usize {
    x.div_ceil(ALIGN) * ALIGN
}

impl BlobWriter {
    /// A blob for `config`. The config is written as given; `Blob::parse` refuses it if it
    /// fails `Config::validate`, so validate it first.
    pub fn new(precision: BlobPrecision, config: &Config) -> BlobWriter {
        BlobWriter { precision, config: *config, tensors: BTreeMap::new(), data_bound: 0 }
    }

    fn add(&mut self, name: &str, dtype: Dtype, len: usize, bytes: Vec<u8>) -> Result<&mut Self, BlobWriteError> {
        if !valid_name(name) {
            return Err(BlobWriteError::BadName(name.to_string()));
        }
        if self.tensors.contains_key(name) {
            return Err(BlobWriteError::Duplicate(name.to_string()));
        }
        let len32 = u32::try_from(len).map_err(|_| BlobWriteError::TooLarge(name.to_string()))?;
        // Headroom for header, config and a directory of this many entries.
        let fixed = (HEADER_LEN + CONFIG_LEN + 2 * ALIGN) as u64 + (self.tensors.len() as u64 + 1) * ENTRY_LEN as u64;
        let bound = self.data_bound + bytes.len() as u64 + ALIGN as u64;
        if fixed + bound > u32::MAX as u64 {
            return Err(BlobWriteError::TooLarge(name.to_string()));
        }
        self.data_bound = bound;
        self.tensors.insert(name.to_string(), Tensor { dtype, len: len32, bytes });
        Ok(self)
    }

    pub fn add_i8(&mut self, name: &str, data: &[i8]) -> Result<&mut Self, BlobWriteError> {
        let bytes = data.iter().map(|&v| v as u8).collect();
        self.add(name, Dtype::I8, data.len(), bytes)
    }

    pub fn add_u8(&mut self, name: &str, data: &[u8]) -> Result<&mut Self, BlobWriteError> {
        self.add(name, Dtype::U8, data.len(), data.to_vec())
    }

    pub fn add_f16(&mut self, name: &str, data: &[half::f16]) -> Result<&mut Self, BlobWriteError> {
        let bytes = data.iter().flat_map(|v| v.to_bits().to_le_bytes()).collect();
        self.add(name, Dtype::F16, data.len(), bytes)
    }

    pub fn add_i32(&mut self, name: &str, data: &[i32]) -> Result<&mut Self, BlobWriteError> {
        let bytes = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.add(name, Dtype::I32, data.len(), bytes)
    }

    pub fn add_f32(&mut self, name: &str, data: &[f32]) -> Result<&mut Self, BlobWriteError> {
        let bytes = data.iter().flat_map(|v| v.to_bits().to_le_bytes()).collect();
        self.add(name, Dtype::F32, data.len(), bytes)
    }

    /// The blob bytes, CRC filled in.
    pub fn finish(&self) -> Vec<u8> {
        let config_off = HEADER_LEN;
        let dir_off = align_up(config_off + CONFIG_LEN);
        let dir_count = self.tensors.len();
        let data_off = align_up(dir_off + dir_count * ENTRY_LEN);

        let mut offsets = Vec::with_capacity(dir_count);
        let mut cursor = data_off;
        for t in self.tensors.values() {
            cursor = align_up(cursor);
            offsets.push(cursor);
            cursor += t.bytes.len();
        }
        let total_len = align_up(cursor);
        let mut out = vec![0u8; total_len];

        let put32 = |out: &mut Vec<u8>, off: usize, v: usize| {
            let v = u32::try_from(v).expect("blob sizes were bounded by add()");
            out[off..off + 4].copy_from_slice(&v.to_le_bytes());
        };

        out[0..4].copy_from_slice(&MAGIC);
        out[4..6].copy_from_slice(&VERSION.to_le_bytes());
        out[6] = self.precision.code();
        out[7] = 0;
        put32(&mut out, 8, total_len);
        put32(&mut out, 16, config_off);
        put32(&mut out, 20, CONFIG_LEN);
        put32(&mut out, 24, dir_off);
        put32(&mut out, 28, dir_count);
        put32(&mut out, 32, data_off);

        out[config_off..config_off + CONFIG_LEN].copy_from_slice(&encode_config(&self.config));

        for (i, ((name, t), &off)) in self.tensors.iter().zip(&offsets).enumerate() {
            let e = dir_off + i * ENTRY_LEN;
            out[e..e + name.len()].copy_from_slice(name.as_bytes());
            debug_assert!(name.len() < NAME_LEN);
            out[e + 32] = t.dtype.code();
            put32(&mut out, e + 36, off);
            put32(&mut out, e + 40, t.len as usize);
            out[off..off + t.bytes.len()].copy_from_slice(&t.bytes);
        }

        let crc = urs_core::blob::crc32(&out[CRC_START..]);
        out[12..16].copy_from_slice(&crc.to_le_bytes());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use half::f16;
    use urs_core::blob::{Blob, BlobError, Entry};

    /// A copy of `bytes` starting `shift` bytes past a 16-byte boundary (a `Vec<u8>` itself
    /// only guarantees alignment 1).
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

    type Sample = (Vec<u8>, Vec<i8>, Vec<u8>, Vec<f16>, Vec<i32>, Vec<f32>);

    fn sample() -> Sample {
        let i8s: Vec<i8> = (-128..=127).collect();
        let u8s: Vec<u8> = (0..=255).rev().collect();
        let f16s: Vec<f16> = [0.0f32, -0.0, 1.5, -65504.0, 1e-7, f32::INFINITY].iter().map(|&x| f16::from_f32(x)).collect();
        let i32s = vec![i32::MIN, -1, 0, 1, i32::MAX];
        let f32s = vec![0.1f32, -3.25, f32::MIN_POSITIVE, f32::MAX, 7.0];
        let mut w = BlobWriter::new(BlobPrecision::Fp16, &Config::DEFAULT);
        // Added out of name order on purpose: the writer sorts.
        w.add_f32("z.f32", &f32s).unwrap();
        w.add_i8("a.i8", &i8s).unwrap();
        w.add_u8("lut.sigmoid", &u8s).unwrap();
        w.add_f16("fnet.conv1.weight", &f16s).unwrap();
        w.add_i32("fnet.conv1.bias", &i32s).unwrap();
        w.add_i8("empty", &[]).unwrap();
        (w.finish(), i8s, u8s, f16s, i32s, f32s)
    }

    #[test]
    fn round_trip_every_dtype_and_config() {
        let (bytes, i8s, u8s, f16s, i32s, f32s) = sample();
        let buf = Placed::new(&bytes, 0);
        let blob = Blob::parse(buf.bytes()).unwrap();
        assert_eq!(blob.precision(), BlobPrecision::Fp16);
        assert_eq!(blob.config(), Config::DEFAULT);
        assert_eq!(blob.i8("a.i8").unwrap(), &i8s[..]);
        assert_eq!(blob.u8("lut.sigmoid").unwrap(), &u8s[..]);
        let got: Vec<u16> = blob.f16("fnet.conv1.weight").unwrap().iter().map(|v| v.to_bits()).collect();
        let want: Vec<u16> = f16s.iter().map(|v| v.to_bits()).collect();
        assert_eq!(got, want);
        assert_eq!(blob.i32("fnet.conv1.bias").unwrap(), &i32s[..]);
        let got: Vec<u32> = blob.f32("z.f32").unwrap().iter().map(|v| v.to_bits()).collect();
        let want: Vec<u32> = f32s.iter().map(|v| v.to_bits()).collect();
        assert_eq!(got, want);
        assert_eq!(blob.i8("empty").unwrap(), &[] as &[i8]);
        let names: Vec<&str> = blob.entries().map(|e: Entry| e.name).collect();
        assert_eq!(names, ["a.i8", "empty", "fnet.conv1.bias", "fnet.conv1.weight", "lut.sigmoid", "z.f32"]);
        for e in blob.entries() {
            assert_eq!(e.offset % 16, 0);
        }
        assert_eq!(bytes.len() % 16, 0);
    }

    #[test]
    fn int8_precision_and_no_tensors() {
        let bytes = BlobWriter::new(BlobPrecision::Int8, &Config::DEFAULT).finish();
        let blob = Blob::parse(&bytes).unwrap();
        assert_eq!(blob.precision(), BlobPrecision::Int8);
        assert_eq!(blob.config(), Config::DEFAULT);
        assert!(blob.is_empty());
        assert_eq!(blob.entries().count(), 0);
    }

    #[test]
    fn writer_refuses_bad_and_duplicate_names() {
        let mut w = BlobWriter::new(BlobPrecision::Int8, &Config::DEFAULT);
        w.add_i8("x", &[1]).unwrap();
        assert_eq!(w.add_u8("x", &[1]).unwrap_err(), BlobWriteError::Duplicate("x".into()));
        for bad in ["", "has space", "tab\t", "é", &"n".repeat(32)] {
            assert_eq!(w.add_i8(bad, &[1]).unwrap_err(), BlobWriteError::BadName(bad.into()));
        }
        w.add_i8(&"n".repeat(31), &[1]).unwrap();
        Blob::parse(&w.finish()).unwrap();
    }

    #[test]
    fn wrong_dtype_and_missing_name_the_tensor() {
        let (bytes, ..) = sample();
        let buf = Placed::new(&bytes, 0);
        let blob = Blob::parse(buf.bytes()).unwrap();
        let e = blob.i8("z.f32").unwrap_err();
        assert!(matches!(e, BlobError::WrongDtype { found: Dtype::F32, requested: Dtype::I8, .. }));
        assert!(e.to_string().contains("z.f32"), "{e}");
        let e = blob.f32("nope").unwrap_err();
        assert!(matches!(e, BlobError::Missing(_)));
        assert_eq!(e.to_string(), "blob has no tensor `nope`");
    }

    #[test]
    fn misaligned_buffer_refuses_multibyte_tensors_only() {
        let (bytes, i8s, ..) = sample();
        let shifted = Placed::new(&bytes, 1);
        let blob = Blob::parse(shifted.bytes()).unwrap();
        assert_eq!(blob.i8("a.i8").unwrap(), &i8s[..]);
        assert_eq!(blob.f16("fnet.conv1.weight").unwrap_err(), BlobError::Misaligned { required: 2 });
        assert_eq!(blob.i32("fnet.conv1.bias").unwrap_err(), BlobError::Misaligned { required: 4 });
        assert_eq!(blob.f32("z.f32").unwrap_err(), BlobError::Misaligned { required: 4 });
    }
}
