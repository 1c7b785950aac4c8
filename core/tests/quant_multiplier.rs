//! Known-answer and property tests of the quantisation arithmetic (spec §3).

use proptest::prelude::*;
use urs_core::quant::*;

fn qm(multiplier: i32, shift: i32) -> QuantMultiplier {
    QuantMultiplier { multiplier, shift }
}

#[test]
fn quantize_multiplier_known_values() {
    assert_eq!(quantize_multiplier(0.5).unwrap(), qm(1 << 30, 0));
    assert_eq!(quantize_multiplier(1.0).unwrap(), qm(1 << 30, 1));
    assert_eq!(quantize_multiplier(0.75).unwrap(), qm(1_610_612_736, 0));
    // 1/3 = (2/3)·2^-1, round(2/3 · 2^31) = 1431655765.
    assert_eq!(quantize_multiplier(1.0 / 3.0).unwrap(), qm(1_431_655_765, -1));
    assert_eq!(quantize_multiplier(0.0).unwrap(), qm(0, 0));
    // Mantissa rounding up to 2^31 renormalises.
    assert_eq!(quantize_multiplier(1.0 - 1e-12).unwrap(), qm(1 << 30, 1));
    // Below 2^-32 the multiplier is 0 (TFLite behaviour), subnormals included.
    assert_eq!(quantize_multiplier(1e-12).unwrap(), qm(0, 0));
    assert_eq!(quantize_multiplier(f64::from_bits(1)).unwrap(), qm(0, 0));
    assert_eq!(quantize_multiplier(2f64.powi(-31)).unwrap(), qm(1 << 30, -30));
    assert_eq!(quantize_multiplier(2f64.powi(29)).unwrap(), qm(1 << 30, 30));
    assert_eq!(quantize_multiplier(2f64.powi(30)), Err(QuantError::TooLarge));
    assert_eq!(quantize_multiplier(-0.5), Err(QuantError::NotPositive));
    assert_eq!(quantize_multiplier(f64::NAN), Err(QuantError::NotFinite));
    assert_eq!(quantize_multiplier(f64::INFINITY), Err(QuantError::NotFinite));
    assert!((quantize_multiplier(1.0 / 3.0).unwrap().to_f64() - 1.0 / 3.0).abs() < 1e-9);
}

#[test]
fn srdhm_known_values_and_saturation() {
    // The single overflow case saturates.
    assert_eq!(saturating_rounding_doubling_high_mul(i32::MIN, i32::MIN), i32::MAX);
    assert_eq!(saturating_rounding_doubling_high_mul(i32::MIN, i32::MAX), -i32::MAX);
    assert_eq!(saturating_rounding_doubling_high_mul(i32::MIN, 1 << 30), -(1 << 30));
    assert_eq!(saturating_rounding_doubling_high_mul(i32::MAX, i32::MAX), i32::MAX - 1);
    // Ties round towards +inf: 3·0.5 = 1.5 → 2, −1.5 → −1, 0.5 → 1, −0.5 → 0.
    assert_eq!(saturating_rounding_doubling_high_mul(3, 1 << 30), 2);
    assert_eq!(saturating_rounding_doubling_high_mul(-3, 1 << 30), -1);
    assert_eq!(saturating_rounding_doubling_high_mul(1, 1 << 30), 1);
    assert_eq!(saturating_rounding_doubling_high_mul(-1, 1 << 30), 0);
    assert_eq!(saturating_rounding_doubling_high_mul(0, i32::MIN), 0);
}

#[test]
fn rdbpot_known_values() {
    // Ties away from zero.
    assert_eq!(rounding_divide_by_pot(5, 1), 3);
    assert_eq!(rounding_divide_by_pot(-5, 1), -3);
    assert_eq!(rounding_divide_by_pot(3, 1), 2);
    assert_eq!(rounding_divide_by_pot(-3, 1), -2);
    assert_eq!(rounding_divide_by_pot(-1, 1), -1);
    assert_eq!(rounding_divide_by_pot(1, 1), 1);
    assert_eq!(rounding_divide_by_pot(6, 2), 2); // 1.5 → 2
    assert_eq!(rounding_divide_by_pot(-6, 2), -2);
    assert_eq!(rounding_divide_by_pot(5, 2), 1); // 1.25 → 1
    assert_eq!(rounding_divide_by_pot(7, 0), 7);
    assert_eq!(rounding_divide_by_pot(i32::MIN, 31), -1);
    assert_eq!(rounding_divide_by_pot(i32::MAX, 31), 1);
    assert_eq!(rounding_divide_by_pot(i32::MIN, 1), -(1 << 30));
}

#[test]
fn mbqm_known_values_double_rounding() {
    let half = quantize_multiplier(0.5).unwrap();
    let quarter = quantize_multiplier(0.25).unwrap();
    let one = quantize_multiplier(1.0).unwrap();
    assert_eq!(one, QuantMultiplier::ONE);
    assert_eq!(multiply_by_quantized_multiplier(100, half), 50);
    assert_eq!(multiply_by_quantized_multiplier(3, half), 2);
    assert_eq!(multiply_by_quantized_multiplier(-3, half), -1);
    assert_eq!(multiply_by_quantized_multiplier(2, quarter), 1); // 0.5 → 1
    assert_eq!(multiply_by_quantized_multiplier(-2, quarter), -1); // −0.5 → −1
    assert_eq!(multiply_by_quantized_multiplier(6, quarter), 2); // 1.5 → 2
    // Double rounding: 5 · 0.25 = 1.25, but SRDHM gives 2.5 → 3, then 3/2 → 2.
    assert_eq!(multiply_by_quantized_multiplier(5, quarter), 2);
    assert_eq!(multiply_by_quantized_multiplier(-5, quarter), -1);
    // Left shifts (shift > 0): exact for integer multipliers.
    for x in [-1000, -7, 0, 1, 123, 1 << 20] {
        assert_eq!(multiply_by_quantized_multiplier(x, one), x);
        assert_eq!(multiply_by_quantized_multiplier(x, quantize_multiplier(4.0).unwrap()), 4 * x);
    }
    // INT32_MIN saturation through SRDHM.
    assert_eq!(multiply_by_quantized_multiplier(i32::MIN, qm(i32::MIN, 0)), i32::MAX);
    // Left shift saturates instead of wrapping.
    assert_eq!(multiply_by_quantized_multiplier(i32::MAX, quantize_multiplier(8.0).unwrap()), 1 << 30);
    assert_eq!(multiply_by_quantized_multiplier(i32::MIN, quantize_multiplier(8.0).unwrap()), -(1 << 30));
    // 1/3: the TFLM value for 300·(1/3) is 100 exactly.
    let third = quantize_multiplier(1.0 / 3.0).unwrap();
    assert_eq!(multiply_by_quantized_multiplier(300, third), 100);
    assert_eq!(multiply_by_quantized_multiplier(-300, third), -100);
    // Double rounding again: 1/3 = (2/3)·2^-1; SRDHM rounds 0.667 → 1, then 1/2 → 1.
    assert_eq!(multiply_by_quantized_multiplier(1, third), 1);
    assert_eq!(multiply_by_quantized_multiplier(2, third), 1);
}

/// Independent models in i128: SRDHM = floor((a·b + 2^30) / 2^31) (ties to +inf),
/// RDBPOT = sign·floor((|x| + 2^(e−1)) / 2^e) (ties away from zero).
fn model(acc: i32, m: QuantMultiplier) -> i32 {
    let x = if m.shift > 0 { ((acc as i128) << m.shift).clamp(i32::MIN as i128, i32::MAX as i128) } else { acc as i128 };
    let hm = if x == i32::MIN as i128 && m.multiplier == i32::MIN {
        i32::MAX as i128
    } else {
        (x * m.multiplier as i128 + (1 << 30)).div_euclid(1 << 31)
    };
    let e = if m.shift > 0 { 0 } else { -m.shift };
    if e == 0 {
        return hm as i32;
    }
    let mag = (hm.abs() + (1 << (e - 1))) >> e;
    (if hm < 0 { -mag } else { mag }) as i32
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn mbqm_matches_independent_model(acc in any::<i32>(), mant in (1i32 << 30)..=i32::MAX, shift in -31i32..=30) {
        let m = qm(mant, shift);
        prop_assert_eq!(multiply_by_quantized_multiplier(acc, m), model(acc, m));
    }

    /// The prepared form equals the general function for every multiplier a blob could
    /// carry, including the ones outside `quantize_multiplier`'s range (negative or `MIN`
    /// mantissas, shifts beyond ±31), on random and on extreme accumulators.
    #[test]
    fn prepared_multiplier_equals_mbqm(acc in any::<i32>(), mant in any::<i32>(), shift in -40i32..=40, pick in 0usize..8) {
        let mant = [mant, i32::MIN, i32::MAX, 1 << 30, 0, -1, mant, mant][pick];
        let m = qm(mant, shift);
        let p = PreparedMultiplier::new(m);
        for a in [acc, i32::MIN, i32::MAX, 0, -1, 1, acc / 3, -(acc / 7)] {
            prop_assert_eq!(p.apply(a), multiply_by_quantized_multiplier(a, m), "acc {} m {:?}", a, m);
        }
    }

    #[test]
    fn mbqm_is_within_one_of_exact(acc in -(1i32 << 24)..(1i32 << 24), real in 1e-6f64..4.0) {
        let m = quantize_multiplier(real).unwrap();
        let got = multiply_by_quantized_multiplier(acc, m) as f64;
        let exact = acc as f64 * m.to_f64();
        prop_assert!((got - exact).abs() <= 1.0, "{} vs {}", got, exact);
    }

    #[test]
    fn quantize_multiplier_roundtrip(real in 1e-9f64..1e9) {
        let m = quantize_multiplier(real).unwrap();
        prop_assert!(m.is_valid());
        prop_assert!(((m.to_f64() - real) / real).abs() <= 2f64.powi(-31));
    }

    #[test]
    fn round_helpers_match_float(n in -(1i64 << 40)..(1i64 << 40), d in 1i64..100_000, s in 1u32..30) {
        let q = round_div_i64(n, d);
        let exact = n as f64 / d as f64;
        prop_assert!((q as f64 - exact).abs() <= 0.5 + 1e-9);
        let r = round_shr_i64(n, s);
        let exact = n as f64 / (1u64 << s) as f64;
        prop_assert!((r as f64 - exact).abs() <= 0.5);
        if (exact - exact.trunc()).abs() == 0.5 {
            prop_assert!((r as f64).abs() > exact.abs(), "ties away from zero");
        }
    }
}

#[test]
fn round_helpers_ties() {
    assert_eq!(round_div_i64(3, 2), 2);
    assert_eq!(round_div_i64(-3, 2), -2);
    assert_eq!(round_div_i64(5, 4), 1);
    assert_eq!(round_div_i64(-7, 4), -2);
    assert_eq!(round_shr_i64(-1, 1), -1);
    assert_eq!(round_shr_i64(1, 1), 1);
    assert_eq!(round_shr_i64(i64::MIN, 62), -2);
    assert_eq!(round_f64(2.5), 3);
    assert_eq!(round_f64(-2.5), -3);
    assert_eq!(round_f64(-0.4), 0);
    assert_eq!(round_f64(f64::NAN), 0);
    assert_eq!(round_f64(1e300), i64::MAX);
}

#[test]
fn qparams_quantize_dequantize() {
    let q = QParams::new(0.1, -3);
    q.validate().unwrap();
    assert_eq!(q.quantize(0.0), -3);
    assert_eq!(q.quantize(1.0), 7);
    let h = QParams::new(0.5, -3);
    assert_eq!(h.quantize(0.25), -2); // 0.5 → 1 (ties away from zero)
    assert_eq!(h.quantize(-0.25), -4); // −0.5 → −1
    assert_eq!(q.quantize(1e9), 127);
    assert_eq!(q.quantize(-1e9), -128);
    assert_eq!(q.quantize(f32::NAN), -3);
    assert!((q.dequantize(7) - 1.0).abs() < 1e-6);
    assert_eq!(QParams::new(0.0, 0).validate(), Err(QuantError::NotPositive));
    assert_eq!(QParams::new(1.0, 128).validate(), Err(QuantError::ZeroPoint(128)));
    let r = QParams::from_range(-1.0, 3.0).unwrap();
    assert!((r.scale - 4.0 / 255.0).abs() < 1e-7);
    assert_eq!(r.quantize(0.0), r.zero_point as i8);
    assert!((r.dequantize(127) - 3.0).abs() < r.scale);
    let mut buf = [0i8; 3];
    assert!(q.quantize_slice(&[0.0, 0.1, -0.1], &mut buf));
    assert_eq!(buf, [-3, -2, -4]);
    assert!(!q.quantize_slice(&[0.0], &mut buf));
}

#[test]
fn headroom_bound_is_tight() {
    // zp = −128 gives |x − zp| ≤ 255; zp = 0 gives ≤ 128.
    let w = [127i8; 4];
    assert_eq!(accumulator_bound(&w, 0, -128), 4 * 127 * 255);
    assert_eq!(accumulator_bound(&w, -10, 0), 4 * 127 * 128 + 10);
    // Largest fan-in of ±127 weights that fits with zp = −128: floor((2^31−1) / (127·255)).
    let n = (i32::MAX as i64 / (127 * 255)) as usize;
    let big = vec![-127i8; n];
    assert!(accumulator_headroom_ok(&big, 0, -128));
    let mut bigger = big.clone();
    bigger.push(127);
    assert!(!accumulator_headroom_ok(&bigger, 0, -128));
    // A bias that tips it over.
    assert!(!accumulator_headroom_ok(&big, i32::MAX, -128));
    let ws = [1i8, 2, 3, 4, 5, 6];
    assert_eq!(check_accumulator_headroom(&ws, &[0, 0], 0), Ok(()));
    assert_eq!(check_accumulator_headroom(&ws, &[0, i32::MAX], 0), Err(QuantError::Headroom { channel: 1 }));
    assert_eq!(check_accumulator_headroom(&ws, &[0; 4], 0), Err(QuantError::Shape));
    assert_eq!(check_accumulator_headroom(&ws, &[], 0), Err(QuantError::Shape));
}

/// gemmlowp's `SaturatingRoundingDoublingHighMul` as written there: a sign-dependent nudge
/// and a division truncating towards zero (the core computes `(a·b + 2^30) >> 31`).
fn srdhm_gemmlowp(a: i32, b: i32) -> i32 {
    if a == i32::MIN && b == i32::MIN {
        return i32::MAX;
    }
    let ab = a as i64 * b as i64;
    let nudge: i64 = if ab >= 0 { 1 << 30 } else { 1 - (1 << 30) };
    ((ab + nudge) / (1i64 << 31)) as i32
}

#[test]
fn srdhm_equals_gemmlowp_at_ties_and_extremes() {
    // every product that is an exact tie (a·b = (2k+1)·2^30), around zero and at the ends
    let specials = [i32::MIN, i32::MIN + 1, -(1 << 30) - 1, -(1 << 30), -(1 << 30) + 1, -3, -2, -1, 0, 1, 2, 3, (1 << 30) - 1, 1 << 30, (1 << 30) + 1, i32::MAX - 1, i32::MAX];
    for &a in &specials {
        for &b in &specials {
            assert_eq!(saturating_rounding_doubling_high_mul(a, b), srdhm_gemmlowp(a, b), "{a} {b}");
        }
    }
    for k in -1000i32..1000 {
        let a = 2 * k + 1;
        assert_eq!(saturating_rounding_doubling_high_mul(a, 1 << 30), srdhm_gemmlowp(a, 1 << 30), "tie {a}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20_000, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn srdhm_equals_gemmlowp(a in any::<i32>(), b in any::<i32>()) {
        prop_assert_eq!(saturating_rounding_doubling_high_mul(a, b), srdhm_gemmlowp(a, b));
    }
}

/// `(a·b + 2^31) >> 32` in 128-bit arithmetic: what `rounded_high_mul` (`SMMULR`) must give.
fn rounded_high_mul_model(a: i32, b: i32) -> i32 {
    ((a as i128 * b as i128 + (1i128 << 31)) >> 32) as i32
}

/// The narrow forms at the ends of their range, at every rounding tie of each shift and
/// around zero: `rounded_high_mul` for every operand pair of the list, `apply_narrow`
/// against the general function for every shift a blob could carry.
#[test]
fn narrow_forms_at_ties_and_extremes() {
    let n = NARROW_MAX;
    let ops = [i32::MIN, i32::MIN + 1, -n - 1, -n, -n + 1, -(1 << 29), -3, -2, -1, 0, 1, 2, 3, 1 << 29, n - 1, n, n + 1, i32::MAX - 1, i32::MAX];
    for &a in &ops {
        for &b in &ops {
            assert_eq!(rounded_high_mul(a, b), rounded_high_mul_model(a, b), "{a} {b}");
        }
    }
    let mants = [1 << 30, (1 << 30) + 1, 1_518_500_250, i32::MAX - 1, i32::MAX, 0, i32::MIN, -(1 << 30)];
    for shift in -40..=40 {
        for &mant in &mants {
            let m = qm(mant, shift);
            let p = PreparedMultiplier::new(m);
            let right = (-shift).clamp(0, 31) as u32;
            let mut xs = vec![-n, -n + 1, -1, 0, 1, n - 1, n];
            // Inputs whose doubling high product lands on a rounding tie of the right shift.
            for k in -3i64..=3 {
                let tie = ((2 * k + 1) << right.saturating_sub(1)) as i64;
                xs.extend([tie - 1, tie, tie + 1].iter().filter(|v| v.unsigned_abs() <= n as u64).map(|&v| v as i32));
            }
            for x in xs {
                assert_eq!(p.apply_narrow(x), multiply_by_quantized_multiplier(x, m), "x {x} m {m:?}");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 20_000, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn rounded_high_mul_equals_model(a in any::<i32>(), b in any::<i32>()) {
        prop_assert_eq!(rounded_high_mul(a, b), rounded_high_mul_model(a, b));
    }

    /// `apply_narrow` equals the general function on its whole range, for every multiplier
    /// a blob could carry (the ones without the short path fall back to it).
    #[test]
    fn apply_narrow_equals_mbqm(x in -NARROW_MAX..=NARROW_MAX, mant in any::<i32>(), shift in -40i32..=40, pick in 0usize..6) {
        let mant = [mant, (1 << 30) | (mant & 0x3fff_ffff), i32::MAX, 1 << 30, 0, i32::MIN][pick];
        let m = qm(mant, shift);
        let p = PreparedMultiplier::new(m);
        for v in [x, x / 3, -(x / 7), x >> 12] {
            prop_assert_eq!(p.apply_narrow(v), multiply_by_quantized_multiplier(v, m), "x {} m {:?}", v, m);
        }
    }
}
