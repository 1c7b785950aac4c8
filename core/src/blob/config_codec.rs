//! The fixed binary encoding of [`Config`] in the blob's config section (layout table in
//! the [`crate::blob`] docs). Encoding is total; decoding validates every byte (reserved
//! bytes zero, bools 0/1, floats finite) and then runs [`Config::validate`].

use super::error::BlobError;
use crate::config::{Config, StageConfig};

/// Bytes of the encoded `Config`.
pub const CONFIG_LEN: usize = 100;
/// Offset of `stages[0]` inside the config section.
const STAGES_OFF: usize = 28;
/// Bytes of one encoded `StageConfig`.
const STAGE_LEN: usize = 24;

const DELTA_NAMES: [&str; 3] = ["stages[0].delta", "stages[1].delta", "stages[2].delta"];
const OFFSET_NAMES: [&str; 3] = ["stages[0].offset_max", "stages[1].offset_max", "stages[2].offset_max"];
const SEPARABLE_NAMES: [&str; 3] = ["stages[0].separable", "stages[1].separable", "stages[2].separable"];
const STAGE_RESERVED_NAMES: [&str; 3] = ["stages[0] reserved byte", "stages[1] reserved byte", "stages[2] reserved byte"];

fn put_u16(b: &mut [u8; CONFIG_LEN], off: usize, v: u16) {
    if let Some(d) = b.get_mut(off..off + 2) {
        d.copy_from_slice(&v.to_le_bytes());
    }
}

fn put_f32(b: &mut [u8; CONFIG_LEN], off: usize, v: f32) {
    if let Some(d) = b.get_mut(off..off + 4) {
        d.copy_from_slice(&v.to_bits().to_le_bytes());
    }
}

fn put_u8(b: &mut [u8; CONFIG_LEN], off: usize, v: u8) {
    if let Some(d) = b.get_mut(off) {
        *d = v;
    }
}

fn get_u8(b: &[u8; CONFIG_LEN], off: usize) -> u8 {
    b.get(off).copied().unwrap_or(0)
}

fn get_u16(b: &[u8; CONFIG_LEN], off: usize) -> u16 {
    match b.get(off..off + 2) {
        Some(&[x0, x1]) => u16::from_le_bytes([x0, x1]),
        _ => 0,
    }
}

fn get_f32(b: &[u8; CONFIG_LEN], off: usize) -> f32 {
    match b.get(off..off + 4) {
        Some(&[x0, x1, x2, x3]) => f32::from_bits(u32::from_le_bytes([x0, x1, x2, x3])),
        _ => 0.0,
    }
}

/// Encodes `cfg` (whether or not it is valid: the parser is the one that refuses).
pub fn encode_config(cfg: &Config) -> [u8; CONFIG_LEN] {
    let mut b = [0u8; CONFIG_LEN];
    put_u8(&mut b, 0, cfg.c_in);
    put_u8(&mut b, 1, cfg.mutual_iters);
    put_u16(&mut b, 2, cfg.dmax);
    put_u16(&mut b, 4, cfg.stem);
    put_u16(&mut b, 6, cfg.reg3d);
    put_u16(&mut b, 8, cfg.head);
    put_u16(&mut b, 10, cfg.unc);
    put_u16(&mut b, 12, cfg.mono[0]);
    put_u16(&mut b, 14, cfg.mono[1]);
    put_u16(&mut b, 16, cfg.mono[2]);
    put_u16(&mut b, 18, cfg.mutual);
    put_u16(&mut b, 20, cfg.dem);
    // 22..24 reserved (0)
    put_f32(&mut b, 24, cfg.conf_threshold);
    for (i, st) in cfg.stages.iter().enumerate() {
        let o = STAGES_OFF + i * STAGE_LEN;
        put_u16(&mut b, o, st.trunk);
        put_u16(&mut b, o + 2, st.feat);
        put_u16(&mut b, o + 4, st.groups);
        put_u16(&mut b, o + 6, st.hidden);
        put_u16(&mut b, o + 8, st.motion);
        put_u8(&mut b, o + 10, st.motion_kernel);
        put_u8(&mut b, o + 11, st.iters);
        put_u8(&mut b, o + 12, st.separable as u8);
        put_u8(&mut b, o + 13, st.lookup_radius);
        put_u8(&mut b, o + 14, st.radius);
        // o + 15 reserved (0)
        put_f32(&mut b, o + 16, st.delta);
        put_f32(&mut b, o + 20, st.offset_max);
    }
    b
}

fn finite(v: f32, field: &'static str) -> Result<f32, BlobError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(BlobError::ConfigField(field))
    }
}

/// Decodes and validates a config section. `bytes` must be exactly [`CONFIG_LEN`] long.
pub fn decode_config(bytes: &[u8]) -> Result<Config, BlobError> {
    let b: &[u8; CONFIG_LEN] = bytes
        .try_into()
        .map_err(|_| BlobError::ConfigLen(bytes.len() as u32))?;
    if get_u16(b, 22) != 0 {
        return Err(BlobError::ConfigField("reserved bytes 22..24"));
    }
    let mut stages = [StageConfig {
        trunk: 0,
        feat: 0,
        groups: 0,
        hidden: 0,
        motion: 0,
        motion_kernel: 0,
        iters: 0,
        separable: false,
        lookup_radius: 0,
        radius: 0,
        delta: 0.0,
        offset_max: 0.0,
    }; 3];
    for (i, st) in stages.iter_mut().enumerate() {
        let o = STAGES_OFF + i * STAGE_LEN;
        let separable = match get_u8(b, o + 12) {
            0 => false,
            1 => true,
            _ => return Err(BlobError::ConfigField(SEPARABLE_NAMES[i % 3])),
        };
        if get_u8(b, o + 15) != 0 {
            return Err(BlobError::ConfigField(STAGE_RESERVED_NAMES[i % 3]));
        }
        *st = StageConfig {
            trunk: get_u16(b, o),
            feat: get_u16(b, o + 2),
            groups: get_u16(b, o + 4),
            hidden: get_u16(b, o + 6),
            motion: get_u16(b, o + 8),
            motion_kernel: get_u8(b, o + 10),
            iters: get_u8(b, o + 11),
            separable,
            lookup_radius: get_u8(b, o + 13),
            radius: get_u8(b, o + 14),
            delta: finite(get_f32(b, o + 16), DELTA_NAMES[i % 3])?,
            offset_max: finite(get_f32(b, o + 20), OFFSET_NAMES[i % 3])?,
        };
    }
    let cfg = Config {
        c_in: get_u8(b, 0),
        dmax: get_u16(b, 2),
        stem: get_u16(b, 4),
        stages,
        reg3d: get_u16(b, 6),
        head: get_u16(b, 8),
        unc: get_u16(b, 10),
        mono: [get_u16(b, 12), get_u16(b, 14), get_u16(b, 16)],
        mutual: get_u16(b, 18),
        mutual_iters: get_u8(b, 1),
        conf_threshold: finite(get_f32(b, 24), "conf_threshold")?,
        dem: get_u16(b, 20),
    };
    cfg.validate().map_err(BlobError::Config)?;
    Ok(cfg)
}
