//! Timings of the int8 convolution implementations, per instruction-set variant the CPU
//! supports, on URS-Tiny layer shapes (320×240).
//! Ignored by default; run with
//! `cargo test --release -p urs-core --test kernels_timing -- --ignored --nocapture`.

use std::time::Instant;
use urs_core::kernels::int8::*;
use urs_core::kernels::simd::Simd;

mod common;
use urs_core::quant::{quantize_multiplier, QuantMultiplier};

/// The CPU runs the variant natively (the emulated `arm-dsp` is not timed off Arm).
fn supported(v: Simd) -> bool {
    common::cpu_runs(v)
}

/// Best of 9 runs, in ms (the minimum is the least disturbed by other processes).
fn time(mut f: impl FnMut()) -> f64 {
    f();
    (0..9)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
#[ignore]
fn conv2d_layer_timings() {
    let layers = [
        ("res4.pw 1x1 24->24 @80x60", Conv2dShape { c_in: 24, h: 60, w: 80, c_out: 24, kernel: 1, stride: 1, groups: 1 }),
        ("res4.dw 3x3 dw24 @80x60", Conv2dShape { c_in: 24, h: 60, w: 80, c_out: 24, kernel: 3, stride: 1, groups: 24 }),
        ("down8.dw 3x3/2 dw24 @80x60", Conv2dShape { c_in: 24, h: 60, w: 80, c_out: 24, kernel: 3, stride: 2, groups: 24 }),
        ("gru8.convz 3x3 57->32 @40x30", Conv2dShape { c_in: 57, h: 30, w: 40, c_out: 32, kernel: 3, stride: 1, groups: 1 }),
        ("head4 3x3 24->16 @80x60", Conv2dShape { c_in: 24, h: 60, w: 80, c_out: 16, kernel: 3, stride: 1, groups: 1 }),
        ("stem 3x3/2 1->16 @320x240", Conv2dShape { c_in: 1, h: 240, w: 320, c_out: 16, kernel: 3, stride: 2, groups: 1 }),
        ("3x3/2 16->24 @160x120", Conv2dShape { c_in: 16, h: 120, w: 160, c_out: 24, kernel: 3, stride: 2, groups: 1 }),
    ];
    for (name, s) in layers {
        let input: Vec<i8> = (0..s.input_len()).map(|i| (i * 31 % 251) as i8).collect();
        let weights: Vec<i8> = (0..s.weight_len()).map(|i| (i * 17 % 255) as i8).collect();
        let bias = vec![100i32; s.c_out];
        let mult: Vec<QuantMultiplier> = vec![quantize_multiplier(0.003).unwrap(); s.c_out];
        let q = ConvQuant { input_zp: -3, output_zp: 2, bias: &bias, multipliers: (&mult[..]).into(), act_min: 2, act_max: 127 };
        let mut out = vec![0i8; s.output_len()];
        let mut scratch = vec![0i8; conv2d_im2col_buffer_size(&s)];
        let macs = s.output_len() * s.weight_len() / s.c_out;
        let r = time(|| conv2d_reference(&s, &q, &input, &weights, &mut out).unwrap());
        let want = out.clone();
        let mut line = format!("{name:32} {:6.2} MMAC  reference {r:7.3} ms", macs as f64 / 1e6);
        for v in Simd::ALL.into_iter().filter(|&v| supported(v)) {
            // SAFETY (all three): `supported` checked the CPU has the variant's features.
            let d = time(|| unsafe { conv2d_direct_on(v, &s, &q, &input, &weights, &mut out).unwrap() });
            assert_eq!(out, want);
            let i = time(|| unsafe { conv2d_im2col_on(v, &s, &q, &input, &weights, &mut scratch, &mut out).unwrap() });
            assert_eq!(out, want);
            let a = time(|| unsafe { conv2d_on(v, &s, &q, &input, &weights, &mut scratch, &mut out).unwrap() });
            assert_eq!(out, want);
            line.push_str(&format!(
                " | {}: direct {d:7.3} im2col {i:7.3} dispatch {a:7.3} ({:.2} GMAC/s)",
                v.name(),
                macs as f64 / 1e6 / a
            ));
        }
        println!("{line}");
    }
}
