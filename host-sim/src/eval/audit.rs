//! Memory audits from the engine's own plan: arena, lower bound, weights, every buffer,
//! the budget tables of `memory-layout.md` and a picture of the arena over time.

use serde_json::json;
use urs_core::engine::plan::{buffer_name, plan, BufId, Plan, Precision, STEP_COUNT};
use urs_core::engine::sites::{for_each_lut, for_each_site};
use urs_core::network::{for_each_layer, ModuleCost};
use urs_core::{Config, FrameShape};

use crate::io::image::Image;

/// Bytes of tensor data in a firmware blob of this config (what goes to flash).
pub fn weights_bytes(cfg: &Config, p: Precision) -> usize {
    let mut n = 0;
    for_each_layer(cfg, |l| {
        n += match p {
            // w (i8) + b, m, s (i32 per channel) + z (2 × i32)
            Precision::Int8 => l.weight_len() + 12 * l.c_out + 8,
            // w (f16) + b (f32)
            Precision::Fp16 => 2 * l.weight_len() + 4 * l.c_out,
        };
    });
    if p == Precision::Int8 {
        for_each_site(cfg, |_, _| n += 8);
        for_each_lut(|_| n += 256);
        n += 1024; // softmax exp table
    }
    n
}

/// A buffer's name with its scale: `gru8.hx`, `ugrsm4.center`, `disparity16`, `input`.
pub fn buffer_label(id: BufId) -> String {
    match buffer_name(id) {
        (n, Some(s)) => {
            let f = s.factor();
            if let Some(rest) = n.strip_prefix("gru.") {
                format!("gru{f}.{rest}")
            } else if let Some(rest) = n.strip_prefix("ugrsm.") {
                format!("ugrsm{f}.{rest}")
            } else {
                format!("{n}{f}")
            }
        }
        (n, None) => n.to_string(),
    }
}

/// The plan for a frame as given (padded to multiples of 16 first).
pub fn frame_plan(cfg: &Config, width: usize, height: usize, p: Precision) -> Plan {
    let s = FrameShape::new(width, height);
    plan(cfg, s.padded_width, s.padded_height, p)
}

/// [`frame_plan`] with `band_rows` rows of the 1/4 map per band (`None`: the plan's choice).
pub fn frame_plan_banded(cfg: &Config, width: usize, height: usize, p: Precision, band_rows: Option<usize>) -> Plan {
    let s = FrameShape::new(width, height);
    let rows = band_rows.unwrap_or(urs_core::engine::default_band_rows(cfg, s.padded_width, s.padded_height));
    urs_core::engine::plan_banded(cfg, s.padded_width, s.padded_height, p, rows)
}

pub fn memory_json(cfg: &Config, width: usize, height: usize, p: Precision) -> serde_json::Value {
    memory_json_banded(cfg, width, height, p, None)
}

pub fn memory_json_banded(cfg: &Config, width: usize, height: usize, p: Precision, band_rows: Option<usize>) -> serde_json::Value {
    let pl = frame_plan_banded(cfg, width, height, p, band_rows);
    let mut buffers: Vec<_> = pl.entries().to_vec();
    buffers.sort_by_key(|e| (e.offset, e.first_step));
    json!({
        "width": width, "height": height, "precision": p.name(),
        "arena_bytes": pl.arena_bytes + urs_core::engine::plan::ALIGN - 1,
        "planned_bytes": pl.arena_bytes,
        "lower_bound_bytes": pl.lower_bound,
        "weights_bytes": weights_bytes(cfg, p),
        "buffers": buffers.iter().map(|e| json!({
            "name": buffer_label(e.id), "offset": e.offset, "bytes": e.bytes,
            "first_step": e.first_step, "last_step": e.last_step,
        })).collect::<Vec<_>>(),
    })
}

fn kib(b: usize) -> String {
    format!("{:.1}", b as f64 / 1024.0)
}

/// The budget table of `memory-layout.md`: arena and weights per frame size, Dmax, precision.
pub fn budget_table(cfg: &Config) -> String {
    let mut s = String::from("| frame | Dmax | precision | arena KiB | lower bound KiB | arena / bound | weights KiB |\n|---|---:|---|---:|---:|---:|---:|\n");
    for (w, h) in [(320, 240), (640, 480), (1242, 375)] {
        for dmax in [128u16, 192, 256] {
            let mut c = *cfg;
            c.dmax = dmax;
            for p in [Precision::Int8, Precision::Fp16] {
                let pl = frame_plan(&c, w, h, p);
                let arena = pl.arena_bytes + urs_core::engine::plan::ALIGN - 1;
                s.push_str(&format!(
                    "| {w}×{h} | {dmax} | {} | {} | {} | {:.3} | {} |\n",
                    p.name(),
                    kib(arena),
                    kib(pl.lower_bound),
                    arena as f64 / pl.lower_bound as f64,
                    kib(weights_bytes(&c, p))
                ));
            }
        }
    }
    s
}

/// The plan's buffers at one size, as a markdown table.
pub fn buffers_table(cfg: &Config, width: usize, height: usize, p: Precision) -> String {
    buffers_table_banded(cfg, width, height, p, None)
}

pub fn buffers_table_banded(cfg: &Config, width: usize, height: usize, p: Precision, band_rows: Option<usize>) -> String {
    let pl = frame_plan_banded(cfg, width, height, p, band_rows);
    let mut e: Vec<_> = pl.entries().to_vec();
    e.sort_by_key(|b| (b.offset, b.first_step));
    let mut s = String::from("| buffer | offset | bytes | steps |\n|---|---:|---:|---|\n");
    for b in &e {
        s.push_str(&format!("| {} | {} | {} | {}–{} |\n", buffer_label(b.id), b.offset, b.bytes, b.first_step, b.last_step));
    }
    s.push_str(&format!("| **arena (planned)** | | {} | |\n| **lower bound** | | {} | |\n", pl.arena_bytes, pl.lower_bound));
    s
}

/// Arena over time: x = schedule step, y = offset; one colour per buffer.
pub fn arena_picture(cfg: &Config, width: usize, height: usize, p: Precision) -> Image {
    let pl = frame_plan(cfg, width, height, p);
    let (cols, rows) = (STEP_COUNT as usize * 10, 600usize);
    let mut img = Image::new(cols, rows, 3);
    for v in img.data.iter_mut() {
        *v = 24;
    }
    let scale = rows as f64 / pl.arena_bytes.max(1) as f64;
    for (i, e) in pl.entries().iter().enumerate() {
        let hue = (i * 47 % 360) as f32;
        let rgb = hsv(hue, 0.65, 0.95);
        let y0 = (e.offset as f64 * scale) as usize;
        let y1 = (((e.offset + e.bytes) as f64 * scale) as usize).max(y0 + 1).min(rows);
        let x0 = e.first_step as usize * 10;
        let x1 = (e.last_step as usize + 1) * 10;
        for y in y0..y1 {
            for x in x0..x1.min(cols) {
                let edge = y == y0 || x == x0;
                let k = (y * cols + x) * 3;
                let c = if edge { [10, 10, 10] } else { rgb };
                img.data[k..k + 3].copy_from_slice(&c);
            }
        }
    }
    img
}

fn hsv(h: f32, s: f32, v: f32) -> [u8; 3] {
    let c = v * s;
    let hp = h / 60.0;
    let x = c * (1.0 - ((hp % 2.0) - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [((r + m) * 255.0) as u8, ((g + m) * 255.0) as u8, ((b + m) * 255.0) as u8]
}

/// Conv MACs per stage as the engine executes them (recomputed halos and rows included),
/// counted by the fp16 engine on one frame of a seeded model of `cfg` — the int8 engine runs
/// the same schedule, and MACs depend on neither weights nor pixels. `band_rows`: `None`
/// the plan's choice, `Some(usize::MAX)` the whole-frame schedule.
pub fn counted_conv_macs(cfg: &Config, width: usize, height: usize, band_rows: Option<usize>) -> Result<[u64; 11], crate::error::HostError> {
    use urs_core::engine::fp16::Fp16Engine;
    let shape = FrameShape::new(width, height);
    let (w, h) = (shape.padded_width, shape.padded_height);
    let model = crate::model::Model::seeded(*cfg, 1);
    let weights = crate::engine::host::HostFp16Weights::from_model(&model);
    let img = vec![128u8; w * h * cfg.c_in as usize];
    let rows = band_rows.unwrap_or(urs_core::engine::default_band_rows(cfg, w, h));
    let size = urs_core::engine::try_arena_size_banded(cfg, w, h, Precision::Fp16, rows)
        .map_err(|e| crate::error::HostError::Input(format!("counting MACs at {w}x{h}: {e}")))?;
    let mut arena = vec![0u8; size];
    let mut e = Fp16Engine::with_band_rows(&weights, *cfg, w, h, Some(rows), &mut arena).map_err(|e| crate::error::HostError::Input(format!("engine: {e}")))?;
    let (mut d, mut u) = (vec![urs_core::kernels::Disp::ZERO; w * h], vec![0u8; w * h]);
    e.run(&img, &img, &mut d, &mut u).map_err(|e| crate::error::HostError::Input(format!("engine: {e}")))?;
    Ok(e.conv_macs())
}

/// Conv MACs per stage of the layer table (each output computed once).
pub fn nominal_conv_macs(cfg: &Config, shape: &FrameShape) -> [u64; 11] {
    use urs_core::network::Module;
    let mut nominal = [0u64; 11];
    for_each_layer(cfg, |l| {
        if let Some(i) = Module::ALL.iter().position(|&m| m == l.module) {
            nominal[i] += l.macs(cfg, shape);
        }
    });
    nominal
}

/// Parameters and MACs per stage as executed by the engine's default (banded) schedule: the
/// model's costs ([`urs_core::network::module_costs`]: convs and the non-conv work) with the
/// layer table's conv MACs replaced by those the engine counts ([`counted_conv_macs`]), so
/// recomputation is counted in the stage that runs it.
pub fn executed_module_costs(cfg: &Config, width: usize, height: usize) -> Result<[ModuleCost; 11], crate::error::HostError> {
    let shape = FrameShape::new(width, height);
    let counted = counted_conv_macs(cfg, width, height, None)?;
    let nominal = nominal_conv_macs(cfg, &shape);
    let mut out = urs_core::network::module_costs(cfg, &shape);
    for (i, c) in out.iter_mut().enumerate() {
        c.macs = c.macs - nominal[i] + counted[i];
    }
    Ok(out)
}

/// Conv MACs per stage of the banded schedule (`band_rows`, `None`: the plan's choice) and of
/// the whole-frame one, counted by the engine ([`counted_conv_macs`]), and the network's
/// nominal MACs (the layer table: each output computed once).
pub fn halo_macs_table(cfg: &Config, width: usize, height: usize, band_rows: Option<usize>) -> Result<String, crate::error::HostError> {
    use urs_core::network::Module;
    let shape = FrameShape::new(width, height);
    let (w, h) = (shape.padded_width, shape.padded_height);
    let run = |rows: usize| counted_conv_macs(cfg, width, height, Some(rows));
    let rows = band_rows.unwrap_or(urs_core::engine::default_band_rows(cfg, w, h));
    let banded = run(rows)?;
    let whole = run(usize::MAX)?;
    let nominal = nominal_conv_macs(cfg, &shape);
    let mut s = format!("conv MACs at {w}x{h}, {rows} rows of the 1/4 map per band (fp16 engine, counted):\n| stage | nominal | whole-frame schedule | banded | banded / whole | banded / nominal |\n|---|---:|---:|---:|---:|---:|\n");
    let pct = |a: u64, b: u64| if b == 0 { 0.0 } else { 100.0 * (a as f64 / b as f64 - 1.0) };
    for (i, m) in Module::ALL.iter().enumerate() {
        s.push_str(&format!("| {} | {} | {} | {} | {:+.1} % | {:+.1} % |\n", m.name(), nominal[i], whole[i], banded[i], pct(banded[i], whole[i]), pct(banded[i], nominal[i])));
    }
    let (n, wh, b) = (nominal.iter().sum::<u64>(), whole.iter().sum::<u64>(), banded.iter().sum::<u64>());
    s.push_str(&format!("| **total** | {n} | {wh} | {b} | {:+.1} % | {:+.1} % |\n", pct(b, wh), pct(b, n)));
    Ok(s)
}
