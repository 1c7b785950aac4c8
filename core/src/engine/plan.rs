//! The arena plan: every buffer the engine uses, its size for a (Config, frame, precision),
//! the schedule steps at which it is live, and its offset in the one caller-owned arena.
//!
//! Everything here is `const fn`, so firmware can size its arena at compile time:
//! `static mut ARENA: [u8; arena_size(&CFG, 320, 240, Precision::Int8)] = …`.
//! Sizes depend only on element sizes and [`ALIGN`], never on the host's pointer width.
//!
//! Placement is greedy, each buffer at the lowest offset that does not collide with an
//! already placed buffer live at an overlapping step (TFLite-Micro's greedy planner idea),
//! repeated with the buffer that ends highest promoted in the order (`place`).
//! `lower_bound` is the largest total of buffers live at one step.

use super::band::{band_len, BAND_ROWS};
use super::blocks::{chain_len, mono_input_tmp, ChainLayer};
use crate::config::{Config, Scale};

/// Numeric path of the engine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Precision {
    Int8,
    Fp16,
}

impl Precision {
    /// Bytes of one activation element.
    pub const fn element_bytes(self) -> usize {
        match self {
            Precision::Int8 => 1,
            Precision::Fp16 => 2,
        }
    }
    pub const fn name(self) -> &'static str {
        match self {
            Precision::Int8 => "int8",
            Precision::Fp16 => "fp16",
        }
    }
}

/// Every buffer offset is a multiple of this (enough for i32 / f32 / SIMD loads on the
/// targets); the arena itself may start anywhere, the engine aligns it.
pub const ALIGN: usize = 16;
/// Bytes of one fixed-point (int8 path) or f32 (fp16 path) disparity element.
pub const DISP_BYTES: usize = 4;
/// Capacity of the plan.
pub const MAX_BUFFERS: usize = 104;

// ---- Buffer ids ------------------------------------------------------------------------
/// A buffer of the plan: one of the global buffers below, or a per-scale one ([`gru_buf`]).
/// Displays as its name (`feat4.L`, `gru.hx@1/8`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BufId(u8);

impl BufId {
    /// The id's number (the plan's order of ids: globals, then per scale).
    pub const fn index(self) -> u8 {
        self.0
    }
}

/// The global buffers: id, number and name (for audits, `host-sim memory`).
macro_rules! buffers {
    ($($(#[$doc:meta])* $id:ident = $n:literal, $name:literal;)*) => {
        $($(#[$doc])* pub const $id: BufId = BufId($n);)*
        const fn global_name(n: u8) -> Option<&'static str> {
            match n {
                $($n => Some($name),)*
                _ => None,
            }
        }
    };
}

buffers! {
    INPUT = 0, "features.chain.R";
    STEM = 1, "trunk4.R";
    FEAT_A = 2, "features.ping.R";
    FEAT_B = 3, "features.pong.R";
    TRUNK4L = 4, "trunk4.again.L";
    TRUNK8L = 5, "trunk8.L";
    TRUNK16L = 6, "trunk16.L";
    F16R = 7, "feat16.R";
    F8R = 8, "feat8.R";
    F4R = 9, "feat4.R";
    F16L = 10, "feat16.L";
    F8L = 11, "feat8.L";
    F4L = 12, "feat4.L";
    CTX16 = 13, "context16";
    CTX8 = 14, "context8";
    CTX4 = 15, "context4";
    VOL16 = 16, "volume16";
    REG_A = 17, "reg16.a";
    REG_B = 18, "reg16.b";
    LOGITS = 19, "reg16.logits";
    SCRATCH = 20, "conv.scratch";
    MONO_IN = 21, "mono.input";
    MONO_A = 22, "mono.a";
    MONO_B = 23, "mono.b";
    MONO_RAW = 24, "mono.raw";
    DISP_MONO = 25, "mono.disparity";
    MUT_IN = 26, "mutual.input";
    MUT_HID = 27, "mutual.hidden";
    MUT_OUT = 28, "mutual.delta";
    DEM_IN = 29, "dem.input";
    DEM_HID = 30, "dem.hidden";
    SLANT = 31, "dem.slant";
    SLANT_D = 32, "dem.slant.fixed";
    /// The left image's feature-pass buffers (`INPUT`, `STEM`, `FEAT_A`, `FEAT_B` serve the right).
    INPUT_L = 33, "features.chain.L";
    STEM_L = 34, "trunk4.L";
    FEAT_A_L = 35, "features.ping.L";
    FEAT_B_L = 36, "features.pong.L";
    /// The line buffers of the 1/4 feature chain when it runs again before the 1/4 stage.
    F4_CHAIN = 37, "features.chain.again.L";
    F4_CHAIN_R = 38, "features.chain.again.R";
    /// The 1/4 trunk of the right image computed again (`TRUNK4L` serves the left one).
    TRUNK4R = 39, "trunk4.again.R";
}

/// The context buffer of a scale.
pub const fn ctx_buf(s: Scale) -> BufId {
    match s {
        Scale::S16 => CTX16,
        Scale::S8 => CTX8,
        Scale::S4 => CTX4,
    }
}

/// The kinds of per-scale buffers: `gru_buf(s, G_*)`.
macro_rules! gru_buffers {
    ($($(#[$doc:meta])* $konst:ident = $variant:ident, $name:literal;)*) => {
        /// A kind of per-scale buffer (the ConvGRU's and the UGRSM's).
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        #[repr(u8)]
        pub enum GruBuf {
            $($(#[$doc])* $variant,)*
        }

        impl GruBuf {
            pub const ALL: [GruBuf; GRU_COUNT as usize] = [$(GruBuf::$variant,)*];
            pub const fn name(self) -> &'static str {
                match self {
                    $(GruBuf::$variant => $name,)*
                }
            }
        }

        $(pub const $konst: GruBuf = GruBuf::$variant;)*
    };
}

/// Per-scale buffers: `GRU_BASE + scale_index * GRU_COUNT + kind`.
pub const GRU_BASE: u8 = 40;
pub const GRU_COUNT: u8 = 19;

gru_buffers! {
    G_DISP = Disp, "disparity";
    G_HX = Hx, "gru.hx";
    /// fp16: the old h while hx holds `r ⊙ h` (steps +3..+5).
    G_HPREV = HPrev, "gru.h_prev";
    G_GEODN = GeoDn, "gru.geometry";
    G_POS = Pos, "gru.positions";
    /// Separable scales: `r ⊙ h` (hx keeps h; convq's bands feed the update directly).
    G_RH = Rh, "gru.rh";
    G_Z = Z, "gru.z";
    /// int8: `(1 − z) ⊙ h`, the update's first term (steps +2..+5).
    G_ZINV = Zinv, "gru.one_minus_z_h";
    G_Q = Q, "gru.q";
    G_DWTMP = DwTmp, "gru.band";
    G_HEAD = Head, "gru.head";
    G_DD = Dd, "gru.delta";
    G_PRED = Pred, "ugrsm.pred";
    G_UIN = Uin, "ugrsm.input";
    G_UHID = Uhid, "ugrsm.hidden";
    G_U = U, "uncertainty";
    G_OFF = Off, "ugrsm.offset";
    G_CENTER = Center, "ugrsm.center";
    G_LV = Lv, "local_volume";
}

pub const fn gru_buf(s: Scale, k: GruBuf) -> BufId {
    BufId(GRU_BASE + s.index() as u8 * GRU_COUNT + k as u8)
}

impl core::fmt::Display for BufId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match buffer_name(*self) {
            (n, Some(s)) => write!(f, "{n}@1/{}", s.factor()),
            (n, None) => f.write_str(n),
        }
    }
}

// ---- Schedule steps --------------------------------------------------------------------
/// Feature pass of the right image (sub-steps 0..8), then of the left image: +0 stem,
/// then per scale 4, 8, 16: +1/+3/+5 the down block's depthwise conv (stride 2), +2/+4/+6
/// its pointwise conv, the res block, the trunk and the head.
pub const STEP_FEAT_R: u16 = 0;
pub const STEP_FEAT_L: u16 = 8;
pub const STEP_VOL: u16 = 17;
pub const STEP_REG: u16 = 18;
pub const STEP_SOFTMAX: u16 = 19;
/// UGRSM at a scale: +0 D_pred, +1 input, +2 hidden, +3 U / offset / centre, +4 local volume.
pub const fn step_ugrsm(s: Scale) -> u16 {
    match s {
        Scale::S16 => 20,
        Scale::S8 => 32,
        Scale::S4 => 50,
    }
}
/// The context of a scale, computed just before its ConvGRU (the trunk it reads stays
/// live until then, the context only for that GRU).
pub const fn step_context(s: Scale) -> u16 {
    step_gru(s) - 1
}
/// ConvGRU at a scale; sub-steps of one iteration: +0 lookup, +1 motion encoder, +2 z,
/// +3 r, +4 q, +5 update, +6 head. Temporaries never cross iterations.
pub const fn step_gru(s: Scale) -> u16 {
    match s {
        Scale::S16 => 24,
        Scale::S8 => 40,
        Scale::S4 => 56,
    }
}
/// The mono head, between the 1/8 and the 1/4 stages (it reads features only).
pub const STEP_MONO_HEAD: u16 = 48;
/// The 1/4 features of the left image and the 1/4 context, computed again from the image
/// (stem → res4 in line buffers, then head4 and cnet4), just before the mono head.
pub const STEP_F4_L: u16 = 47;
/// The 1/4 features of the right image, computed again just before the 1/4 UGRSM.
pub const STEP_F4_R: u16 = 49;
/// The mono fit is `STEP_MONO + 5`.
pub const STEP_MONO: u16 = 64;
pub const STEP_MUTUAL: u16 = 72;
pub const STEP_DEM: u16 = 80;
pub const STEP_COUNT: u16 = 88;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PlanEntry {
    pub id: BufId,
    /// Footprint in the arena (the length rounded up to [`ALIGN`]).
    pub bytes: usize,
    /// Exact length the schedule uses (regions are handed out with this length).
    pub len: usize,
    pub offset: usize,
    pub first_step: u16,
    pub last_step: u16,
}

#[derive(Clone, Copy, Debug)]
pub struct Plan {
    pub entries: [PlanEntry; MAX_BUFFERS],
    pub count: usize,
    /// Bytes from the (aligned) arena start to the end of the last buffer.
    pub arena_bytes: usize,
    /// The largest total of buffers live at one step.
    pub lower_bound: usize,
    /// Rows per band of the 1/16, 1/8 and 1/4 ConvGRU stages (index [`Scale::index`]);
    /// 0 where the stage runs on whole-frame maps.
    pub gru_band: [usize; 3],
    /// Rows of the 1/4 map per wave of the mono head's chain (the map's height: one wave).
    pub mono_band: usize,
    /// Input rows per wave of the 1/4 feature chain ([`feat_band_rows`]).
    pub feat_band: usize,
    /// Position in `entries` of each buffer id ([`BufId::index`]; `NO_SLOT`: not planned),
    /// so [`Plan::entry`] is one index.
    slots: [u8; BUF_SLOTS],
}

/// Buffer ids a plan can hold: the globals and three scales of per-scale buffers.
const BUF_SLOTS: usize = GRU_BASE as usize + 3 * GRU_COUNT as usize;
const NO_SLOT: u8 = u8::MAX;
const _: () = assert!(MAX_BUFFERS < NO_SLOT as usize);

const EMPTY: PlanEntry = PlanEntry { id: BufId(0), bytes: 0, len: 0, offset: 0, first_step: 0, last_step: 0 };

/// Pixels of a padded frame at down-sampling factor `f`.
const fn pixels(width: usize, height: usize, f: usize) -> usize {
    (width / f).saturating_mul(height / f)
}

/// Saturating products: sizes of absurd frames saturate at `usize::MAX` (and the plan then
/// reports [`Plan::overflowed`]) instead of wrapping or panicking.
const fn m2(a: usize, b: usize) -> usize {
    a.saturating_mul(b)
}
const fn m3(a: usize, b: usize, c: usize) -> usize {
    a.saturating_mul(b).saturating_mul(c)
}
const fn m4(a: usize, b: usize, c: usize, d: usize) -> usize {
    a.saturating_mul(b).saturating_mul(c).saturating_mul(d)
}

const fn align_up(v: usize) -> usize {
    v.saturating_add(ALIGN - 1) / ALIGN * ALIGN
}

/// The largest arena a plan may ask for: no Rust object can be larger than `isize::MAX`.
pub const MAX_ARENA_BYTES: usize = isize::MAX as usize;

const fn min(a: usize, b: usize) -> usize {
    if a < b {
        a
    } else {
        b
    }
}

const fn max(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

struct Builder {
    entries: [PlanEntry; MAX_BUFFERS],
    count: usize,
}

impl Builder {
    const fn push(&mut self, id: BufId, bytes: usize, first: u16, last: u16) {
        if bytes == 0 {
            return;
        }
        // A plan that outgrew its capacity is an engine bug: fail loudly (at compile time
        // where `arena_size` sizes a static) rather than drop a buffer.
        assert!(self.count < MAX_BUFFERS, "plan: raise MAX_BUFFERS");
        self.entries[self.count] = PlanEntry { id, bytes: align_up(bytes), len: bytes, offset: 0, first_step: first, last_step: last };
        self.count += 1;
    }
}

/// Scratch of the int8 im2col convolution: the largest `k·k·c_in/groups × COLS` byte patch
/// over the network's non-pointwise, non-depthwise convs (see `kernels::int8::conv2d`).
/// The UGRSM buffers of scale `i` (1/8 or 1/4), the same in the banded and whole-frame
/// schedules: D_pred, the head's input and hidden maps, U (the 1/4 one lives on to the DEM's
/// uncertainty output), the offset and the centre the GRU's lookups use.
const fn push_ugrsm(b: &mut Builder, cfg: &Config, i: usize, px: usize, e: usize) {
    let s = Scale::ALL[i];
    let (u, g) = (step_ugrsm(s), step_gru(s));
    b.push(gru_buf(s, G_PRED), m2(px, DISP_BYTES), u, u + 3);
    b.push(gru_buf(s, G_UIN), m3(cfg.stages[i].feat as usize + 1, px, e), u + 1, u + 2);
    b.push(gru_buf(s, G_UHID), m3(cfg.unc as usize, px, e), u + 2, u + 3);
    let u_last = if i == 2 { STEP_DEM + 3 } else { u + 3 };
    b.push(gru_buf(s, G_U), m2(px, e), u + 3, u_last);
    b.push(gru_buf(s, G_OFF), m2(px, e), u + 3, u + 3);
    b.push(gru_buf(s, G_CENTER), m2(px, DISP_BYTES), u + 3, g + 6);
}

const fn im2col_scratch(cfg: &Config, precision: Precision) -> usize {
    if let Precision::Fp16 = precision {
        return 0;
    }
    // Largest fan-in of a full 3×3 conv in the table (the im2col path is used for
    // non-depthwise k > 1 or strided convs).
    let mut fan = 9 * cfg.c_in as usize;
    let mut i = 0;
    while i < 3 {
        let st = &cfg.stages[i];
        let gin = (st.hidden + st.motion + 1) as usize;
        fan = max(fan, 9 * st.trunk as usize); // heads and context
        if !st.separable {
            fan = max(fan, 9 * gin);
            fan = max(fan, 9 * st.hidden as usize);
        }
        fan = max(fan, m3(st.motion_kernel as usize, st.motion_kernel as usize, cfg.geo_channels(Scale::ALL[i]) + 1));
        fan = max(fan, 9 * (st.feat as usize + 1));
        i += 1;
    }
    fan = max(fan, 9 * cfg.mono_in());
    fan = max(fan, 9 * (2 * cfg.stages[2].feat as usize + 2));
    fan = max(fan, 9 * max(max(cfg.unc as usize, cfg.head as usize), max(cfg.mutual as usize, cfg.dem as usize)));
    fan = max(fan, 9 * max(cfg.mono[0] as usize, cfg.mono[1] as usize));
    // One patch per output pixel of the im2col kernel's block (`kernels::int8::IM2COL_COLS`).
    m2(fan, crate::kernels::int8::IM2COL_COLS)
}

/// The plan for a padded frame of `width × height` (multiples of 16), the ConvGRU stages
/// in bands of [`default_band_rows`] rows of the 1/4 map.
pub const fn plan(cfg: &Config, width: usize, height: usize, precision: Precision) -> Plan {
    plan_banded(cfg, width, height, precision, default_band_rows(cfg, width, height))
}

/// The smallest rows per band (each ConvGRU band reads two rows of the previous band's
/// old hidden state, which must not yet be overwritten).
pub const MIN_BAND_ROWS: usize = 2;

/// Input rows per wave of the feature chain (stem → res4): 4 input rows per row of the
/// 1/4 map, half the band rows' worth (at least 2 rows of the 1/4 map); the whole image
/// where the 1/4 stage runs whole-frame.
pub const fn feat_band_rows(height: usize, band_rows: usize) -> usize {
    if band_rows >= height / 4 {
        return height;
    }
    4 * max(band_rows / 2, MIN_BAND_ROWS)
}

/// The 1/4 feature chain of §1: stem (stride 2), down4.dw (stride 2), down4.pw, res4.dw, res4.pw.
pub(crate) const fn feature_chain(cfg: &Config) -> [ChainLayer; 5] {
    let (c, st, t4) = (cfg.c_in as usize, cfg.stem as usize, cfg.stages[2].trunk as usize);
    [ChainLayer::new(c, st, 3, 2), ChainLayer::new(st, st, 3, 2), ChainLayer::new(st, t4, 1, 1), ChainLayer::new(t4, t4, 3, 1), ChainLayer::new(t4, t4, 1, 1)]
}

/// The band height the plan picks: rows of the 1/4 map per band (see [`plan_banded`]).
/// 4 rows: at 320×240 the int8 arena is 467.3 KiB for 12.2 % more conv MACs than the layer
/// table's (each output once; 5 rows 472.4 KiB / 10.8 %, 6 rows 484.8 KiB / 9.4 %, the
/// issue's budget for recomputed halos is 15 %); `host-sim memory --band-rows N --macs`
/// shows the trade.
pub const fn default_band_rows(_cfg: &Config, _width: usize, _height: usize) -> usize {
    4
}

/// Rows per band of the ConvGRU stage of `s` for `band_rows` rows of the 1/4 map, or 0 where
/// it runs whole-frame: the 1/16 stage always (its maps are small and its volume is whole
/// anyway), a stage of full 3×3 convs at 1/8 (a conv over a band computes its two halo rows
/// too, and full convs are where the MACs are: whole, it adds no more arena than the 1/4
/// stage needs), and any stage whose map is not taller than one band.
pub const fn gru_band_rows(cfg: &Config, s: Scale, height: usize, band_rows: usize) -> usize {
    let rows = match s {
        Scale::S16 => return 0,
        Scale::S8 if !cfg.stages[1].separable => return 0,
        Scale::S8 | Scale::S4 => band_rows,
    };
    let rows = max(rows, MIN_BAND_ROWS);
    if rows >= height / s.factor() {
        0
    } else {
        rows
    }
}

/// Row counts of one ConvGRU band of `rows` output rows in a map of `h` rows: the rows the
/// lookup and motion encoder cover (`a` = 2 + motion_kernel/2 either side), the rows the
/// gates' input `[h | x]` covers (2 either side: convr → r ⊙ h → convq) and the rows r ⊙ h
/// covers (1 either side); each clipped to the map.
pub const fn gru_band_spans(cfg: &Config, s: Scale, rows: usize, h: usize) -> (usize, usize, usize) {
    let a = 2 + cfg.stages[s.index()].motion_kernel as usize / 2;
    (min(rows + 2 * a, h), min(rows + 4, h), min(rows + 2, h))
}

/// Elements of the band region of a banded ConvGRU scale (see `stages::gru` for its layout).
pub const fn gru_band_len(cfg: &Config, s: Scale, w: usize, h: usize, rows: usize) -> usize {
    let st = &cfg.stages[s.index()];
    let (hd, m, feat) = (st.hidden as usize, st.motion as usize, st.feat as usize);
    let gin = hd + m + 1;
    let (na, n2, n1) = gru_band_spans(cfg, s, rows, h);
    let gk = st.groups as usize * cfg.candidates(s);
    let geo1 = cfg.geo_channels(s) + 1;
    let ctx = if st.separable { st.trunk as usize + hd } else { hd };
    let head = cfg.head as usize;
    let pending = m3(hd, rows, w);
    let x = m3(gin, n2, w);
    let phase1 = m2(gk, na).saturating_add(max(m3(2, feat, na), m2(geo1 + m, na))).saturating_mul(w);
    let conv_tmp = m2(max(max(gin, hd), head), n2).saturating_mul(w);
    let phase2 = max(conv_tmp, m3(ctx, n1, w)).saturating_add(m3(2 * hd, rows, w)).saturating_add(m3(gin, n1, w));
    let head_pass = m2(hd, n2).saturating_add(conv_tmp / w).saturating_add(m2(head + 1, n1)).saturating_mul(w);
    max(pending.saturating_add(x).saturating_add(max(phase1, phase2)), head_pass)
}

/// The plan with the ConvGRU stages of 1/8 and 1/4 in bands of `band_rows` rows (see
/// [`gru_band_rows`]); `band_rows ≥ height / 4` is the
/// whole-frame schedule. Outputs are bit-identical for every band height.
pub const fn plan_banded(cfg: &Config, width: usize, height: usize, precision: Precision, band_rows: usize) -> Plan {
    let e = precision.element_bytes();
    let gru_band = [gru_band_rows(cfg, Scale::S16, height, band_rows), gru_band_rows(cfg, Scale::S8, height, band_rows), gru_band_rows(cfg, Scale::S4, height, band_rows)];
    let mut b = Builder { entries: [EMPTY; MAX_BUFFERS], count: 0 };
    let [s16, s8, s4] = cfg.stages;
    let (t4, t8, t16) = (s4.trunk as usize, s8.trunk as usize, s16.trunk as usize);

    // Feature passes (§1), right image first, then the left: the 1/4 trunk streams out of
    // the chain stem → down4 → res4 (`Blocks::chain_bands`) into a transient whole map, the
    // 1/8 and 1/16 stages follow on whole maps. The 1/4 features and context are computed
    // again from the images just before the 1/4 stage (`STEP_F4_L`, `STEP_F4_R`), so no 1/4
    // map is kept through the 1/16 and 1/8 stages.
    let (h4, w4) = (height / 4, width / 4);
    let feat_band = feat_band_rows(height, band_rows);
    let chain4 = m2(chain_len(&feature_chain(cfg), feat_band, height, width), e);
    let mut ping = max(m2(t4, pixels(width, height, 8)), m2(t8, pixels(width, height, 8)));
    ping = max(ping, max(m2(t8, pixels(width, height, 16)), m2(t16, pixels(width, height, 16))));
    let mut k = 0;
    while k < 2 {
        let (f0, ids) = if k == 0 { (STEP_FEAT_R, [INPUT, STEM, FEAT_A, FEAT_B]) } else { (STEP_FEAT_L, [INPUT_L, STEM_L, FEAT_A_L, FEAT_B_L]) };
        b.push(ids[0], chain4, f0, f0 + 2);
        b.push(ids[1], m3(t4, pixels(width, height, 4), e), f0, f0 + 3);
        b.push(ids[2], m2(ping, e), f0 + 3, f0 + 6);
        b.push(ids[3], m2(ping, e), f0 + 3, f0 + 6);
        k += 1;
    }
    b.push(F4_CHAIN, chain4, STEP_F4_L, STEP_F4_L);
    b.push(TRUNK4L, m3(t4, pixels(width, height, 4), e), STEP_F4_L, STEP_F4_L);
    b.push(F4_CHAIN_R, chain4, STEP_F4_R, STEP_F4_R);
    b.push(TRUNK4R, m3(t4, pixels(width, height, 4), e), STEP_F4_R, STEP_F4_R);
    b.push(TRUNK8L, m3(t8, pixels(width, height, 8), e), STEP_FEAT_L + 4, step_context(Scale::S8));
    b.push(TRUNK16L, m3(t16, pixels(width, height, 16), e), STEP_FEAT_L + 6, step_context(Scale::S16));
    b.push(F16R, m3(s16.feat as usize, pixels(width, height, 16), e), STEP_FEAT_R + 6, STEP_VOL);
    // A banded 1/8 ConvGRU samples its local volume from the features band by band.
    let f8r_last = if gru_band[1] > 0 { step_gru(Scale::S8) + 6 } else { step_ugrsm(Scale::S8) + 4 };
    b.push(F8R, m3(s8.feat as usize, pixels(width, height, 8), e), STEP_FEAT_R + 4, f8r_last);
    b.push(F4R, m3(s4.feat as usize, pixels(width, height, 4), e), STEP_F4_R, STEP_MUTUAL + 2);
    b.push(F16L, m3(s16.feat as usize, pixels(width, height, 16), e), STEP_FEAT_L + 6, STEP_VOL);
    b.push(F8L, m3(s8.feat as usize, pixels(width, height, 8), e), STEP_FEAT_L + 4, STEP_MONO_HEAD);
    b.push(F4L, m3(s4.feat as usize, pixels(width, height, 4), e), STEP_F4_L, STEP_DEM + 1);

    // Context per scale, read by that scale's GRU: [h0 | cz | cr | cq] after a full conv;
    // after a separable block only its depthwise output (trunk channels), the pointwise
    // rows of each part being applied when a gate reads them.
    let mut i = 0;
    while i < 3 {
        let s = Scale::ALL[i];
        let st = &cfg.stages[i];
        let c = if st.separable { st.trunk as usize } else { 4 * st.hidden as usize };
        let first = if i == 2 { STEP_F4_L } else { step_context(s) };
        b.push(ctx_buf(s), m3(c, pixels(width, height, s.factor()), e), first, step_gru(s) + 6);
        i += 1;
    }

    // 1/16 volume and its regularisation.
    let d16 = cfg.d16();
    b.push(VOL16, m4(s16.groups as usize, d16, pixels(width, height, 16), e), STEP_VOL, step_gru(Scale::S16) + 6);
    b.push(REG_A, m4(cfg.reg3d as usize, d16, pixels(width, height, 16), e), STEP_REG, STEP_REG);
    b.push(REG_B, m4(cfg.reg3d as usize, d16, pixels(width, height, 16), e), STEP_REG, STEP_REG);
    b.push(LOGITS, m3(d16, pixels(width, height, 16), e), STEP_REG, STEP_SOFTMAX);
    b.push(SCRATCH, im2col_scratch(cfg, precision), 0, STEP_COUNT - 1);

    // Per-scale UGRSM and ConvGRU buffers.
    let mut i = 0;
    while i < 3 {
        let s = Scale::ALL[i];
        let st = &cfg.stages[i];
        let px = pixels(width, height, s.factor());
        let (h, m) = (st.hidden as usize, st.motion as usize);
        let g = step_gru(s);
        let u = step_ugrsm(s);
        let gin = h + m + 1;
        // The disparity lives from its creation to its reading by the next scale's D_pred
        // (the 1/4 one until the DEM).
        let disp_first = if i == 0 { STEP_SOFTMAX } else { u + 3 };
        let disp_last = match s {
            Scale::S16 => step_ugrsm(Scale::S8),
            Scale::S8 => step_ugrsm(Scale::S4),
            Scale::S4 => STEP_DEM + 3,
        };
        b.push(gru_buf(s, G_DISP), m2(px, DISP_BYTES), disp_first, disp_last);
        let rows = gru_band[i];
        if rows > 0 {
            // Banded: only h is whole; everything else of an iteration lives in the band
            // region (the local volume is sampled there too, band by band).
            let hs = height / s.factor();
            let w = width / s.factor();
            b.push(gru_buf(s, G_HX), m3(h, px, e), g, g + 6);
            b.push(gru_buf(s, G_POS), m3(gru_band_spans(cfg, s, rows, hs).0, w, DISP_BYTES), g, g + 6);
            b.push(gru_buf(s, G_DWTMP), m2(gru_band_len(cfg, s, w, hs, rows), e), g, g + 6);
            push_ugrsm(&mut b, cfg, i, px, e);
            i += 1;
            continue;
        }
        b.push(gru_buf(s, G_HX), m3(gin, px, e), g, g + 6);
        b.push(gru_buf(s, G_GEODN), m3(cfg.geo_channels(s) + 1, px, e), g, g + 1);
        b.push(gru_buf(s, G_POS), m2(px, DISP_BYTES), g, g);
        // The gates write their conv outputs in place: z, r (into q's buffer, before q),
        // q; hx holds [r ⊙ h | x] for convq, so the update keeps one more h-sized term.
        // Separable scales run in row bands: z (int8: its pre-activation) and r ⊙ h only.
        b.push(gru_buf(s, G_Z), m3(h, px, e), g + 2, g + 5);
        if st.separable {
            b.push(gru_buf(s, G_RH), m3(h, px, e), g + 3, g + 5);
        } else {
            match precision {
                Precision::Int8 => b.push(gru_buf(s, G_ZINV), m3(h, px, e), g + 2, g + 5),
                Precision::Fp16 => b.push(gru_buf(s, G_HPREV), m3(h, px, e), g + 3, g + 5),
            }
            b.push(gru_buf(s, G_Q), m3(h, px, e), g + 3, g + 5);
        }
        // Row bands of the separable gate and head blocks and of the context's pointwise
        // parts (a token 16 bytes for full convs, so the schedule can name it uniformly).
        let w = width / s.factor();
        // convq's bands and the context rows its update reads are used together.
        let band = max(band_len(gin, h, 3, w), band_len(h, cfg.head as usize, 3, w)).saturating_add(m3(st.trunk as usize + h, BAND_ROWS, w));
        b.push(gru_buf(s, G_DWTMP), if st.separable { m2(band, e) } else { ALIGN }, g, g + 6);
        b.push(gru_buf(s, G_HEAD), m3(cfg.head as usize, px, e), g + 6, g + 6);
        b.push(gru_buf(s, G_DD), m2(px, e), g + 6, g + 6);
        if i > 0 {
            push_ugrsm(&mut b, cfg, i, px, e);
            b.push(gru_buf(s, G_LV), m4(st.groups as usize, cfg.candidates(s), px, e), u + 4, g + 6);
        }
        i += 1;
    }

    // Mono head (one step between the 1/8 and 1/4 stages; its output lives to the fit at
    // STEP_MONO + 5), mutual refinement, DEM.
    let p4 = pixels(width, height, 4);
    let f4 = s4.feat as usize;
    // The mono head's chain streams through line buffers (`Blocks::chain_bands`) and the
    // up-sampled F8 rows of its input.
    // Each wave's convs compute two rows they cannot keep, so the mono chain (whose arena
    // peak is below the 1/4 stage's) takes twice the band rows per wave.
    let mono_band = if band_rows < h4 { min(max(band_rows, MIN_BAND_ROWS).saturating_mul(2), h4) } else { h4 };
    let [mo0, mo1, mo2] = [cfg.mono[0] as usize, cfg.mono[1] as usize, cfg.mono[2] as usize];
    let chain = chain_len(&[ChainLayer::new(cfg.mono_in(), mo0, 3, 1), ChainLayer::new(mo0, mo1, 3, 1), ChainLayer::new(mo1, mo2, 3, 1), ChainLayer::new(mo2, 1, 3, 1)], mono_band, h4, w4);
    let mono_tmp = mono_input_tmp(cfg.stages[1].feat as usize, mono_band, h4, w4);
    b.push(MONO_IN, m2(chain.saturating_add(mono_tmp), e), STEP_MONO_HEAD, STEP_MONO_HEAD);
    b.push(MONO_RAW, m2(p4, e), STEP_MONO_HEAD, STEP_MONO + 5);
    b.push(DISP_MONO, m2(p4, DISP_BYTES), STEP_MONO + 5, STEP_MUTUAL + 2);
    // MUT_IN is also the f32 scratch of the mono fit (+5).
    b.push(MUT_IN, max(m3(2 * f4 + 2, p4, e), m3(2, p4, DISP_BYTES)), STEP_MONO + 5, STEP_MUTUAL + 1);
    b.push(MUT_HID, m3(cfg.mutual as usize, p4, e), STEP_MUTUAL + 1, STEP_MUTUAL + 1);
    b.push(MUT_OUT, m3(2, p4, e), STEP_MUTUAL + 1, STEP_MUTUAL + 2);
    b.push(DEM_IN, m3(f4 + 1, p4, e), STEP_DEM, STEP_DEM + 2);
    b.push(DEM_HID, m3(cfg.dem as usize, p4, e), STEP_DEM, STEP_DEM + 2);
    b.push(SLANT, m3(2, p4, e), STEP_DEM, STEP_DEM + 3);
    b.push(SLANT_D, m3(2, p4, DISP_BYTES), STEP_DEM + 3, STEP_DEM + 3);

    place(b.entries, b.count, gru_band, mono_band, feat_band)
}

/// Greedy passes per placement strategy at most (each an O(n²) pass over the plan's
/// buffers, a strategy stops at the lower bound).
const PLACEMENT_PASSES: usize = 48;

/// The placement strategies [`place`] runs, best kept: (initial order, promotion). Initial
/// order 0 is the largest bytes × steps first, 1 the largest first (TFLite-Micro's greedy
/// order); promotion `f` moves the buffer that ends highest to `f/4` of its position in the
/// order. Chosen on the default config's plans (int8 and fp16) at 320×240 (band rows 4–6),
/// 640×480, 1248×384 and 320×960: the best of the four is within 1.035 × the lower bound at
/// each of them; a single strategy was up to 1.124 at some.
const PLACEMENT_STRATEGIES: [(u8, u8); 4] = [(0, 0), (0, 1), (0, 2), (1, 1)];

/// Greedy placement with promotion. A pass places the buffers in order, each at the lowest
/// offset where it collides with no placed buffer live at an overlapping step (TFLite-Micro's
/// greedy planner). The buffer that ends highest is then moved toward the front of the order
/// and the pass repeated: a small buffer that lives long is otherwise placed after the
/// larger ones and lands on top of the arena (the 1/4 mono output over the 1/4 stage). The
/// smallest arena of all passes of all [`PLACEMENT_STRATEGIES`] wins (ties: the earliest),
/// so the plan is deterministic and never worse than the plain greedy one.
const fn place(mut entries: [PlanEntry; MAX_BUFFERS], count: usize, gru_band: [usize; 3], mono_band: usize, feat_band: usize) -> Plan {
    let mut scratch_idx = MAX_BUFFERS;
    let mut q = 0;
    while q < count {
        if entries[q].id.0 == SCRATCH.0 {
            scratch_idx = q;
        }
        q += 1;
    }
    // The best order found (re-placed at the end: an order is smaller than a copy of the
    // entries, which matters on an MCU's stack at engine creation).
    let mut best_order = [0usize; MAX_BUFFERS];
    let mut best_top = usize::MAX;
    let mut n_all = 0;
    // Every pass works on `entries` itself (no copy: an MCU's stack holds this at engine
    // creation): a pass sets each buffer's offset before any later buffer of the pass reads
    // it, so what an earlier pass left is never read.
    // No placement ends below the most bytes live at one step: a strategy that reaches it stops.
    let scratch_bytes = if scratch_idx < MAX_BUFFERS { entries[scratch_idx].bytes } else { 0 };
    let bound = lower_bound(&entries, count).saturating_sub(scratch_bytes);
    let mut strategy = 0;
    while strategy < PLACEMENT_STRATEGIES.len() && (strategy == 0 || best_top > bound) {
        let (key, promote) = PLACEMENT_STRATEGIES[strategy];
        // The initial order: every buffer but the conv scratch (live at every step, placed
        // after all others below), by `key`, largest first (ties: lowest index).
        let mut order = [0usize; MAX_BUFFERS];
        let mut n = 0;
        let mut taken = [false; MAX_BUFFERS];
        loop {
            let mut best = MAX_BUFFERS;
            let mut j = 0;
            while j < count {
                if !taken[j] && j != scratch_idx && (best == MAX_BUFFERS || order_key(&entries[j], key) > order_key(&entries[best], key)) {
                    best = j;
                }
                j += 1;
            }
            if best == MAX_BUFFERS {
                break;
            }
            taken[best] = true;
            order[n] = best;
            n += 1;
        }
        let mut pass = 0;
        while pass < PLACEMENT_PASSES {
            let top = place_in_order(&mut entries, &order, n);
            // (The very first pass always counts: a saturated size still yields a plan.)
            if top < best_top || (strategy == 0 && pass == 0) {
                best_top = top;
                best_order = order;
                n_all = n;
            }
            if best_top <= bound {
                break;
            }
            // The buffer that ends highest (ties: lowest index) moves toward the front.
            let mut t = 0;
            let mut k = 1;
            while k < n {
                let (e, et) = (&entries[order[k]], &entries[order[t]]);
                let (end, end_t) = (e.offset.saturating_add(e.bytes), et.offset.saturating_add(et.bytes));
                if end > end_t || (end == end_t && order[k] < order[t]) {
                    t = k;
                }
                k += 1;
            }
            if t == 0 {
                break;
            }
            let moved = order[t];
            let to = t * promote as usize / 4;
            let mut i = t;
            while i > to {
                order[i] = order[i - 1];
                i -= 1;
            }
            order[to] = moved;
            pass += 1;
        }
        strategy += 1;
    }
    // (No buffer placed: the pass returns 0.)
    let mut arena = place_in_order(&mut entries, &best_order, n_all);
    // The scratch ends the arena, so the engine can hand it out beside any set of regions.
    if scratch_idx < MAX_BUFFERS {
        entries[scratch_idx].offset = arena;
        arena = arena.saturating_add(entries[scratch_idx].bytes);
    }
    // Buffer id → entry (the first entry of an id, as a search would find).
    let mut slots = [NO_SLOT; BUF_SLOTS];
    let mut k = 0;
    while k < count {
        let id = entries[k].id.0 as usize;
        if id < BUF_SLOTS && slots[id] == NO_SLOT {
            slots[id] = k as u8;
        }
        k += 1;
    }
    Plan { entries, count, arena_bytes: arena, lower_bound: lower_bound(&entries, count), gru_band, mono_band, feat_band, slots }
}

/// A buffer's placement key: bytes × steps live (`key` 0) or bytes (1).
const fn order_key(e: &PlanEntry, key: u8) -> usize {
    if key == 0 {
        e.bytes.saturating_mul((e.last_step - e.first_step) as usize + 1)
    } else {
        e.bytes
    }
}

/// One greedy pass: `order[..n]` placed in turn, each at the lowest offset among {0} ∪ {end
/// of a placed, time-overlapping buffer} that fits; returns the highest end. Each buffer is
/// checked against the placed buffers live with it only (listed once per buffer), which keeps
/// the passes cheap enough for engine creation on an MCU.
const fn place_in_order(entries: &mut [PlanEntry; MAX_BUFFERS], order: &[usize; MAX_BUFFERS], n: usize) -> usize {
    let mut top = 0;
    let mut done = 0;
    let mut live = [0usize; MAX_BUFFERS];
    while done < n {
        let idx = order[done];
        let mut m = 0;
        let mut i = 0;
        while i < done {
            if overlaps_in_time(&entries[order[i]], &entries[idx]) {
                live[m] = order[i];
                m += 1;
            }
            i += 1;
        }
        let bytes = entries[idx].bytes;
        let mut chosen = usize::MAX;
        let mut c = 0;
        while c <= m {
            let cand = if c == 0 { 0 } else { entries[live[c - 1]].offset.saturating_add(entries[live[c - 1]].bytes) };
            if cand < chosen {
                let mut ok = true;
                let mut j = 0;
                while j < m {
                    let o = &entries[live[j]];
                    if cand < o.offset.saturating_add(o.bytes) && o.offset < cand.saturating_add(bytes) {
                        ok = false;
                        break;
                    }
                    j += 1;
                }
                if ok {
                    chosen = cand;
                }
            }
            c += 1;
        }
        entries[idx].offset = chosen;
        top = max(top, chosen.saturating_add(bytes));
        done += 1;
    }
    top
}

const fn overlaps_in_time(a: &PlanEntry, b: &PlanEntry) -> bool {
    a.first_step <= b.last_step && b.first_step <= a.last_step
}

const fn lower_bound(entries: &[PlanEntry; MAX_BUFFERS], count: usize) -> usize {
    let mut best = 0;
    let mut s = 0;
    while s < STEP_COUNT {
        let mut sum: usize = 0;
        let mut i = 0;
        while i < count {
            if entries[i].first_step <= s && s <= entries[i].last_step {
                sum = sum.saturating_add(entries[i].bytes);
            }
            i += 1;
        }
        best = max(best, sum);
        s += 1;
    }
    best
}

/// Bytes a caller must provide for a frame (the plan plus slack to align the arena start).
///
/// `const`, for statics. It never panics: for a frame so large that its plan overflows
/// ([`Plan::overflowed`]) it returns `usize::MAX`, which no static can be (a compile-time
/// refusal) and no arena matches (`ArenaTooSmall`). At run time prefer [`try_arena_size`].
pub const fn arena_size(cfg: &Config, width: usize, height: usize, precision: Precision) -> usize {
    let p = plan(cfg, width, height, precision);
    if p.overflowed() {
        return usize::MAX;
    }
    p.arena_bytes.saturating_add(ALIGN - 1)
}

/// [`arena_size`] of the plan with `band_rows` rows of the 1/4 map per band ([`plan_banded`]).
pub const fn arena_size_banded(cfg: &Config, width: usize, height: usize, precision: Precision, band_rows: usize) -> usize {
    let p = plan_banded(cfg, width, height, precision, band_rows);
    if p.overflowed() {
        return usize::MAX;
    }
    p.arena_bytes.saturating_add(ALIGN - 1)
}

/// [`arena_size`] for a config and frame the engines accept: an invalid config, a frame
/// size [`super::check_frame`] refuses, or a plan that overflows is an error value.
pub fn try_arena_size(cfg: &Config, width: usize, height: usize, precision: Precision) -> Result<usize, super::EngineError> {
    try_arena_size_banded(cfg, width, height, precision, default_band_rows(cfg, width, height))
}

/// [`try_arena_size`] of the plan with `band_rows` rows of the 1/4 map per band.
pub fn try_arena_size_banded(cfg: &Config, width: usize, height: usize, precision: Precision, band_rows: usize) -> Result<usize, super::EngineError> {
    super::check_config(cfg)?;
    super::check_frame(width, height)?;
    let p = plan_banded(cfg, width, height, precision, band_rows);
    if p.overflowed() {
        return Err(super::EngineError::PlanOverflow { width, height });
    }
    Ok(p.arena_bytes + (ALIGN - 1))
}

impl Plan {
    /// Whether some size of this plan saturated (an absurd frame or config): such a plan
    /// must not be used, and the engines refuse it.
    pub const fn overflowed(&self) -> bool {
        // Every size saturates at `usize::MAX`, and the arena total is the largest sum.
        self.arena_bytes > MAX_ARENA_BYTES - ALIGN
    }
    pub fn entry(&self, id: BufId) -> Option<&PlanEntry> {
        let i = *self.slots.get(id.0 as usize)?;
        self.entries[..self.count].get(i as usize)
    }
    pub fn entries(&self) -> &[PlanEntry] {
        &self.entries[..self.count]
    }
    /// Rows per band of the ConvGRU stage of `s`, `None` where it runs whole-frame.
    pub const fn gru_band_at(&self, s: Scale) -> Option<usize> {
        match self.gru_band[s.index()] {
            0 => None,
            r => Some(r),
        }
    }
}

/// Human-readable buffer names (for audits, `host-sim memory`), with the scale of a
/// per-scale buffer.
pub const fn buffer_name(id: BufId) -> (&'static str, Option<Scale>) {
    if let Some(n) = global_name(id.0) {
        return (n, None);
    }
    if id.0 >= GRU_BASE && id.0 < GRU_BASE + 3 * GRU_COUNT {
        let k = id.0 - GRU_BASE;
        return (GruBuf::ALL[(k % GRU_COUNT) as usize].name(), Some(Scale::ALL[(k / GRU_COUNT) as usize]));
    }
    ("?", None)
}
