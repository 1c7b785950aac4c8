//! int8 kernels: known answers for every op, and property tests asserting every optimised
//! convolution is bit-exact with the reference (one macro runs each implementation).

use proptest::prelude::*;
use urs_core::kernels::int8::*;
use urs_core::kernels::{Disp, KernelError};
use urs_core::network::Act;
use urs_core::quant::{quantize_multiplier, QParams, QuantMultiplier};

// ---------------------------------------------------------------- conv2d, reference vs optimised

#[derive(Clone, Debug)]
struct Conv2dCase {
    shape: Conv2dShape,
    input: Vec<i8>,
    weights: Vec<i8>,
    bias: Vec<i32>,
    mult: Vec<QuantMultiplier>,
    zp_in: i32,
    zp_out: i32,
    act: Act,
}

impl Conv2dCase {
    fn quant(&self) -> ConvQuant<'_> {
        let (act_min, act_max) = activation_range(self.act, self.zp_out);
        ConvQuant { input_zp: self.zp_in, output_zp: self.zp_out, bias: &self.bias, multipliers: (&self.mult[..]).into(), act_min, act_max }
    }
}

fn conv2d_case() -> impl Strategy<Value = Conv2dCase> {
    (1usize..4, 1usize..4, 1usize..4, 1usize..8, 1usize..72, prop_oneof![Just(1usize), Just(2), Just(3), Just(5)], 1usize..4)
        .prop_flat_map(|(cig, cog, groups, h, w, k, s)| {
            let shape = Conv2dShape { c_in: cig * groups, h, w, c_out: cog * groups, kernel: k, stride: s, groups };
            (
                Just(shape),
                proptest::collection::vec(any::<i8>(), shape.input_len()),
                proptest::collection::vec(any::<i8>(), shape.weight_len()),
                proptest::collection::vec(-70_000i32..70_000, shape.c_out),
                proptest::collection::vec(1e-5f64..1.5, shape.c_out),
                -128i32..128,
                -128i32..128,
                prop_oneof![Just(Act::None), Just(Act::Relu)],
            )
        })
        .prop_map(|(shape, input, weights, bias, reals, zp_in, zp_out, act)| Conv2dCase {
            shape,
            input,
            weights,
            bias,
            mult: reals.iter().map(|&r| quantize_multiplier(r).unwrap()).collect(),
            zp_in,
            zp_out,
            act,
        })
}

fn conv2d_ref(c: &Conv2dCase) -> Vec<i8> {
    let mut out = vec![0i8; c.shape.output_len()];
    conv2d_reference(&c.shape, &c.quant(), &c.input, &c.weights, &mut out).unwrap();
    out
}

fn run_direct(c: &Conv2dCase) -> Vec<i8> {
    let mut out = vec![0i8; c.shape.output_len()];
    conv2d_direct(&c.shape, &c.quant(), &c.input, &c.weights, &mut out).unwrap();
    out
}

fn run_im2col(c: &Conv2dCase) -> Vec<i8> {
    let mut out = vec![0i8; c.shape.output_len()];
    let mut scratch = vec![0i8; conv2d_im2col_buffer_size(&c.shape)];
    conv2d_im2col(&c.shape, &c.quant(), &c.input, &c.weights, &mut scratch, &mut out).unwrap();
    out
}

fn run_dispatch(c: &Conv2dCase) -> Vec<i8> {
    let mut out = vec![0i8; c.shape.output_len()];
    let mut scratch = vec![0i8; conv2d_im2col_buffer_size(&c.shape)];
    conv2d(&c.shape, &c.quant(), &c.input, &c.weights, &mut scratch, &mut out).unwrap();
    out
}

/// One property test per implementation, each compared with the reference kernel.
macro_rules! bit_exact_with_reference {
    ($strategy:expr, $reference:path; $($name:ident => $imp:path),+ $(,)?) => {
        proptest! {
            #![proptest_config(ProptestConfig { cases: 160, failure_persistence: None, ..ProptestConfig::default() })]
            $(
                #[test]
                fn $name(case in $strategy) {
                    prop_assert_eq!($imp(&case), $reference(&case), "{:?}", case.shape);
                }
            )+
        }
    };
}

bit_exact_with_reference!(conv2d_case(), conv2d_ref;
    conv2d_direct_is_bit_exact => run_direct,
    conv2d_im2col_is_bit_exact => run_im2col,
    conv2d_dispatch_is_bit_exact => run_dispatch,
);

// ---------------------------------------------------------------- conv3d

#[derive(Clone, Debug)]
struct Conv3dCase {
    shape: Conv3dShape,
    input: Vec<i8>,
    weights: Vec<i8>,
    bias: Vec<i32>,
    mult: Vec<QuantMultiplier>,
    zp_in: i32,
    zp_out: i32,
}

fn conv3d_case() -> impl Strategy<Value = Conv3dCase> {
    (1usize..4, 1usize..4, 1usize..5, 1usize..5, 1usize..70, prop_oneof![Just(1usize), Just(3)])
        .prop_flat_map(|(c_in, c_out, d, h, w, k)| {
            let shape = Conv3dShape { c_in, d, h, w, c_out, kernel: k };
            (
                Just(shape),
                proptest::collection::vec(any::<i8>(), shape.input_len()),
                proptest::collection::vec(any::<i8>(), shape.weight_len()),
                proptest::collection::vec(-70_000i32..70_000, c_out),
                proptest::collection::vec(1e-5f64..1.5, c_out),
                -128i32..128,
                -128i32..128,
            )
        })
        .prop_map(|(shape, input, weights, bias, reals, zp_in, zp_out)| Conv3dCase {
            shape,
            input,
            weights,
            bias,
            mult: reals.iter().map(|&r| quantize_multiplier(r).unwrap()).collect(),
            zp_in,
            zp_out,
        })
}

type Conv3dFn = fn(&Conv3dShape, &ConvQuant<'_>, &[i8], &[i8], &mut [i8]) -> Result<(), KernelError>;

fn conv3d_run(c: &Conv3dCase, f: Conv3dFn) -> Vec<i8> {
    let q = ConvQuant { input_zp: c.zp_in, output_zp: c.zp_out, bias: &c.bias, multipliers: (&c.mult[..]).into(), act_min: -128, act_max: 127 };
    let mut out = vec![0i8; c.shape.output_len()];
    f(&c.shape, &q, &c.input, &c.weights, &mut out).unwrap();
    out
}
fn conv3d_ref(c: &Conv3dCase) -> Vec<i8> {
    conv3d_run(c, conv3d_reference)
}
fn conv3d_opt(c: &Conv3dCase) -> Vec<i8> {
    conv3d_run(c, conv3d_direct)
}

bit_exact_with_reference!(conv3d_case(), conv3d_ref;
    conv3d_direct_is_bit_exact => conv3d_opt,
);

// ---------------------------------------------------------------- conv known answers

type Conv2dFn = dyn Fn(&Conv2dShape, &ConvQuant<'_>, &[i8], &[i8], &mut [i8]) -> Result<(), KernelError>;

fn all_conv2d() -> Vec<Box<Conv2dFn>> {
    vec![
        Box::new(conv2d_reference),
        Box::new(conv2d_direct),
        Box::new(|s, q, i, w, o| {
            let mut scratch = vec![0i8; conv2d_im2col_buffer_size(s)];
            conv2d_im2col(s, q, i, w, &mut scratch, o)
        }),
    ]
}

#[test]
fn conv2d_identity_kernel() {
    let one = QuantMultiplier::ONE;
    let ones = [one; 3];
    for groups in [1usize, 3] {
        let shape = Conv2dShape { c_in: 3, h: 5, w: 7, c_out: 3, kernel: 3, stride: 1, groups };
        let cig = 3 / groups;
        let mut wts = vec![0i8; shape.weight_len()];
        for o in 0..3 {
            let i = o % cig; // own channel within the group
            wts[((o * cig + i) * 3 + 1) * 3 + 1] = 1;
        }
        let input: Vec<i8> = (0..shape.input_len()).map(|i| (i as i32 * 37 % 256 - 128) as i8).collect();
        let q = ConvQuant { input_zp: -5, output_zp: -5, bias: &[0; 3], multipliers: (&ones).into(), act_min: -128, act_max: 127 };
        for f in all_conv2d() {
            let mut out = vec![0i8; shape.output_len()];
            f(&shape, &q, &input, &wts, &mut out).unwrap();
            assert_eq!(out, input, "groups {groups}");
        }
    }
}

#[test]
fn conv2d_relu_box_filter_and_stride() {
    // 1 channel 4×4 of ones (zp 0), 3×3 box, stride 2 → corners see 4 taps, others 6 or 9.
    let shape = Conv2dShape { c_in: 1, h: 4, w: 4, c_out: 2, kernel: 3, stride: 2, groups: 1 };
    assert_eq!(shape.out_hw(), (2, 2));
    let input = vec![1i8; 16];
    let mut wts = vec![1i8; 9];
    wts.extend([-1i8; 9]);
    let (lo, hi) = activation_range(Act::Relu, 3);
    let q = ConvQuant { input_zp: 0, output_zp: 3, bias: &[0, 0], multipliers: (&[QuantMultiplier::ONE; 2][..]).into(), act_min: lo, act_max: hi };
    for f in all_conv2d() {
        let mut out = vec![0i8; 8];
        f(&shape, &q, &input, &wts, &mut out).unwrap();
        assert_eq!(out, [4 + 3, 6 + 3, 6 + 3, 9 + 3, 3, 3, 3, 3]);
    }
}

#[test]
fn conv2d_pointwise_and_requant() {
    // 1×1 conv: out = round((2·a − b + bias) · 0.5) + zp_out.
    let shape = Conv2dShape { c_in: 2, h: 1, w: 3, c_out: 1, kernel: 1, stride: 1, groups: 1 };
    let input = [10i8, 20, 30, /* ch 1 */ 1, 2, 3];
    let half = [quantize_multiplier(0.5).unwrap()];
    let q = ConvQuant { input_zp: 0, output_zp: 1, bias: &[5], multipliers: (&half).into(), act_min: -128, act_max: 127 };
    for f in all_conv2d() {
        let mut out = [0i8; 3];
        f(&shape, &q, &input, &[2, -1], &mut out).unwrap();
        // (19+5)/2=12, (38+5)/2=21.5→22, (57+5)/2=31
        assert_eq!(out, [13, 23, 32]);
    }
}

#[test]
fn conv_entry_points_reject_bad_input() {
    let shape = Conv2dShape { c_in: 2, h: 3, w: 3, c_out: 2, kernel: 3, stride: 1, groups: 1 };
    let q = ConvQuant { input_zp: 0, output_zp: 0, bias: &[0; 2], multipliers: (&[QuantMultiplier::ONE; 2][..]).into(), act_min: -128, act_max: 127 };
    let input = vec![0i8; 18];
    let w = vec![0i8; 36];
    let mut out = vec![0i8; 18];
    for f in all_conv2d() {
        assert!(matches!(f(&shape, &q, &input[..17], &w, &mut out), Err(KernelError::Length { arg: "input", .. })));
        assert!(matches!(f(&shape, &q, &input, &w[..35], &mut out), Err(KernelError::Length { arg: "weights", .. })));
        assert!(matches!(f(&shape, &q, &input, &w, &mut out[..1]), Err(KernelError::Length { arg: "output", .. })));
        assert_eq!(f(&Conv2dShape { groups: 3, ..shape }, &q, &input, &w, &mut out), Err(KernelError::Groups));
        assert_eq!(f(&Conv2dShape { groups: 0, ..shape }, &q, &input, &w, &mut out), Err(KernelError::Groups));
        assert_eq!(f(&Conv2dShape { stride: 0, ..shape }, &q, &input, &w, &mut out), Err(KernelError::Stride));
        assert_eq!(f(&Conv2dShape { kernel: 0, ..shape }, &q, &input, &w, &mut out), Err(KernelError::Kernel));
        assert_eq!(f(&Conv2dShape { h: 0, ..shape }, &q, &input, &w, &mut out), Err(KernelError::Shape));
        assert_eq!(f(&Conv2dShape { w: usize::MAX, ..shape }, &q, &input, &w, &mut out), Err(KernelError::Shape));
        let bad = ConvQuant { input_zp: 200, ..q };
        assert_eq!(f(&shape, &bad, &input, &w, &mut out), Err(KernelError::Param("input_zp")));
        let bad = ConvQuant { bias: &[0], ..q };
        assert!(matches!(f(&shape, &bad, &input, &w, &mut out), Err(KernelError::Length { arg: "bias", .. })));
        let bad = ConvQuant { act_min: 5, act_max: 4, ..q };
        assert!(f(&shape, &bad, &input, &w, &mut out).is_err());
    }
    let mut small = [0i8; 3];
    assert_eq!(conv2d_im2col(&shape, &q, &input, &w, &mut small, &mut out), Err(KernelError::Scratch { needed: 72, actual: 3 }));
    // The dispatcher refuses a short scratch instead of silently taking another kernel.
    let strided = Conv2dShape { stride: 2, ..shape };
    let needed = urs_core::kernels::int8::conv2d_im2col_buffer_size(&strided);
    assert_eq!(conv2d(&strided, &q, &input, &w, &mut small, &mut out[..8]), Err(KernelError::Scratch { needed, actual: 3 }));
    let s3 = Conv3dShape { c_in: 1, d: 2, h: 2, w: 2, c_out: 1, kernel: 2 };
    let q1 = ConvQuant { bias: &[0], multipliers: (&[QuantMultiplier::ONE][..]).into(), ..q };
    assert_eq!(conv3d_reference(&s3, &q1, &[0; 8], &[0; 8], &mut [0; 8]), Err(KernelError::Kernel));
    assert!(conv3d_direct(&Conv3dShape { kernel: 3, ..s3 }, &q1, &[0; 8], &[0; 26], &mut [0; 8]).is_err());
}

#[test]
fn conv3d_identity() {
    let shape = Conv3dShape { c_in: 2, d: 3, h: 4, w: 5, c_out: 2, kernel: 3 };
    let mut wts = vec![0i8; shape.weight_len()];
    for o in 0..2 {
        wts[(o * 2 + o) * 27 + 13] = 1;
    }
    let input: Vec<i8> = (0..shape.input_len()).map(|i| (i as i32 * 53 % 256 - 128) as i8).collect();
    let q = ConvQuant { input_zp: 7, output_zp: 7, bias: &[0; 2], multipliers: (&[QuantMultiplier::ONE; 2][..]).into(), act_min: -128, act_max: 127 };
    for f in [conv3d_reference, conv3d_direct] {
        let mut out = vec![0i8; shape.output_len()];
        f(&shape, &q, &input, &wts, &mut out).unwrap();
        assert_eq!(out, input);
    }
}

/// A seeded xorshift64 stream for the randomised kernel-equality tests.
fn xorshift(mut state: u64) -> impl FnMut() -> u64 {
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    }
}

// ---------------------------------------------------------------- element-wise

/// The prepared element-wise ops (what the engine runs) equal the plain ones on every
/// input pair, for parameters from real scales and for hand-built raw multipliers the
/// prepared fast path must leave to the general one (left shifts, `MIN` and negative
/// mantissas, shifts beyond −31).
#[test]
fn prepared_add_mul_equal_plain_on_every_pair() {
    let scales = [(QParams::new(0.1, 0), QParams::new(0.2, -10), QParams::new(0.1, 5)), (QParams::new(1.0 / 256.0, -128), QParams::new(0.03, 7), QParams::new(0.02, -3)), (QParams::new(0.5, 3), QParams::new(0.001, -100), QParams::new(4.0, 0))];
    let mut adds = vec![];
    let mut muls = vec![];
    for &(a, b, o) in &scales {
        adds.push(AddParams::new(a, b, o, -128, 127).unwrap());
        adds.push(AddParams::new_sub(a, b, o, -20, 90).unwrap());
        muls.push(MulParams::new(a, b, o, -128, 127).unwrap());
    }
    let raw = [QuantMultiplier { multiplier: i32::MIN, shift: -3 }, QuantMultiplier { multiplier: 1 << 30, shift: 4 }, QuantMultiplier { multiplier: -(1 << 30), shift: -5 }, QuantMultiplier { multiplier: i32::MAX, shift: -40 }, QuantMultiplier { multiplier: 0, shift: 0 }];
    for m in raw {
        adds.push(AddParams { m_a: m, m_out: m, ..adds[0] });
        adds.push(AddParams { m_b: m, ..adds[2] });
        muls.push(MulParams { m, ..muls[0] });
    }
    let (mut fast_adds, mut fast_muls) = (0, 0);
    let (mut lane_adds, mut lane_muls) = (0, 0);
    let mut table = Box::new([0i8; PairTable::LEN]);
    for p in &adds {
        let q = p.prepare();
        let fast = q.fast();
        fast_adds += fast.is_some() as usize;
        // The Helium lane form, where every multiplier rounds (exponent ≥ 1).
        let lanes = fast.and_then(|f| f.lanes());
        lane_adds += lanes.is_some() as usize;
        // The pair table of the op (asymmetric ops: a − b, different scales, so a swapped
        // index would show).
        let t = PairTable::build(&q, &mut table);
        for a in -128..=127i8 {
            for b in -128..=127i8 {
                assert_eq!(q.apply(a, b), p.apply(a, b), "{p:?} ({a}, {b})");
                assert_eq!(BinaryOp::apply(&t, a, b), p.apply(a, b), "table {p:?} ({a}, {b})");
                if let Some(f) = &fast {
                    assert_eq!(BinaryOp::apply(f, a, b), p.apply(a, b), "fast {p:?} ({a}, {b})");
                }
                if let Some(l) = &lanes {
                    assert_eq!(l.apply(a, b), p.apply(a, b), "lanes {p:?} ({a}, {b})");
                }
            }
        }
    }
    for p in &muls {
        let q = p.prepare();
        let fast = q.fast();
        fast_muls += fast.is_some() as usize;
        let lanes = fast.and_then(|f| f.lanes());
        lane_muls += lanes.is_some() as usize;
        for a in -128..=127i8 {
            for b in -128..=127i8 {
                assert_eq!(q.apply(a, b), p.apply(a, b), "{p:?} ({a}, {b})");
                if let Some(f) = &fast {
                    assert_eq!(BinaryOp::apply(f, a, b), p.apply(a, b), "fast {p:?} ({a}, {b})");
                }
                if let Some(l) = &lanes {
                    assert_eq!(l.apply(a, b), p.apply(a, b), "lanes {p:?} ({a}, {b})");
                }
            }
        }
    }
    // Every op built from real scales with the full int8 range has a fast form; a clamped
    // range and the raw multipliers with a left shift or a `MIN` mantissa must not get one.
    assert!(fast_adds >= 3 && fast_adds < adds.len(), "{fast_adds} of {}", adds.len());
    assert!(fast_muls >= 3 && fast_muls < muls.len(), "{fast_muls} of {}", muls.len());
    assert!(lane_adds >= 3 && lane_muls >= 3, "lane forms: {lane_adds} adds, {lane_muls} muls");
}

/// The Helium lane forms of the fast ops ([`AddLanes`], [`MulLanes`]) equal the plain ops on
/// every input pair for seeded random scales and zero points (adds, subtracts, multiplies;
/// products of scales above and below 1/2, so multipliers with and without a rounding
/// exponent), and the row passes the gates run (`lane_row_*`, `lut_row`, in place over
/// either operand and into a third row, with and without a LUT) equal the per-value op.
#[test]
fn lane_forms_equal_plain_ops_and_rows() {
    let mut rnd = xorshift(0x5eed_1a9e);
    let mut unit = move || (rnd() >> 11) as f64 / (1u64 << 53) as f64;
    let (mut adds, mut muls, mut no_lanes) = (0, 0, 0);
    let mut lut = [0i8; 256];
    for (i, v) in lut.iter_mut().enumerate() {
        *v = ((i as i32 * 37 + 11) % 256 - 128) as i8;
    }
    for case in 0..24 {
        let mut q = || QParams::new((2f64.powf(unit() * 12.0 - 9.0)) as f32, (unit() * 255.0) as i32 - 128);
        let (a, b, o) = (q(), q(), q());
        let add = if case % 2 == 0 { AddParams::new(a, b, o, -128, 127) } else { AddParams::new_sub(a, b, o, -128, 127) }.unwrap();
        let mul = MulParams::new(a, b, o, -128, 127).unwrap();
        let (fa, fm) = (add.prepare().fast(), mul.prepare().fast());
        let (la, lm) = (fa.and_then(|f| f.lanes()), fm.and_then(|f| f.lanes()));
        no_lanes += (fa.is_some() && la.is_none()) as usize + (fm.is_some() && lm.is_none()) as usize;
        let vals: Vec<i8> = (-128..=127i8).collect();
        let other: Vec<i8> = vals.iter().map(|&v| v.wrapping_mul(73).wrapping_add(case as i8)).collect();
        if let Some(l) = &la {
            adds += 1;
            for &x in &vals {
                for &y in &vals {
                    assert_eq!(l.apply(x, y), add.apply(x, y), "lanes {add:?} ({x}, {y})");
                }
            }
            // Row passes of every length class (tails of 1..3 lanes), in place and not.
            for n in [0, 1, 3, 4, 5, 7, 8, 255, 256] {
                let want: Vec<i8> = (0..n).map(|i| add.apply(vals[i], other[i])).collect();
                let mut out = vec![0i8; n];
                lane_row_into(l, None, &vals[..n], &other[..n], &mut out);
                assert_eq!(out, want, "add into, n = {n}");
                let mut a_row = vals[..n].to_vec();
                lane_row_a(l, None, &mut a_row, &other[..n]);
                assert_eq!(a_row, want, "add over a, n = {n}");
                let mut b_row = other[..n].to_vec();
                lane_row_b(l, None, &vals[..n], &mut b_row);
                assert_eq!(b_row, want, "add over b, n = {n}");
            }
        }
        if let Some(l) = &lm {
            muls += 1;
            for &x in &vals {
                for &y in &vals {
                    assert_eq!(l.apply(x, y), mul.apply(x, y), "lanes {mul:?} ({x}, {y})");
                }
            }
            for n in [0, 1, 2, 3, 4, 5, 9, 256] {
                let plain: Vec<i8> = (0..n).map(|i| mul.apply(vals[i], other[i])).collect();
                let looked: Vec<i8> = (0..n).map(|i| mul.apply(lut[vals[i] as u8 as usize], other[i])).collect();
                let mut out = vec![0i8; n];
                lane_row_into(l, Some(&lut), &vals[..n], &other[..n], &mut out);
                assert_eq!(out, looked, "mul(lut) into, n = {n}");
                let mut a_row = vals[..n].to_vec();
                lane_row_a(l, None, &mut a_row, &other[..n]);
                assert_eq!(a_row, plain, "mul over a, n = {n}");
                let mut b_row = other[..n].to_vec();
                lane_row_b(l, Some(&lut), &vals[..n], &mut b_row);
                assert_eq!(b_row, looked, "mul(lut) over b, n = {n}");
            }
        }
    }
    for n in [0, 1, 7, 8, 9, 17, 256] {
        let mut row: Vec<i8> = (0..n).map(|i| (i as i32 * 5 - 128) as i8).collect();
        let want: Vec<i8> = row.iter().map(|&v| lut[v as u8 as usize]).collect();
        lut_row(&lut, &mut row);
        assert_eq!(row, want, "lut row, n = {n}");
    }
    // Most real ops have a lane form; the test must have exercised both kinds.
    assert!(adds >= 12 && muls >= 6, "{adds} adds, {muls} muls with lane forms ({no_lanes} without)");
}

#[test]
fn add_sub_mul_known_and_against_float() {
    let (a, b, o) = (QParams::new(0.1, 0), QParams::new(0.2, -10), QParams::new(0.1, 5));
    let p = AddParams::new(a, b, o, -128, 127).unwrap();
    let mut out = [0i8; 1];
    add(&p, &[10], &[-5], &mut out).unwrap(); // 1.0 + 1.0 = 2.0 → 20 + 5
    assert_eq!(out, [25]);
    let ps = AddParams::new_sub(a, b, o, -128, 127).unwrap();
    add(&ps, &[10], &[-5], &mut out).unwrap();
    assert_eq!(out, [5]);
    let pm = MulParams::new(a, b, QParams::new(0.05, 0), -128, 127).unwrap();
    mul(&pm, &[20], &[-5], &mut out).unwrap(); // 2.0 · 1.0 = 2.0 → 40
    assert_eq!(out, [40]);
    // Against float for every pair on a grid: within 1 LSB.
    for x in (-128..=127).step_by(7) {
        for y in (-128..=127).step_by(5) {
            let (x, y) = (x as i8, y as i8);
            let exact = o.quantize(a.dequantize(x) + b.dequantize(y)) as i32;
            assert!((p.apply(x, y) as i32 - exact).abs() <= 1);
            let exact = o.quantize(a.dequantize(x) - b.dequantize(y)) as i32;
            assert!((ps.apply(x, y) as i32 - exact).abs() <= 1);
            let exact = QParams::new(0.05, 0).quantize(a.dequantize(x) * b.dequantize(y)) as i32;
            assert!((pm.apply(x, y) as i32 - exact).abs() <= 1);
        }
    }
    assert!(add(&p, &[1, 2], &[1], &mut [0; 2]).is_err());
    assert!(mul(&pm, &[1, 2], &[1, 2], &mut [0; 1]).is_err());
    let broken = AddParams { left_shift: 40, ..p };
    assert_eq!(add(&broken, &[1], &[1], &mut out), Err(KernelError::Param("left_shift")));
    let _ = broken.apply(1, 1); // never panics, even unvalidated
}

#[test]
fn gru_update_composition() {
    // h' = (1 − z)·h + z·q with z from a sigmoid LUT, 1 − z from the σ(−x) LUT.
    let xq = QParams::new(0.05, 0);
    let zq = QParams::new(1.0 / 256.0, -128);
    let hq = QParams::new(1.0 / 128.0, 0);
    let sig = |x: f32| 1.0 / (1.0 + (-x).exp());
    let z_lut = build_lut(xq, zq, sig);
    let omz_lut = build_lut(xq, zq, |x| 1.0 / (1.0 + x.exp()));
    let mulp = MulParams::new(zq, hq, hq, -128, 127).unwrap();
    let addp = AddParams::new(hq, hq, hq, -128, 127).unwrap();
    let x = [-60i8, -10, 0, 10, 60];
    let h = [-100i8, 50, 64, -30, 100];
    let q = [100i8, -50, -64, 30, -100];
    let (mut z, mut omz, mut a, mut b, mut out) = ([0i8; 5], [0i8; 5], [0i8; 5], [0i8; 5], [0i8; 5]);
    apply_lut(&z_lut, &x, &mut z).unwrap();
    apply_lut(&omz_lut, &x, &mut omz).unwrap();
    mul(&mulp, &omz, &h, &mut a).unwrap();
    mul(&mulp, &z, &q, &mut b).unwrap();
    add(&addp, &a, &b, &mut out).unwrap();
    for i in 0..5 {
        let zf = sig(xq.dequantize(x[i]));
        let want = (1.0 - zf) * hq.dequantize(h[i]) + zf * hq.dequantize(q[i]);
        assert!((hq.dequantize(out[i]) - want).abs() <= 3.0 * hq.scale, "{i}: {} vs {want}", hq.dequantize(out[i]));
    }
}

#[test]
fn lut_sigmoid_tanh() {
    let inq = QParams::new(0.0625, 0);
    let sq = QParams::new(1.0 / 256.0, -128);
    let tq = QParams::new(1.0 / 128.0, 0);
    let s = build_lut(inq, sq, |x| 1.0 / (1.0 + (-x).exp()));
    let t = build_lut(inq, tq, f32::tanh);
    assert_eq!(s[0], 0); // σ(0) = 0.5 → 128 − 128
    assert_eq!(t[0], 0);
    assert_eq!(s[127], 127); // σ(7.9) ≈ 0.9996 → saturates
    assert_eq!(s[128], -128); // σ(−8) ≈ 0.0003 → 0.09 → −128
    assert_eq!(t[127], 127);
    assert_eq!(t[128], -128); // tanh(−8) ≈ −1 → −128
    let src: Vec<i8> = (-128..=127).map(|v| v as i8).collect();
    let mut dst = vec![0i8; 256];
    apply_lut(&s, &src, &mut dst).unwrap();
    assert!(dst.windows(2).all(|w| w[0] <= w[1]), "sigmoid LUT is monotone");
    let mut inplace = src.clone();
    apply_lut_in_place(&s, &mut inplace);
    assert_eq!(inplace, dst);
    assert!(apply_lut(&s, &src, &mut dst[..3]).is_err());
}

// ---------------------------------------------------------------- correlation

#[test]
fn correlation_full_constant_features() {
    let (c, h, w, dmax, groups) = (4usize, 2usize, 6usize, 4usize, 2usize);
    let lq = QParams::new(0.05, 0);
    let oq = QParams::new(0.01, 10);
    let q = CorrQuant::new(lq, lq, oq, c / groups).unwrap();
    let left = vec![20i8; c * h * w]; // 1.0
    let right = vec![-10i8; c * h * w]; // -0.5
    let mut out = vec![0i8; groups * dmax * h * w];
    correlation_full(&q, groups, c, h, w, dmax, &left, &right, &mut out).unwrap();
    for g in 0..groups {
        for d in 0..dmax {
            for x in 0..w {
                let v = out[((g * dmax + d) * h + 1) * w + x];
                // mean(1.0 · −0.5) = −0.5 → −50 + 10; real zero (zp = 10) where x < d.
                assert_eq!(v, if x < d { 10 } else { -40 });
            }
        }
    }
    assert!(correlation_full(&q, 3, c, h, w, dmax, &left, &right, &mut out).is_err());
    assert!(correlation_full(&q, groups, c, h, w, dmax, &left[1..], &right, &mut out).is_err());
}

fn ramp(n: usize, seed: i32) -> Vec<i8> {
    (0..n).map(|i| ((i as i32 * 29 + seed * 7) % 200 - 100) as i8).collect()
}

#[test]
fn correlation_local_integer_window_equals_full_volume() {
    let (c, h, w, groups) = (4usize, 3usize, 20usize, 2usize);
    let (lq, rq) = (QParams::new(0.03, 3), QParams::new(0.04, -2));
    let oq = QParams::new(0.002, 0);
    let q = CorrQuant::new(lq, rq, oq, 2).unwrap();
    let (left, right) = (ramp(c * h * w, 1), ramp(c * h * w, 5));
    let dmax = 16;
    let mut full = vec![0i8; groups * dmax * h * w];
    correlation_full(&q, groups, c, h, w, dmax, &left, &right, &mut full).unwrap();
    let r = 3usize;
    let kn = 2 * r + 1;
    let center = vec![Disp::from_num(6); h * w];
    let mut local = vec![0i8; groups * kn * h * w];
    correlation_local(&q, groups, c, h, w, LocalWindow { radius: r, delta: Disp::from_num(1) }, &left, &right, &center, &mut local).unwrap();
    for g in 0..groups {
        for k in 0..kn {
            let d = 6 + k - r;
            for p in 0..h * w {
                assert_eq!(local[(g * kn + k) * h * w + p], full[(g * dmax + d) * h * w + p], "g{g} k{k} p{p}");
            }
        }
    }
    // Half-pixel centre: within 1 LSB of the float definition.
    let center = vec![Disp::from_num(4.5); h * w];
    correlation_local(&q, groups, c, h, w, LocalWindow { radius: r, delta: Disp::from_num(0.5) }, &left, &right, &center, &mut local).unwrap();
    for g in 0..groups {
        for k in 0..kn {
            for y in 0..h {
                for x in 0..w {
                    let pos = x as f32 - (4.5 + (k as f32 - r as f32) * 0.5);
                    let samp = |ch: usize| {
                        let x0 = pos.floor();
                        let wt = pos - x0;
                        let at = |xi: f32| if xi >= 0.0 && xi < w as f32 { rq.dequantize(right[(ch * h + y) * w + xi as usize]) } else { 0.0 };
                        (1.0 - wt) * at(x0) + wt * at(x0 + 1.0)
                    };
                    let mut s = 0.0;
                    for ch in g * 2..g * 2 + 2 {
                        s += lq.dequantize(left[(ch * h + y) * w + x]) * samp(ch);
                    }
                    let want = oq.quantize(s / 2.0) as i32;
                    let got = local[((g * kn + k) * h + y) * w + x] as i32;
                    assert!((got - want).abs() <= 1, "{got} vs {want}");
                }
            }
        }
    }
}

// ---------------------------------------------------------------- softmax regression

#[test]
fn softmax_one_hot_and_uniform() {
    let lut = build_exp_lut(0.1, f32::exp);
    assert_eq!(lut.q16[0], 65536);
    let (dn, h, w) = (8usize, 1usize, 3usize);
    let mut logits = vec![-128i8; dn * h * w];
    for (p, d) in [(0usize, 0usize), (1, 5), (2, 7)] {
        logits[d * h * w + p] = 127;
    }
    let mut out = vec![Disp::ZERO; h * w];
    softmax_regression(&lut, dn, h, w, &logits, &mut out).unwrap();
    assert_eq!(out, [Disp::from_num(0), Disp::from_num(5), Disp::from_num(7)]);
    let flat = vec![3i8; dn * h * w];
    softmax_regression(&lut, dn, h, w, &flat, &mut out).unwrap();
    assert!(out.iter().all(|&v| v == Disp::from_num(3.5)));
    // Two equal peaks at 2 and 4 → 3.
    let mut two = vec![-128i8; dn];
    two[2] = 50;
    two[4] = 50;
    let mut o1 = [Disp::ZERO];
    softmax_regression(&lut, dn, 1, 1, &two, &mut o1).unwrap();
    assert_eq!(o1[0], Disp::from_num(3));
    // Against float.
    let lg: Vec<i8> = (0..dn).map(|d| (d as i32 * 13 % 40 - 20) as i8).collect();
    softmax_regression(&lut, dn, 1, 1, &lg, &mut o1).unwrap();
    let e: Vec<f64> = lg.iter().map(|&v| (0.1 * v as f64).exp()).collect();
    let want = e.iter().enumerate().map(|(d, v)| d as f64 * v).sum::<f64>() / e.iter().sum::<f64>();
    assert!((o1[0].to_num::<f64>() - want).abs() < 2e-3, "{} vs {want}", o1[0]);
    assert!(softmax_regression(&lut, dn, h, w, &logits[1..], &mut out).is_err());
}

// ---------------------------------------------------------------- upsampling

fn up_float(src: &[f32], h: usize, w: usize, f: usize) -> Vec<f32> {
    let ax = |o: usize, n: usize| {
        let s = ((o as f32 + 0.5) / f as f32 - 0.5).max(0.0);
        let i0 = (s.floor() as usize).min(n - 1);
        (i0, (i0 + 1).min(n - 1), s - i0 as f32)
    };
    let mut out = vec![0.0; h * w * f * f];
    for oy in 0..h * f {
        let (y0, y1, ly) = ax(oy, h);
        for ox in 0..w * f {
            let (x0, x1, lx) = ax(ox, w);
            let top = src[y0 * w + x0] * (1.0 - lx) + src[y0 * w + x1] * lx;
            let bot = src[y1 * w + x0] * (1.0 - lx) + src[y1 * w + x1] * lx;
            out[oy * w * f + ox] = top * (1.0 - ly) + bot * ly;
        }
    }
    out
}

/// The i32 / shift forms equal the readable i64 references for every factor, extreme and
/// random maps, zero points and gains (a disparity map near the I16F16 limits saturates
/// the same way).
#[test]
fn upsample_equals_reference() {
    let mut next = xorshift(0x6a09_e667_f3bc_c909u64);
    for case in 0..160usize {
        let f = 1 + case % 8;
        let (c, h, w) = (1 + case % 3, 1 + case % 4, 1 + (case / 3) % 13);
        let zp = [-128, 127, 0, 9][case % 4];
        let src: Vec<i8> = (0..c * h * w).map(|i| if case % 5 == 0 { [-128i8, 127][(i + case) % 2] } else { next() as i8 }).collect();
        let n = c * h * w * f * f;
        let (mut fast, mut reference) = (vec![0i8; n], vec![1i8; n]);
        upsample_bilinear(zp, c, h, w, f, &src, &mut fast).unwrap();
        upsample_bilinear_reference(zp, c, h, w, f, &src, &mut reference).unwrap();
        assert_eq!(fast, reference, "int8 case {case}: f {f} {c}x{h}x{w} zp {zp}");
        let gain = [2, 1, -3, 256, -256][case % 5];
        let disp: Vec<Disp> = (0..h * w).map(|i| Disp::from_bits(if case % 4 == 0 { [i32::MAX, i32::MIN][(i + case) % 2] } else { next() as i32 >> (case % 12) })).collect();
        let m = h * w * f * f;
        let (mut fd, mut rd) = (vec![Disp::from_bits(0); m], vec![Disp::from_bits(1); m]);
        upsample_bilinear_disp(h, w, f, gain, &disp, &mut fd).unwrap();
        upsample_bilinear_disp_reference(h, w, f, gain, &disp, &mut rd).unwrap();
        assert_eq!(fd, rd, "disp case {case}: f {f} {h}x{w} gain {gain}");
    }
}

#[test]
fn upsample_constant_and_against_float() {
    for f in [1usize, 2, 4] {
        let (c, h, w) = (2usize, 3usize, 5usize);
        let mut out = vec![0i8; c * h * w * f * f];
        upsample_bilinear(-7, c, h, w, f, &vec![42i8; c * h * w], &mut out).unwrap();
        assert!(out.iter().all(|&v| v == 42));
        let src = ramp(h * w, 3);
        let mut o = vec![0i8; h * w * f * f];
        upsample_bilinear(-7, 1, h, w, f, &src, &mut o).unwrap();
        let want = up_float(&src.iter().map(|&v| v as f32 + 7.0).collect::<Vec<_>>(), h, w, f);
        for (g, w) in o.iter().zip(&want) {
            assert!((*g as f32 + 7.0 - w).abs() <= 0.5 + 1e-4, "{g} vs {w}");
        }
        let ds: Vec<Disp> = (0..h * w).map(|i| Disp::from_num(i as f32 * 0.37 - 2.0)).collect();
        let mut od = vec![Disp::ZERO; h * w * f * f];
        upsample_bilinear_disp(h, w, f, 2, &ds, &mut od).unwrap();
        let want = up_float(&ds.iter().map(|v| v.to_num::<f32>()).collect::<Vec<_>>(), h, w, f);
        for (g, w) in od.iter().zip(&want) {
            assert!((g.to_num::<f32>() - 2.0 * w).abs() < 1e-4);
        }
    }
    assert_eq!(upsample_bilinear(0, 1, 2, 2, 0, &[0; 4], &mut [0; 4]), Err(KernelError::Factor));
    assert!(upsample_bilinear(0, 1, 2, 2, 2, &[0; 4], &mut [0; 15]).is_err());
    assert!(upsample_bilinear_disp(2, 2, 2, 1000, &[Disp::ZERO; 4], &mut [Disp::ZERO; 16]).is_err());
}

// ---------------------------------------------------------------- warp

#[test]
fn warp_integer_and_half_shift() {
    let (c, h, w, zp) = (2usize, 2usize, 6usize, 4i32);
    let src = ramp(c * h * w, 2);
    let mut out = vec![0i8; c * h * w];
    let disp = vec![Disp::from_num(2); h * w];
    warp_horizontal(zp, c, h, w, &src, &disp, &mut out).unwrap();
    for ch in 0..c {
        for y in 0..h {
            for x in 0..w {
                let want = if x >= 2 { src[(ch * h + y) * w + x - 2] } else { zp as i8 };
                assert_eq!(out[(ch * h + y) * w + x], want);
            }
        }
    }
    let disp = vec![Disp::from_num(0.5); h * w];
    warp_horizontal(zp, c, h, w, &src, &disp, &mut out).unwrap();
    for x in 1..w {
        let (a, b) = (src[x - 1] as i32 - zp, src[x] as i32 - zp);
        let s = a + b; // (a+b)/2 rounded half away
        let want = (if s >= 0 { (s + 1) / 2 } else { -((-s + 1) / 2) }) + zp;
        assert_eq!(out[x] as i32, want);
    }
    // x = 0 samples −0.5: half of src[0], half of the zero outside.
    let a = src[0] as i32 - zp;
    assert_eq!(out[0] as i32, (if a >= 0 { (a + 1) / 2 } else { -((-a + 1) / 2) }) + zp);
    // Huge disparities never panic.
    warp_horizontal(zp, c, h, w, &src, &vec![Disp::MIN; h * w], &mut out).unwrap();
    assert!(out.iter().all(|&v| v as i32 == zp));
    assert!(warp_horizontal(zp, c, h, w, &src, &disp[1..], &mut out).is_err());
}

// ---------------------------------------------------------------- least squares

#[test]
fn scale_shift_fit_exact_and_degenerate() {
    let n = 64;
    let m: Vec<i8> = (0..n).map(|i| (i as i32 * 5 % 120 - 60) as i8).collect();
    let zp = -3;
    // D = 0.25·(m − zp) + 7.5
    let d: Vec<Disp> = m.iter().map(|&q| Disp::from_num(0.25 * (q as i32 - zp) as f64 + 7.5)).collect();
    let u = vec![-100i8; n];
    let p = FitParams { min_pixels: 16, min_var: fixed::types::I32F32::from_num(1e-6) };
    let r = fit_scale_shift(&m, zp, &d, &u, 0, &p).unwrap();
    assert_eq!(r.scale, fixed::types::I32F32::from_num(0.25));
    assert_eq!(r.shift, fixed::types::I32F32::from_num(7.5));
    let mut out = vec![Disp::ZERO; n];
    apply_scale_shift(&m, zp, r, &mut out).unwrap();
    assert_eq!(out, d);
    // No confident pixel → refit on all pixels, same answer.
    let r2 = fit_scale_shift(&m, zp, &d, &vec![100i8; n], 0, &p).unwrap();
    assert_eq!(r2, r);
    // Constant M → scale 0, shift = mean(D).
    let mc = vec![9i8; n];
    let r3 = fit_scale_shift(&mc, zp, &d, &u, 0, &p).unwrap();
    let mean = d.iter().map(|v| v.to_num::<f64>()).sum::<f64>() / n as f64;
    assert_eq!(r3.scale, fixed::types::I32F32::ZERO);
    assert!((r3.shift.to_num::<f64>() - mean).abs() < 1e-6);
    // Noisy data: agrees with the float fit.
    let dn: Vec<Disp> = m.iter().enumerate().map(|(i, &q)| Disp::from_num(0.3 * q as f64 - 2.0 + ((i * 7919) % 13) as f64 * 0.01)).collect();
    let r4 = fit_scale_shift(&m, 0, &dn, &u, 0, &p).unwrap();
    let f = urs_core::kernels::fp16::fit_scale_shift(
        &m.iter().map(|&v| v as f32).collect::<Vec<_>>(),
        &dn.iter().map(|v| v.to_num::<f32>()).collect::<Vec<_>>(),
        &vec![0.0; n],
        0.5,
    )
    .unwrap();
    assert!((r4.scale.to_num::<f32>() - f.scale).abs() < 1e-5);
    assert!((r4.shift.to_num::<f32>() - f.shift).abs() < 1e-4);
    assert!(fit_scale_shift(&[], 0, &[], &[], 0, &p).is_err());
    assert!(fit_scale_shift(&m, 0, &d[1..], &u, 0, &p).is_err());
}

// ---------------------------------------------------------------- DEM

#[test]
fn dem_of_a_plane_is_exact() {
    // Full-resolution plane d(x, y) = α x + β y + γ; the 1/4 map holds d/4 at tile centres.
    let (h, w) = (3usize, 4usize);
    let (al, be, ga) = (0.5f64, -0.25f64, 10.0f64);
    let mut disp = vec![Disp::ZERO; h * w];
    for y in 0..h {
        for x in 0..w {
            disp[y * w + x] = Disp::from_num((al * (4 * x) as f64 + al * 1.5 + be * (4 * y) as f64 + be * 1.5 + ga) / 4.0);
        }
    }
    let sx = vec![Disp::from_num(al); h * w];
    let sy = vec![Disp::from_num(be); h * w];
    let mut out = vec![Disp::ZERO; 16 * h * w];
    dem_expand(h, w, &disp, &sx, &sy, &mut out).unwrap();
    for y in 0..4 * h {
        for x in 0..4 * w {
            assert_eq!(out[y * 4 * w + x], Disp::from_num(al * x as f64 + be * y as f64 + ga), "({x},{y})");
        }
    }
    assert!(dem_expand(h, w, &disp, &sx, &sy, &mut out[1..]).is_err());
    // int8 slant → I16F16 through a Q31 multiplier carrying scale·2^16.
    let m = quantize_multiplier(0.01 * 65536.0).unwrap();
    let mut dd = [Disp::ZERO; 3];
    dequantize_to_disp(-4, m, &[-4, 46, -104], &mut dd).unwrap();
    assert_eq!(dd[0], Disp::ZERO);
    assert!((dd[1].to_num::<f64>() - 0.5).abs() < 1e-4);
    assert!((dd[2].to_num::<f64>() + 1.0).abs() < 1e-4);
}

// ---------------------------------------------------------------- never panics on bad input

fn dim() -> impl Strategy<Value = usize> {
    prop_oneof![6 => 0usize..6, 1 => Just(usize::MAX), 1 => Just(1usize << 33), 1 => 60usize..70]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn entry_points_return_errors_instead_of_panicking(
        c_in in dim(), h in dim(), w in dim(), c_out in dim(), kernel in dim(), stride in dim(), groups in dim(),
        n_in in 0usize..300, n_w in 0usize..300, n_out in 0usize..300, n_b in 0usize..5, n_s in 0usize..200,
        zp in -300i32..300, bits in any::<i32>(), f in dim(),
    ) {
        let shape = Conv2dShape { c_in, h, w, c_out, kernel, stride, groups };
        let _ = (shape.out_hw(), shape.input_len(), shape.output_len(), shape.weight_len(), conv2d_im2col_buffer_size(&shape));
        let bias = vec![bits; n_b];
        let mult = vec![QuantMultiplier { multiplier: bits, shift: bits % 40 }; n_b];
        let q = ConvQuant { input_zp: zp, output_zp: zp, bias: &bias, multipliers: (&mult[..]).into(), act_min: -128, act_max: 127 };
        let input = vec![1i8; n_in];
        let weights = vec![1i8; n_w];
        let mut out = vec![0i8; n_out];
        let mut scratch = vec![0i8; n_s];
        let _ = conv2d_reference(&shape, &q, &input, &weights, &mut out);
        let _ = conv2d_direct(&shape, &q, &input, &weights, &mut out);
        let _ = conv2d_im2col(&shape, &q, &input, &weights, &mut scratch, &mut out);
        let _ = conv2d(&shape, &q, &input, &weights, &mut scratch, &mut out);
        let s3 = Conv3dShape { c_in, d: h, h: w, w: c_out, c_out: groups, kernel };
        let _ = (s3.input_len(), s3.output_len(), s3.weight_len());
        let _ = conv3d_reference(&s3, &q, &input, &weights, &mut out);
        let _ = conv3d_direct(&s3, &q, &input, &weights, &mut out);
        let cq = CorrQuant { zp_l: zp, zp_r: zp, zp_out: zp, m: QuantMultiplier { multiplier: bits, shift: bits % 33 } };
        let _ = correlation_full(&cq, groups, c_in, h, w, stride, &input, &weights, &mut out);
        let center = vec![Disp::from_bits(bits); n_b * 10];
        let win = LocalWindow { radius: stride, delta: Disp::from_bits(bits.wrapping_mul(3)) };
        let _ = correlation_local(&cq, groups, c_in, h, w, win, &input, &weights, &center, &mut out);
        let _ = warp_horizontal(zp, c_in, h, w, &input, &center, &mut out);
        let mut dout = vec![Disp::ZERO; n_out];
        let _ = softmax_regression(&build_exp_lut(0.1, f32::exp), c_in, h, w, &input, &mut dout);
        let _ = upsample_bilinear(zp, c_in, h, w, f, &input, &mut out);
        let _ = upsample_bilinear_disp(h, w, f, bits % 300, &center, &mut dout);
        let _ = dem_expand(h, w, &center, &center, &center, &mut dout);
        let _ = dequantize_to_disp(zp, QuantMultiplier { multiplier: bits, shift: bits }, &input, &mut dout);
        let p = FitParams { min_pixels: f, min_var: fixed::types::I32F32::from_bits(bits as i64) };
        let _ = fit_scale_shift(&input, zp, &center, &weights, 0, &p);
        let _ = apply_scale_shift(&input, zp, ScaleShift { scale: fixed::types::I32F32::from_bits(bits as i64 * 1_000_000_007), shift: fixed::types::I32F32::MAX }, &mut dout);
        let ap = AddParams { zp_a: zp, zp_b: zp, zp_out: zp, left_shift: bits % 64, m_a: QuantMultiplier::ONE, m_b: QuantMultiplier::ONE, m_out: QuantMultiplier::ONE, subtract: bits < 0, act_min: 0, act_max: 5 };
        let _ = add(&ap, &input, &weights, &mut out);
        let _ = ap.apply(127, -128);
        let mp = MulParams { zp_a: zp, zp_b: zp, zp_out: zp, m: QuantMultiplier { multiplier: bits, shift: bits }, act_min: -128, act_max: 127 };
        let _ = mul(&mp, &input, &weights, &mut out);
        let _ = mp.apply(-128, -128);
    }
}

// ---------------------------------------------------------------- geometry lookup

#[test]
fn volume_lookup_integer_and_fractional() {
    let (g, k, h, w, r, zp) = (2usize, 5usize, 1usize, 3usize, 1usize, -2i32);
    let vol: Vec<i8> = (0..g * k * h * w).map(|i| (i as i32 * 9 - 60) as i8).collect();
    let at = |gi: usize, i: usize, p: usize| vol[(gi * k + i) * h * w + p];
    let pos = [Disp::from_num(0), Disp::from_num(2.5), Disp::from_num(4)];
    let mut out = vec![0i8; g * 3 * h * w];
    volume_lookup(zp, g, k, h, w, r, &vol, &pos, &mut out).unwrap();
    for gi in 0..g {
        // p = 0: taps −1 (outside → zp), 0, 1.
        assert_eq!(out[(gi * 3) * 3], zp as i8);
        assert_eq!(out[(gi * 3 + 1) * 3], at(gi, 0, 0));
        assert_eq!(out[(gi * 3 + 2) * 3], at(gi, 1, 0));
        // p = 4: taps 3, 4, 5 (outside).
        assert_eq!(out[(gi * 3) * 3 + 2], at(gi, 3, 2));
        assert_eq!(out[(gi * 3 + 2) * 3 + 2], zp as i8);
        // p = 2.5: midpoint of 2 and 3, rounded half away from zero (around zp).
        let s = (at(gi, 2, 1) as i32 - zp) + (at(gi, 3, 1) as i32 - zp);
        let want = (if s >= 0 { (s + 1) / 2 } else { -((-s + 1) / 2) }) + zp;
        assert_eq!(out[(gi * 3 + 1) * 3 + 1] as i32, want);
    }
    assert!(volume_lookup(zp, g, k, h, w, r, &vol, &pos[..2], &mut out).is_err());
    assert!(volume_lookup(zp, g, k, h, w, 65, &vol, &pos, &mut out).is_err());
}

/// The i32 warp equals the i64 reference on extreme and random rows, any zero point,
/// fractional, integer, half and out-of-row shifts.
#[test]
fn warp_horizontal_equals_reference() {
    let mut next = xorshift(0xbb67_ae85_84ca_a73bu64);
    for case in 0..200usize {
        let (c, h, w) = (1 + case % 3, 1 + case % 4, 1 + case % 11);
        let zp = [-128, 127, 0, -7][case % 4];
        let src: Vec<i8> = (0..c * h * w).map(|i| if case % 6 == 0 { [-128i8, 127][(i + case) % 2] } else { next() as i8 }).collect();
        let disp: Vec<Disp> = (0..h * w)
            .map(|i| match (i + case) % 4 {
                0 => Disp::from_bits((next() % ((w as u64 + 4) << 17)) as i32 - ((w as i32 + 4) << 16)),
                1 => Disp::from_num((next() % (w as u64 + 2)) as i32),
                2 => Disp::from_bits(((next() % 8) as i32) << 16 | 0x8000),
                _ => Disp::from_bits(next() as i32),
            })
            .collect();
        let (mut fast, mut reference) = (vec![0i8; c * h * w], vec![1i8; c * h * w]);
        warp_horizontal(zp, c, h, w, &src, &disp, &mut fast).unwrap();
        warp_horizontal_reference(zp, c, h, w, &src, &disp, &mut reference).unwrap();
        assert_eq!(fast, reference, "case {case}: {c}x{h}x{w} zp {zp}");
    }
}

/// The i32 lookup equals the i64 reference on every zero point's extremes, fractional,
/// integer, half and out-of-range positions, and on random volumes.
#[test]
fn volume_lookup_equals_reference() {
    let mut next = xorshift(0x853c_49e6_748f_ea9bu64);
    for case in 0..300usize {
        let (g, k, r) = (1 + case % 4, 2 + case % 9, case % 4);
        let (h, w) = (1 + case % 3, 1 + case % 7);
        let zp = [-128, 127, 0, -3, 5][case % 5];
        let vol: Vec<i8> = (0..g * k * h * w).map(|i| if case % 7 == 0 { [-128i8, 127][i % 2] } else { next() as i8 }).collect();
        let pos: Vec<Disp> = (0..h * w)
            .map(|i| match (i + case) % 5 {
                0 => Disp::from_bits((next() % ((k as u64 + 6) << 16)) as i32 - (3 << 16)),
                1 => Disp::from_num((next() % k as u64) as i32),
                2 => Disp::from_bits(((next() % k as u64) as i32) << 16 | 0x8000),
                3 => Disp::from_bits(-((next() % (1 << 20)) as i32)),
                _ => Disp::from_bits((next() % (1 << 16)) as i32),
            })
            .collect();
        let n = g * (2 * r + 1) * h * w;
        let (mut fast, mut reference) = (vec![0i8; n], vec![1i8; n]);
        volume_lookup(zp, g, k, h, w, r, &vol, &pos, &mut fast).unwrap();
        volume_lookup_reference(zp, g, k, h, w, r, &vol, &pos, &mut reference).unwrap();
        assert_eq!(fast, reference, "case {case}: g {g} k {k} r {r} {h}x{w} zp {zp}");
    }
}
