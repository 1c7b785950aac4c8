//! The one precision enum of host-sim: the numeric path a frame runs on, and the kind of
//! blob `quantize` writes. The core has its own two-valued `urs_core::engine::Precision`
//! (arena planning) and `urs_core::blob::BlobPrecision` (the blob header code); those are
//! the core's API and are reached only through [`Precision::engine`] / [`Precision::blob`].

use urs_core::blob::BlobPrecision;

use crate::error::HostError;

/// Numeric path a frame runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// The float reference (host-sim).
    F32,
    /// The core engine, f16 storage.
    Fp16,
    /// The core engine, int8.
    Int8,
}

impl Precision {
    pub const ALL: [Precision; 3] = [Precision::F32, Precision::Fp16, Precision::Int8];

    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::Fp16 => "fp16",
            Precision::Int8 => "int8",
        }
    }

    pub fn parse(s: &str) -> Result<Precision, HostError> {
        match s {
            "f32" => Ok(Precision::F32),
            "fp16" => Ok(Precision::Fp16),
            "int8" => Ok(Precision::Int8),
            _ => Err(HostError::Input(format!("unknown precision `{s}` (expected f32, fp16 or int8)"))),
        }
    }

    /// A precision a firmware blob can have (`quantize --precision`): int8 or fp16.
    pub fn parse_blob(s: &str) -> Result<Precision, HostError> {
        match Precision::parse(s) {
            Ok(p) if p.blob().is_some() => Ok(p),
            _ => Err(HostError::Input(format!("unknown blob precision `{s}` (expected int8 or fp16)"))),
        }
    }

    /// The core engine's precision (arena planning); `None` for the f32 reference.
    pub fn engine(self) -> Option<urs_core::engine::Precision> {
        match self {
            Precision::F32 => None,
            Precision::Fp16 => Some(urs_core::engine::Precision::Fp16),
            Precision::Int8 => Some(urs_core::engine::Precision::Int8),
        }
    }

    /// The blob header's precision; `None` for f32 (no blob form).
    pub fn blob(self) -> Option<BlobPrecision> {
        match self {
            Precision::F32 => None,
            Precision::Fp16 => Some(BlobPrecision::Fp16),
            Precision::Int8 => Some(BlobPrecision::Int8),
        }
    }

    pub fn from_blob(p: BlobPrecision) -> Precision {
        match p {
            BlobPrecision::Int8 => Precision::Int8,
            BlobPrecision::Fp16 => Precision::Fp16,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_map_to_the_core() {
        for p in Precision::ALL {
            assert_eq!(Precision::parse(p.name()).unwrap(), p);
            assert_eq!(p.engine().map(|e| e.name()), p.blob().map(|_| p.name()));
            if let Some(b) = p.blob() {
                assert_eq!(Precision::from_blob(b), p);
            }
        }
        assert!(Precision::parse("f16").is_err());
        assert!(Precision::parse_blob("f32").is_err());
        assert_eq!(Precision::parse_blob("int8").unwrap(), Precision::Int8);
    }
}
