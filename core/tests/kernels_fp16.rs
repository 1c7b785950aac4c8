//! fp16 kernels against f32 computations of the same definitions, by tolerance.

use half::f16;
use proptest::prelude::*;
use urs_core::kernels::fp16;
use urs_core::kernels::{Conv2dShape, Conv3dShape};
use urs_core::network::Act;

fn h(v: &[f32]) -> Vec<f16> {
    v.iter().map(|&x| f16::from_f32(x)).collect()
}
fn f(v: &[f16]) -> Vec<f32> {
    v.iter().map(|x| x.to_f32()).collect()
}
/// One f16 rounding of the exact value plus f32 accumulation noise.
fn close(got: f32, want: f32, scale: f32) -> bool {
    (got - want).abs() <= want.abs() * 1e-3 + scale * 1e-5 + 1e-6
}

#[test]
fn exp_sigmoid_tanh_accuracy() {
    let mut worst = 0f64;
    let mut x = -87.0f32;
    while x < 88.0 {
        let e = fp16::exp_f32(x) as f64;
        let r = (x as f64).exp();
        worst = worst.max(((e - r) / r).abs());
        x += 0.0137;
    }
    assert!(worst < 3e-7, "exp relative error {worst}");
    assert_eq!(fp16::exp_f32(0.0), 1.0);
    assert_eq!(fp16::exp_f32(-200.0), 0.0);
    assert!(fp16::exp_f32(100.0).is_infinite());
    assert!(fp16::exp_f32(f32::NAN).is_nan());
    assert!(fp16::exp_f32(-100.0) > 0.0); // subnormal result
    for i in -400..400 {
        let x = i as f32 * 0.05;
        assert!((fp16::sigmoid_f32(x) as f64 - 1.0 / (1.0 + (-(x as f64)).exp())).abs() < 1e-6);
        assert!((fp16::tanh_f32(x) as f64 - (x as f64).tanh()).abs() < 1e-6);
    }
    let src = h(&[-2.0, 0.0, 3.0]);
    let mut dst = vec![f16::ZERO; 3];
    fp16::sigmoid(&src, &mut dst).unwrap();
    assert_eq!(dst[1], f16::from_f32(0.5));
    fp16::tanh(&src, &mut dst).unwrap();
    assert_eq!(dst[2], f16::from_f32(3f32.tanh()));
    assert!(fp16::tanh(&src, &mut dst[..2]).is_err());
}

fn conv2d_f32(s: &Conv2dShape, x: &[f32], wt: &[f32], b: &[f32], relu: bool) -> Vec<f32> {
    let (ho, wo) = s.out_hw();
    let (cig, cog, k, p) = (s.c_in / s.groups, s.c_out / s.groups, s.kernel, (s.kernel / 2) as isize);
    let mut out = vec![0.0; s.output_len()];
    for o in 0..s.c_out {
        for oy in 0..ho {
            for ox in 0..wo {
                let mut acc = b[o] as f64;
                for i in 0..cig {
                    for ky in 0..k {
                        for kx in 0..k {
                            let iy = (oy * s.stride + ky) as isize - p;
                            let ix = (ox * s.stride + kx) as isize - p;
                            if iy >= 0 && ix >= 0 && (iy as usize) < s.h && (ix as usize) < s.w {
                                let ic = (o / cog) * cig + i;
                                acc += wt[((o * cig + i) * k + ky) * k + kx] as f64 * x[(ic * s.h + iy as usize) * s.w + ix as usize] as f64;
                            }
                        }
                    }
                }
                out[(o * ho + oy) * wo + ox] = if relu { acc.max(0.0) as f32 } else { acc as f32 };
            }
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn conv2d_f16_matches_f32(cig in 1usize..4, cog in 1usize..3, groups in 1usize..3, hh in 1usize..7, ww in 1usize..70,
                              k in prop_oneof![Just(1usize), Just(3)], stride in 1usize..3, relu in any::<bool>(), seed in 0u32..1000) {
        let s = Conv2dShape { c_in: cig * groups, h: hh, w: ww, c_out: cog * groups, kernel: k, stride, groups };
        let gen = |n: usize, m: u32| -> Vec<f32> { (0..n).map(|i| (((i as u32).wrapping_mul(2654435761u32).wrapping_add(seed.wrapping_mul(m)) >> 16) % 2001) as f32 / 1000.0 - 1.0).collect() };
        let x = f(&h(&gen(s.input_len(), 3)));
        let wt = f(&h(&gen(s.weight_len(), 7)));
        let b = gen(s.c_out, 11);
        let want = conv2d_f32(&s, &x, &wt, &b, relu);
        let mut out = vec![f16::ZERO; s.output_len()];
        fp16::conv2d(&s, &h(&x), &h(&wt), &b, if relu { Act::Relu } else { Act::None }, &mut out).unwrap();
        let fan = (cig * k * k) as f32;
        for (g, w) in f(&out).iter().zip(&want) {
            prop_assert!(close(*g, *w, fan), "{} vs {}", g, w);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]
    /// The output-channel-blocked kernel against the one-channel reference loop: bit-equal
    /// f16 outputs, on shapes with partial blocks (c_out per group 1–9), several tiles per
    /// row (w up to 150), strides 1–3, kernels 1/3/5, groups and both activations.
    #[test]
    fn conv2d_f16_is_bit_identical_to_the_reference(cig in 1usize..5, cog in 1usize..10, groups in 1usize..4, hh in 1usize..6,
                                                   ww in 1usize..150, k in prop_oneof![Just(1usize), Just(3), Just(5)],
                                                   stride in 1usize..4, relu in any::<bool>(), seed in 0u32..1000) {
        let s = Conv2dShape { c_in: cig * groups, h: hh, w: ww, c_out: cog * groups, kernel: k, stride, groups };
        let gen = |n: usize, m: u32| -> Vec<f32> { (0..n).map(|i| (((i as u32).wrapping_mul(2654435761u32).wrapping_add(seed.wrapping_mul(m)) >> 13) % 60001) as f32 / 3000.0 - 10.0).collect() };
        let (x, wt, b) = (h(&gen(s.input_len(), 3)), h(&gen(s.weight_len(), 7)), gen(s.c_out, 11));
        let act = if relu { Act::Relu } else { Act::None };
        let mut want = vec![f16::ZERO; s.output_len()];
        fp16::conv2d_reference(&s, &x, &wt, &b, act, &mut want).unwrap();
        let mut got = vec![f16::from_f32(7.0); s.output_len()];
        fp16::conv2d(&s, &x, &wt, &b, act, &mut got).unwrap();
        let differ = got.iter().zip(&want).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
        prop_assert_eq!(differ, 0, "{:?}", s);
    }
}

#[test]
fn conv3d_f16_matches_f32() {
    let s = Conv3dShape { c_in: 2, d: 4, h: 3, w: 9, c_out: 3, kernel: 3 };
    let x: Vec<f32> = (0..s.input_len()).map(|i| ((i * 37) % 101) as f32 / 50.0 - 1.0).collect();
    let wt: Vec<f32> = (0..s.weight_len()).map(|i| ((i * 53) % 97) as f32 / 48.0 - 1.0).collect();
    let (x, wt) = (f(&h(&x)), f(&h(&wt)));
    let b = [0.1f32, -0.2, 0.3];
    let mut out = vec![f16::ZERO; s.output_len()];
    fp16::conv3d(&s, &h(&x), &h(&wt), &b, Act::Relu, &mut out).unwrap();
    let (d, hh, w) = (s.d as isize, s.h as isize, s.w as isize);
    for o in 0..3 {
        for z in 0..d {
            for y in 0..hh {
                for xx in 0..w {
                    let mut acc = b[o] as f64;
                    for i in 0..2 {
                        for kd in 0..3isize {
                            for ky in 0..3isize {
                                for kx in 0..3isize {
                                    let (iz, iy, ix) = (z + kd - 1, y + ky - 1, xx + kx - 1);
                                    if iz < 0 || iy < 0 || ix < 0 || iz >= d || iy >= hh || ix >= w {
                                        continue;
                                    }
                                    acc += wt[(((o * 2 + i) * 3 + kd as usize) * 3 + ky as usize) * 3 + kx as usize] as f64
                                        * x[(((i as isize * d + iz) * hh + iy) * w + ix) as usize] as f64;
                                }
                            }
                        }
                    }
                    let want = acc.max(0.0) as f32;
                    let got = out[(((o as isize * d + z) * hh + y) * w + xx) as usize].to_f32();
                    assert!(close(got, want, 54.0), "{got} vs {want}");
                }
            }
        }
    }
}

#[test]
fn elementwise_and_gru() {
    let a = h(&[1.5, -2.0, 0.25]);
    let b = h(&[0.5, 4.0, -0.125]);
    let mut o = vec![f16::ZERO; 3];
    fp16::add(&a, &b, &mut o).unwrap();
    assert_eq!(f(&o), [2.0, 2.0, 0.125]);
    fp16::sub(&a, &b, &mut o).unwrap();
    assert_eq!(f(&o), [1.0, -6.0, 0.375]);
    fp16::mul(&a, &b, &mut o).unwrap();
    assert_eq!(f(&o), [0.75, -8.0, -0.03125]);
    let z = h(&[0.0, 1.0, 0.25]);
    let mut hs = a.clone();
    fp16::gru_update(&z, &b, &mut hs).unwrap();
    assert_eq!(f(&hs), [1.5, 4.0, 0.75 * 0.25 + 0.25 * -0.125]);
    assert!(fp16::add(&a, &b[..2], &mut o).is_err());
}

#[test]
fn correlation_softmax_resample_warp_dem() {
    // Constant features: V = mean(L·R) = 0.5 · −0.25, 0 where x < d.
    let (c, hh, w, g, dm) = (4usize, 2usize, 5usize, 2usize, 3usize);
    let l = vec![f16::from_f32(0.5); c * hh * w];
    let r = vec![f16::from_f32(-0.25); c * hh * w];
    let mut v = vec![f16::ZERO; g * dm * hh * w];
    fp16::correlation_full(g, c, hh, w, dm, &l, &r, &mut v).unwrap();
    for gi in 0..g {
        for d in 0..dm {
            for x in 0..w {
                assert_eq!(v[((gi * dm + d) * hh) * w + x].to_f32(), if x < d { 0.0 } else { -0.125 });
            }
        }
    }
    // Local with integer centre equals the full volume at d = centre + k − r.
    let lr: Vec<f16> = (0..c * hh * w).map(|i| f16::from_f32(((i * 7) % 11) as f32 / 8.0 - 0.6)).collect();
    let rr: Vec<f16> = (0..c * hh * w).map(|i| f16::from_f32(((i * 5) % 13) as f32 / 8.0 - 0.7)).collect();
    let mut full = vec![f16::ZERO; g * 5 * hh * w];
    fp16::correlation_full(g, c, hh, w, 5, &lr, &rr, &mut full).unwrap();
    let mut loc = vec![f16::ZERO; g * 3 * hh * w];
    fp16::correlation_local(g, c, hh, w, 1, 1.0, &lr, &rr, &[2.0; 10], &mut loc).unwrap();
    for gi in 0..g {
        for k in 0..3 {
            for p in 0..hh * w {
                assert_eq!(loc[(gi * 3 + k) * hh * w + p], full[(gi * 5 + k + 1) * hh * w + p]);
            }
        }
    }
    // Softmax one-hot → index.
    let mut lg = vec![f16::from_f32(-30.0); 6];
    lg[4] = f16::from_f32(10.0);
    let mut d = [0f32];
    fp16::softmax_regression(6, 1, 1, &lg, &mut d).unwrap();
    assert!((d[0] - 4.0).abs() < 1e-6);
    // Upsample a constant; disparity gain.
    let mut up = vec![f16::ZERO; 2 * 16 * 4];
    fp16::upsample_bilinear(2, 2, 2, 4, &[f16::from_f32(0.75); 8], &mut up).unwrap();
    assert!(up.iter().all(|&x| x.to_f32() == 0.75));
    let mut ud = vec![0f32; 16];
    fp16::upsample_bilinear_disp(2, 2, 2, 2.0, &[1.0, 1.0, 1.0, 1.0], &mut ud).unwrap();
    assert!(ud.iter().all(|&x| x == 2.0));
    fp16::upsample_bilinear_disp(1, 2, 2, 1.0, &[0.0, 4.0], &mut ud[..8]).unwrap();
    assert_eq!(&ud[..4], &[0.0, 1.0, 3.0, 4.0]);
    // Warp by one pixel.
    let src = h(&[1.0, 2.0, 3.0, 4.0]);
    let mut o = vec![f16::ZERO; 4];
    fp16::warp_horizontal(1, 1, 4, &src, &[1.0; 4], &mut o).unwrap();
    assert_eq!(f(&o), [0.0, 1.0, 2.0, 3.0]);
    fp16::warp_horizontal(1, 1, 4, &src, &[0.5; 4], &mut o).unwrap();
    assert_eq!(f(&o), [0.5, 1.5, 2.5, 3.5]);
    // DEM of a plane.
    let (al, be) = (0.5f32, -0.25f32);
    let disp: Vec<f32> = (0..4).map(|i| ((4 * (i % 2)) as f32 * al + 1.5 * al + (4 * (i / 2)) as f32 * be + 1.5 * be + 8.0) / 4.0).collect();
    let mut full = vec![0f32; 64];
    fp16::dem_expand(2, 2, &disp, &[al; 4], &[be; 4], &mut full).unwrap();
    for y in 0..8 {
        for x in 0..8 {
            assert!((full[y * 8 + x] - (al * x as f32 + be * y as f32 + 8.0)).abs() < 1e-5);
        }
    }
    assert!(fp16::dem_expand(2, 2, &disp, &[al; 3], &[be; 4], &mut full).is_err());
}

#[test]
fn volume_lookup_f16() {
    let vol = h(&[0.0, 1.0, 2.0, 3.0]); // g = 1, k = 4, 1×1
    let mut out = vec![f16::ZERO; 3];
    fp16::volume_lookup(1, 4, 1, 1, 1, &vol, &[0.25], &mut out).unwrap();
    assert_eq!(f(&out), [0.75 * 0.0, 0.25, 1.25]);
    fp16::volume_lookup(1, 4, 1, 1, 1, &vol, &[3.0], &mut out).unwrap();
    assert_eq!(f(&out), [2.0, 3.0, 0.0]);
}
