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
//! - per LUT `T`: `lut.T` `i8[256]`; the softmax table `exp.reg16` `i32[256]` (Q16).
//!
//! Concatenated tensors (CHW buffers placed side by side) share one site: every producer
//! writes its channels at that site's parameters.

use crate::config::{Config, Scale};
use crate::network::{for_each_layer, LayerId};

/// A site's name as an owned string (host tools and the string-keyed helpers).
pub type SiteName = heapless::String<32>;

fn s(text: &str) -> SiteName {
    let mut n = SiteName::new();
    let _ = n.push_str(text);
    n
}

/// The site table. Sites named like a layer (the layer's own output site) are listed by the
/// layer's id and take its name from the layer table; the others have a name here.
macro_rules! site_table {
    (layers { $($l:ident,)* } others { $($o:ident = $name:literal,)* }) => {
        /// A quantisation site of the int8 schedule; displays as its name (`gru8.zpre`), the
        /// `S` of its blob entry `q.S`.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        #[repr(u8)]
        pub enum SiteId {
            $($l,)*
            $($o,)*
        }

        impl SiteId {
            /// Every site of the table (of all configs together).
            pub const ALL: [SiteId; SiteId::COUNT] = [$(SiteId::$l,)* $(SiteId::$o,)*];
            pub const COUNT: usize = [$(SiteId::$l,)* $(SiteId::$o,)*].len();

            pub const fn name(self) -> &'static str {
                match self {
                    $(SiteId::$l => LayerId::$l.name(),)*
                    $(SiteId::$o => $name,)*
                }
            }

            /// The site named like layer `l` (`None` for the layers that write another site:
            /// the motion encoders and the pointwise halves of the context and GRU blocks).
            pub const fn of_layer(l: LayerId) -> Option<SiteId> {
                match l {
                    $(LayerId::$l => Some(SiteId::$l),)*
                    _ => None,
                }
            }
        }
    };
}

site_table! {
    layers {
        FnetStem, FnetDown4Dw, FnetDown4Pw, FnetRes4Dw, FnetRes4Pw, FnetDown8Dw, FnetDown8Pw, FnetRes8Dw, FnetRes8Pw,
        FnetDown16Dw, FnetDown16Pw, FnetRes16Dw, FnetRes16Pw, FnetHead4, FnetHead8, FnetHead16,
        Cnet16, Cnet16Dw, Cnet8, Cnet8Dw, Cnet4, Cnet4Dw,
        Reg16Conv0, Reg16Conv1, Reg16Cls,
        Gru16Convz, Gru16ConvzDw, Gru16Convr, Gru16ConvrDw, Gru16Convq, Gru16ConvqDw, Gru16Head1, Gru16Head1Dw, Gru16Head2,
        Ugrsm8Conv, Ugrsm8Unc, Ugrsm8Off,
        Gru8Convz, Gru8ConvzDw, Gru8Convr, Gru8ConvrDw, Gru8Convq, Gru8ConvqDw, Gru8Head1, Gru8Head1Dw, Gru8Head2,
        Ugrsm4Conv, Ugrsm4Unc, Ugrsm4Off,
        Gru4Convz, Gru4ConvzDw, Gru4Convr, Gru4ConvrDw, Gru4Convq, Gru4ConvqDw, Gru4Head1, Gru4Head1Dw, Gru4Head2,
        MonoConv0, MonoConv1, MonoConv2, MonoOut, MutualStereo0, MutualStereo1, MutualMono0, MutualMono1,
        DemConv0, DemSlant,
    }
    others {
        Input = "input",
        Gru16Geo = "gru16.geo", Gru16Hx = "gru16.hx", Gru16Zpre = "gru16.zpre", Gru16Rpre = "gru16.rpre",
        Gru16Qpre = "gru16.qpre", Gru16UpdA = "gru16.upd_a", Gru16UpdB = "gru16.upd_b",
        Gru8Geo = "gru8.geo", Gru8Hx = "gru8.hx", Gru8Zpre = "gru8.zpre", Gru8Rpre = "gru8.rpre",
        Gru8Qpre = "gru8.qpre", Gru8UpdA = "gru8.upd_a", Gru8UpdB = "gru8.upd_b",
        Gru4Geo = "gru4.geo", Gru4Hx = "gru4.hx", Gru4Zpre = "gru4.zpre", Gru4Rpre = "gru4.rpre",
        Gru4Qpre = "gru4.qpre", Gru4UpdA = "gru4.upd_a", Gru4UpdB = "gru4.upd_b",
        Ugrsm8In = "ugrsm8.in", Ugrsm4In = "ugrsm4.in", MonoIn = "mono.in", MutualIn = "mutual.in", DemIn = "dem.in",
    }
}

impl SiteId {
    /// The site of this name, if the table has one.
    pub fn from_name(name: &str) -> Option<SiteId> {
        SiteId::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl core::fmt::Display for SiteId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// The sites of one ConvGRU scale: its inputs (geometry, `[h | m | D/n]`, the context), the
/// gate pre-activations and the update's two terms, and the gate convs' outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GruSites {
    pub geo: SiteId,
    pub hx: SiteId,
    pub ctx: SiteId,
    pub zpre: SiteId,
    pub rpre: SiteId,
    pub qpre: SiteId,
    pub upd_a: SiteId,
    pub upd_b: SiteId,
    pub convz: SiteId,
    pub convr: SiteId,
    pub convq: SiteId,
    pub head2: SiteId,
}

/// The sites of a ConvGRU scale.
pub const fn gru_sites(s: Scale) -> GruSites {
    use SiteId::*;
    match s {
        Scale::S16 => GruSites {
            geo: Gru16Geo, hx: Gru16Hx, ctx: Cnet16, zpre: Gru16Zpre, rpre: Gru16Rpre, qpre: Gru16Qpre, upd_a: Gru16UpdA, upd_b: Gru16UpdB,
            convz: Gru16Convz, convr: Gru16Convr, convq: Gru16Convq, head2: Gru16Head2,
        },
        Scale::S8 => GruSites {
            geo: Gru8Geo, hx: Gru8Hx, ctx: Cnet8, zpre: Gru8Zpre, rpre: Gru8Rpre, qpre: Gru8Qpre, upd_a: Gru8UpdA, upd_b: Gru8UpdB,
            convz: Gru8Convz, convr: Gru8Convr, convq: Gru8Convq, head2: Gru8Head2,
        },
        Scale::S4 => GruSites {
            geo: Gru4Geo, hx: Gru4Hx, ctx: Cnet4, zpre: Gru4Zpre, rpre: Gru4Rpre, qpre: Gru4Qpre, upd_a: Gru4UpdA, upd_b: Gru4UpdB,
            convz: Gru4Convz, convr: Gru4Convr, convq: Gru4Convq, head2: Gru4Head2,
        },
    }
}

/// The UGRSM input site of 1/8 (`S8`) or 1/4 (any other scale).
pub const fn ugrsm_in(s: Scale) -> SiteId {
    match s {
        Scale::S8 => SiteId::Ugrsm8In,
        _ => SiteId::Ugrsm4In,
    }
}

/// The features site of a scale (the output of its feature head).
pub const fn features_site(s: Scale) -> SiteId {
    match s {
        Scale::S16 => SiteId::FnetHead16,
        Scale::S8 => SiteId::FnetHead8,
        Scale::S4 => SiteId::FnetHead4,
    }
}

/// Input and output site of a conv layer: the site table's wiring of the layer table.
pub const fn layer_sites(l: LayerId) -> (SiteId, SiteId) {
    use LayerId as L;
    use SiteId as S;
    let input = match l {
        L::FnetStem => S::Input,
        L::FnetDown4Dw => S::FnetStem,
        L::FnetDown4Pw => S::FnetDown4Dw,
        L::FnetRes4Dw => S::FnetDown4Pw,
        L::FnetRes4Pw => S::FnetRes4Dw,
        L::FnetHead4 | L::FnetDown8Dw => S::FnetRes4Pw,
        L::FnetDown8Pw => S::FnetDown8Dw,
        L::FnetRes8Dw => S::FnetDown8Pw,
        L::FnetRes8Pw => S::FnetRes8Dw,
        L::FnetHead8 | L::FnetDown16Dw => S::FnetRes8Pw,
        L::FnetDown16Pw => S::FnetDown16Dw,
        L::FnetRes16Dw => S::FnetDown16Pw,
        L::FnetRes16Pw => S::FnetRes16Dw,
        L::FnetHead16 => S::FnetRes16Pw,
        L::Cnet16 | L::Cnet16Dw => S::FnetRes16Pw,
        L::Cnet8 | L::Cnet8Dw => S::FnetRes8Pw,
        L::Cnet4 | L::Cnet4Dw => S::FnetRes4Pw,
        L::Cnet16Pw => S::Cnet16Dw,
        L::Cnet8Pw => S::Cnet8Dw,
        L::Cnet4Pw => S::Cnet4Dw,
        L::Reg16Conv0 => S::Gru16Geo,
        L::Reg16Conv1 => S::Reg16Conv0,
        L::Reg16Cls => S::Reg16Conv1,
        L::Gru16Enc => S::Gru16Geo,
        L::Gru8Enc => S::Gru8Geo,
        L::Gru4Enc => S::Gru4Geo,
        L::Gru16Convz | L::Gru16ConvzDw | L::Gru16Convr | L::Gru16ConvrDw | L::Gru16Convq | L::Gru16ConvqDw | L::Gru16Head1 | L::Gru16Head1Dw => S::Gru16Hx,
        L::Gru8Convz | L::Gru8ConvzDw | L::Gru8Convr | L::Gru8ConvrDw | L::Gru8Convq | L::Gru8ConvqDw | L::Gru8Head1 | L::Gru8Head1Dw => S::Gru8Hx,
        L::Gru4Convz | L::Gru4ConvzDw | L::Gru4Convr | L::Gru4ConvrDw | L::Gru4Convq | L::Gru4ConvqDw | L::Gru4Head1 | L::Gru4Head1Dw => S::Gru4Hx,
        L::Gru16ConvzPw => S::Gru16ConvzDw,
        L::Gru16ConvrPw => S::Gru16ConvrDw,
        L::Gru16ConvqPw => S::Gru16ConvqDw,
        L::Gru16Head1Pw => S::Gru16Head1Dw,
        L::Gru8ConvzPw => S::Gru8ConvzDw,
        L::Gru8ConvrPw => S::Gru8ConvrDw,
        L::Gru8ConvqPw => S::Gru8ConvqDw,
        L::Gru8Head1Pw => S::Gru8Head1Dw,
        L::Gru4ConvzPw => S::Gru4ConvzDw,
        L::Gru4ConvrPw => S::Gru4ConvrDw,
        L::Gru4ConvqPw => S::Gru4ConvqDw,
        L::Gru4Head1Pw => S::Gru4Head1Dw,
        L::Gru16Head2 => S::Gru16Head1,
        L::Gru8Head2 => S::Gru8Head1,
        L::Gru4Head2 => S::Gru4Head1,
        L::Ugrsm8Conv => S::Ugrsm8In,
        L::Ugrsm4Conv => S::Ugrsm4In,
        L::Ugrsm8Unc | L::Ugrsm8Off => S::Ugrsm8Conv,
        L::Ugrsm4Unc | L::Ugrsm4Off => S::Ugrsm4Conv,
        L::MonoConv0 => S::MonoIn,
        L::MonoConv1 => S::MonoConv0,
        L::MonoConv2 => S::MonoConv1,
        L::MonoOut => S::MonoConv2,
        L::MutualStereo0 | L::MutualMono0 => S::MutualIn,
        L::MutualStereo1 => S::MutualStereo0,
        L::MutualMono1 => S::MutualMono0,
        L::DemConv0 => S::DemIn,
        L::DemSlant => S::DemConv0,
    };
    // Output: the layer's own site, except the motion encoder, which writes into hx, and
    // the pointwise half of a context / GRU block, which is the block's output.
    let output = match l {
        L::Gru16Enc => S::Gru16Hx,
        L::Gru8Enc => S::Gru8Hx,
        L::Gru4Enc => S::Gru4Hx,
        L::Cnet16Pw => S::Cnet16,
        L::Cnet8Pw => S::Cnet8,
        L::Cnet4Pw => S::Cnet4,
        L::Gru16ConvzPw => S::Gru16Convz,
        L::Gru16ConvrPw => S::Gru16Convr,
        L::Gru16ConvqPw => S::Gru16Convq,
        L::Gru16Head1Pw => S::Gru16Head1,
        L::Gru8ConvzPw => S::Gru8Convz,
        L::Gru8ConvrPw => S::Gru8Convr,
        L::Gru8ConvqPw => S::Gru8Convq,
        L::Gru8Head1Pw => S::Gru8Head1,
        L::Gru4ConvzPw => S::Gru4Convz,
        L::Gru4ConvrPw => S::Gru4Convr,
        L::Gru4ConvqPw => S::Gru4Convq,
        L::Gru4Head1Pw => S::Gru4Head1,
        _ => match SiteId::of_layer(l) {
            Some(s) => s,
            // Every other layer has a site of its name (a unit test walks the table).
            None => S::Input,
        },
    };
    (input, output)
}

/// Input and output site of a conv layer of the table, by name (host tools).
pub fn conv_sites(cfg: &Config, layer: &str) -> Option<(SiteName, SiteName)> {
    let _ = cfg;
    let (i, o) = layer_sites(LayerId::from_name(layer)?);
    Some((s(i.name()), s(o.name())))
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

/// The LUT table: each LUT's name (the `T` of its blob entry `lut.T`), input site and
/// function.
macro_rules! lut_table {
    ($($id:ident = $name:literal, $input:ident, $f:ident;)*) => {
        /// A LUT of the int8 schedule; displays as its name (`gru4.zinv`).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        #[repr(u8)]
        pub enum LutId {
            $($id,)*
        }

        impl LutId {
            /// Every LUT, in blob order.
            pub const ALL: [LutId; LutId::COUNT] = [$(LutId::$id,)*];
            pub const COUNT: usize = [$(LutId::$id,)*].len();

            pub const fn name(self) -> &'static str {
                match self {
                    $(LutId::$id => $name,)*
                }
            }

            /// The site the LUT reads.
            pub const fn input(self) -> SiteId {
                match self {
                    $(LutId::$id => SiteId::$input,)*
                }
            }

            pub const fn function(self) -> LutFn {
                match self {
                    $(LutId::$id => LutFn::$f,)*
                }
            }
        }
    };
}

lut_table! {
    H0Cnet16 = "h0.cnet16", Cnet16, Tanh;
    Gru16Z = "gru16.z", Gru16Zpre, Sigmoid;
    Gru16Zinv = "gru16.zinv", Gru16Zpre, SigmoidNeg;
    Gru16R = "gru16.r", Gru16Rpre, Sigmoid;
    Gru16Q = "gru16.q", Gru16Qpre, Tanh;
    H0Cnet8 = "h0.cnet8", Cnet8, Tanh;
    Gru8Z = "gru8.z", Gru8Zpre, Sigmoid;
    Gru8Zinv = "gru8.zinv", Gru8Zpre, SigmoidNeg;
    Gru8R = "gru8.r", Gru8Rpre, Sigmoid;
    Gru8Q = "gru8.q", Gru8Qpre, Tanh;
    H0Cnet4 = "h0.cnet4", Cnet4, Tanh;
    Gru4Z = "gru4.z", Gru4Zpre, Sigmoid;
    Gru4Zinv = "gru4.zinv", Gru4Zpre, SigmoidNeg;
    Gru4R = "gru4.r", Gru4Rpre, Sigmoid;
    Gru4Q = "gru4.q", Gru4Qpre, Tanh;
    Ugrsm8Unc = "ugrsm8.unc", Ugrsm8Unc, Sigmoid;
    Ugrsm8Off = "ugrsm8.off", Ugrsm8Off, Tanh;
    Ugrsm4Unc = "ugrsm4.unc", Ugrsm4Unc, Sigmoid;
    Ugrsm4Off = "ugrsm4.off", Ugrsm4Off, Tanh;
}

impl core::fmt::Display for LutId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// The LUTs of one ConvGRU scale: `h0 = tanh(c[0:h])`, the gates and `1 − z`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GruLuts {
    pub h0: LutId,
    pub z: LutId,
    pub zinv: LutId,
    pub r: LutId,
    pub q: LutId,
}

pub const fn gru_luts(s: Scale) -> GruLuts {
    use LutId::*;
    match s {
        Scale::S16 => GruLuts { h0: H0Cnet16, z: Gru16Z, zinv: Gru16Zinv, r: Gru16R, q: Gru16Q },
        Scale::S8 => GruLuts { h0: H0Cnet8, z: Gru8Z, zinv: Gru8Zinv, r: Gru8R, q: Gru8Q },
        Scale::S4 => GruLuts { h0: H0Cnet4, z: Gru4Z, zinv: Gru4Zinv, r: Gru4R, q: Gru4Q },
    }
}

/// The uncertainty and offset LUTs of 1/8 (`S8`) or 1/4 (any other scale).
pub const fn ugrsm_luts(s: Scale) -> (LutId, LutId) {
    match s {
        Scale::S8 => (LutId::Ugrsm8Unc, LutId::Ugrsm8Off),
        _ => (LutId::Ugrsm4Unc, LutId::Ugrsm4Off),
    }
}

/// Calls `f` for every activation site of the int8 schedule (in blob order): the input,
/// every conv's output site but the motion encoders' (hx, listed with its scale), the
/// sites of each ConvGRU scale, and the inputs of UGRSM, mono, mutual and DEM.
pub fn for_each_site(cfg: &Config, mut f: impl FnMut(SiteId, SiteKind)) {
    f(SiteId::Input, SiteKind::Input);
    for_each_layer(cfg, |l| {
        if !matches!(l.id, LayerId::Gru16Enc | LayerId::Gru8Enc | LayerId::Gru4Enc) {
            f(layer_sites(l.id).1, SiteKind::Calibrated);
        }
    });
    for sc in Scale::ALL {
        let g = gru_sites(sc);
        for site in [g.geo, g.hx, g.zpre, g.rpre, g.qpre, g.upd_a, g.upd_b] {
            f(site, SiteKind::Calibrated);
        }
    }
    for site in [SiteId::Ugrsm8In, SiteId::Ugrsm4In, SiteId::MonoIn, SiteId::MutualIn, SiteId::DemIn] {
        f(site, SiteKind::Calibrated);
    }
}

/// Calls `f(lut)` for every LUT, in blob order.
pub fn for_each_lut(mut f: impl FnMut(LutId)) {
    for l in LutId::ALL {
        f(l);
    }
}

// ---- Blob keys ---------------------------------------------------------------------------
// The one place where the blob's string keys are derived from the ids (the file format of
// `docs/QUANTIZATION.md`).

/// A blob entry's name.
pub type BlobKey = heapless::String<40>;

/// The tensors of a conv layer `L` in a blob.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LayerTensor {
    /// `L.w`: weights (int8: i8 OIHW; fp16: f16).
    Weights,
    /// `L.b`: bias (int8: i32 in units of `s_in·s_w[o]`; fp16: f32).
    Bias,
    /// `L.m`: int8 Q31 multiplier per output channel.
    Multiplier,
    /// `L.s`: int8 shift per output channel.
    Shift,
    /// `L.z`: int8 `[input_zp, output_zp]`.
    ZeroPoints,
}

impl LayerTensor {
    /// The tensors of an int8 layer, in blob order.
    pub const INT8: [LayerTensor; 5] = [LayerTensor::Weights, LayerTensor::Bias, LayerTensor::Multiplier, LayerTensor::Shift, LayerTensor::ZeroPoints];
    /// The tensors of an fp16 layer, in blob order.
    pub const FP16: [LayerTensor; 2] = [LayerTensor::Weights, LayerTensor::Bias];

    const fn suffix(self) -> &'static str {
        match self {
            LayerTensor::Weights => ".w",
            LayerTensor::Bias => ".b",
            LayerTensor::Multiplier => ".m",
            LayerTensor::Shift => ".s",
            LayerTensor::ZeroPoints => ".z",
        }
    }
}

fn key(a: &str, b: &str) -> BlobKey {
    // Every name of the tables fits (a unit test checks); a failed push would only give a
    // key that is not found.
    let mut k = BlobKey::new();
    let _ = k.push_str(a);
    let _ = k.push_str(b);
    k
}

/// `L.w`, `L.b`, `L.m`, `L.s`, `L.z` of layer `L`.
pub fn layer_key(l: LayerId, t: LayerTensor) -> BlobKey {
    key(l.name(), t.suffix())
}

/// `q.S` of site `S`: f32 `[scale, zero_point]`.
pub fn site_key(s: SiteId) -> BlobKey {
    key("q.", s.name())
}

/// `lut.T` of LUT `T`: `i8[256]`.
pub fn lut_key(l: LutId) -> BlobKey {
    key("lut.", l.name())
}

/// The softmax table of the 1/16 regression: `i32[256]` (Q16).
pub const EXP_KEY: &str = "exp.reg16";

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
            let mut sites: heapless::Vec<SiteId, 256> = heapless::Vec::new();
            for_each_site(&cfg, |n, _| {
                assert!(!sites.iter().any(|s| *s == n), "duplicate site {n}");
                let _ = sites.push(n);
            });
            for_each_layer(&cfg, |l| {
                let (i, o) = layer_sites(l.id);
                assert!(sites.iter().any(|s| *s == i), "{}: input site {i} undefined", l.name);
                assert!(sites.iter().any(|s| *s == o), "{}: output site {o} undefined", l.name);
            });
            for_each_lut(|l| assert!(sites.iter().any(|s| *s == l.input()), "lut input {}", l.input()));
        }
    }

    /// Only the motion encoders and the blocks' pointwise halves write a site not of their
    /// name; every name is unique and every key fits.
    #[test]
    fn layer_output_sites_and_keys() {
        for l in LayerId::ALL {
            let (_, o) = layer_sites(l);
            let own = SiteId::of_layer(l).is_some();
            let other = l.name().ends_with(".enc") || ((l.name().starts_with("cnet") || l.name().starts_with("gru")) && l.name().ends_with(".pw"));
            assert_eq!(own, !other, "{l}");
            if own {
                assert_eq!(o.name(), l.name());
            }
            for t in LayerTensor::INT8 {
                assert_eq!(layer_key(l, t).len(), l.name().len() + 2, "{l}");
            }
        }
        for (i, a) in SiteId::ALL.iter().enumerate() {
            assert_eq!(site_key(*a).len(), a.name().len() + 2);
            assert_eq!(SiteId::from_name(a.name()), Some(*a));
            assert!(SiteId::ALL[..i].iter().all(|b| b.name() != a.name()));
        }
        for l in LutId::ALL {
            assert_eq!(lut_key(l).len(), l.name().len() + 4);
        }
    }
}
