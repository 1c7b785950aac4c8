//! The float reference's principal tensors at a frame size, with the pipeline step at which
//! each is created and last read. Sizes are f32 elements × 4 bytes, derived from the
//! `Config`; `memory-layout.md` carries the table for 320×240 and a test keeps it true.
//! (The reference also makes short-lived copies inside single ops; those are not listed.)

use serde_json::json;
use urs_core::{Config, FrameShape, Scale};

/// Pipeline steps, in execution order.
pub const STEPS: [&str; 13] = [
    "features L", "features R", "context", "volume16", "reg16", "gru16", "ugrsm8", "gru8", "ugrsm4", "gru4", "mono",
    "mutual", "dem",
];

#[derive(Clone, Debug, PartialEq)]
pub struct Buffer {
    pub name: String,
    /// `[C, (D,) H, W]`
    pub shape: Vec<usize>,
    pub bytes: usize,
    pub first_step: usize,
    pub last_step: usize,
}

fn buf(name: impl Into<String>, shape: &[usize], first: usize, last: usize) -> Buffer {
    Buffer { name: name.into(), shape: shape.to_vec(), bytes: shape.iter().product::<usize>() * 4, first_step: first, last_step: last }
}

pub fn plan(cfg: &Config, shape: &FrameShape) -> Vec<Buffer> {
    let c = cfg.c_in as usize;
    let (w, h) = shape.at(1);
    let (w2, h2) = shape.at(2);
    let st = |s: Scale| cfg.stage(s);
    let dims = |s: Scale| shape.at(s.factor());
    let mut v = vec![
        buf("input.left", &[c, h, w], 0, 0),
        buf("input.right", &[c, h, w], 1, 1),
        buf("stem", &[cfg.stem as usize, h2, w2], 0, 1),
    ];
    // Trunk and matching features; the left trunk lives until the context is built.
    let last_feat_l = [3usize, 10, 12];
    let last_feat_r = [3usize, 7, 11];
    for s in Scale::ALL {
        let (sw, sh) = dims(s);
        let f = s.factor();
        let i = s.index();
        v.push(buf(format!("trunk{f}.L"), &[st(s).trunk as usize, sh, sw], 0, 2));
        v.push(buf(format!("trunk{f}.R"), &[st(s).trunk as usize, sh, sw], 1, 1));
        v.push(buf(format!("feat{f}.L"), &[st(s).feat as usize, sh, sw], 0, last_feat_l[i]));
        v.push(buf(format!("feat{f}.R"), &[st(s).feat as usize, sh, sw], 1, last_feat_r[i]));
    }
    // Context: [h0 | cz | cr | cq] per scale, read by that scale's GRU.
    let gru_step = [5usize, 7, 9];
    for s in Scale::ALL {
        let (sw, sh) = dims(s);
        v.push(buf(format!("context{}", s.factor()), &[4 * st(s).hidden as usize, sh, sw], 2, gru_step[s.index()]));
    }
    let (w16, h16) = dims(Scale::S16);
    let d16 = cfg.d16();
    v.push(buf("volume16", &[st(Scale::S16).groups as usize, d16, h16, w16], 3, 5));
    v.push(buf("reg16.a", &[cfg.reg3d as usize, d16, h16, w16], 4, 4));
    v.push(buf("reg16.b", &[cfg.reg3d as usize, d16, h16, w16], 4, 4));
    v.push(buf("reg16.logits", &[1, d16, h16, w16], 4, 4));
    // Per-scale GRU state and temporaries.
    for s in Scale::ALL {
        let (sw, sh) = dims(s);
        let f = s.factor();
        let g = gru_step[s.index()];
        let stc = st(s);
        let (hd, m) = (stc.hidden as usize, stc.motion as usize);
        let start = if s == Scale::S16 { 4 } else { g - 1 };
        v.push(buf(format!("disparity{f}"), &[1, sh, sw], start, if s == Scale::S4 { 12 } else { g + 1 }));
        v.push(buf(format!("gru{f}.h"), &[hd, sh, sw], g, g));
        v.push(buf(format!("gru{f}.geometry"), &[cfg.geo_channels(s), sh, sw], g, g));
        v.push(buf(format!("gru{f}.hx"), &[hd + m + 1, sh, sw], g, g));
        v.push(buf(format!("gru{f}.z"), &[hd, sh, sw], g, g));
        v.push(buf(format!("gru{f}.r"), &[hd, sh, sw], g, g));
        v.push(buf(format!("gru{f}.q"), &[hd, sh, sw], g, g));
        v.push(buf(format!("gru{f}.head"), &[cfg.head as usize, sh, sw], g, g));
        if s != Scale::S16 {
            let u = g - 1;
            v.push(buf(format!("ugrsm{f}.hidden"), &[cfg.unc as usize, sh, sw], u, u));
            v.push(buf(format!("uncertainty{f}"), &[1, sh, sw], u, if s == Scale::S4 { 12 } else { u }));
            v.push(buf(format!("center{f}"), &[1, sh, sw], u, g));
            v.push(buf(format!("local_volume{f}"), &[stc.groups as usize, cfg.candidates(s), sh, sw], u, g));
        }
    }
    let (w4, h4) = dims(Scale::S4);
    let f4 = st(Scale::S4).feat as usize;
    v.push(buf("mono.input", &[cfg.mono_in(), h4, w4], 10, 10));
    v.push(buf("mono.hidden", &[cfg.mono[0].max(cfg.mono[1]) as usize, h4, w4], 10, 10));
    v.push(buf("mono.disparity", &[1, h4, w4], 10, 11));
    v.push(buf("mutual.input", &[2 * f4 + 2, h4, w4], 11, 11));
    v.push(buf("mutual.hidden", &[cfg.mutual as usize, h4, w4], 11, 11));
    v.push(buf("dem.hidden", &[cfg.dem as usize, h4, w4], 12, 12));
    v.push(buf("dem.slant", &[2, h4, w4], 12, 12));
    v.push(buf("output.disparity", &[1, h, w], 12, 12));
    v.push(buf("output.uncertainty", &[1, h, w], 12, 12));
    v
}

/// The largest total of buffers live at one step.
pub fn peak_bytes(b: &[Buffer]) -> usize {
    (0..STEPS.len())
        .map(|s| b.iter().filter(|x| x.first_step <= s && s <= x.last_step).map(|x| x.bytes).sum())
        .max()
        .unwrap_or(0)
}

pub fn to_json(b: &[Buffer]) -> serde_json::Value {
    json!({
        "peak_bytes": peak_bytes(b),
        "buffers": b.iter().map(|x| json!({
            "name": x.name, "shape": x.shape, "bytes": x.bytes,
            "first_step": x.first_step, "last_step": x.last_step,
        })).collect::<Vec<_>>(),
    })
}

/// The table as it appears in `memory-layout.md`.
pub fn markdown_table(b: &[Buffer]) -> String {
    let mut s = String::new();
    s.push_str("| buffer | shape | bytes | live (steps) |\n|---|---|---:|---|\n");
    for x in b {
        let shape: Vec<String> = x.shape.iter().map(|v| v.to_string()).collect();
        let live = if x.first_step == x.last_step {
            STEPS[x.first_step].to_string()
        } else {
            format!("{} → {}", STEPS[x.first_step], STEPS[x.last_step])
        };
        s.push_str(&format!("| {} | {} | {} | {} |\n", x.name, shape.join("×"), x.bytes, live));
    }
    let total: usize = b.iter().map(|x| x.bytes).sum();
    s.push_str(&format!("| **sum of all buffers** | | {total} | |\n"));
    s.push_str(&format!("| **peak live at one step** | | {} | |\n", peak_bytes(b)));
    s
}
