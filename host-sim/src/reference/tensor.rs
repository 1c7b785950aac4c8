//! A plain `[C, H, W]` f32 tensor (batch 1) for the float reference.

#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    pub c: usize,
    pub h: usize,
    pub w: usize,
    pub data: Vec<f32>,
}

impl Tensor {
    pub fn zeros(c: usize, h: usize, w: usize) -> Tensor {
        Tensor { c, h, w, data: vec![0.0; c * h * w] }
    }

    pub fn filled(c: usize, h: usize, w: usize, v: f32) -> Tensor {
        Tensor { c, h, w, data: vec![v; c * h * w] }
    }

    pub fn from_fn(c: usize, h: usize, w: usize, f: impl Fn(usize, usize, usize) -> f32) -> Tensor {
        let mut t = Tensor::zeros(c, h, w);
        for ci in 0..c {
            for y in 0..h {
                for x in 0..w {
                    t.data[(ci * h + y) * w + x] = f(ci, y, x);
                }
            }
        }
        t
    }

    #[inline]
    pub fn at(&self, c: usize, y: usize, x: usize) -> f32 {
        self.data[(c * self.h + y) * self.w + x]
    }

    #[inline]
    pub fn set(&mut self, c: usize, y: usize, x: usize, v: f32) {
        self.data[(c * self.h + y) * self.w + x] = v;
    }

    pub fn plane(&self, c: usize) -> &[f32] {
        &self.data[c * self.h * self.w..(c + 1) * self.h * self.w]
    }

    /// Channels `[from, to)` as a new tensor.
    pub fn channels(&self, from: usize, to: usize) -> Tensor {
        let n = self.h * self.w;
        Tensor { c: to - from, h: self.h, w: self.w, data: self.data[from * n..to * n].to_vec() }
    }

    /// Channel concatenation in the order given.
    pub fn cat(parts: &[&Tensor]) -> Tensor {
        let (h, w) = (parts[0].h, parts[0].w);
        let mut data = Vec::new();
        let mut c = 0;
        for p in parts {
            assert!(p.h == h && p.w == w, "cat of tensors with different spatial sizes");
            data.extend_from_slice(&p.data);
            c += p.c;
        }
        Tensor { c, h, w, data }
    }

    pub fn map(&self, f: impl Fn(f32) -> f32) -> Tensor {
        Tensor { c: self.c, h: self.h, w: self.w, data: self.data.iter().map(|&v| f(v)).collect() }
    }

    pub fn zip(&self, o: &Tensor, f: impl Fn(f32, f32) -> f32) -> Tensor {
        assert_eq!((self.c, self.h, self.w), (o.c, o.h, o.w), "element-wise op on different shapes");
        Tensor { c: self.c, h: self.h, w: self.w, data: self.data.iter().zip(&o.data).map(|(&a, &b)| f(a, b)).collect() }
    }

    pub fn scale(&self, s: f32) -> Tensor {
        self.map(|v| v * s)
    }

    pub fn max_abs_diff(&self, o: &Tensor) -> f32 {
        self.data.iter().zip(&o.data).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max)
    }
}

/// A 1/16 cost volume `[G, D, H, W]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    pub g: usize,
    pub d: usize,
    pub h: usize,
    pub w: usize,
    pub data: Vec<f32>,
}

impl Volume {
    pub fn zeros(g: usize, d: usize, h: usize, w: usize) -> Volume {
        Volume { g, d, h, w, data: vec![0.0; g * d * h * w] }
    }
    #[inline]
    pub fn idx(&self, g: usize, d: usize, y: usize, x: usize) -> usize {
        ((g * self.d + d) * self.h + y) * self.w + x
    }
    #[inline]
    pub fn at(&self, g: usize, d: usize, y: usize, x: usize) -> f32 {
        self.data[self.idx(g, d, y, x)]
    }
}
