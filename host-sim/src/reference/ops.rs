//! The float reference's operators, written as the definitions in `docs/NETWORK.md`:
//! naive loops, f32, no tricks. This is the oracle the core's kernels are checked against.

use super::tensor::{Tensor, Volume};

/// Weights of one convolution (OIHW or OIDHW, flattened) and its bias.
#[derive(Clone, Debug)]
pub struct ConvParams<'a> {
    pub weight: &'a [f32],
    pub bias: &'a [f32],
    pub c_in: usize,
    pub c_out: usize,
    pub kernel: usize,
    pub stride: usize,
    pub groups: usize,
}

/// 2D convolution, zero padding `kernel / 2`, PyTorch semantics (cross-correlation).
pub fn conv2d(x: &Tensor, p: &ConvParams) -> Tensor {
    assert_eq!(x.c, p.c_in, "conv2d input channels");
    let k = p.kernel;
    let pad = k / 2;
    let oh = (x.h + 2 * pad - k) / p.stride + 1;
    let ow = (x.w + 2 * pad - k) / p.stride + 1;
    let cin_g = p.c_in / p.groups;
    let cout_g = p.c_out / p.groups;
    let mut out = Tensor::zeros(p.c_out, oh, ow);
    for o in 0..p.c_out {
        let g = o / cout_g;
        let plane = &mut out.data[o * oh * ow..(o + 1) * oh * ow];
        plane.fill(p.bias[o]);
        for ci in 0..cin_g {
            let ic = g * cin_g + ci;
            let src = x.plane(ic);
            for ky in 0..k {
                for kx in 0..k {
                    let wv = p.weight[((o * cin_g + ci) * k + ky) * k + kx];
                    for oy in 0..oh {
                        let iy = (oy * p.stride + ky) as isize - pad as isize;
                        if iy < 0 || iy >= x.h as isize {
                            continue;
                        }
                        let row = &src[iy as usize * x.w..(iy as usize + 1) * x.w];
                        let orow = &mut plane[oy * ow..(oy + 1) * ow];
                        for (ox, acc) in orow.iter_mut().enumerate() {
                            let ix = (ox * p.stride + kx) as isize - pad as isize;
                            if ix >= 0 && ix < x.w as isize {
                                *acc += wv * row[ix as usize];
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// 3D convolution over (disparity, y, x), 3×3×3, zero padding 1, stride 1, groups 1.
pub fn conv3d(v: &Volume, p: &ConvParams) -> Volume {
    assert_eq!(v.g, p.c_in, "conv3d input channels");
    let k = p.kernel as isize;
    let pad = k / 2;
    let mut out = Volume::zeros(p.c_out, v.d, v.h, v.w);
    for o in 0..p.c_out {
        for d in 0..v.d {
            for y in 0..v.h {
                for x in 0..v.w {
                    let mut acc = p.bias[o];
                    for ci in 0..p.c_in {
                        for kd in 0..k {
                            let id = d as isize + kd - pad;
                            if id < 0 || id >= v.d as isize {
                                continue;
                            }
                            for ky in 0..k {
                                let iy = y as isize + ky - pad;
                                if iy < 0 || iy >= v.h as isize {
                                    continue;
                                }
                                for kx in 0..k {
                                    let ix = x as isize + kx - pad;
                                    if ix < 0 || ix >= v.w as isize {
                                        continue;
                                    }
                                    let wi = ((((o * p.c_in + ci) as isize * k + kd) * k + ky) * k + kx) as usize;
                                    acc += p.weight[wi] * v.at(ci, id as usize, iy as usize, ix as usize);
                                }
                            }
                        }
                    }
                    let i = out.idx(o, d, y, x);
                    out.data[i] = acc;
                }
            }
        }
    }
    out
}

pub fn relu(x: &Tensor) -> Tensor {
    x.map(|v| v.max(0.0))
}

pub fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + (-v).exp())
}

/// Linear interpolation of `v` at position `q`; taps outside `[0, len − 1]` are zero.
pub fn interp_zero(v: impl Fn(usize) -> f32, len: usize, q: f32) -> f32 {
    let q0 = q.floor();
    let w = q - q0;
    let i0 = q0 as i64;
    let tap = |i: i64| if i >= 0 && (i as usize) < len { v(i as usize) } else { 0.0 };
    (1.0 - w) * tap(i0) + w * tap(i0 + 1)
}

/// Bilinear up-sampling by an integer factor, `align_corners = False` (PyTorch semantics).
pub fn upsample_bilinear(x: &Tensor, f: usize) -> Tensor {
    let (oh, ow) = (x.h * f, x.w * f);
    let coords = |o: usize, n_in: usize| -> (usize, usize, f32) {
        let src = ((o as f32 + 0.5) / f as f32 - 0.5).max(0.0);
        let i0 = (src.floor() as usize).min(n_in - 1);
        let i1 = if i0 + 1 < n_in { i0 + 1 } else { i0 };
        (i0, i1, src - i0 as f32)
    };
    let mut out = Tensor::zeros(x.c, oh, ow);
    for c in 0..x.c {
        for oy in 0..oh {
            let (y0, y1, ly) = coords(oy, x.h);
            for ox in 0..ow {
                let (x0, x1, lx) = coords(ox, x.w);
                let top = (1.0 - lx) * x.at(c, y0, x0) + lx * x.at(c, y0, x1);
                let bot = (1.0 - lx) * x.at(c, y1, x0) + lx * x.at(c, y1, x1);
                out.set(c, oy, ox, (1.0 - ly) * top + ly * bot);
            }
        }
    }
    out
}

/// 1/16 group-wise correlation: `V[g,d,y,x] = mean_{c∈g} L[c,y,x]·R[c,y,x−d]`, zero for `x < d`.
pub fn gwc_full(l: &Tensor, r: &Tensor, groups: usize, disparities: usize) -> Volume {
    let cg = l.c / groups;
    let mut v = Volume::zeros(groups, disparities, l.h, l.w);
    for g in 0..groups {
        for d in 0..disparities {
            for y in 0..l.h {
                for x in d..l.w {
                    let mut acc = 0.0;
                    for c in g * cg..(g + 1) * cg {
                        acc += l.at(c, y, x) * r.at(c, y, x - d);
                    }
                    let i = v.idx(g, d, y, x);
                    v.data[i] = acc / cg as f32;
                }
            }
        }
    }
    v
}

/// Local GWC volume of radius `radius` around `center` (one disparity per pixel), candidates
/// `center + (k − r)·δ`; right features sampled by linear interpolation along x, zero outside.
pub fn gwc_local(l: &Tensor, r: &Tensor, center: &Tensor, groups: usize, radius: usize, delta: f32) -> Volume {
    let cg = l.c / groups;
    let k_n = 2 * radius + 1;
    let mut v = Volume::zeros(groups, k_n, l.h, l.w);
    for y in 0..l.h {
        for x in 0..l.w {
            for k in 0..k_n {
                let d = center.at(0, y, x) + (k as f32 - radius as f32) * delta;
                let q = x as f32 - d;
                for g in 0..groups {
                    let mut acc = 0.0;
                    for c in g * cg..(g + 1) * cg {
                        acc += l.at(c, y, x) * interp_zero(|i| r.at(c, y, i), r.w, q);
                    }
                    let i = v.idx(g, k, y, x);
                    v.data[i] = acc / cg as f32;
                }
            }
        }
    }
    v
}

/// Geometry feature: each group's volume column sampled at `pos + j`, `j ∈ [−L, L]`,
/// channel `g·(2L+1) + (j+L)`.
pub fn lookup(vol: &Volume, pos: &Tensor, radius: usize) -> Tensor {
    let n = 2 * radius + 1;
    let mut out = Tensor::zeros(vol.g * n, vol.h, vol.w);
    for g in 0..vol.g {
        for j in 0..n {
            for y in 0..vol.h {
                for x in 0..vol.w {
                    let q = pos.at(0, y, x) + j as f32 - radius as f32;
                    let s = interp_zero(|d| vol.at(g, d, y, x), vol.d, q);
                    out.set(g * n + j, y, x, s);
                }
            }
        }
    }
    out
}

/// Horizontal warp `W(F, D)[c,y,x] = samp(F[c,y,·], x − D[y,x])`.
pub fn warp(f: &Tensor, disp: &Tensor) -> Tensor {
    Tensor::from_fn(f.c, f.h, f.w, |c, y, x| {
        interp_zero(|i| f.at(c, y, i), f.w, x as f32 - disp.at(0, y, x))
    })
}

/// Softmax over the disparity axis of a 1-channel volume and regression `Σ d·P(d)`.
pub fn softmax_regression(logits: &Volume) -> Tensor {
    assert_eq!(logits.g, 1);
    Tensor::from_fn(1, logits.h, logits.w, |_, y, x| {
        let m = (0..logits.d).map(|d| logits.at(0, d, y, x)).fold(f32::NEG_INFINITY, f32::max);
        let (mut num, mut den) = (0.0f32, 0.0f32);
        for d in 0..logits.d {
            let e = (logits.at(0, d, y, x) - m).exp();
            num += d as f32 * e;
            den += e;
        }
        num / den
    })
}

/// Least-squares `target ≈ s·m + t` over the pixels where `mask` holds (NETWORK.md §6).
pub fn align_scale_shift(m: &[f32], target: &[f32], mask: &[bool]) -> (f32, f32) {
    let solve = |use_all: bool| -> Option<(f64, f64)> {
        let (mut n, mut sm, mut smm, mut sd, mut smd) = (0f64, 0f64, 0f64, 0f64, 0f64);
        for i in 0..m.len() {
            if use_all || mask[i] {
                let (a, b) = (m[i] as f64, target[i] as f64);
                n += 1.0;
                sm += a;
                smm += a * a;
                sd += b;
                smd += a * b;
            }
        }
        let det = n * smm - sm * sm;
        if n < 16.0 || det <= 1e-6 * n * n {
            return None;
        }
        let s = (n * smd - sm * sd) / det;
        Some((s, (sd - s * sm) / n))
    };
    match solve(false).or_else(|| solve(true)) {
        Some((s, t)) => (s as f32, t as f32),
        None => {
            let mean = target.iter().map(|&v| v as f64).sum::<f64>() / target.len().max(1) as f64;
            (0.0, mean as f32)
        }
    }
}

/// DEM: every 1/4 pixel becomes a 4×4 tile, `D_full = 4·D + (i−1.5)·sx + (j−1.5)·sy`.
pub fn dem_expand(d4: &Tensor, slant: &Tensor) -> Tensor {
    Tensor::from_fn(1, d4.h * 4, d4.w * 4, |_, y, x| {
        let (qy, qx) = (y / 4, x / 4);
        let (j, i) = ((y % 4) as f32, (x % 4) as f32);
        4.0 * d4.at(0, qy, qx) + (i - 1.5) * slant.at(0, qy, qx) + (j - 1.5) * slant.at(1, qy, qx)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params<'a>(w: &'a [f32], b: &'a [f32], c_in: usize, c_out: usize, k: usize, s: usize, g: usize) -> ConvParams<'a> {
        ConvParams { weight: w, bias: b, c_in, c_out, kernel: k, stride: s, groups: g }
    }

    #[test]
    fn conv_identity_kernel_copies_input_and_adds_bias() {
        let x = Tensor::from_fn(1, 4, 5, |_, y, x| (y * 5 + x) as f32);
        let mut w = [0.0f32; 9];
        w[4] = 1.0;
        let out = conv2d(&x, &params(&w, &[0.5], 1, 1, 3, 1, 1));
        assert_eq!(out.h, 4);
        for (a, b) in out.data.iter().zip(&x.data) {
            assert_eq!(*a, b + 0.5);
        }
    }

    #[test]
    fn conv_box_kernel_zero_pads_borders_and_strides() {
        let x = Tensor::filled(1, 4, 4, 1.0);
        let w = [1.0f32; 9];
        let out = conv2d(&x, &params(&w, &[0.0], 1, 1, 3, 2, 1));
        assert_eq!((out.h, out.w), (2, 2));
        // Output (0,0) is centred on input (0,0): 4 taps inside; (1,1) on (2,2): 9 taps.
        assert_eq!(out.data, vec![4.0, 6.0, 6.0, 9.0]);
    }

    #[test]
    fn depthwise_conv_keeps_channels_apart() {
        let x = Tensor::from_fn(2, 3, 3, |c, _, _| if c == 0 { 1.0 } else { 10.0 });
        let mut w = [0.0f32; 18];
        w[4] = 2.0;
        w[9 + 4] = 3.0;
        let out = conv2d(&x, &params(&w, &[0.0, 0.0], 2, 2, 3, 1, 2));
        assert_eq!(out.at(0, 1, 1), 2.0);
        assert_eq!(out.at(1, 1, 1), 30.0);
    }

    #[test]
    fn conv3d_centre_tap_is_identity() {
        let mut v = Volume::zeros(1, 3, 2, 2);
        for (i, x) in v.data.iter_mut().enumerate() {
            *x = i as f32;
        }
        let mut w = [0.0f32; 27];
        w[13] = 1.0;
        let out = conv3d(&v, &params(&w, &[1.0], 1, 1, 3, 1, 1));
        for (a, b) in out.data.iter().zip(&v.data) {
            assert_eq!(*a, b + 1.0);
        }
    }

    #[test]
    fn gwc_of_constant_features_is_constant_and_zero_outside() {
        let l = Tensor::filled(8, 2, 6, 2.0);
        let r = Tensor::filled(8, 2, 6, 3.0);
        let v = gwc_full(&l, &r, 4, 4);
        for g in 0..4 {
            for d in 0..4 {
                for x in 0..6 {
                    let want = if x >= d { 6.0 } else { 0.0 };
                    assert_eq!(v.at(g, d, 1, x), want);
                }
            }
        }
    }

    #[test]
    fn gwc_full_peaks_at_true_shift() {
        // Right = left shifted by 2 px: the correlation of a random pattern peaks at d = 2.
        let pattern: Vec<f32> = (0..32u64).map(|i| if (i * 2654435761) % 97 > 48 { 1.0 } else { -1.0 }).collect();
        let l = Tensor::from_fn(4, 1, 16, |c, _, x| pattern[x + 2 + c]);
        let r = Tensor::from_fn(4, 1, 16, |c, _, x| pattern[x + 4 + c]);
        let v = gwc_full(&l, &r, 1, 5);
        let x = 10;
        let best = (0..5).max_by(|&a, &b| v.at(0, a, 0, x).total_cmp(&v.at(0, b, 0, x))).unwrap();
        assert_eq!(best, 2);
    }

    #[test]
    fn interpolation_at_fractional_positions_and_outside() {
        let v = [1.0f32, 3.0, 5.0];
        let f = |i: usize| v[i];
        assert_eq!(interp_zero(f, 3, 0.5), 2.0);
        assert_eq!(interp_zero(f, 3, 1.25), 3.5);
        assert_eq!(interp_zero(f, 3, 2.0), 5.0);
        assert_eq!(interp_zero(f, 3, 2.5), 2.5); // half of the last tap, half zero
        assert_eq!(interp_zero(f, 3, -0.5), 0.5);
        assert_eq!(interp_zero(f, 3, -1.0), 0.0);
        assert_eq!(interp_zero(f, 3, 7.0), 0.0);
    }

    #[test]
    fn warp_by_integer_disparity_shifts_rows() {
        let f = Tensor::from_fn(1, 1, 6, |_, _, x| x as f32);
        let d = Tensor::filled(1, 1, 6, 2.0);
        let w = warp(&f, &d);
        assert_eq!(w.data, vec![0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
        let d = Tensor::filled(1, 1, 6, 0.5);
        assert_eq!(warp(&f, &d).at(0, 0, 3), 2.5);
    }

    #[test]
    fn softmax_regression_of_one_hot_volume_gives_its_index() {
        let mut v = Volume::zeros(1, 8, 1, 3);
        for (x, d) in [(0, 0usize), (1, 5), (2, 7)] {
            let i = v.idx(0, d, 0, x);
            v.data[i] = 60.0;
        }
        let out = softmax_regression(&v);
        for (x, d) in [(0, 0.0), (1, 5.0), (2, 7.0)] {
            assert!((out.at(0, 0, x) - d).abs() < 1e-6, "{} vs {}", out.at(0, 0, x), d);
        }
        // Two equal peaks regress to their midpoint.
        let mut v = Volume::zeros(1, 8, 1, 1);
        v.data[2] = 50.0;
        v.data[6] = 50.0;
        assert!((softmax_regression(&v).data[0] - 4.0).abs() < 1e-5);
    }

    #[test]
    fn upsampling_matches_pytorch_align_corners_false() {
        // F.interpolate(torch.tensor([[[[0., 1., 2.]]]]), scale_factor=2, mode="bilinear",
        // align_corners=False) along x → [0, 0.25, 0.75, 1.25, 1.75, 2].
        let x = Tensor::from_fn(1, 1, 3, |_, _, x| x as f32);
        let up = upsample_bilinear(&x, 2);
        assert_eq!(up.data, vec![0.0, 0.25, 0.75, 1.25, 1.75, 2.0, 0.0, 0.25, 0.75, 1.25, 1.75, 2.0]);
        // ×4: src = (o + 0.5)/4 − 0.5 → o=0,1 clamp to 0; o=2 → 0.125.
        let up4 = upsample_bilinear(&x, 4);
        assert_eq!(&up4.data[..4], &[0.0, 0.0, 0.125, 0.375]);
        let c = upsample_bilinear(&Tensor::filled(2, 3, 2, 7.0), 4);
        assert!(c.data.iter().all(|&v| v == 7.0));
    }

    #[test]
    fn alignment_recovers_known_scale_and_shift() {
        let m: Vec<f32> = (0..100).map(|i| (i as f32 * 0.37).sin() * 3.0 + i as f32 * 0.01).collect();
        let d: Vec<f32> = m.iter().map(|v| 2.5 * v - 1.25).collect();
        let mask: Vec<bool> = (0..100).map(|i| i % 3 != 0).collect();
        let (s, t) = align_scale_shift(&m, &d, &mask);
        assert!((s - 2.5).abs() < 1e-5 && (t + 1.25).abs() < 1e-5, "s={s} t={t}");
        // Outliers outside the mask do not move the fit.
        let mut d2 = d.clone();
        for i in (0..100).step_by(3) {
            d2[i] = 1000.0;
        }
        let (s2, t2) = align_scale_shift(&m, &d2, &mask);
        assert!((s2 - 2.5).abs() < 1e-4 && (t2 + 1.25).abs() < 1e-4);
        // Constant mono map: degenerate, falls back to the mean.
        let (s3, t3) = align_scale_shift(&[1.0; 32], &[4.0; 32], &[true; 32]);
        assert_eq!((s3, t3), (0.0, 4.0));
    }

    #[test]
    fn dem_of_a_plane_reproduces_the_plane() {
        // Full-res plane D(x, y) = 0.3 x − 0.2 y + 20, sampled at 1/4 pixel centres.
        let (a, b, c) = (0.3f32, -0.2f32, 20.0f32);
        let d4 = Tensor::from_fn(1, 3, 5, |_, y, x| (a * (4.0 * x as f32 + 1.5) + b * (4.0 * y as f32 + 1.5) + c) / 4.0);
        let slant = Tensor::from_fn(2, 3, 5, |ch, _, _| if ch == 0 { a } else { b });
        let full = dem_expand(&d4, &slant);
        for y in 0..12 {
            for x in 0..20 {
                let want = a * x as f32 + b * y as f32 + c;
                assert!((full.at(0, y, x) - want).abs() < 1e-4);
            }
        }
    }

    #[test]
    fn local_volume_with_integer_centre_equals_full_volume_columns() {
        let l = Tensor::from_fn(4, 2, 12, |c, y, x| ((c * 31 + y * 7 + x * 3) % 11) as f32 - 5.0);
        let r = Tensor::from_fn(4, 2, 12, |c, y, x| ((c * 17 + y * 5 + x * 13) % 7) as f32 - 3.0);
        let full = gwc_full(&l, &r, 2, 9);
        let centre = Tensor::filled(1, 2, 12, 4.0);
        let local = gwc_local(&l, &r, &centre, 2, 3, 1.0);
        for g in 0..2 {
            for k in 0..7 {
                for x in 0..12 {
                    let d = 4 + k - 3;
                    assert!((local.at(g, k, 1, x) - full.at(g, d, 1, x)).abs() < 1e-5);
                }
            }
        }
    }

    #[test]
    fn lookup_samples_between_candidates() {
        let mut v = Volume::zeros(1, 4, 1, 1);
        v.data.copy_from_slice(&[0.0, 10.0, 20.0, 30.0]);
        let pos = Tensor::filled(1, 1, 1, 1.5);
        let g = lookup(&v, &pos, 2);
        // positions −0.5, 0.5, 1.5, 2.5, 3.5
        assert_eq!(g.data, vec![0.0, 5.0, 15.0, 25.0, 15.0]);
    }
}
