//! Quantisation sites: every activation tensor of the int8 schedule that carries its own
//! per-tensor affine parameters, which conv reads and writes which site, and which LUTs
//! exist. The host quantiser (calibration) and the int8 executor both use this table, so
//! the firmware blob's entries are defined in one place.
//!
//! Blob entries of an int8 model (`docs/QUANTIZATION.md`):
//! - per conv layer `L`: `L.w` i8 OIHW (symmetric per output channel), `L.b` i32 (units of
//!   `s_in·s_w[o]`), `L.m` / `L.s` i32 per output channel (Q31 multiplier and shift of
//!   `s_in·s_w[o]/s_out`), `L.z` i32 `[input_zp, output_zp]`;
//! - per site `S`: `q.S` f32 `[scale, zero_point]`;
//! - per LUT `T`: `lut.T` i8[256]; the softmax table `exp.reg16` i32[256] (Q16).
//!
//! Concatenated tensors (CHW buffers placed side by side) share one site: every producer
//! writes its channels at that site's parameters.

use crate::config::{Config, Scale};
use crate::network::for_each_layer;

pub type SiteName = heapless::String<32>;

fn s(text: &str) -> SiteName {
    let mut n = SiteName::new();
    let _ = n.push_str(text);
    n
}

fn join(a: &str, b: &str) -> SiteName {
    let mut n = s(a);
    let _ = n.push_str(b);
    n
}

/// Parameters a site takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SiteKind {
    /// Calibrated min/max → affine int8.
    Calibrated,
    /// Fixed: the normalised input `(p − 128)/128`, scale 1/128, zero point 0.
    Input,
}

/// Fixed output parameters of the sigmoid LUTs: scale 1/256, zero point −128 (TFLite's).
pub const SIGMOID_SCALE: f32 = 1.0 / 256.0;
pub const SIGMOID_ZP: i32 = -128;
/// Fixed output parameters of the tanh LUTs: scale 1/128, zero point 0.
pub const TANH_SCALE: f32 = 1.0 / 128.0;
pub const TANH_ZP: i32 = 0;

/// Function of a LUT.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LutFn {
    Sigmoid,
    /// `σ(−x) = 1 − σ(x)`, for the GRU's `1 − z`.
    SigmoidNeg,
    Tanh,
}

const GRU: [&str; 3] = ["gru16", "gru8", "gru4"];

/// The GRU prefix of a scale.
pub const fn gru_prefix(s: Scale) -> &'static str {
    GRU[s.index()]
}

/// Input and output site of a conv layer of the table.
pub fn conv_sites(cfg: &Config, layer: &str) -> Option<(SiteName, SiteName)> {
    // Output: the layer's own site, except the motion encoder, which writes into hx, and
    // the pointwise half of a context / GRU block, which is the block's output.
    let out = if let Some(p) = layer.strip_suffix(".enc") {
        join(p, ".hx")
    } else if let (true, Some(base)) = (layer.starts_with("cnet") || layer.starts_with("gru"), layer.strip_suffix(".pw")) {
        s(base)
    } else {
        s(layer)
    };
    let input = match layer {
        "fnet.stem" => s("input"),
        "fnet.down4.dw" => s("fnet.stem"),
        "fnet.down4.pw" => s("fnet.down4.dw"),
        "fnet.res4.dw" => s("fnet.down4.pw"),
        "fnet.res4.pw" => s("fnet.res4.dw"),
        "fnet.head4" | "fnet.down8.dw" => s("fnet.res4.pw"),
        "fnet.down8.pw" => s("fnet.down8.dw"),
        "fnet.res8.dw" => s("fnet.down8.pw"),
        "fnet.res8.pw" => s("fnet.res8.dw"),
        "fnet.head8" | "fnet.down16.dw" => s("fnet.res8.pw"),
        "fnet.down16.pw" => s("fnet.down16.dw"),
        "fnet.res16.dw" => s("fnet.down16.pw"),
        "fnet.res16.pw" => s("fnet.res16.dw"),
        "fnet.head16" => s("fnet.res16.pw"),
        "reg16.conv0" => s("gru16.geo"),
        "reg16.conv1" => s("reg16.conv0"),
        "reg16.cls" => s("reg16.conv1"),
        "mono.conv0" => s("mono.in"),
        "mono.conv1" => s("mono.conv0"),
        "mono.conv2" => s("mono.conv1"),
        "mono.out" => s("mono.conv2"),
        "mutual.stereo0" | "mutual.mono0" => s("mutual.in"),
        "mutual.stereo1" => s("mutual.stereo0"),
        "mutual.mono1" => s("mutual.mono0"),
        "dem.conv0" => s("dem.in"),
        "dem.slant" => s("dem.conv0"),
        "ugrsm8.conv" => s("ugrsm8.in"),
        "ugrsm4.conv" => s("ugrsm4.in"),
        "ugrsm8.unc" | "ugrsm8.off" => s("ugrsm8.conv"),
        "ugrsm4.unc" | "ugrsm4.off" => s("ugrsm4.conv"),
        _ => return block_input(cfg, layer).map(|i| (i, out)),
    };
    Some((input, out))
}

/// Inputs of the context and GRU blocks (full, or `.dw` + `.pw`).
fn block_input(cfg: &Config, layer: &str) -> Option<SiteName> {
    if let Some(pw) = layer.strip_suffix(".pw") {
        return Some(join(pw, ".dw"));
    }
    let base = layer.strip_suffix(".dw").unwrap_or(layer);
    for sc in Scale::ALL {
        let f = sc.factor();
        let p = gru_prefix(sc);
        let cnet = match f {
            16 => "cnet16",
            8 => "cnet8",
            _ => "cnet4",
        };
        if base == cnet {
            let trunk = match f {
                16 => "fnet.res16.pw",
                8 => "fnet.res8.pw",
                _ => "fnet.res4.pw",
            };
            return Some(s(trunk));
        }
        if let Some(rest) = base.strip_prefix(p) {
            return match rest {
                ".enc" => Some(join(p, ".geo")),
                ".convz" | ".convr" | ".convq" | ".head1" => Some(join(p, ".hx")),
                ".head2" => Some(join(p, ".head1")),
                _ => None,
            };
        }
    }
    let _ = cfg;
    None
}

/// Calls `f` for every activation site of the int8 schedule.
pub fn for_each_site(cfg: &Config, mut f: impl FnMut(&str, SiteKind)) {
    f("input", SiteKind::Input);
    for_each_layer(cfg, |l| {
        if let Some((_, out)) = conv_sites(cfg, l.name) {
            if !l.name.ends_with(".enc") {
                f(&out, SiteKind::Calibrated);
            }
        }
    });
    for sc in Scale::ALL {
        let p = gru_prefix(sc);
        for suffix in [".geo", ".hx", ".zpre", ".rpre", ".qpre", ".upd_a", ".upd_b"] {
            f(&join(p, suffix), SiteKind::Calibrated);
        }
    }
    for name in ["ugrsm8.in", "ugrsm4.in", "mono.in", "mutual.in", "dem.in"] {
        f(name, SiteKind::Calibrated);
    }
}

/// Calls `f(lut, input_site, function)` for every LUT.
pub fn for_each_lut(mut f: impl FnMut(&str, &str, LutFn)) {
    for sc in Scale::ALL {
        let p = gru_prefix(sc);
        let cnet = ["cnet16", "cnet8", "cnet4"][sc.index()];
        f(&join("h0.", cnet), cnet, LutFn::Tanh);
        f(&join(p, ".z"), &join(p, ".zpre"), LutFn::Sigmoid);
        f(&join(p, ".zinv"), &join(p, ".zpre"), LutFn::SigmoidNeg);
        f(&join(p, ".r"), &join(p, ".rpre"), LutFn::Sigmoid);
        f(&join(p, ".q"), &join(p, ".qpre"), LutFn::Tanh);
    }
    for u in ["ugrsm8", "ugrsm4"] {
        f(&join(u, ".unc"), &join(u, ".unc"), LutFn::Sigmoid);
        f(&join(u, ".off"), &join(u, ".off"), LutFn::Tanh);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_conv_input_is_a_site_and_sites_are_unique() {
        for cfg in [Config::DEFAULT, {
            let mut c = Config::DEFAULT;
            c.stages[1].separable = true;
            c.stages[2].separable = false;
            c
        }] {
            let mut sites: heapless::Vec<SiteName, 256> = heapless::Vec::new();
            for_each_site(&cfg, |n, _| {
                assert!(!sites.iter().any(|s| s == n), "duplicate site {n}");
                let _ = sites.push(s(n));
            });
            for_each_layer(&cfg, |l| {
                let (i, o) = conv_sites(&cfg, l.name).unwrap_or_else(|| panic!("no sites for {}", l.name));
                assert!(sites.iter().any(|s| *s == i), "{}: input site {i} undefined", l.name);
                assert!(sites.iter().any(|s| *s == o), "{}: output site {o} undefined", l.name);
            });
            for_each_lut(|_, input, _| assert!(sites.iter().any(|s| s == input), "lut input {input}"));
        }
    }
}
