//! `quant::exact` against the f64 formulas it replaces (bit for bit), and the arena plan's
//! overflow handling.

use fixed::types::I32F32;
use proptest::prelude::*;
use urs_core::config::Config;
use urs_core::engine::plan::{plan, Precision};
use urs_core::engine::{arena_size, try_arena_size, EngineError};
use urs_core::kernels::Disp;
use urs_core::quant::exact::{ceil_scaled, ratio_i32f32_bits, ratio_multiplier, round_ne_bits, small_int, Exact};
use urs_core::quant::quantize_multiplier;

/// Positive finite f32 scales over the whole range, subnormals included.
fn scale() -> impl Strategy<Value = f32> {
    prop_oneof![
        (1u32..0x7f80_0000).prop_map(f32::from_bits),
        (0x3000_0000u32..0x4400_0000).prop_map(f32::from_bits),
        (1u32..0x0080_0000).prop_map(f32::from_bits),
    ]
}

fn ex(v: f32) -> Exact {
    Exact::from_f32(v).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20000, ..ProptestConfig::default() })]

    #[test]
    fn ratio_of_two_scales(a in scale(), b in scale()) {
        prop_assert_eq!(ratio_multiplier(ex(a), ex(b)), quantize_multiplier(a as f64 / b as f64));
    }

    #[test]
    fn product_over_scale(a in scale(), b in scale(), c in scale(), cg in 1u64..4096) {
        let want = quantize_multiplier(a as f64 * b as f64 / (cg as f64 * c as f64));
        let got = ratio_multiplier(ex(a).mul(ex(b)).unwrap(), Exact::int(cg).unwrap().mul(ex(c)).unwrap());
        prop_assert_eq!(got, want);
    }

    #[test]
    fn add_params_formulas(a in scale(), b in scale(), o in scale()) {
        let twice_max = 2.0 * (a as f64).max(b as f64);
        let t = ex(a).max(ex(b)).mul(Exact::pow2(1)).unwrap();
        prop_assert_eq!(ratio_multiplier(ex(a), t), quantize_multiplier(a as f64 / twice_max));
        let want = quantize_multiplier(twice_max / ((1u64 << 20) as f64 * o as f64));
        prop_assert_eq!(ratio_multiplier(t, Exact::pow2(20).mul(ex(o)).unwrap()), want);
    }

    #[test]
    fn disparity_multipliers(s in scale(), dmax in 16u64..1024, f in prop::sample::select(vec![4u32, 8, 16])) {
        let norm = dmax as f32 / f as f32;
        let want = quantize_multiplier(1.0 / (65536.0 * norm as f64 * s as f64));
        let n = Exact { mant: dmax, exp: 16 - f.trailing_zeros() as i32 };
        prop_assert_eq!(ratio_multiplier(Exact::pow2(0), n.mul(ex(s)).unwrap()), want);
        let want = quantize_multiplier(s as f64 * 65536.0);
        prop_assert_eq!(ratio_multiplier(ex(s).mul(Exact::pow2(16)).unwrap(), Exact::pow2(0)), want);
    }

    #[test]
    fn fit_min_var(s in scale()) {
        let want = I32F32::saturating_from_num(1e-6 / (s as f64 * s as f64)).to_bits();
        prop_assert_eq!(ratio_i32f32_bits(Exact::from_f64_const(1e-6), ex(s).mul(ex(s)).unwrap()), want);
    }

    #[test]
    fn conf_threshold_ceil(t in (1u32..=0x3f80_0000).prop_map(f32::from_bits)) {
        prop_assert_eq!(ceil_scaled(t, 8), Some((256.0 * t as f64).ceil() as i64));
    }

    #[test]
    fn config_constants_to_disp(v in (0u32..=0x4280_0000).prop_map(f32::from_bits)) {
        let e = Exact::from_f32(v);
        let got = e.map(|e| round_ne_bits(e.mant, e.exp, 16)).unwrap_or(0);
        prop_assert_eq!(got, Disp::saturating_from_num(v).to_bits() as i64);
    }

    /// The config's float range checks, now on the bits, accept exactly what the float
    /// comparisons accept (NaN, ±0, negatives, infinities, subnormals included).
    #[test]
    fn config_range_checks_on_bits(bits in any::<u32>(), edge in prop::sample::select(vec![0u32, 0x8000_0000, 0x3f80_0000, 0x4100_0000, 0x4280_0000, 0x7f80_0000, 0x7fc0_0000, 1]), pick in 0u8..2) {
        let x = f32::from_bits(if pick == 0 { bits } else { edge });
        let mut c = Config::DEFAULT;
        c.conf_threshold = x;
        prop_assert_eq!(c.validate().is_ok(), x > 0.0 && x <= 1.0);
        let mut c = Config::DEFAULT;
        c.stages[1].delta = x;
        prop_assert_eq!(c.validate().is_ok(), x > 0.0 && x <= 8.0);
        let mut c = Config::DEFAULT;
        c.stages[2].offset_max = x;
        prop_assert_eq!(c.validate().is_ok(), x >= 0.0 && x <= 64.0);
        let q = urs_core::quant::QParams { scale: x, zero_point: 0 };
        prop_assert_eq!(q.validate().is_ok(), x.is_finite() && x > 0.0);
    }

    #[test]
    fn zero_points(v in -300i32..300, frac in prop::bool::ANY) {
        let f = if frac { v as f32 + 0.5 } else { v as f32 };
        let want = if !frac { Some(v) } else { None };
        prop_assert_eq!(small_int(f), want);
    }
}

#[test]
fn non_positive_and_non_finite_scales_have_no_exact_value() {
    for v in [0.0f32, -0.0, -1.0, f32::INFINITY, f32::NAN, f32::NEG_INFINITY] {
        assert!(Exact::from_f32(v).is_none(), "{v}");
    }
    assert_eq!(small_int(f32::NAN), None);
}

/// Huge frames: sizes saturate, the plan says so, `arena_size` never panics and
/// `try_arena_size` is an error value (all three panicked or wrapped before).
#[test]
fn absurd_frames_overflow_into_errors_not_panics() {
    let cfg = Config::DEFAULT;
    for (w, h) in [(usize::MAX / 2, 64), (1 << 40, 1 << 40), (usize::MAX, usize::MAX)] {
        for p in [Precision::Int8, Precision::Fp16] {
            assert!(plan(&cfg, w, h, p).overflowed(), "{w}x{h} {p:?}");
            assert_eq!(arena_size(&cfg, w, h, p), usize::MAX);
        }
    }
    // 100000² does not overflow 64 bits (106 GB) but is beyond the engines' frame limit.
    assert!(matches!(try_arena_size(&cfg, 100_000, 100_000, Precision::Int8), Err(EngineError::FrameSize { .. })));
    let mut bad = cfg;
    bad.stages[0].hidden = 0;
    assert!(matches!(try_arena_size(&bad, 320, 240, Precision::Int8), Err(EngineError::Config(_))));
    for p in [Precision::Int8, Precision::Fp16] {
        assert!(!plan(&cfg, 4096, 4096, p).overflowed());
        assert_eq!(try_arena_size(&cfg, 320, 240, p), Ok(arena_size(&cfg, 320, 240, p)));
    }
}
