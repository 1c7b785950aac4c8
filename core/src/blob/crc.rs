//! IEEE CRC-32 (the zlib / PNG / Ethernet one, CRC-32/ISO-HDLC): reflected polynomial
//! `0xEDB8_8320`, initial value `0xFFFF_FFFF`, final XOR `0xFFFF_FFFF`. Check value:
//! `crc32(b"123456789") == 0xCBF4_3926`.
//!
//! The `crc` crate (no_std) computes it, table-driven, with tables built at compile time.
//! Bare-metal targets check a blob once at boot and are short of flash, so they use the
//! byte-wise 1 KiB table; hosted builds (host-sim, the fuzzer, which checksums every mutant
//! twice) use slicing-by-16 (16 KiB, several times faster). Both give the same value;
//! `core/tests/blob_format.rs` checks it bit for bit against a bitwise reference.

#[cfg(target_os = "none")]
type Lanes = crc::Table<1>;
#[cfg(not(target_os = "none"))]
type Lanes = crc::Table<16>;

const CRC: crc::Crc<u32, Lanes> = crc::Crc::<u32, Lanes>::new(&crc::CRC_32_ISO_HDLC);
static CRC_STATIC: crc::Crc<u32, Lanes> = CRC;

/// Incremental IEEE CRC-32.
#[derive(Clone)]
pub struct Crc32(crc::Digest<'static, u32, Lanes>);

impl Crc32 {
    pub const fn new() -> Crc32 {
        Crc32(CRC_STATIC.digest())
    }

    pub fn update(&mut self, data: &[u8]) {
        self.0.update(data);
    }

    pub const fn finish(self) -> u32 {
        self.0.finalize()
    }
}

impl core::fmt::Debug for Crc32 {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Crc32")
    }
}

impl Default for Crc32 {
    fn default() -> Self {
        Crc32::new()
    }
}

/// IEEE CRC-32 of `data`.
pub fn crc32(data: &[u8]) -> u32 {
    CRC_STATIC.checksum(data)
}
