//! The project's own procedural stereo pair with exact ground truth, for the
//! `demo` command (no licensed data is bundled).
//!
//! Scene, back to front: a slanted background plane covering everything, five
//! objects (a slanted rectangle, a fronto-parallel rectangle with a
//! low-contrast half, a fronto-parallel disc, a slanted disc, a small
//! fronto-parallel rectangle) and one thin vertical bar in front of all.
//! Every surface is a plane in left-image coordinates,
//! `d(x, y) = d0 + bx (x - cx) + by (y - cy)`, with a footprint (full, rectangle
//! or disc) also in left-image coordinates, and carries its own multi-octave
//! value-noise texture, also a function of left-image coordinates.
//!
//! Pixel (x, y) samples the scene at the continuous point (x, y) (no
//! anti-aliasing). Left view: the frontmost (largest-disparity) surface whose
//! footprint holds (x, y) gives colour and exact GT. Right view: for pixel
//! (xv, y) each surface is hit where `x_left = xv + d(x_left, y)`, solved in
//! closed form `x_left = (xv + d0 - bx cx + by (y - cy)) / (1 - bx)`; among
//! surfaces whose footprint holds (x_left, y) the frontmost wins and its
//! texture is sampled at (x_left, y), so both views see the same texture.
//! The match of left pixel (x, y) is right (x - d, y), as in the real data.
//!
//! Disparities lie in [4, 48] px at 320×240 and scale with `width / 320`.

use crate::io::disparity::DispMap;
use crate::io::image::Image;

/// A rendered pair plus the left-view visibility mask.
#[derive(Clone, Debug)]
pub struct ProceduralPair {
    pub left: Image,
    pub right: Image,
    /// Exact left-view disparity, dense.
    pub gt_left: DispMap,
    /// `true` where the left pixel's surface point is visible in the right view
    /// (not occluded and not outside the right image).
    pub nonocc_left: Vec<bool>,
}

/// `(left, right, gt_left)` for a seed; `c_in == 1` gives gray images, any
/// other value RGB. Deterministic for a given (width, height, seed, c_in).
pub fn render_pair(width: usize, height: usize, seed: u64, c_in: usize) -> (Image, Image, DispMap) {
    let p = render_scene(width, height, seed, c_in);
    (p.left, p.right, p.gt_left)
}

/// Like [`render_pair`], also returning the non-occlusion mask.
pub fn render_scene(width: usize, height: usize, seed: u64, c_in: usize) -> ProceduralPair {
    let r = render_full(width, height, seed, c_in);
    ProceduralPair { left: r.left, right: r.right, gt_left: r.gt_left, nonocc_left: r.nonocc_left }
}

struct Full {
    left: Image,
    right: Image,
    gt_left: DispMap,
    nonocc_left: Vec<bool>,
    /// Surface index per pixel (0 = background), for the tests.
    #[allow(dead_code)]
    left_id: Vec<u8>,
    #[allow(dead_code)]
    right_id: Vec<u8>,
}

#[derive(Clone, Copy, Debug)]
enum Shape {
    All,
    Rect { x0: f64, y0: f64, x1: f64, y1: f64 },
    Disc { cx: f64, cy: f64, r: f64 },
}

impl Shape {
    fn contains(&self, x: f64, y: f64) -> bool {
        match *self {
            Shape::All => true,
            Shape::Rect { x0, y0, x1, y1 } => x >= x0 && x < x1 && y >= y0 && y < y1,
            Shape::Disc { cx, cy, r } => (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r,
        }
    }
}

#[derive(Clone, Debug)]
struct Surface {
    shape: Shape,
    d0: f64,
    bx: f64,
    by: f64,
    cx: f64,
    cy: f64,
    tex_seed: u64,
    base: [f64; 3],
    /// Largest noise cell in px.
    cell: f64,
    /// Regions (left coords) where the texture contrast drops to 8 %.
    low: Vec<Shape>,
}

impl Surface {
    #[inline]
    fn disp(&self, x: f64, y: f64) -> f64 {
        self.d0 + self.bx * (x - self.cx) + self.by * (y - self.cy)
    }

    /// Left-image x where the ray of right pixel (xv, y) meets this plane.
    #[inline]
    fn left_x(&self, xv: f64, y: f64) -> f64 {
        (xv + self.d0 - self.bx * self.cx + self.by * (y - self.cy)) / (1.0 - self.bx)
    }

    /// Half-extent of the disparity variation over the footprint.
    fn disp_spread(&self, w: f64, h: f64) -> f64 {
        match self.shape {
            Shape::All => self.bx.abs() * w / 2.0 + self.by.abs() * h / 2.0,
            Shape::Rect { x0, y0, x1, y1 } => self.bx.abs() * (x1 - x0) / 2.0 + self.by.abs() * (y1 - y0) / 2.0,
            Shape::Disc { r, .. } => (self.bx * self.bx + self.by * self.by).sqrt() * r,
        }
    }

    /// Texture colour at left-image point (x, y), channels in 0..=255.
    fn color(&self, x: f64, y: f64) -> [f64; 3] {
        let mut n = 0.0;
        let mut amp = 1.0;
        let mut norm = 0.0;
        let mut cell = self.cell;
        for o in 0..5u64 {
            n += amp * value_noise(x, y, cell, self.tex_seed.wrapping_add(o));
            norm += amp;
            amp *= 0.62;
            cell *= 0.5;
        }
        let mut t = 0.5 + (n / norm - 0.5) * 1.8;
        if self.low.iter().any(|s| s.contains(x, y)) {
            t = 0.5 + (t - 0.5) * 0.08;
        }
        let t = t.clamp(0.0, 1.0);
        let mut c = [0.0; 3];
        for (ch, out) in c.iter_mut().enumerate() {
            let tint = value_noise(x, y, self.cell * 1.5, self.tex_seed.wrapping_add(100 + ch as u64)) - 0.5;
            *out = (self.base[ch] * (0.35 + 1.1 * t) + 40.0 * tint).clamp(0.0, 255.0);
        }
        c
    }
}

/// 64-bit mixer (splitmix64 finaliser).
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Deterministic lattice value in [0, 1).
#[inline]
fn lattice(ix: i64, iy: i64, seed: u64) -> f64 {
    let h = mix(mix(seed ^ (ix as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)) ^ (iy as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f));
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise with lattice spacing `cell`.
fn value_noise(x: f64, y: f64, cell: f64, seed: u64) -> f64 {
    let (gx, gy) = (x / cell, y / cell);
    let (fx0, fy0) = (gx.floor(), gy.floor());
    let (ix, iy) = (fx0 as i64, fy0 as i64);
    let s = |f: f64| f * f * (3.0 - 2.0 * f);
    let (u, v) = (s(gx - fx0), s(gy - fy0));
    let a = lattice(ix, iy, seed);
    let b = lattice(ix + 1, iy, seed);
    let c = lattice(ix, iy + 1, seed);
    let d = lattice(ix + 1, iy + 1, seed);
    (a + (b - a) * u) * (1.0 - v) + (c + (d - c) * u) * v
}

/// splitmix64 stream for scene layout.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix(self.0)
    }
    fn uni(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn sign(&mut self) -> f64 {
        if self.next() & 1 == 0 {
            1.0
        } else {
            -1.0
        }
    }
}

/// Lays out the scene for a seed (see the module notes).
fn build_scene(width: usize, height: usize, seed: u64) -> Vec<Surface> {
    let (w, h) = (width as f64, height as f64);
    let (sx, sy) = (w / 320.0, h / 240.0);
    let ds = sx; // disparity scale
    let sm = sx.min(sy);
    let mut rng = Rng(seed ^ 0x5552_532d_5354_4552); // "URS-STER"
    let mut surfaces = Vec::new();
    let base = |rng: &mut Rng| [rng.uni(90.0, 190.0), rng.uni(90.0, 190.0), rng.uni(90.0, 190.0)];
    let tex_seed = |rng: &mut Rng| rng.next();

    // Background plane: far, gently slanted, bottom nearer.
    let (lx, ly) = (rng.uni(0.05, 0.6) * w, rng.uni(0.05, 0.6) * h);
    let bg_low = Shape::Rect { x0: lx, y0: ly, x1: lx + 70.0 * sx, y1: ly + 45.0 * sy };
    surfaces.push(Surface {
        shape: Shape::All,
        d0: rng.uni(9.0, 11.0) * ds,
        bx: rng.uni(-0.012, 0.012),
        by: rng.uni(0.006, 0.016),
        cx: w / 2.0,
        cy: h / 2.0,
        tex_seed: tex_seed(&mut rng),
        base: base(&mut rng),
        cell: 24.0 * sm,
        low: vec![bg_low],
    });

    // Objects: (kind, d0 range, slanted?).
    #[derive(Clone, Copy)]
    enum K {
        Rect,
        Disc,
    }
    let specs: [(K, f64, f64, bool); 5] = [
        (K::Rect, 16.0, 22.0, true),
        (K::Rect, 20.0, 27.0, false),
        (K::Disc, 25.0, 31.0, false),
        (K::Disc, 29.0, 35.0, true),
        (K::Rect, 34.0, 39.0, false),
    ];
    for (i, &(kind, dlo, dhi, slanted)) in specs.iter().enumerate() {
        let cx = rng.uni(0.15, 0.85) * w;
        let cy = rng.uni(0.2, 0.8) * h;
        let shape = match kind {
            K::Rect => {
                let scale = if i == 4 { 0.55 } else { 1.0 };
                let hw = rng.uni(25.0, 55.0) * sx * scale;
                let hh = rng.uni(20.0, 45.0) * sy * scale;
                Shape::Rect { x0: cx - hw, y0: cy - hh, x1: cx + hw, y1: cy + hh }
            }
            K::Disc => Shape::Disc { cx, cy, r: rng.uni(18.0, 35.0) * sm },
        };
        let (bx, by) = if slanted {
            (rng.sign() * rng.uni(0.04, 0.09), rng.uni(-0.03, 0.03))
        } else {
            (0.0, 0.0)
        };
        // A low-contrast left half on the fronto-parallel rectangle.
        let low = match (i, shape) {
            (1, Shape::Rect { x0, y0, x1, y1 }) => vec![Shape::Rect { x0, y0, x1: (x0 + x1) / 2.0, y1 }],
            _ => Vec::new(),
        };
        let mut s = Surface {
            shape,
            d0: rng.uni(dlo, dhi) * ds,
            bx,
            by,
            cx,
            cy,
            tex_seed: tex_seed(&mut rng),
            base: base(&mut rng),
            cell: rng.uni(10.0, 20.0) * sm,
            low,
        };
        // Keep the object between 12 and 40 px (scaled) over its footprint.
        let spread = s.disp_spread(w, h);
        s.d0 = s.d0.clamp(12.0 * ds + spread, (40.0 * ds - spread).max(12.0 * ds + spread));
        surfaces.push(s);
    }

    // The thin bar, in front of everything.
    let bw = (3.0 * sx).round().max(2.0);
    let bx0 = rng.uni(0.15, 0.9) * w;
    surfaces.push(Surface {
        shape: Shape::Rect { x0: bx0, y0: 0.08 * h, x1: bx0 + bw, y1: 0.92 * h },
        d0: rng.uni(43.0, 47.0) * ds,
        bx: 0.0,
        by: 0.0,
        cx: bx0,
        cy: h / 2.0,
        tex_seed: tex_seed(&mut rng),
        base: base(&mut rng),
        cell: 6.0 * sm,
        low: Vec::new(),
    });
    surfaces
}

fn render_full(width: usize, height: usize, seed: u64, c_in: usize) -> Full {
    let surfaces = build_scene(width, height, seed);
    let n = width * height;
    let mut left = Image::new(width, height, 3);
    let mut right = Image::new(width, height, 3);
    let mut gt = DispMap::filled(width, height, f32::NAN);
    let mut left_id = vec![0u8; n];
    let mut right_id = vec![0u8; n];
    let mut nonocc = vec![false; n];
    let put = |img: &mut Image, i: usize, c: [f64; 3]| {
        for (dst, v) in img.data[i * 3..i * 3 + 3].iter_mut().zip(c) {
            *dst = v.round().clamp(0.0, 255.0) as u8;
        }
    };
    // Frontmost surface hit by the right-view ray at (xv, y): (id, d, x_left).
    let right_hit = |xv: f64, y: f64| -> (usize, f64, f64) {
        let mut best = (0usize, f64::NEG_INFINITY, xv);
        for (k, s) in surfaces.iter().enumerate() {
            let xl = s.left_x(xv, y);
            if s.shape.contains(xl, y) {
                let d = s.disp(xl, y);
                if d > best.1 {
                    best = (k, d, xl);
                }
            }
        }
        best
    };
    for yi in 0..height {
        let y = yi as f64;
        for xi in 0..width {
            let x = xi as f64;
            let i = yi * width + xi;
            // Left view.
            let mut best = (0usize, f64::NEG_INFINITY);
            for (k, s) in surfaces.iter().enumerate() {
                if s.shape.contains(x, y) {
                    let d = s.disp(x, y);
                    if d > best.1 {
                        best = (k, d);
                    }
                }
            }
            let (k, d) = best;
            left_id[i] = k as u8;
            gt.data[i] = d as f32;
            put(&mut left, i, surfaces[k].color(x, y));
            // Visible in the right view: inside it, and no other surface in
            // front along the right ray through x - d.
            let xv = x - d;
            nonocc[i] = xv >= 0.0
                && !surfaces.iter().enumerate().any(|(t, s)| {
                    if t == k {
                        return false;
                    }
                    let xl = s.left_x(xv, y);
                    s.shape.contains(xl, y) && s.disp(xl, y) > d + 1e-9
                });
            // Right view.
            let (rk, _, xl) = right_hit(x, y);
            right_id[i] = rk as u8;
            put(&mut right, i, surfaces[rk].color(xl, y));
        }
    }
    if c_in == 1 {
        left = left.to_gray();
        right = right.to_gray();
    }
    Full { left, right, gt_left: gt, nonocc_left: nonocc, left_id, right_id }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_seed_dependent() {
        let a = render_pair(96, 72, 7, 3);
        let b = render_pair(96, 72, 7, 3);
        assert_eq!(a.0, b.0);
        assert_eq!(a.1, b.1);
        assert_eq!(a.2, b.2);
        let c = render_pair(96, 72, 8, 3);
        assert_ne!(a.0, c.0);
        let g = render_pair(96, 72, 7, 1);
        assert_eq!(g.0.channels, 1);
        assert_eq!(g.0, a.0.to_gray());
        assert_eq!((a.0.width, a.0.height, a.0.channels), (96, 72, 3));
        // Degenerate sizes do not panic.
        let z = render_pair(0, 0, 1, 3);
        assert!(z.0.data.is_empty() && z.2.data.is_empty());
        let _ = render_pair(1, 1, 1, 1);
    }

    #[test]
    fn disparity_range_and_structure() {
        for seed in 0..6u64 {
            let r = render_full(320, 240, seed, 3);
            let (lo, hi) = r.gt_left.finite_range().unwrap();
            assert!(r.gt_left.data.iter().all(|v| v.is_finite()), "dense");
            assert!(lo >= 4.0 && hi <= 48.0, "seed {seed}: {lo}..{hi}");
            assert!(hi - lo > 25.0, "seed {seed}: too flat {lo}..{hi}");
            // Background, at least four objects and the bar are visible.
            let mut seen = [0usize; 7];
            for &id in &r.left_id {
                seen[id as usize] += 1;
            }
            assert!(seen[0] > 320 * 240 / 4, "seed {seed}: {seen:?}");
            assert!(seen[1..6].iter().filter(|&&c| c > 200).count() >= 4, "seed {seed}: {seen:?}");
            assert!(seen[6] >= 2 * 150, "seed {seed}: bar {seen:?}");
            // Occlusions exist away from the left border band.
            let occ = (0..320 * 240)
                .filter(|&i| !r.nonocc_left[i] && (i % 320) as f32 >= r.gt_left.data[i] + 1.0)
                .count();
            assert!(occ > 320 * 240 / 100, "seed {seed}: only {occ} occluded");
        }
    }

    #[test]
    fn photometric_consistency() {
        for seed in [1u64, 42] {
            let r = render_full(320, 240, seed, 3);
            let (lg, rg) = (r.left.to_gray(), r.right.to_gray());
            let (w, h) = (320usize, 240usize);
            let (mut sum, mut n, mut occ_cmp, mut occ_n) = (0f64, 0usize, 0f64, 0usize);
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    let d = r.gt_left.data[i] as f64;
                    let xv = x as f64 - d;
                    if xv < 0.0 {
                        continue;
                    }
                    let x0 = xv.floor() as usize;
                    let x1 = (x0 + 1).min(w - 1);
                    let f = xv - x0 as f64;
                    let rv = rg.at(x0, y, 0) as f64 * (1.0 - f) + rg.at(x1, y, 0) as f64 * f;
                    let diff = (lg.at(x, y, 0) as f64 - rv).abs();
                    let id = r.left_id[i];
                    if r.nonocc_left[i] && r.right_id[y * w + x0] == id && r.right_id[y * w + x1] == id {
                        sum += diff;
                        n += 1;
                    } else if !r.nonocc_left[i] {
                        occ_cmp += diff;
                        occ_n += 1;
                    }
                }
            }
            let mad = sum / n as f64;
            assert!(n > w * h / 2, "seed {seed}: only {n} checked");
            assert!(mad < 1.5, "seed {seed}: mean |L - R(x-d)| = {mad}");
            // Occluded pixels do not match: a sanity check that the test bites.
            assert!(occ_n > 0 && occ_cmp / occ_n as f64 > 4.0 * mad.max(1.0), "seed {seed}");
            // Same check with a 1-px GT offset is clearly worse.
            let mut s1 = 0f64;
            let mut n1 = 0usize;
            for y in 0..h {
                for x in 60..w {
                    let i = y * w + x;
                    if !r.nonocc_left[i] {
                        continue;
                    }
                    let xv = (x as f64 - r.gt_left.data[i] as f64 - 1.0).round();
                    if xv >= 0.0 {
                        s1 += (lg.at(x, y, 0) as f64 - rg.at(xv as usize, y, 0) as f64).abs();
                        n1 += 1;
                    }
                }
            }
            eprintln!(
                "seed {seed}: non-occluded MAD {mad:.3} over {n} px, occluded {:.2}, GT+1px {:.2}",
                occ_cmp / occ_n as f64,
                s1 / n1 as f64
            );
            assert!(s1 / n1 as f64 > 2.0 * mad, "seed {seed}: texture too smooth");
        }
    }
}
