//! The network's layer table: every convolution of spec §2 with its PyTorch tensor name,
//! OIHW shape, scale and how often it runs per frame. Model files, the float reference,
//! the trainer's `state_dict` and the engine's plan are all checked against this table.
//!
//! Pipeline order: features → context → 1/16 volume → ConvGRU 1/16 → UGRSM + local
//! volumes + ConvGRU at 1/8 and 1/4 → mono head + mutual refinement → DEM.

use crate::config::{Config, FrameShape, Scale};

/// Module of the network a layer belongs to (the rows of `host-sim info`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Module {
    Features,
    Context,
    Volume16,
    Gru16,
    Ugrsm8,
    Gru8,
    Ugrsm4,
    Gru4,
    Mono,
    Mutual,
    Dem,
}

impl Module {
    pub const ALL: [Module; 11] = [
        Module::Features,
        Module::Context,
        Module::Volume16,
        Module::Gru16,
        Module::Ugrsm8,
        Module::Gru8,
        Module::Ugrsm4,
        Module::Gru4,
        Module::Mono,
        Module::Mutual,
        Module::Dem,
    ];
    pub const fn name(self) -> &'static str {
        match self {
            Module::Features => "features",
            Module::Context => "context",
            Module::Volume16 => "volume16",
            Module::Gru16 => "gru16",
            Module::Ugrsm8 => "ugrsm8",
            Module::Gru8 => "gru8",
            Module::Ugrsm4 => "ugrsm4",
            Module::Gru4 => "gru4",
            Module::Mono => "mono",
            Module::Mutual => "mutual",
            Module::Dem => "dem",
        }
    }
}

/// Activation applied after the convolution (and its bias).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Act {
    /// Linear output; the consumer applies sigmoid/tanh where the spec says so.
    None,
    Relu,
}

/// One convolution (2D, or 3D over the 1/16 disparity axis).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LayerSpec {
    /// The layer's id in the table.
    pub id: LayerId,
    /// PyTorch module path (`id.name()`); tensors are `{name}.weight` and `{name}.bias`.
    pub name: &'static str,
    pub module: Module,
    pub c_in: usize,
    pub c_out: usize,
    pub kernel: usize,
    pub stride: usize,
    pub groups: usize,
    /// 3D convolution over (disparity, y, x) at 1/16.
    pub is_3d: bool,
    pub act: Act,
    /// Down-sampling factor of the output.
    pub out_scale: usize,
    /// Executions per frame (2 for the shared feature extractor, `N_s` in a GRU, …).
    pub runs: usize,
}

impl LayerSpec {
    /// Weight shape, OIHW (OIDHW for 3D); unused trailing entries are 0.
    pub fn weight_shape(&self) -> ([usize; 5], usize) {
        let i = self.c_in / self.groups;
        if self.is_3d {
            ([self.c_out, i, self.kernel, self.kernel, self.kernel], 5)
        } else {
            ([self.c_out, i, self.kernel, self.kernel, 0], 4)
        }
    }
    pub fn weight_len(&self) -> usize {
        let k = if self.is_3d { self.kernel * self.kernel * self.kernel } else { self.kernel * self.kernel };
        self.c_out * (self.c_in / self.groups) * k
    }
    pub fn params(&self) -> usize {
        self.weight_len() + self.c_out
    }
    /// Multiply-accumulates per frame for the given shape.
    pub fn macs(&self, cfg: &Config, shape: &FrameShape) -> u64 {
        let mut px = shape.pixels_at(self.out_scale) as u64;
        if self.is_3d {
            px *= cfg.d16() as u64;
        }
        px * (self.weight_len() as u64) * self.runs as u64
    }
}

/// The geometry of one conv of the table (everything of a [`LayerSpec`] but its id).
#[derive(Clone, Copy)]
struct Geom {
    c_in: usize,
    c_out: usize,
    kernel: usize,
    stride: usize,
    groups: usize,
    is_3d: bool,
    act: Act,
    out_scale: usize,
    runs: usize,
}

#[allow(clippy::too_many_arguments)]
const fn conv(c_in: usize, c_out: usize, kernel: usize, stride: usize, groups: usize, act: Act, out_scale: usize, runs: usize) -> Option<Geom> {
    Some(Geom { c_in, c_out, kernel, stride, groups, is_3d: false, act, out_scale, runs })
}

/// A 3×3 stride-1 conv (the heads, UGRSM, mono, mutual and DEM layers).
const fn conv3(c_in: usize, c_out: usize, act: Act, out_scale: usize, runs: usize) -> Option<Geom> {
    conv(c_in, c_out, 3, 1, 1, act, out_scale, runs)
}

/// A 3D 3×3×3 conv of the 1/16 volume regularisation.
const fn conv3d(c_in: usize, c_out: usize, act: Act) -> Option<Geom> {
    Some(Geom { c_in, c_out, kernel: 3, stride: 1, groups: 1, is_3d: true, act, out_scale: 16, runs: 1 })
}

/// Which conv of a block a layer is: a block is either one full 3×3 conv or (separable) a
/// depthwise 3×3 (linear) followed by a pointwise 1×1.
#[derive(Clone, Copy)]
enum Part {
    Full,
    Dw,
    Pw,
}

/// Part `part` of a 3×3 block, present only in the block's form (`separable` or not).
const fn block(part: Part, separable: bool, c_in: usize, c_out: usize, act: Act, out_scale: usize, runs: usize) -> Option<Geom> {
    match (part, separable) {
        (Part::Full, false) => conv(c_in, c_out, 3, 1, 1, act, out_scale, runs),
        (Part::Dw, true) => conv(c_in, c_in, 3, 1, c_in, Act::None, out_scale, runs),
        (Part::Pw, true) => conv(c_in, c_out, 1, 1, 1, act, out_scale, runs),
        _ => None,
    }
}

/// The context block of scale `s`: `[h0 | c_z | c_r | c_h]` from the left trunk.
const fn context(cfg: &Config, s: Scale, part: Part) -> Option<Geom> {
    let st = cfg.stage(s);
    block(part, st.separable, st.trunk as usize, 4 * st.hidden as usize, Act::None, s.factor(), 1)
}

/// Layers of the ConvGRU of scale `s`.
#[derive(Clone, Copy)]
enum Gru {
    Enc,
    /// convz, convr, convq: `[h | m | D/n] → hidden`.
    Gate(Part),
    Head1(Part),
    Head2,
}

const fn gru(cfg: &Config, s: Scale, l: Gru) -> Option<Geom> {
    let st = cfg.stage(s);
    let (f, it, sep) = (s.factor(), st.iters as usize, st.separable);
    let (h, m) = (st.hidden as usize, st.motion as usize);
    match l {
        Gru::Enc => {
            let mk = st.motion_kernel as usize;
            conv(cfg.geo_channels(s) + 1, m, mk, 1, 1, Act::Relu, f, it)
        }
        Gru::Gate(p) => block(p, sep, h + m + 1, h, Act::None, f, it),
        Gru::Head1(p) => block(p, sep, h, cfg.head as usize, Act::Relu, f, it),
        Gru::Head2 => conv3(cfg.head as usize, 1, Act::None, f, it),
    }
}

/// Layers of the UGRSM head of scale `s` (1/8, 1/4).
#[derive(Clone, Copy)]
enum Ugrsm {
    Conv,
    /// The uncertainty and the offset output.
    Out,
}

const fn ugrsm(cfg: &Config, s: Scale, l: Ugrsm) -> Option<Geom> {
    let u = cfg.unc as usize;
    match l {
        Ugrsm::Conv => conv3(cfg.stage(s).feat as usize + 1, u, Act::Relu, s.factor(), 1),
        Ugrsm::Out => conv3(u, 1, Act::None, s.factor(), 1),
    }
}

/// The mutual refinement's layers, present when it iterates.
const fn mutual(cfg: &Config, c_in: usize, c_out: usize, act: Act) -> Option<Geom> {
    match cfg.mutual_iters {
        0 => None,
        mi => conv3(c_in, c_out, act, 4, mi as usize),
    }
}

/// The layer table: one row per conv the network can have, in execution order, with its
/// id, its PyTorch / blob name, its module and its geometry for a config (`None` where the
/// config does not have it: the other form of a block, the mutual layers without
/// iterations). The rows define [`LayerId`]; [`for_each_layer`] walks them.
macro_rules! layer_table {
    (|$cfg:ident| { $(let $pat:pat = $val:expr;)* } $($id:ident = $name:literal, $module:ident => $geom:expr;)*) => {
        /// A conv of the layer table; displays as its name (`fnet.head4`), which is also the
        /// stem of its tensors' names in a model and a firmware blob.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        #[repr(u8)]
        pub enum LayerId {
            $($id,)*
        }

        impl LayerId {
            /// Every id, in table (execution) order.
            pub const ALL: [LayerId; LayerId::COUNT] = [$(LayerId::$id,)*];
            /// Rows of the table (the layers of all configs together).
            pub const COUNT: usize = [$(LayerId::$id,)*].len();

            /// The layer's PyTorch module path.
            pub const fn name(self) -> &'static str {
                match self {
                    $(LayerId::$id => $name,)*
                }
            }

            pub const fn module(self) -> Module {
                match self {
                    $(LayerId::$id => Module::$module,)*
                }
            }

            const fn geometry(self, $cfg: &Config) -> Option<Geom> {
                $(let $pat = $val;)*
                match self {
                    $(LayerId::$id => $geom,)*
                }
            }
        }
    };
}

layer_table! {
    |cfg| {
        let [s16, s8, s4] = cfg.stages;
        let (t4, t8, t16) = (s4.trunk as usize, s8.trunk as usize, s16.trunk as usize);
        let stem = cfg.stem as usize;
        let (f4, r3d) = (s4.feat as usize, cfg.reg3d as usize);
        let [m0, m1, m2] = [cfg.mono[0] as usize, cfg.mono[1] as usize, cfg.mono[2] as usize];
        let (mu, dem) = (cfg.mutual as usize, cfg.dem as usize);
    }
    // 1. Feature extractor, shared by left and right (runs twice).
    FnetStem = "fnet.stem", Features => conv(cfg.c_in as usize, stem, 3, 2, 1, Act::Relu, 2, 2);
    FnetDown4Dw = "fnet.down4.dw", Features => conv(stem, stem, 3, 2, stem, Act::Relu, 4, 2);
    FnetDown4Pw = "fnet.down4.pw", Features => conv(stem, t4, 1, 1, 1, Act::Relu, 4, 2);
    FnetRes4Dw = "fnet.res4.dw", Features => conv(t4, t4, 3, 1, t4, Act::Relu, 4, 2);
    FnetRes4Pw = "fnet.res4.pw", Features => conv(t4, t4, 1, 1, 1, Act::Relu, 4, 2);
    FnetDown8Dw = "fnet.down8.dw", Features => conv(t4, t4, 3, 2, t4, Act::Relu, 8, 2);
    FnetDown8Pw = "fnet.down8.pw", Features => conv(t4, t8, 1, 1, 1, Act::Relu, 8, 2);
    FnetRes8Dw = "fnet.res8.dw", Features => conv(t8, t8, 3, 1, t8, Act::Relu, 8, 2);
    FnetRes8Pw = "fnet.res8.pw", Features => conv(t8, t8, 1, 1, 1, Act::Relu, 8, 2);
    FnetDown16Dw = "fnet.down16.dw", Features => conv(t8, t8, 3, 2, t8, Act::Relu, 16, 2);
    FnetDown16Pw = "fnet.down16.pw", Features => conv(t8, t16, 1, 1, 1, Act::Relu, 16, 2);
    FnetRes16Dw = "fnet.res16.dw", Features => conv(t16, t16, 3, 1, t16, Act::Relu, 16, 2);
    FnetRes16Pw = "fnet.res16.pw", Features => conv(t16, t16, 1, 1, 1, Act::Relu, 16, 2);
    FnetHead4 = "fnet.head4", Features => conv3(t4, s4.feat as usize, Act::None, 4, 2);
    FnetHead8 = "fnet.head8", Features => conv3(t8, s8.feat as usize, Act::None, 8, 2);
    FnetHead16 = "fnet.head16", Features => conv3(t16, s16.feat as usize, Act::None, 16, 2);

    // 2. Context from the left trunk: [h0 | c_z | c_r | c_h], h0 = tanh(·).
    Cnet16 = "cnet16", Context => context(cfg, Scale::S16, Part::Full);
    Cnet16Dw = "cnet16.dw", Context => context(cfg, Scale::S16, Part::Dw);
    Cnet16Pw = "cnet16.pw", Context => context(cfg, Scale::S16, Part::Pw);
    Cnet8 = "cnet8", Context => context(cfg, Scale::S8, Part::Full);
    Cnet8Dw = "cnet8.dw", Context => context(cfg, Scale::S8, Part::Dw);
    Cnet8Pw = "cnet8.pw", Context => context(cfg, Scale::S8, Part::Pw);
    Cnet4 = "cnet4", Context => context(cfg, Scale::S4, Part::Full);
    Cnet4Dw = "cnet4.dw", Context => context(cfg, Scale::S4, Part::Dw);
    Cnet4Pw = "cnet4.pw", Context => context(cfg, Scale::S4, Part::Pw);

    // 3. 1/16 full volume regularisation (G → reg3d → reg3d → 1), softmax regression.
    Reg16Conv0 = "reg16.conv0", Volume16 => conv3d(s16.groups as usize, r3d, Act::Relu);
    Reg16Conv1 = "reg16.conv1", Volume16 => conv3d(r3d, r3d, Act::Relu);
    Reg16Cls = "reg16.cls", Volume16 => conv3d(r3d, 1, Act::None);

    // 4./5. ConvGRU at every scale; UGRSM heads before the 1/8 and 1/4 GRUs.
    Gru16Enc = "gru16.enc", Gru16 => gru(cfg, Scale::S16, Gru::Enc);
    Gru16Convz = "gru16.convz", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Full));
    Gru16ConvzDw = "gru16.convz.dw", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Dw));
    Gru16ConvzPw = "gru16.convz.pw", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Pw));
    Gru16Convr = "gru16.convr", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Full));
    Gru16ConvrDw = "gru16.convr.dw", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Dw));
    Gru16ConvrPw = "gru16.convr.pw", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Pw));
    Gru16Convq = "gru16.convq", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Full));
    Gru16ConvqDw = "gru16.convq.dw", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Dw));
    Gru16ConvqPw = "gru16.convq.pw", Gru16 => gru(cfg, Scale::S16, Gru::Gate(Part::Pw));
    Gru16Head1 = "gru16.head1", Gru16 => gru(cfg, Scale::S16, Gru::Head1(Part::Full));
    Gru16Head1Dw = "gru16.head1.dw", Gru16 => gru(cfg, Scale::S16, Gru::Head1(Part::Dw));
    Gru16Head1Pw = "gru16.head1.pw", Gru16 => gru(cfg, Scale::S16, Gru::Head1(Part::Pw));
    Gru16Head2 = "gru16.head2", Gru16 => gru(cfg, Scale::S16, Gru::Head2);

    Ugrsm8Conv = "ugrsm8.conv", Ugrsm8 => ugrsm(cfg, Scale::S8, Ugrsm::Conv);
    Ugrsm8Unc = "ugrsm8.unc", Ugrsm8 => ugrsm(cfg, Scale::S8, Ugrsm::Out);
    Ugrsm8Off = "ugrsm8.off", Ugrsm8 => ugrsm(cfg, Scale::S8, Ugrsm::Out);
    Gru8Enc = "gru8.enc", Gru8 => gru(cfg, Scale::S8, Gru::Enc);
    Gru8Convz = "gru8.convz", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Full));
    Gru8ConvzDw = "gru8.convz.dw", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Dw));
    Gru8ConvzPw = "gru8.convz.pw", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Pw));
    Gru8Convr = "gru8.convr", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Full));
    Gru8ConvrDw = "gru8.convr.dw", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Dw));
    Gru8ConvrPw = "gru8.convr.pw", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Pw));
    Gru8Convq = "gru8.convq", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Full));
    Gru8ConvqDw = "gru8.convq.dw", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Dw));
    Gru8ConvqPw = "gru8.convq.pw", Gru8 => gru(cfg, Scale::S8, Gru::Gate(Part::Pw));
    Gru8Head1 = "gru8.head1", Gru8 => gru(cfg, Scale::S8, Gru::Head1(Part::Full));
    Gru8Head1Dw = "gru8.head1.dw", Gru8 => gru(cfg, Scale::S8, Gru::Head1(Part::Dw));
    Gru8Head1Pw = "gru8.head1.pw", Gru8 => gru(cfg, Scale::S8, Gru::Head1(Part::Pw));
    Gru8Head2 = "gru8.head2", Gru8 => gru(cfg, Scale::S8, Gru::Head2);

    Ugrsm4Conv = "ugrsm4.conv", Ugrsm4 => ugrsm(cfg, Scale::S4, Ugrsm::Conv);
    Ugrsm4Unc = "ugrsm4.unc", Ugrsm4 => ugrsm(cfg, Scale::S4, Ugrsm::Out);
    Ugrsm4Off = "ugrsm4.off", Ugrsm4 => ugrsm(cfg, Scale::S4, Ugrsm::Out);
    Gru4Enc = "gru4.enc", Gru4 => gru(cfg, Scale::S4, Gru::Enc);
    Gru4Convz = "gru4.convz", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Full));
    Gru4ConvzDw = "gru4.convz.dw", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Dw));
    Gru4ConvzPw = "gru4.convz.pw", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Pw));
    Gru4Convr = "gru4.convr", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Full));
    Gru4ConvrDw = "gru4.convr.dw", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Dw));
    Gru4ConvrPw = "gru4.convr.pw", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Pw));
    Gru4Convq = "gru4.convq", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Full));
    Gru4ConvqDw = "gru4.convq.dw", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Dw));
    Gru4ConvqPw = "gru4.convq.pw", Gru4 => gru(cfg, Scale::S4, Gru::Gate(Part::Pw));
    Gru4Head1 = "gru4.head1", Gru4 => gru(cfg, Scale::S4, Gru::Head1(Part::Full));
    Gru4Head1Dw = "gru4.head1.dw", Gru4 => gru(cfg, Scale::S4, Gru::Head1(Part::Dw));
    Gru4Head1Pw = "gru4.head1.pw", Gru4 => gru(cfg, Scale::S4, Gru::Head1(Part::Pw));
    Gru4Head2 = "gru4.head2", Gru4 => gru(cfg, Scale::S4, Gru::Head2);

    // 6. Mono head on F^(4) ⊕ up2(F^(8)), then mutual refinement on the 1/4 features.
    MonoConv0 = "mono.conv0", Mono => conv3(cfg.mono_in(), m0, Act::Relu, 4, 1);
    MonoConv1 = "mono.conv1", Mono => conv3(m0, m1, Act::Relu, 4, 1);
    MonoConv2 = "mono.conv2", Mono => conv3(m1, m2, Act::Relu, 4, 1);
    MonoOut = "mono.out", Mono => conv3(m2, 1, Act::None, 4, 1);
    MutualStereo0 = "mutual.stereo0", Mutual => mutual(cfg, 2 * f4 + 2, mu, Act::Relu);
    MutualStereo1 = "mutual.stereo1", Mutual => mutual(cfg, mu, 1, Act::None);
    MutualMono0 = "mutual.mono0", Mutual => mutual(cfg, 2 * f4 + 2, mu, Act::Relu);
    MutualMono1 = "mutual.mono1", Mutual => mutual(cfg, mu, 1, Act::None);

    // 7. DEM slant head.
    DemConv0 = "dem.conv0", Dem => conv3(f4 + 1, dem, Act::Relu, 4, 1);
    DemSlant = "dem.slant", Dem => conv3(dem, 2, Act::None, 4, 1);
}

impl LayerId {
    /// Position in [`LayerId::ALL`] (below [`LayerId::COUNT`]): an index for per-layer tables.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The layer of this name, if the table has one.
    pub fn from_name(name: &str) -> Option<LayerId> {
        LayerId::ALL.into_iter().find(|l| l.name() == name)
    }

    /// The layer's spec for a config, `None` where the config does not have this layer.
    pub const fn spec(self, cfg: &Config) -> Option<LayerSpec> {
        match self.geometry(cfg) {
            Some(g) => Some(LayerSpec {
                id: self,
                name: self.name(),
                module: self.module(),
                c_in: g.c_in,
                c_out: g.c_out,
                kernel: g.kernel,
                stride: g.stride,
                groups: g.groups,
                is_3d: g.is_3d,
                act: g.act,
                out_scale: g.out_scale,
                runs: g.runs,
            }),
            None => None,
        }
    }
}

impl core::fmt::Display for LayerId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// The ids of a block: one full 3×3 conv, or (separable) its depthwise and pointwise halves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockIds {
    pub full: LayerId,
    pub dw: LayerId,
    pub pw: LayerId,
}

/// The layers of the ConvGRU of one scale.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GruLayers {
    pub enc: LayerId,
    pub convz: BlockIds,
    pub convr: BlockIds,
    pub convq: BlockIds,
    pub head1: BlockIds,
    pub head2: LayerId,
}

/// The layers of the UGRSM head of one scale (1/8, 1/4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UgrsmLayers {
    pub conv: LayerId,
    pub unc: LayerId,
    pub off: LayerId,
}

macro_rules! block_ids {
    ($full:ident, $dw:ident, $pw:ident) => {
        BlockIds { full: LayerId::$full, dw: LayerId::$dw, pw: LayerId::$pw }
    };
}

/// The context block of a scale.
pub const fn context_layers(s: Scale) -> BlockIds {
    match s {
        Scale::S16 => block_ids!(Cnet16, Cnet16Dw, Cnet16Pw),
        Scale::S8 => block_ids!(Cnet8, Cnet8Dw, Cnet8Pw),
        Scale::S4 => block_ids!(Cnet4, Cnet4Dw, Cnet4Pw),
    }
}

/// The ConvGRU layers of a scale.
pub const fn gru_layers(s: Scale) -> GruLayers {
    use LayerId::*;
    match s {
        Scale::S16 => GruLayers {
            enc: Gru16Enc,
            convz: block_ids!(Gru16Convz, Gru16ConvzDw, Gru16ConvzPw),
            convr: block_ids!(Gru16Convr, Gru16ConvrDw, Gru16ConvrPw),
            convq: block_ids!(Gru16Convq, Gru16ConvqDw, Gru16ConvqPw),
            head1: block_ids!(Gru16Head1, Gru16Head1Dw, Gru16Head1Pw),
            head2: Gru16Head2,
        },
        Scale::S8 => GruLayers {
            enc: Gru8Enc,
            convz: block_ids!(Gru8Convz, Gru8ConvzDw, Gru8ConvzPw),
            convr: block_ids!(Gru8Convr, Gru8ConvrDw, Gru8ConvrPw),
            convq: block_ids!(Gru8Convq, Gru8ConvqDw, Gru8ConvqPw),
            head1: block_ids!(Gru8Head1, Gru8Head1Dw, Gru8Head1Pw),
            head2: Gru8Head2,
        },
        Scale::S4 => GruLayers {
            enc: Gru4Enc,
            convz: block_ids!(Gru4Convz, Gru4ConvzDw, Gru4ConvzPw),
            convr: block_ids!(Gru4Convr, Gru4ConvrDw, Gru4ConvrPw),
            convq: block_ids!(Gru4Convq, Gru4ConvqDw, Gru4ConvqPw),
            head1: block_ids!(Gru4Head1, Gru4Head1Dw, Gru4Head1Pw),
            head2: Gru4Head2,
        },
    }
}

/// The UGRSM layers of 1/8 (`S8`) or 1/4 (any other scale: the 1/16 stage has none).
pub const fn ugrsm_layers(s: Scale) -> UgrsmLayers {
    match s {
        Scale::S8 => UgrsmLayers { conv: LayerId::Ugrsm8Conv, unc: LayerId::Ugrsm8Unc, off: LayerId::Ugrsm8Off },
        _ => UgrsmLayers { conv: LayerId::Ugrsm4Conv, unc: LayerId::Ugrsm4Unc, off: LayerId::Ugrsm4Off },
    }
}

/// Calls `f` for every layer of the network, in execution order.
pub fn for_each_layer(cfg: &Config, mut f: impl FnMut(&LayerSpec)) {
    for id in LayerId::ALL {
        if let Some(l) = id.spec(cfg) {
            f(&l);
        }
    }
}

/// Number of layers of a config.
pub fn layer_count(cfg: &Config) -> usize {
    let mut n = 0;
    for_each_layer(cfg, |_| n += 1);
    n
}

/// Finds a layer by name.
pub fn find_layer(cfg: &Config, name: &str) -> Option<LayerSpec> {
    LayerId::from_name(name)?.spec(cfg)
}

/// Parameters and MACs of one module.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ModuleCost {
    pub params: u64,
    pub macs: u64,
}

/// Parameters and MACs per module (indexed like `Module::ALL`) for a frame shape.
/// Non-conv work (correlation, lookups, warps, softmax) is counted in its module too.
pub fn module_costs(cfg: &Config, shape: &FrameShape) -> [ModuleCost; 11] {
    let mut out = [ModuleCost::default(); 11];
    for_each_layer(cfg, |l| {
        let i = Module::ALL.iter().position(|m| *m == l.module).unwrap_or(0);
        out[i].params += l.params() as u64;
        out[i].macs += l.macs(cfg, shape);
    });
    // Correlation MACs: one multiply-accumulate per feature channel and candidate.
    let s16 = cfg.stage(Scale::S16);
    out[2].macs += (shape.pixels_at(16) * cfg.d16() * s16.feat as usize) as u64;
    for (idx, s) in [(4usize, Scale::S8), (6usize, Scale::S4)] {
        let st = cfg.stage(s);
        out[idx].macs += (shape.pixels_at(s.factor()) * cfg.candidates(s) * st.feat as usize * 2) as u64;
    }
    out
}

/// Total MACs per frame.
pub fn total_macs(cfg: &Config, shape: &FrameShape) -> u64 {
    module_costs(cfg, shape).iter().map(|c| c.macs).sum()
}

/// Total parameters.
pub fn total_params(cfg: &Config) -> u64 {
    let mut n = 0u64;
    for_each_layer(cfg, |l| n += l.params() as u64);
    n
}

