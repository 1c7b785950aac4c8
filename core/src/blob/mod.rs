//! The firmware model blob (spec §4): versioned header, [`Config`], tensor directory,
//! 16-byte aligned tensors, CRC-32. Parsed zero-copy from `&'static [u8]` (flash) by
//! [`Blob::parse`]; every field is validated before it is used, and nothing panics on any
//! input. The host writes blobs with `host_sim::blob_writer::BlobWriter`.
//!
//! # Byte layout, format version 1
//!
//! All integers little-endian; all offsets are from the first byte of the blob.
//!
//! ## Header (64 bytes, at offset 0)
//!
//! | offset | type | field | rule |
//! | --- | --- | --- | --- |
//! | 0 | `[u8; 4]` | magic | `b"URSB"` |
//! | 4 | u16 | version | `1` ([`VERSION`]); another value is [`BlobError::UnsupportedVersion`] |
//! | 6 | u8 | precision | 1 = int8, 2 = fp16 ([`BlobPrecision`]) |
//! | 7 | u8 | flags | `0` |
//! | 8 | u32 | total_len | bytes of the blob, `64 <= total_len <= input length`; bytes past it are ignored |
//! | 12 | u32 | crc32 | IEEE CRC-32 ([`crc32`]) of bytes `[16, total_len)` |
//! | 16 | u32 | config_off | multiple of 16, `>= 64` |
//! | 20 | u32 | config_len | `100` ([`CONFIG_LEN`]) |
//! | 24 | u32 | dir_off | multiple of 16, `>= config_off + config_len` |
//! | 28 | u32 | dir_count | number of directory entries |
//! | 32 | u32 | data_off | multiple of 16, `>= dir_off + 48·dir_count`, `<= total_len` |
//! | 36 | `[u8; 28]` | reserved | all zero |
//!
//! The CRC covers everything after the 16-byte group `magic … crc32` (so the section
//! table, reserved header bytes, config, directory, padding and data); the bytes it does
//! not cover are checked field by field. Verification order: length, magic, version,
//! precision, flags, `total_len`, CRC, then the fields below.
//!
//! ## Config section (`config_len` = 100 bytes at `config_off`)
//!
//! Every field of [`Config`]; `f32` as IEEE-754 bits (must be finite), `bool` as u8 0/1,
//! reserved bytes 0. The decoded config must pass [`Config::validate`].
//!
//! | offset | type | field |
//! | --- | --- | --- |
//! | 0 | u8 | `c_in` |
//! | 1 | u8 | `mutual_iters` |
//! | 2 | u16 | `dmax` |
//! | 4 | u16 | `stem` |
//! | 6 | u16 | `reg3d` |
//! | 8 | u16 | `head` |
//! | 10 | u16 | `unc` |
//! | 12 | 3 × u16 | `mono[0..3]` |
//! | 18 | u16 | `mutual` |
//! | 20 | u16 | `dem` |
//! | 22 | u16 | reserved (0) |
//! | 24 | f32 | `conf_threshold` |
//! | 28 + 24·i | 24 bytes | `stages[i]`, i = 0 (1/16), 1 (1/8), 2 (1/4), layout below |
//!
//! `StageConfig` (24 bytes):
//!
//! | offset | type | field |
//! | --- | --- | --- |
//! | 0 | u16 | `trunk` |
//! | 2 | u16 | `feat` |
//! | 4 | u16 | `groups` |
//! | 6 | u16 | `hidden` |
//! | 8 | u16 | `motion` |
//! | 10 | u8 | `motion_kernel` |
//! | 11 | u8 | `iters` |
//! | 12 | u8 | `separable` (0/1) |
//! | 13 | u8 | `lookup_radius` |
//! | 14 | u8 | `radius` |
//! | 15 | u8 | reserved (0) |
//! | 16 | f32 | `delta` |
//! | 20 | f32 | `offset_max` |
//!
//! ## Directory (`dir_count` × 48 bytes at `dir_off`)
//!
//! | offset | type | field | rule |
//! | --- | --- | --- | --- |
//! | 0 | `[u8; 32]` | name | 1–31 graphic ASCII bytes (`0x21..=0x7E`), then NUL to the end |
//! | 32 | u8 | dtype | 1 = i8, 2 = f16, 3 = i32, 4 = f32, 5 = u8 ([`Dtype`]) |
//! | 33 | `[u8; 3]` | reserved | 0 |
//! | 36 | u32 | offset | multiple of 16, `>= data_off` |
//! | 40 | u32 | len | number of **elements** (bytes = `len · size(dtype)`) |
//! | 44 | u32 | reserved | 0 |
//!
//! Entries are sorted by name, strictly ascending in byte order (which makes the names
//! unique and lets lookups binary-search), and their tensors lie in the same order without
//! overlap: entry `i` starts at or after the end of entry `i − 1`, and every tensor ends
//! at or before `total_len`.
//!
//! ## Data (`[data_off, total_len)`)
//!
//! Raw little-endian elements, each tensor at a 16-byte aligned offset; padding zero
//! (covered by the CRC, not otherwise checked).
//!
//! # Alignment
//!
//! Tensors are aligned *relative to the blob*; to hand out `&[f16]`, `&[i32]` or `&[f32]`
//! without copying, the blob's first byte must be aligned in memory too. The accessors check
//! the actual address and return [`BlobError::Misaligned`] otherwise (they never copy).
//! Embed a blob with [`include_blob!`](crate::include_blob) or place it in an [`Aligned16`].

mod config_codec;
mod crc;
mod error;

pub use config_codec::{decode_config, encode_config, CONFIG_LEN};
pub use crc::{crc32, Crc32};
pub use error::{BlobError, Dtype, TensorName};

use crate::config::Config;

/// `b"URSB"`.
pub const MAGIC: [u8; 4] = *b"URSB";
/// The format version this parser reads and the host writes.
pub const VERSION: u16 = 1;
/// Bytes of the header.
pub const HEADER_LEN: usize = 64;
/// First byte covered by the CRC.
pub const CRC_START: usize = 16;
/// Bytes of a directory entry.
pub const ENTRY_LEN: usize = 48;
/// Bytes of the name field of a directory entry (names are at most `NAME_LEN − 1` bytes).
pub const NAME_LEN: usize = 32;
/// Alignment of sections and tensors, relative to the blob start.
pub const ALIGN: usize = 16;

/// Numeric path the blob's tensors were prepared for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum BlobPrecision {
    Int8 = 1,
    Fp16 = 2,
}

impl BlobPrecision {
    pub const fn from_code(code: u8) -> Option<BlobPrecision> {
        match code {
            1 => Some(BlobPrecision::Int8),
            2 => Some(BlobPrecision::Fp16),
            _ => None,
        }
    }
    pub const fn code(self) -> u8 {
        self as u8
    }
}

/// Whether `name` can be stored in a directory entry: 1..=31 bytes, each graphic ASCII
/// (`0x21..=0x7E`).
pub fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.len() < NAME_LEN && name.bytes().all(|b| b.is_ascii_graphic())
}

/// A 16-byte aligned wrapper, for blobs in RAM or flash.
///
/// `Aligned16<[u8; N]>` coerces to `Aligned16<[u8]>`, whose `.0` is a 16-byte aligned
/// `[u8]`: `static B: &Aligned16<[u8]> = &Aligned16(*include_bytes!("m.ursb"));`.
#[repr(C, align(16))]
pub struct Aligned16<T: ?Sized>(pub T);

/// Embeds a file as a 16-byte aligned `&'static [u8]` (in flash on a microcontroller).
/// The path is resolved like `include_bytes!`'s, relative to the invoking file. With
/// `link_section = "…"` the bytes go to that output section (a model in external XIP
/// flash, say, while the internal flash keeps the code; the linker script places it).
///
/// ```ignore
/// static MODEL: &[u8] = urs_core::include_blob!("../models/urs-tiny.ursb");
/// static IN_QSPI: &[u8] = urs_core::include_blob!("../models/urs-tiny.ursb", link_section = ".urs_model");
/// let blob = urs_core::blob::Blob::parse(MODEL)?;
/// ```
#[macro_export]
macro_rules! include_blob {
    ($path:expr) => {{
        static ALIGNED: &$crate::blob::Aligned16<[u8]> = &$crate::blob::Aligned16(*include_bytes!($path));
        &ALIGNED.0
    }};
    ($path:expr, link_section = $section:literal) => {{
        // The bytes themselves in the section (not a reference to a promoted constant).
        #[unsafe(link_section = $section)]
        static ALIGNED: $crate::blob::Aligned16<[u8; include_bytes!($path).len()]> = $crate::blob::Aligned16(*include_bytes!($path));
        &ALIGNED.0 as &[u8]
    }};
}

/// One directory entry, as validated by [`Blob::parse`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Entry<'a> {
    pub name: &'a str,
    pub dtype: Dtype,
    /// Number of elements.
    pub len: usize,
    /// Byte offset from the blob start (a multiple of 16).
    pub offset: usize,
}

/// A parsed, fully validated blob borrowing its bytes.
#[derive(Clone, Copy, Debug)]
pub struct Blob<'a> {
    /// Exactly `total_len` bytes.
    bytes: &'a [u8],
    precision: BlobPrecision,
    config: Config,
    dir_off: usize,
    dir_count: usize,
}

fn rd_u16(b: &[u8], off: usize) -> u16 {
    match b.get(off..).and_then(|s| s.first_chunk::<2>()) {
        Some(c) => u16::from_le_bytes(*c),
        None => 0,
    }
}

fn rd_u32(b: &[u8], off: usize) -> u32 {
    match b.get(off..).and_then(|s| s.first_chunk::<4>()) {
        Some(c) => u32::from_le_bytes(*c),
        None => 0,
    }
}

/// `a` as usize, or the section error (only fails where usize is narrower than u32).
fn us(a: u64, what: &'static str) -> Result<usize, BlobError> {
    usize::try_from(a).map_err(|_| BlobError::Section(what))
}

/// The name bytes (before the first NUL) of a well-formed 32-byte name field.
fn name_bytes(field: &[u8; NAME_LEN]) -> Option<&[u8]> {
    let n = field.iter().position(|&b| b == 0)?;
    let (name, pad) = field.split_at(n);
    if name.is_empty() || !name.iter().all(|b| b.is_ascii_graphic()) || !pad.iter().all(|&b| b == 0) {
        return None;
    }
    Some(name)
}

/// A decoded directory entry (fields not yet checked against the layout).
struct RawEntry<'a> {
    name: &'a [u8; NAME_LEN],
    dtype: u8,
    reserved_ok: bool,
    offset: u32,
    len: u32,
}

fn raw_entry(e: &[u8; ENTRY_LEN]) -> RawEntry<'_> {
    let (name, rest) = e.split_first_chunk::<NAME_LEN>().unwrap_or((&[0; NAME_LEN], &[]));
    RawEntry {
        name,
        dtype: rest.first().copied().unwrap_or(0),
        reserved_ok: rest.get(1..4) == Some(&[0, 0, 0]) && rd_u32(rest, 12) == 0,
        offset: rd_u32(rest, 4),
        len: rd_u32(rest, 8),
    }
}

impl<'a> Blob<'a> {
    /// Validates `bytes` completely (see the module docs for every rule) and borrows it.
    pub fn parse(bytes: &'a [u8]) -> Result<Blob<'a>, BlobError> {
        if cfg!(target_endian = "big") {
            return Err(BlobError::BigEndian);
        }
        let Some(h) = bytes.first_chunk::<HEADER_LEN>() else {
            return Err(BlobError::Truncated { needed: HEADER_LEN, actual: bytes.len() });
        };
        let magic = [h[0], h[1], h[2], h[3]];
        if magic != MAGIC {
            return Err(BlobError::BadMagic(magic));
        }
        let version = rd_u16(h, 4);
        if version != VERSION {
            return Err(BlobError::UnsupportedVersion { found: version, supported: VERSION });
        }
        let precision = BlobPrecision::from_code(h[6]).ok_or(BlobError::Precision(h[6]))?;
        if h[7] != 0 {
            return Err(BlobError::Flags(h[7]));
        }
        let total_len = rd_u32(h, 8);
        if (total_len as u64) < HEADER_LEN as u64 {
            return Err(BlobError::TotalLen(total_len));
        }
        let total = us(total_len as u64, "data")?;
        let Some(bytes) = bytes.get(..total) else {
            return Err(BlobError::Truncated { needed: total, actual: bytes.len() });
        };
        let stored = rd_u32(h, 12);
        let computed = crc32(bytes.get(CRC_START..).unwrap_or(&[]));
        if stored != computed {
            return Err(BlobError::Crc { stored, computed });
        }
        if !h[36..].iter().all(|&b| b == 0) {
            return Err(BlobError::HeaderReserved);
        }

        // Sections: header < config < directory < data <= total_len, all 16-aligned.
        let config_off = rd_u32(h, 16) as u64;
        let config_len = rd_u32(h, 20);
        let dir_off = rd_u32(h, 24) as u64;
        let dir_count = rd_u32(h, 28) as u64;
        let data_off = rd_u32(h, 32) as u64;
        let total64 = total_len as u64;
        let align = ALIGN as u64;
        if config_len as usize != CONFIG_LEN {
            return Err(BlobError::ConfigLen(config_len));
        }
        let config_end = config_off + config_len as u64;
        if !config_off.is_multiple_of(align) || config_off < HEADER_LEN as u64 || config_end > total64 {
            return Err(BlobError::Section("config"));
        }
        // u32 · 48 + u32 cannot overflow u64.
        let dir_end = dir_off + dir_count * ENTRY_LEN as u64;
        if !dir_off.is_multiple_of(align) || dir_off < config_end || dir_end > total64 {
            return Err(BlobError::Section("directory"));
        }
        if !data_off.is_multiple_of(align) || data_off < dir_end || data_off > total64 {
            return Err(BlobError::Section("data"));
        }

        let config_bytes = bytes
            .get(us(config_off, "config")?..us(config_end, "config")?)
            .ok_or(BlobError::Section("config"))?;
        let config = decode_config(config_bytes)?;

        let blob = Blob {
            bytes,
            precision,
            config,
            dir_off: us(dir_off, "directory")?,
            dir_count: us(dir_count, "directory")?,
        };
        blob.check_directory(data_off)?;
        Ok(blob)
    }

    fn raw(&self, i: usize) -> Option<&'a [u8; ENTRY_LEN]> {
        let start = i.checked_mul(ENTRY_LEN)?.checked_add(self.dir_off)?;
        self.bytes.get(start..)?.first_chunk::<ENTRY_LEN>()
    }

    fn check_directory(&self, data_off: u64) -> Result<(), BlobError> {
        let total = self.bytes.len() as u64;
        let mut prev_name: Option<&[u8]> = None;
        let mut prev_end = data_off;
        for i in 0..self.dir_count {
            let index = i as u32;
            let e = raw_entry(self.raw(i).ok_or(BlobError::Section("directory"))?);
            let name = name_bytes(e.name).ok_or(BlobError::Name { index })?;
            if let Some(p) = prev_name {
                if name == p {
                    let s = core::str::from_utf8(name).unwrap_or("");
                    return Err(BlobError::DuplicateName(TensorName::new(s)));
                }
                if name < p {
                    return Err(BlobError::Unsorted { index });
                }
            }
            prev_name = Some(name);
            let dtype = Dtype::from_code(e.dtype).ok_or(BlobError::UnknownDtype { index, code: e.dtype })?;
            if !e.reserved_ok {
                return Err(BlobError::EntryReserved { index });
            }
            if !(e.offset as usize).is_multiple_of(ALIGN) {
                return Err(BlobError::TensorAlign { index, offset: e.offset });
            }
            let start = e.offset as u64;
            let end = start + e.len as u64 * dtype.size() as u64;
            if start < data_off || end > total {
                return Err(BlobError::TensorBounds { index });
            }
            if start < prev_end {
                return Err(BlobError::TensorOverlap { index });
            }
            // Every byte range must be addressable (only matters where usize < 64 bits).
            us(end, "data").map_err(|_| BlobError::TensorBounds { index })?;
            prev_end = end;
        }
        Ok(())
    }

    /// The `i`-th entry; `None` past the end (entries were validated by `parse`).
    fn entry_at(&self, i: usize) -> Option<Entry<'a>> {
        let e = raw_entry(self.raw(i)?);
        let name = core::str::from_utf8(name_bytes(e.name)?).ok()?;
        Some(Entry {
            name,
            dtype: Dtype::from_code(e.dtype)?,
            len: e.len as usize,
            offset: e.offset as usize,
        })
    }

    pub fn precision(&self) -> BlobPrecision {
        self.precision
    }

    /// The validated config.
    pub fn config(&self) -> Config {
        self.config
    }

    /// The blob's bytes (`total_len` of them).
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Number of tensors.
    pub fn len(&self) -> usize {
        self.dir_count
    }

    pub fn is_empty(&self) -> bool {
        self.dir_count == 0
    }

    /// All entries in directory (= name) order.
    pub fn entries(&self) -> impl Iterator<Item = Entry<'a>> + 'a {
        let this = *self;
        (0..self.dir_count).filter_map(move |i| this.entry_at(i))
    }

    /// The entry named `name` (binary search: names are sorted).
    pub fn entry(&self, name: &str) -> Result<Entry<'a>, BlobError> {
        let key = name.as_bytes();
        let (mut lo, mut hi) = (0usize, self.dir_count);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            let e = self.entry_at(mid).ok_or(BlobError::Missing(TensorName::new(name)))?;
            match e.name.as_bytes().cmp(key) {
                core::cmp::Ordering::Equal => return Ok(e),
                core::cmp::Ordering::Less => lo = mid + 1,
                core::cmp::Ordering::Greater => hi = mid,
            }
        }
        Err(BlobError::Missing(TensorName::new(name)))
    }

    /// The bytes of tensor `name`, which must have dtype `want`.
    fn tensor_bytes(&self, name: &str, want: Dtype) -> Result<&'a [u8], BlobError> {
        let e = self.entry(name)?;
        if e.dtype != want {
            return Err(BlobError::WrongDtype { name: TensorName::new(name), found: e.dtype, requested: want });
        }
        let n = e.len.checked_mul(want.size()).ok_or(BlobError::Missing(TensorName::new(name)))?;
        e.offset
            .checked_add(n)
            .and_then(|end| self.bytes.get(e.offset..end))
            .ok_or(BlobError::Missing(TensorName::new(name)))
    }

    /// Reinterprets validated tensor bytes as `[T]`, refusing (never copying) a misaligned address.
    fn cast<T: bytemuck::Pod>(&self, name: &str, b: &'a [u8]) -> Result<&'a [T], BlobError> {
        let required = core::mem::align_of::<T>();
        if !(b.as_ptr() as usize).is_multiple_of(required) {
            return Err(BlobError::Misaligned { required });
        }
        bytemuck::try_cast_slice(b).map_err(|_| BlobError::Missing(TensorName::new(name)))
    }

    pub fn i8(&self, name: &str) -> Result<&'a [i8], BlobError> {
        let b = self.tensor_bytes(name, Dtype::I8)?;
        self.cast(name, b)
    }

    pub fn u8(&self, name: &str) -> Result<&'a [u8], BlobError> {
        self.tensor_bytes(name, Dtype::U8)
    }

    pub fn f16(&self, name: &str) -> Result<&'a [half::f16], BlobError> {
        let b = self.tensor_bytes(name, Dtype::F16)?;
        self.cast(name, b)
    }

    pub fn i32(&self, name: &str) -> Result<&'a [i32], BlobError> {
        let b = self.tensor_bytes(name, Dtype::I32)?;
        self.cast(name, b)
    }

    pub fn f32(&self, name: &str) -> Result<&'a [f32], BlobError> {
        let b = self.tensor_bytes(name, Dtype::F32)?;
        self.cast(name, b)
    }
}
