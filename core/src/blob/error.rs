//! Why a blob was refused, or why a tensor could not be handed out.

use crate::error::ConfigError;

/// Element type of a tensor, as coded in the directory's `dtype` byte.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum Dtype {
    I8 = 1,
    F16 = 2,
    I32 = 3,
    F32 = 4,
    U8 = 5,
}

impl Dtype {
    /// The `dtype` byte → `Dtype`; `None` for an unknown code.
    pub const fn from_code(code: u8) -> Option<Dtype> {
        match code {
            1 => Some(Dtype::I8),
            2 => Some(Dtype::F16),
            3 => Some(Dtype::I32),
            4 => Some(Dtype::F32),
            5 => Some(Dtype::U8),
            _ => None,
        }
    }
    pub const fn code(self) -> u8 {
        self as u8
    }
    /// Bytes per element.
    pub const fn size(self) -> usize {
        match self {
            Dtype::I8 | Dtype::U8 => 1,
            Dtype::F16 => 2,
            Dtype::I32 | Dtype::F32 => 4,
        }
    }
    pub const fn as_str(self) -> &'static str {
        match self {
            Dtype::I8 => "i8",
            Dtype::F16 => "f16",
            Dtype::I32 => "i32",
            Dtype::F32 => "f32",
            Dtype::U8 => "u8",
        }
    }
}

impl core::fmt::Display for Dtype {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A tensor name carried by an error (no heap: up to 31 bytes inline; a longer name,
/// which no blob can hold, is cut at a char boundary and shown with a trailing `…`).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct TensorName {
    bytes: [u8; 31],
    len: u8,
    truncated: bool,
}

impl TensorName {
    pub fn new(name: &str) -> TensorName {
        let mut len = name.len().min(31);
        while len > 0 && !name.is_char_boundary(len) {
            len -= 1;
        }
        let mut bytes = [0u8; 31];
        if let (Some(d), Some(s)) = (bytes.get_mut(..len), name.as_bytes().get(..len)) {
            d.copy_from_slice(s);
        }
        TensorName { bytes, len: len as u8, truncated: len < name.len() }
    }

    /// The (possibly truncated) name.
    pub fn as_str(&self) -> &str {
        let b = self.bytes.get(..self.len as usize).unwrap_or(&[]);
        core::str::from_utf8(b).unwrap_or("")
    }

    pub fn is_truncated(&self) -> bool {
        self.truncated
    }
}

impl core::fmt::Display for TensorName {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())?;
        if self.truncated {
            f.write_str("…")?;
        }
        Ok(())
    }
}

impl core::fmt::Debug for TensorName {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.as_str())?;
        if self.truncated {
            f.write_str("…")?;
        }
        Ok(())
    }
}

#[cfg(feature = "defmt")]
impl defmt::Format for TensorName {
    fn format(&self, f: defmt::Formatter) {
        defmt::write!(f, "{=str}{=str}", self.as_str(), if self.truncated { "…" } else { "" })
    }
}

/// Every way [`super::Blob::parse`] or a tensor accessor can fail. Nothing panics.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum BlobError {
    /// The blob format is little-endian and parsed in place; big-endian targets are refused.
    BigEndian,
    /// Fewer bytes than the header (or `total_len`) says there are.
    Truncated { needed: usize, actual: usize },
    /// The first four bytes are not `URSB`.
    BadMagic([u8; 4]),
    /// A format version this parser does not read.
    UnsupportedVersion { found: u16, supported: u16 },
    /// Precision byte other than 1 (int8) or 2 (fp16).
    Precision(u8),
    /// Flags byte other than 0 (no flags are defined in version 1).
    Flags(u8),
    /// `total_len` smaller than the header.
    TotalLen(u32),
    /// CRC-32 over bytes `[16, total_len)` differs from the stored one.
    Crc { stored: u32, computed: u32 },
    /// Header bytes 36..64 are not all zero.
    HeaderReserved,
    /// A section (`"config"`, `"directory"`, `"data"`) is misaligned, out of order or out of bounds.
    Section(&'static str),
    /// `config_len` differs from the encoding's fixed length.
    ConfigLen(u32),
    /// A config byte that no `Config` encodes (reserved byte set, bool not 0/1, float not finite).
    ConfigField(&'static str),
    /// The decoded config fails [`crate::Config::validate`].
    Config(ConfigError),
    /// Directory entry `index` has a malformed name (empty, no NUL, non-printable, junk after NUL).
    Name { index: u32 },
    /// Two directory entries share a name.
    DuplicateName(TensorName),
    /// Directory names are not in strictly ascending byte order at entry `index`.
    Unsorted { index: u32 },
    /// Directory entry `index` has an unknown dtype code.
    UnknownDtype { index: u32, code: u8 },
    /// Directory entry `index` has non-zero reserved bytes.
    EntryReserved { index: u32 },
    /// Directory entry `index`'s offset is not a multiple of 16.
    TensorAlign { index: u32, offset: u32 },
    /// Directory entry `index`'s bytes are not inside `[data_off, total_len)`.
    TensorBounds { index: u32 },
    /// Directory entry `index` starts before the previous tensor ends.
    TensorOverlap { index: u32 },
    /// No tensor of that name.
    Missing(TensorName),
    /// The tensor exists with another dtype.
    WrongDtype { name: TensorName, found: Dtype, requested: Dtype },
    /// A multi-byte tensor was requested but its address is not aligned to `required`
    /// bytes (the blob's first byte must be 16-byte aligned; see [`super::Aligned16`]).
    Misaligned { required: usize },
}

impl core::fmt::Display for BlobError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        use BlobError::*;
        match self {
            BigEndian => write!(f, "model blobs are little-endian; big-endian targets are not supported"),
            Truncated { needed, actual } => write!(f, "blob truncated: {actual} bytes, {needed} needed"),
            BadMagic(m) => write!(f, "not a URS blob (magic {m:02x?}, expected \"URSB\")"),
            UnsupportedVersion { found, supported } => {
                write!(f, "blob format version {found} is not supported (this firmware reads version {supported})")
            }
            Precision(p) => write!(f, "blob precision code {p} unknown (1 = int8, 2 = fp16)"),
            Flags(x) => write!(f, "blob flags {x:#04x} unknown (must be 0)"),
            TotalLen(n) => write!(f, "blob total_len {n} smaller than the 64-byte header"),
            Crc { stored, computed } => {
                write!(f, "blob CRC mismatch: stored {stored:#010x}, computed {computed:#010x}")
            }
            HeaderReserved => write!(f, "blob header reserved bytes 36..64 are not zero"),
            Section(s) => write!(f, "blob {s} section misaligned, out of order or out of bounds"),
            ConfigLen(n) => write!(f, "blob config section is {n} bytes, expected {}", super::CONFIG_LEN),
            ConfigField(s) => write!(f, "blob config field `{s}` holds an invalid encoding"),
            Config(e) => write!(f, "blob config invalid: {e}"),
            Name { index } => write!(f, "blob directory entry {index} has a malformed name"),
            DuplicateName(n) => write!(f, "blob has two tensors named `{n}`"),
            Unsorted { index } => write!(f, "blob directory names not strictly ascending at entry {index}"),
            UnknownDtype { index, code } => write!(f, "blob directory entry {index} has unknown dtype code {code}"),
            EntryReserved { index } => write!(f, "blob directory entry {index} has non-zero reserved bytes"),
            TensorAlign { index, offset } => {
                write!(f, "blob directory entry {index}: offset {offset} is not a multiple of 16")
            }
            TensorBounds { index } => write!(f, "blob directory entry {index}: tensor lies outside the data section"),
            TensorOverlap { index } => write!(f, "blob directory entry {index}: tensor overlaps the previous one"),
            Missing(n) => write!(f, "blob has no tensor `{n}`"),
            WrongDtype { name, found, requested } => {
                write!(f, "tensor `{name}` is {found}, requested as {requested}")
            }
            Misaligned { required } => {
                write!(f, "blob not aligned to {required} bytes in memory; place it with Aligned16 / include_blob!")
            }
        }
    }
}
