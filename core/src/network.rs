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
    /// PyTorch module path; tensors are `{name}.weight` and `{name}.bias`.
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

/// Names of a block that is either one full 3×3 conv or a depthwise + pointwise pair.
struct BlockNames {
    full: &'static str,
    dw: &'static str,
    pw: &'static str,
}

macro_rules! block {
    ($n:literal) => {
        BlockNames { full: $n, dw: concat!($n, ".dw"), pw: concat!($n, ".pw") }
    };
}

struct Emitter<'a, F: FnMut(&LayerSpec)> {
    f: &'a mut F,
}

impl<F: FnMut(&LayerSpec)> Emitter<'_, F> {
    #[allow(clippy::too_many_arguments)]
    fn conv(&mut self, name: &'static str, module: Module, c_in: usize, c_out: usize, kernel: usize, stride: usize, groups: usize, act: Act, out_scale: usize, runs: usize) {
        (self.f)(&LayerSpec { name, module, c_in, c_out, kernel, stride, groups, is_3d: false, act, out_scale, runs });
    }
    /// A 3×3 block: full conv, or depthwise 3×3 (linear) followed by pointwise 1×1.
    #[allow(clippy::too_many_arguments)]
    fn block(&mut self, n: BlockNames, separable: bool, module: Module, c_in: usize, c_out: usize, act: Act, out_scale: usize, runs: usize) {
        if separable {
            self.conv(n.dw, module, c_in, c_in, 3, 1, c_in, Act::None, out_scale, runs);
            self.conv(n.pw, module, c_in, c_out, 1, 1, 1, act, out_scale, runs);
        } else {
            self.conv(n.full, module, c_in, c_out, 3, 1, 1, act, out_scale, runs);
        }
    }
}

/// Calls `f` for every layer of the network, in execution order.
pub fn for_each_layer(cfg: &Config, mut f: impl FnMut(&LayerSpec)) {
    let mut e = Emitter { f: &mut f };
    let [s16, s8, s4] = cfg.stages;
    let (t4, t8, t16) = (s4.trunk as usize, s8.trunk as usize, s16.trunk as usize);
    let stem = cfg.stem as usize;
    use Module::*;

    // 1. Feature extractor, shared by left and right (runs twice).
    e.conv("fnet.stem", Features, cfg.c_in as usize, stem, 3, 2, 1, Act::Relu, 2, 2);
    e.conv("fnet.down4.dw", Features, stem, stem, 3, 2, stem, Act::Relu, 4, 2);
    e.conv("fnet.down4.pw", Features, stem, t4, 1, 1, 1, Act::Relu, 4, 2);
    e.conv("fnet.res4.dw", Features, t4, t4, 3, 1, t4, Act::Relu, 4, 2);
    e.conv("fnet.res4.pw", Features, t4, t4, 1, 1, 1, Act::Relu, 4, 2);
    e.conv("fnet.down8.dw", Features, t4, t4, 3, 2, t4, Act::Relu, 8, 2);
    e.conv("fnet.down8.pw", Features, t4, t8, 1, 1, 1, Act::Relu, 8, 2);
    e.conv("fnet.res8.dw", Features, t8, t8, 3, 1, t8, Act::Relu, 8, 2);
    e.conv("fnet.res8.pw", Features, t8, t8, 1, 1, 1, Act::Relu, 8, 2);
    e.conv("fnet.down16.dw", Features, t8, t8, 3, 2, t8, Act::Relu, 16, 2);
    e.conv("fnet.down16.pw", Features, t8, t16, 1, 1, 1, Act::Relu, 16, 2);
    e.conv("fnet.res16.dw", Features, t16, t16, 3, 1, t16, Act::Relu, 16, 2);
    e.conv("fnet.res16.pw", Features, t16, t16, 1, 1, 1, Act::Relu, 16, 2);
    e.conv("fnet.head4", Features, t4, s4.feat as usize, 3, 1, 1, Act::None, 4, 2);
    e.conv("fnet.head8", Features, t8, s8.feat as usize, 3, 1, 1, Act::None, 8, 2);
    e.conv("fnet.head16", Features, t16, s16.feat as usize, 3, 1, 1, Act::None, 16, 2);

    // 2. Context from the left trunk: [h0 | c_z | c_r | c_h], h0 = tanh(·).
    e.block(block!("cnet16"), s16.separable, Context, t16, 4 * s16.hidden as usize, Act::None, 16, 1);
    e.block(block!("cnet8"), s8.separable, Context, t8, 4 * s8.hidden as usize, Act::None, 8, 1);
    e.block(block!("cnet4"), s4.separable, Context, t4, 4 * s4.hidden as usize, Act::None, 4, 1);

    // 3. 1/16 full volume regularisation (G → reg3d → reg3d → 1), softmax regression.
    let g16 = s16.groups as usize;
    let r = cfg.reg3d as usize;
    let mut conv3d = |name: &'static str, c_in: usize, c_out: usize, act: Act| {
        (e.f)(&LayerSpec { name, module: Volume16, c_in, c_out, kernel: 3, stride: 1, groups: 1, is_3d: true, act, out_scale: 16, runs: 1 });
    };
    conv3d("reg16.conv0", g16, r, Act::Relu);
    conv3d("reg16.conv1", r, r, Act::Relu);
    conv3d("reg16.cls", r, 1, Act::None);

    // 4./5. ConvGRU at every scale; UGRSM heads before the 1/8 and 1/4 GRUs.
    for s in Scale::ALL {
        let st = cfg.stage(s);
        let f = s.factor();
        let (module, names) = match s {
            Scale::S16 => (Gru16, GruNames::S16),
            Scale::S8 => (Gru8, GruNames::S8),
            Scale::S4 => (Gru4, GruNames::S4),
        };
        if s != Scale::S16 {
            let (um, un) = if s == Scale::S8 { (Ugrsm8, UgrsmNames::S8) } else { (Ugrsm4, UgrsmNames::S4) };
            let u = cfg.unc as usize;
            e.conv(un.conv, um, st.feat as usize + 1, u, 3, 1, 1, Act::Relu, f, 1);
            e.conv(un.unc, um, u, 1, 3, 1, 1, Act::None, f, 1);
            e.conv(un.off, um, u, 1, 3, 1, 1, Act::None, f, 1);
        }
        let it = st.iters as usize;
        let (h, m) = (st.hidden as usize, st.motion as usize);
        let mk = st.motion_kernel as usize;
        e.conv(names.enc, module, cfg.geo_channels(s) + 1, m, mk, 1, 1, Act::Relu, f, it);
        let gin = h + m + 1;
        e.block(names.z, st.separable, module, gin, h, Act::None, f, it);
        e.block(names.r, st.separable, module, gin, h, Act::None, f, it);
        e.block(names.q, st.separable, module, gin, h, Act::None, f, it);
        e.block(names.head1, st.separable, module, h, cfg.head as usize, Act::Relu, f, it);
        e.conv(names.head2, module, cfg.head as usize, 1, 3, 1, 1, Act::None, f, it);
    }

    // 6. Mono head on F^(4) ⊕ up2(F^(8)), then mutual refinement on the 1/4 features.
    let [m0, m1, m2] = cfg.mono.map(|v| v as usize);
    e.conv("mono.conv0", Mono, cfg.mono_in(), m0, 3, 1, 1, Act::Relu, 4, 1);
    e.conv("mono.conv1", Mono, m0, m1, 3, 1, 1, Act::Relu, 4, 1);
    e.conv("mono.conv2", Mono, m1, m2, 3, 1, 1, Act::Relu, 4, 1);
    e.conv("mono.out", Mono, m2, 1, 3, 1, 1, Act::None, 4, 1);
    let f4 = s4.feat as usize;
    let mi = cfg.mutual_iters as usize;
    let mu = cfg.mutual as usize;
    if mi > 0 {
        e.conv("mutual.stereo0", Mutual, 2 * f4 + 2, mu, 3, 1, 1, Act::Relu, 4, mi);
        e.conv("mutual.stereo1", Mutual, mu, 1, 3, 1, 1, Act::None, 4, mi);
        e.conv("mutual.mono0", Mutual, 2 * f4 + 2, mu, 3, 1, 1, Act::Relu, 4, mi);
        e.conv("mutual.mono1", Mutual, mu, 1, 3, 1, 1, Act::None, 4, mi);
    }

    // 7. DEM slant head.
    e.conv("dem.conv0", Dem, f4 + 1, cfg.dem as usize, 3, 1, 1, Act::Relu, 4, 1);
    e.conv("dem.slant", Dem, cfg.dem as usize, 2, 3, 1, 1, Act::None, 4, 1);
}

struct GruNames {
    enc: &'static str,
    z: BlockNames,
    r: BlockNames,
    q: BlockNames,
    head1: BlockNames,
    head2: &'static str,
}

impl GruNames {
    const S16: GruNames = GruNames {
        enc: "gru16.enc",
        z: block!("gru16.convz"),
        r: block!("gru16.convr"),
        q: block!("gru16.convq"),
        head1: block!("gru16.head1"),
        head2: "gru16.head2",
    };
    const S8: GruNames = GruNames {
        enc: "gru8.enc",
        z: block!("gru8.convz"),
        r: block!("gru8.convr"),
        q: block!("gru8.convq"),
        head1: block!("gru8.head1"),
        head2: "gru8.head2",
    };
    const S4: GruNames = GruNames {
        enc: "gru4.enc",
        z: block!("gru4.convz"),
        r: block!("gru4.convr"),
        q: block!("gru4.convq"),
        head1: block!("gru4.head1"),
        head2: "gru4.head2",
    };
}

struct UgrsmNames {
    conv: &'static str,
    unc: &'static str,
    off: &'static str,
}

impl UgrsmNames {
    const S8: UgrsmNames = UgrsmNames { conv: "ugrsm8.conv", unc: "ugrsm8.unc", off: "ugrsm8.off" };
    const S4: UgrsmNames = UgrsmNames { conv: "ugrsm4.conv", unc: "ugrsm4.unc", off: "ugrsm4.off" };
}

/// Number of layers of a config.
pub fn layer_count(cfg: &Config) -> usize {
    let mut n = 0;
    for_each_layer(cfg, |_| n += 1);
    n
}

/// Finds a layer by name.
pub fn find_layer(cfg: &Config, name: &str) -> Option<LayerSpec> {
    let mut out = None;
    for_each_layer(cfg, |l| {
        if out.is_none() && l.name == name {
            out = Some(*l);
        }
    });
    out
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

