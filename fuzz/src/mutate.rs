//! A seeded, structure-aware mutator for firmware blobs (the format of `urs_core::blob`):
//! it knows where the header, config, directory and tensor data are, so a mutation lands in
//! one region on purpose, and it recomputes the CRC so the mutated blob reaches the
//! validators behind the checksum instead of stopping at it.

use urs_core::blob::crc32;

/// xorshift64*: small, seedable, the same sequence on every machine.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
    pub fn chance(&mut self, num: u64, den: u64) -> bool {
        self.next() % den < num
    }
}

fn rd_u32(b: &[u8], off: usize) -> Option<usize> {
    b.get(off..off + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
}

/// Byte ranges of a blob's regions (from its own header; clamped to its length).
pub fn regions(b: &[u8]) -> [(usize, usize); 4] {
    let len = b.len();
    let cl = |x: Option<usize>| x.unwrap_or(len).min(len);
    let config = cl(rd_u32(b, 16));
    let dir = cl(rd_u32(b, 24));
    let data = cl(rd_u32(b, 32));
    [(0, 64.min(len)), (config, (config + 100).min(len)), (dir, data.max(dir)), (data, len)]
}

/// Rewrites the CRC field over `[16, total_len)` (the checksum the parser verifies).
pub fn fix_crc(b: &mut [u8]) {
    if b.len() < 16 {
        return;
    }
    let total = rd_u32(b, 8).unwrap_or(0).clamp(16, b.len());
    let c = crc32(&b[16..total]);
    b[12..16].copy_from_slice(&c.to_le_bytes());
}

/// Interesting values for a field: boundaries, sign flips, huge, tiny, NaN / inf bit patterns.
const INTERESTING_U32: [u32; 12] =
    [0, 1, 15, 16, 17, 0x7F, 0x80, 0xFF, 0xFFFF, 0x7FFF_FFFF, 0x8000_0000, 0xFFFF_FFFF];
const INTERESTING_F32: [f32; 8] = [0.0, -0.0, 1e38, -1e38, f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 1e-45];

/// One mutation of `base` (with `other` as splice partner); the CRC is recomputed unless the
/// mutation is meant to test the checksum itself (1 in 16).
pub fn mutate(rng: &mut Rng, base: &[u8], other: &[u8]) -> Vec<u8> {
    let mut b = base.to_vec();
    let n_mut = 1 + rng.below(3);
    for _ in 0..n_mut {
        let reg = regions(&b);
        let (lo, hi) = reg[rng.below(4)];
        let pick = |rng: &mut Rng, lo: usize, hi: usize| if hi > lo { lo + rng.below(hi - lo) } else { lo };
        match rng.below(9) {
            // bit flip
            0 | 1 if !b.is_empty() => {
                let i = pick(rng, lo, hi).min(b.len() - 1);
                b[i] ^= 1 << rng.below(8);
            }
            // random byte
            2 if !b.is_empty() => {
                let i = pick(rng, lo, hi).min(b.len() - 1);
                b[i] = rng.next() as u8;
            }
            // interesting u32 at a 4-aligned offset of the region
            3 => {
                let i = pick(rng, lo, hi) & !3;
                if i + 4 <= b.len() {
                    b[i..i + 4].copy_from_slice(&INTERESTING_U32[rng.below(12)].to_le_bytes());
                }
            }
            // interesting f32 (weights, biases, multipliers, config floats)
            4 => {
                let i = pick(rng, lo, hi) & !3;
                if i + 4 <= b.len() {
                    b[i..i + 4].copy_from_slice(&INTERESTING_F32[rng.below(8)].to_bits().to_le_bytes());
                }
            }
            // interesting u16 (config fields are u16)
            5 => {
                let i = pick(rng, lo, hi) & !1;
                if i + 2 <= b.len() {
                    let v = [0u16, 1, 2, 3, 7, 8, 16, 160, 255, 256, 2048, 0xFFFF][rng.below(12)];
                    b[i..i + 2].copy_from_slice(&v.to_le_bytes());
                }
            }
            // truncate (total_len kept: the parser must notice)
            6 => {
                let keep = rng.below(b.len() + 1);
                b.truncate(keep);
            }
            // splice a run of the other blob in
            7 if !other.is_empty() && !b.is_empty() => {
                let len = 1 + rng.below(256);
                let src = rng.below(other.len());
                let dst = pick(rng, lo, hi).min(b.len() - 1);
                let len = len.min(other.len() - src).min(b.len() - dst);
                b[dst..dst + len].copy_from_slice(&other[src..src + len]);
            }
            // a run of one byte value over a tensor (saturating weights, zero scales)
            _ if !b.is_empty() => {
                let i = pick(rng, lo, hi).min(b.len() - 1);
                let len = (1 + rng.below(64)).min(b.len() - i);
                let v = [0u8, 0x7F, 0x80, 0xFF][rng.below(4)];
                b[i..i + len].fill(v);
            }
            _ => {}
        }
    }
    if !rng.chance(1, 16) {
        fix_crc(&mut b);
    }
    b
}
