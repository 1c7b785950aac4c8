//! The digest the firmware prints and `scripts/cross-check.sh` compares with the host's:
//! IEEE CRC-32 of the disparity (I16F16 bits, little-endian, row-major) and of the
//! uncertainty bytes (host side: `host-sim/examples/firmware_digest.rs`).

use urs_core::blob::Crc32;
use urs_core::kernels::Disp;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Digest {
    pub disparity: u32,
    pub uncertainty: u32,
}

pub fn digest(disparity: &[Disp], uncertainty: &[u8]) -> Digest {
    let mut c = Crc32::new();
    for d in disparity {
        c.update(&d.to_bits().to_le_bytes());
    }
    Digest { disparity: c.finish(), uncertainty: urs_core::blob::crc32(uncertainty) }
}

impl core::fmt::Display for Digest {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "disp={:08x} unc={:08x}", self.disparity, self.uncertainty)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use std::vec::Vec;

    #[test]
    fn matches_crc_of_le_bytes() {
        let d = [Disp::from_num(1.5), Disp::from_num(-2), Disp::ZERO];
        let bytes: Vec<u8> = d.iter().flat_map(|v| v.to_bits().to_le_bytes()).collect();
        let g = digest(&d, b"123456789");
        assert_eq!(g.disparity, urs_core::blob::crc32(&bytes));
        assert_eq!(g.uncertainty, 0xCBF4_3926);
        assert_eq!(std::format!("{g}"), std::format!("disp={:08x} unc=cbf43926", g.disparity));
    }
}
