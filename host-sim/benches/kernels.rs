//! Kernel micro-benchmarks at the URS-Tiny layer shapes of a 320×240 frame.
//!
//! Each criterion group is one op; each bench in it is one implementation
//! (`int8_reference`, `int8_direct`, `int8_im2col`, `int8_dispatch`, `fp16`). Inputs are
//! random but seeded (SplitMix64), quantisation parameters are valid (multipliers from
//! `quantize_multiplier`, zero points in range), so every call takes its normal path.
//!
//! ```text
//! cargo bench -p host-sim --bench kernels                 # full run
//! cargo bench -p host-sim --bench kernels -- --quick      # smoke run
//! cargo bench -p host-sim --bench kernels -- conv2d_pw    # one group
//! ```

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use half::f16;
use host_sim::model::SplitMix64;
use urs_core::kernels::{fp16, int8, Conv2dShape, Conv3dShape, Disp};
use urs_core::network::Act;
use urs_core::quant::{quantize_multiplier, QParams, QuantMultiplier};

const SEED: u64 = 0x4245_4e43_485f_4b52; // "BENCH_KR"

/// Seeded random inputs.
struct Gen(SplitMix64);

impl Gen {
    fn new(salt: u64) -> Gen {
        Gen(SplitMix64(SEED ^ salt))
    }
    fn i8s(&mut self, n: usize) -> Vec<i8> {
        (0..n).map(|_| (self.0.next_u64() >> 56) as u8 as i8).collect()
    }
    /// Uniform in `[-a, a)`.
    fn f32s(&mut self, n: usize, a: f32) -> Vec<f32> {
        (0..n).map(|_| self.0.next_signed() * a).collect()
    }
    fn f16s(&mut self, n: usize, a: f32) -> Vec<f16> {
        self.f32s(n, a).into_iter().map(f16::from_f32).collect()
    }
    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (self.0.next_signed() + 1.0) * 0.5 * (hi - lo)
    }
}

/// Owned int8 conv inputs and parameters (bias and multipliers per output channel).
struct Int8Conv {
    input: Vec<i8>,
    weights: Vec<i8>,
    bias: Vec<i32>,
    mult: Vec<QuantMultiplier>,
}

const ZP_IN: i32 = -3;
const ZP_OUT: i32 = -128; // a ReLU output: clamp at the zero point

impl Int8Conv {
    fn new(g: &mut Gen, input_len: usize, weight_len: usize, c_out: usize, fan_in: usize) -> Int8Conv {
        // |w·(x − zp)| is ~73·74 per tap; aim the output at ~±40 codes.
        let m = quantize_multiplier(0.0075 / (fan_in as f64).sqrt()).expect("multiplier");
        Int8Conv {
            input: g.i8s(input_len),
            weights: g.i8s(weight_len),
            bias: (0..c_out).map(|_| (g.0.next_u64() % 2001) as i32 - 1000).collect(),
            mult: vec![m; c_out],
        }
    }
    fn q(&self) -> int8::ConvQuant<'_> {
        let (act_min, act_max) = int8::activation_range(Act::Relu, ZP_OUT);
        int8::ConvQuant { input_zp: ZP_IN, output_zp: ZP_OUT, bias: &self.bias, multipliers: (&self.mult[..]).into(), act_min, act_max }
    }
}

/// fp16 conv inputs: activations in [-1, 1), weights U(±sqrt(3/fan_in)), small bias.
struct Fp16Conv {
    input: Vec<f16>,
    weights: Vec<f16>,
    bias: Vec<f32>,
}

impl Fp16Conv {
    fn new(g: &mut Gen, input_len: usize, weight_len: usize, c_out: usize, fan_in: usize) -> Fp16Conv {
        Fp16Conv { input: g.f16s(input_len, 1.0), weights: g.f16s(weight_len, (3.0 / fan_in as f32).sqrt()), bias: g.f32s(c_out, 0.1) }
    }
}

/// One 2D conv group: reference, direct, im2col, the dispatcher and fp16.
fn conv2d_group(c: &mut Criterion, name: &str, shape: Conv2dShape) {
    let mut g = Gen::new(shape.c_in as u64 * 1000 + shape.c_out as u64 * 10 + shape.kernel as u64);
    let fan_in = shape.c_in / shape.groups * shape.kernel * shape.kernel;
    let p8 = Int8Conv::new(&mut g, shape.input_len(), shape.weight_len(), shape.c_out, fan_in);
    let q = p8.q();
    let p16 = Fp16Conv::new(&mut g, shape.input_len(), shape.weight_len(), shape.c_out, fan_in);
    let mut out8 = vec![0i8; shape.output_len()];
    let mut out16 = vec![f16::ZERO; shape.output_len()];
    let mut scratch = vec![0i8; int8::conv2d_im2col_buffer_size(&shape)];

    // Sanity: the fast kernels agree with the reference on these inputs.
    let mut check = vec![0i8; shape.output_len()];
    int8::conv2d_reference(&shape, &q, &p8.input, &p8.weights, &mut check).expect("reference");
    int8::conv2d_direct(&shape, &q, &p8.input, &p8.weights, &mut out8).expect("direct");
    assert_eq!(out8, check, "{name}: direct != reference");
    int8::conv2d_im2col(&shape, &q, &p8.input, &p8.weights, &mut scratch, &mut out8).expect("im2col");
    assert_eq!(out8, check, "{name}: im2col != reference");

    let mut grp = c.benchmark_group(name);
    grp.throughput(Throughput::Elements((shape.output_len() * fan_in) as u64)); // MACs
    grp.bench_function("int8_reference", |b| {
        b.iter(|| int8::conv2d_reference(&shape, &q, black_box(&p8.input), &p8.weights, &mut out8).unwrap())
    });
    grp.bench_function("int8_direct", |b| b.iter(|| int8::conv2d_direct(&shape, &q, black_box(&p8.input), &p8.weights, &mut out8).unwrap()));
    grp.bench_function("int8_im2col", |b| {
        b.iter(|| int8::conv2d_im2col(&shape, &q, black_box(&p8.input), &p8.weights, &mut scratch, &mut out8).unwrap())
    });
    grp.bench_function("int8_dispatch", |b| {
        b.iter(|| int8::conv2d(&shape, &q, black_box(&p8.input), &p8.weights, &mut scratch, &mut out8).unwrap())
    });
    grp.bench_function("fp16", |b| {
        b.iter(|| fp16::conv2d(&shape, black_box(&p16.input), &p16.weights, &p16.bias, Act::Relu, &mut out16).unwrap())
    });
    grp.finish();
}

fn bench_conv2d(c: &mut Criterion) {
    // fnet.res4.pw / fnet.down4.pw at 24 ch: 1×1 24→24 at 1/4 (80×60).
    conv2d_group(c, "conv2d_pw1x1_24to24_80x60", Conv2dShape { c_in: 24, h: 60, w: 80, c_out: 24, kernel: 1, stride: 1, groups: 1 });
    // fnet.res4.dw: depthwise 3×3, 24 ch at 80×60.
    conv2d_group(c, "conv2d_dw3x3_24_80x60", Conv2dShape { c_in: 24, h: 60, w: 80, c_out: 24, kernel: 3, stride: 1, groups: 24 });
    // gru8.convz / convr / convq: 3×3 (hidden 32 + motion 24 + disparity 1 = 57) → 32 at 1/8.
    conv2d_group(c, "conv2d_3x3_57to32_40x30", Conv2dShape { c_in: 57, h: 30, w: 40, c_out: 32, kernel: 3, stride: 1, groups: 1 });
    // fnet.stem: 3×3 stride 2, gray 1 → 16 on the full 320×240 frame.
    conv2d_group(c, "conv2d_stem3x3s2_1to16_320x240", Conv2dShape { c_in: 1, h: 240, w: 320, c_out: 16, kernel: 3, stride: 2, groups: 1 });
}

/// reg16.conv1: 3×3×3 8→8 over the 1/16 volume (D = 8 candidates, 15×20).
fn bench_conv3d(c: &mut Criterion) {
    let shape = Conv3dShape { c_in: 8, d: 8, h: 15, w: 20, c_out: 8, kernel: 3 };
    let mut g = Gen::new(3);
    let fan_in = shape.c_in * 27;
    let p8 = Int8Conv::new(&mut g, shape.input_len(), shape.weight_len(), shape.c_out, fan_in);
    let q = p8.q();
    let p16 = Fp16Conv::new(&mut g, shape.input_len(), shape.weight_len(), shape.c_out, fan_in);
    let mut out8 = vec![0i8; shape.output_len()];
    let mut check = vec![0i8; shape.output_len()];
    let mut out16 = vec![f16::ZERO; shape.output_len()];
    int8::conv3d_reference(&shape, &q, &p8.input, &p8.weights, &mut check).expect("reference");
    int8::conv3d_direct(&shape, &q, &p8.input, &p8.weights, &mut out8).expect("direct");
    assert_eq!(out8, check, "conv3d: direct != reference");

    let mut grp = c.benchmark_group("conv3d_3x3x3_8to8_8x15x20");
    grp.throughput(Throughput::Elements((shape.output_len() * fan_in) as u64));
    grp.bench_function("int8_reference", |b| b.iter(|| int8::conv3d_reference(&shape, &q, black_box(&p8.input), &p8.weights, &mut out8).unwrap()));
    grp.bench_function("int8_direct", |b| b.iter(|| int8::conv3d_direct(&shape, &q, black_box(&p8.input), &p8.weights, &mut out8).unwrap()));
    grp.bench_function("fp16", |b| b.iter(|| fp16::conv3d(&shape, black_box(&p16.input), &p16.weights, &p16.bias, Act::Relu, &mut out16).unwrap()));
    grp.finish();
}

/// Feature quantisation of the correlation inputs (head outputs, linear).
const FEAT: QParams = QParams::new(0.05, 2);

fn corr_quant(cg: usize) -> int8::CorrQuant {
    int8::CorrQuant::new(FEAT, FEAT, QParams::new(0.02, 0), cg).expect("corr quant")
}

/// Full volume at 1/16: 32 ch, G = 8, D = 8 (Dmax 128 / 16), 20×15.
fn bench_correlation_full(c: &mut Criterion) {
    let (groups, ch, h, w, dmax) = (8, 32, 15, 20, 8);
    let mut g = Gen::new(4);
    let (l8, r8) = (g.i8s(ch * h * w), g.i8s(ch * h * w));
    let (l16, r16) = (g.f16s(ch * h * w, 1.0), g.f16s(ch * h * w, 1.0));
    let q = corr_quant(ch / groups);
    let mut out8 = vec![0i8; groups * dmax * h * w];
    let mut out16 = vec![f16::ZERO; groups * dmax * h * w];
    let mut grp = c.benchmark_group("correlation_full_32c_g8_d8_20x15");
    grp.throughput(Throughput::Elements((ch * dmax * h * w) as u64));
    grp.bench_function("int8", |b| b.iter(|| int8::correlation_full(&q, groups, ch, h, w, dmax, black_box(&l8), &r8, &mut out8).unwrap()));
    grp.bench_function("fp16", |b| b.iter(|| fp16::correlation_full(groups, ch, h, w, dmax, black_box(&l16), &r16, &mut out16).unwrap()));
    grp.finish();
}

/// Local (UGRSM) volume at 1/4: 16 ch, G = 4, r = 3 (7 candidates), δ = 1, 80×60, around
/// fractional centres in [0, 32) px.
fn bench_correlation_local(c: &mut Criterion) {
    let (groups, ch, h, w, radius) = (4, 16, 60, 80, 3);
    let mut g = Gen::new(5);
    let (l8, r8) = (g.i8s(ch * h * w), g.i8s(ch * h * w));
    let (l16, r16) = (g.f16s(ch * h * w, 1.0), g.f16s(ch * h * w, 1.0));
    let center_f: Vec<f32> = (0..h * w).map(|_| g.uniform(0.0, 32.0)).collect();
    let center: Vec<Disp> = center_f.iter().map(|&v| Disp::from_num(v)).collect();
    let q = corr_quant(ch / groups);
    let win = int8::LocalWindow { radius, delta: Disp::ONE };
    let kn = 2 * radius + 1;
    let mut out8 = vec![0i8; groups * kn * h * w];
    let mut out16 = vec![f16::ZERO; groups * kn * h * w];
    let mut grp = c.benchmark_group("correlation_local_16c_g4_r3_80x60");
    grp.throughput(Throughput::Elements((ch * kn * h * w) as u64));
    grp.bench_function("int8", |b| {
        b.iter(|| int8::correlation_local(&q, groups, ch, h, w, win, black_box(&l8), &r8, &center, &mut out8).unwrap())
    });
    grp.bench_function("fp16", |b| {
        b.iter(|| fp16::correlation_local(groups, ch, h, w, radius, 1.0, black_box(&l16), &r16, &center_f, &mut out16).unwrap())
    });
    grp.finish();
}

/// Geometry lookup of the ConvGRU: `(groups, candidates, h, w)` volume, lookup radius 2,
/// fractional positions inside the candidate range.
fn lookup_group(c: &mut Criterion, name: &str, groups: usize, k: usize, h: usize, w: usize) {
    let radius = 2;
    let taps = 2 * radius + 1;
    let mut g = Gen::new(6 + k as u64);
    let vol8 = g.i8s(groups * k * h * w);
    let vol16 = g.f16s(groups * k * h * w, 1.0);
    let pos_f: Vec<f32> = (0..h * w).map(|_| g.uniform(0.0, (k - 1) as f32)).collect();
    let pos: Vec<Disp> = pos_f.iter().map(|&v| Disp::from_num(v)).collect();
    let mut out8 = vec![0i8; groups * taps * h * w];
    let mut out16 = vec![f16::ZERO; groups * taps * h * w];
    let mut grp = c.benchmark_group(name);
    grp.throughput(Throughput::Elements((groups * taps * h * w) as u64));
    grp.bench_function("int8", |b| b.iter(|| int8::volume_lookup(-5, groups, k, h, w, radius, black_box(&vol8), &pos, &mut out8).unwrap()));
    grp.bench_function("fp16", |b| b.iter(|| fp16::volume_lookup(groups, k, h, w, radius, black_box(&vol16), &pos_f, &mut out16).unwrap()));
    grp.finish();
}

fn bench_volume_lookup(c: &mut Criterion) {
    // gru16: full volume G = 8, K = 8 at 20×15; gru4: local volume G = 4, K = 7 at 80×60.
    lookup_group(c, "volume_lookup_g8_k8_r2_20x15", 8, 8, 15, 20);
    lookup_group(c, "volume_lookup_g4_k7_r2_80x60", 4, 7, 60, 80);
}

/// Soft-argmax over the 8 candidates of the 1/16 volume (reg16.cls output), 20×15.
fn bench_softmax_regression(c: &mut Criterion) {
    let (dn, h, w) = (8, 15, 20);
    let mut g = Gen::new(7);
    let logits8 = g.i8s(dn * h * w);
    let logits16 = g.f16s(dn * h * w, 4.0);
    let lut = int8::build_exp_lut(0.05, f32::exp);
    let mut out8 = vec![Disp::ZERO; h * w];
    let mut out32 = vec![0f32; h * w];
    let mut grp = c.benchmark_group("softmax_regression_d8_20x15");
    grp.throughput(Throughput::Elements((dn * h * w) as u64));
    grp.bench_function("int8", |b| b.iter(|| int8::softmax_regression(&lut, dn, h, w, black_box(&logits8), &mut out8).unwrap()));
    grp.bench_function("fp16", |b| b.iter(|| fp16::softmax_regression(dn, h, w, black_box(&logits16), &mut out32).unwrap()));
    grp.finish();
}

/// Bilinear ×2: the 1/8 features (32 ch, 40×30 → 80×60) into the mono head, and the
/// disparity prediction `D_pred = 2·up2(D)` from 1/8 to 1/4.
fn bench_upsample(c: &mut Criterion) {
    let (ch, h, w) = (32, 30, 40);
    let mut g = Gen::new(8);
    let src8 = g.i8s(ch * h * w);
    let src16 = g.f16s(ch * h * w, 1.0);
    let mut out8 = vec![0i8; ch * h * w * 4];
    let mut out16 = vec![f16::ZERO; ch * h * w * 4];
    let mut grp = c.benchmark_group("upsample_bilinear_x2_32c_40x30");
    grp.throughput(Throughput::Elements((ch * h * w * 4) as u64));
    grp.bench_function("int8", |b| b.iter(|| int8::upsample_bilinear(ZP_IN, ch, h, w, 2, black_box(&src8), &mut out8).unwrap()));
    grp.bench_function("fp16", |b| b.iter(|| fp16::upsample_bilinear(ch, h, w, 2, black_box(&src16), &mut out16).unwrap()));
    grp.finish();

    let disp_f: Vec<f32> = (0..h * w).map(|_| g.uniform(0.0, 16.0)).collect();
    let disp: Vec<Disp> = disp_f.iter().map(|&v| Disp::from_num(v)).collect();
    let mut dout = vec![Disp::ZERO; h * w * 4];
    let mut dout_f = vec![0f32; h * w * 4];
    let mut grp = c.benchmark_group("upsample_bilinear_disp_x2_40x30");
    grp.throughput(Throughput::Elements((h * w * 4) as u64));
    grp.bench_function("int8", |b| b.iter(|| int8::upsample_bilinear_disp(h, w, 2, 2, black_box(&disp), &mut dout).unwrap()));
    grp.bench_function("fp16", |b| b.iter(|| fp16::upsample_bilinear_disp(h, w, 2, 2.0, black_box(&disp_f), &mut dout_f).unwrap()));
    grp.finish();
}

criterion_group!(
    benches,
    bench_conv2d,
    bench_conv3d,
    bench_correlation_full,
    bench_correlation_local,
    bench_volume_lookup,
    bench_softmax_regression,
    bench_upsample
);
criterion_main!(benches);
