//! IEEE CRC-32 (the zlib / PNG / Ethernet one, CRC-32/ISO-HDLC): reflected polynomial
//! `0xEDB8_8320`, initial value `0xFFFF_FFFF`, final XOR `0xFFFF_FFFF`. Check value:
//! `crc32(b"123456789") == 0xCBF4_3926`.
//!
//! The `crc` crate (no_std) computes it, table-driven; its 1 KiB table is built at compile
//! time, so it lives in flash. `core/tests/blob_format.rs` checks it bit for bit against a
//! bitwise reference.

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
static CRC_STATIC: crc::Crc<u32> = CRC;

/// Incremental IEEE CRC-32.
#[derive(Clone)]
pub struct Crc32(crc::Digest<'static, u32>);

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
