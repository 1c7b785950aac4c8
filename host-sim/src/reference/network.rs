//! The whole URS-Stereo forward pass in f32, transcribed from `docs/NETWORK.md` section by
//! section. Every stage output is kept, named as in the parity fixtures.

use urs_core::network::find_layer;
use urs_core::{Config, Scale};

use super::ops::{self, ConvParams};
use super::tensor::{Tensor, Volume};
use crate::model::Model;

/// Options of a forward pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct ForwardOptions {
    /// Force `U ≡ 0`: the plain coarse-to-fine ablation.
    pub zero_uncertainty: bool,
}

/// Everything a forward pass produces, at the padded size.
#[derive(Clone, Debug)]
pub struct Outputs {
    /// Stage outputs in execution order, named as in NETWORK.md.
    pub stages: Vec<(String, Tensor)>,
    /// Full-resolution disparity `[1, H, W]` (padded size).
    pub disparity: Tensor,
    /// Full-resolution uncertainty `[1, H, W]` in [0, 1].
    pub uncertainty: Tensor,
}

impl Outputs {
    pub fn stage(&self, name: &str) -> Option<&Tensor> {
        self.stages.iter().find(|(n, _)| n == name).map(|(_, t)| t)
    }
}

struct Net<'a> {
    m: &'a Model,
    cfg: &'a Config,
}

struct Features {
    trunk: [Tensor; 3],
    feat: [Tensor; 3],
}

struct Context {
    h0: Tensor,
    cz: Tensor,
    cr: Tensor,
    cq: Tensor,
}

impl Net<'_> {
    /// The table's shape and the model's tensors of one layer (the model was validated
    /// against the table when it was loaded, so a miss is a bug).
    fn params(&self, name: &str) -> ConvParams<'_> {
        let l = find_layer(self.cfg, name).unwrap_or_else(|| panic!("layer {name} not in the table"));
        ConvParams {
            weight: self.m.weight(name),
            bias: self.m.bias(name),
            c_in: l.c_in,
            c_out: l.c_out,
            kernel: l.kernel,
            stride: l.stride,
            groups: l.groups,
        }
    }

    fn conv(&self, name: &str, x: &Tensor) -> Tensor {
        ops::conv2d(x, &self.params(name))
    }

    fn conv_relu(&self, name: &str, x: &Tensor) -> Tensor {
        ops::relu(&self.conv(name, x))
    }

    fn conv3d(&self, name: &str, v: &Volume) -> Volume {
        ops::conv3d(v, &self.params(name))
    }

    /// A full 3×3 conv, or linear depthwise 3×3 then pointwise 1×1.
    fn block(&self, name: &str, separable: bool, x: &Tensor) -> Tensor {
        if separable {
            let dw = self.conv(&format!("{name}.dw"), x);
            self.conv(&format!("{name}.pw"), &dw)
        } else {
            self.conv(name, x)
        }
    }

    /// §1: the shared feature extractor.
    fn features(&self, x: &Tensor) -> Features {
        let a = self.conv_relu("fnet.stem", x);
        let mut t = a;
        let mut trunk = Vec::new();
        for s in ["4", "8", "16"] {
            t = self.conv_relu(&format!("fnet.down{s}.pw"), &self.conv_relu(&format!("fnet.down{s}.dw"), &t));
            t = self.conv_relu(&format!("fnet.res{s}.pw"), &self.conv_relu(&format!("fnet.res{s}.dw"), &t));
            trunk.push(t.clone());
        }
        let feat = [
            self.conv("fnet.head16", &trunk[2]),
            self.conv("fnet.head8", &trunk[1]),
            self.conv("fnet.head4", &trunk[0]),
        ];
        let [t4, t8, t16]: [Tensor; 3] = trunk.try_into().expect("three scales");
        Features { trunk: [t16, t8, t4], feat }
    }

    /// §2: context of one scale.
    fn context(&self, s: Scale, trunk: &Tensor) -> Context {
        let st = self.cfg.stage(s);
        let h = st.hidden as usize;
        let c = self.block(&format!("cnet{}", s.factor()), st.separable, trunk);
        Context {
            h0: c.channels(0, h).map(f32::tanh),
            cz: c.channels(h, 2 * h),
            cr: c.channels(2 * h, 3 * h),
            cq: c.channels(3 * h, 4 * h),
        }
    }

    /// §4: one ConvGRU iteration.
    fn gru_step(&self, s: Scale, ctx: &Context, h: &Tensor, geo: &Tensor, d: &Tensor) -> (Tensor, Tensor) {
        let st = self.cfg.stage(s);
        let p = format!("gru{}", s.factor());
        let dn = d.scale(1.0 / self.cfg.disp_norm(s));
        let m = self.conv_relu(&format!("{p}.enc"), &Tensor::cat(&[geo, &dn]));
        let x = Tensor::cat(&[&m, &dn]);
        let hx = Tensor::cat(&[h, &x]);
        let z = self.block(&format!("{p}.convz"), st.separable, &hx).zip(&ctx.cz, |a, b| ops::sigmoid(a + b));
        let r = self.block(&format!("{p}.convr"), st.separable, &hx).zip(&ctx.cr, |a, b| ops::sigmoid(a + b));
        let rh = r.zip(h, |a, b| a * b);
        let q = self.block(&format!("{p}.convq"), st.separable, &Tensor::cat(&[&rh, &x])).zip(&ctx.cq, |a, b| (a + b).tanh());
        let zq = z.zip(&q, |a, b| a * b);
        let h_new = z.zip(h, |a, b| (1.0 - a) * b).zip(&zq, |a, b| a + b);
        let head1 = ops::relu(&self.block(&format!("{p}.head1"), st.separable, &h_new));
        let delta = self.conv(&format!("{p}.head2"), &head1);
        (h_new, d.zip(&delta, |a, b| a + b))
    }
}

/// Runs the network on normalised inputs `x = (p − 128) / 128`, `[C, H, W]` with H, W
/// multiples of 16.
pub fn forward(model: &Model, left: &Tensor, right: &Tensor, opt: ForwardOptions) -> Outputs {
    let cfg = &model.config;
    let net = Net { m: model, cfg };
    let mut stages: Vec<(String, Tensor)> = Vec::new();

    // §1 features, §2 context.
    let fl = net.features(left);
    let fr = net.features(right);
    let ctx: Vec<Context> = Scale::ALL.iter().map(|&s| net.context(s, &fl.trunk[s.index()])).collect();

    // §3 1/16 full volume, regularisation, softmax regression.
    let s16 = cfg.stage(Scale::S16);
    let vol = ops::gwc_full(&fl.feat[0], &fr.feat[0], s16.groups as usize, cfg.d16());
    let a = relu3(&net.conv3d("reg16.conv0", &vol));
    let a = relu3(&net.conv3d("reg16.conv1", &a));
    let logits = net.conv3d("reg16.cls", &a);
    let mut d = ops::softmax_regression(&logits);
    stages.push(("d16.init".into(), d.clone()));

    // §4 ConvGRU at 1/16, lookups in the full volume at the current disparity.
    let mut h = ctx[0].h0.clone();
    for i in 1..=s16.iters {
        let geo = ops::lookup(&vol, &d, s16.lookup_radius as usize);
        (h, d) = net.gru_step(Scale::S16, &ctx[0], &h, &geo, &d);
        stages.push((format!("d16.iter{i}"), d.clone()));
    }

    // §5 UGRSM + local volume + ConvGRU at 1/8 and 1/4.
    let mut u4 = Tensor::zeros(1, 1, 1);
    for s in [Scale::S8, Scale::S4] {
        let st = cfg.stage(s);
        let f = s.factor();
        let i = s.index();
        let norm = cfg.disp_norm(s);
        let d_pred = ops::upsample_bilinear(&d, 2).scale(2.0);
        stages.push((format!("d{f}.pred"), d_pred.clone()));
        let u = net.conv_relu(&format!("ugrsm{f}.conv"), &Tensor::cat(&[&fl.feat[i], &d_pred.scale(1.0 / norm)]));
        let unc = if opt.zero_uncertainty {
            Tensor::zeros(1, d_pred.h, d_pred.w)
        } else {
            net.conv(&format!("ugrsm{f}.unc"), &u).map(ops::sigmoid)
        };
        let offset = net.conv(&format!("ugrsm{f}.off"), &u).map(|v| st.offset_max * v.tanh());
        let center = d_pred.zip(&unc.zip(&offset, |a, b| a * b), |a, b| a + b);
        stages.push((format!("u{f}"), unc.clone()));
        stages.push((format!("d{f}.center"), center.clone()));
        let radius = st.radius as usize;
        let lv = ops::gwc_local(&fl.feat[i], &fr.feat[i], &center, st.groups as usize, radius, st.delta);
        d = center.clone();
        h = ctx[i].h0.clone();
        for it in 1..=st.iters {
            let pos = d.zip(&center, |a, c| (a - c) / st.delta + radius as f32);
            let geo = ops::lookup(&lv, &pos, st.lookup_radius as usize);
            (h, d) = net.gru_step(s, &ctx[i], &h, &geo, &d);
            stages.push((format!("d{f}.iter{it}"), d.clone()));
        }
        if s == Scale::S4 {
            u4 = unc;
        }
    }

    // §6 mono head, scale/shift alignment, mutual refinement.
    let up8 = ops::upsample_bilinear(&fl.feat[1], 2);
    let mono_in = Tensor::cat(&[&fl.feat[2], &up8]);
    let m = net.conv("mono.out", &net.conv_relu("mono.conv2", &net.conv_relu("mono.conv1", &net.conv_relu("mono.conv0", &mono_in))));
    stages.push(("mono.raw".into(), m.clone()));
    let mask: Vec<bool> = u4.data.iter().map(|&u| u < cfg.conf_threshold).collect();
    let (sc, sh) = ops::align_scale_shift(&m.data, &d.data, &mask);
    let mut dm = m.map(|v| sc * v + sh);
    stages.push(("mono.aligned".into(), dm.clone()));
    let mut ds = d;
    let norm4 = cfg.disp_norm(Scale::S4);
    for t in 1..=cfg.mutual_iters {
        let es = fl.feat[2].zip(&ops::warp(&fr.feat[2], &ds), |a, b| a - b);
        let em = fl.feat[2].zip(&ops::warp(&fr.feat[2], &dm), |a, b| a - b);
        let inp = Tensor::cat(&[&es, &em, &ds.scale(1.0 / norm4), &dm.scale(1.0 / norm4)]);
        let dds = net.conv("mutual.stereo1", &net.conv_relu("mutual.stereo0", &inp));
        let ddm = net.conv("mutual.mono1", &net.conv_relu("mutual.mono0", &inp));
        ds = ds.zip(&dds, |a, b| a + b);
        dm = dm.zip(&ddm, |a, b| a + b);
        stages.push((format!("mutual.stereo{t}"), ds.clone()));
        stages.push((format!("mutual.mono{t}"), dm.clone()));
    }

    // §7 DEM.
    let slant = net.conv("dem.slant", &net.conv_relu("dem.conv0", &Tensor::cat(&[&fl.feat[2], &ds.scale(1.0 / norm4)])));
    stages.push(("dem.slant".into(), slant.clone()));
    let disparity = ops::dem_expand(&ds, &slant);
    let uncertainty = ops::upsample_bilinear(&u4, 4);
    stages.push(("disp.full".into(), disparity.clone()));
    stages.push(("unc.full".into(), uncertainty.clone()));
    Outputs { stages, disparity, uncertainty }
}

fn relu3(v: &Volume) -> Volume {
    Volume { data: v.data.iter().map(|&x| x.max(0.0)).collect(), ..*v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Model;

    fn inputs(w: usize, h: usize) -> (Tensor, Tensor) {
        // A textured left image and a right image shifted by 3 px.
        let tex = |x: f32, y: f32| ((x * 0.37).sin() + (y * 0.23 + x * 0.11).cos() * 0.5) * 0.6;
        let l = Tensor::from_fn(1, h, w, |_, y, x| tex(x as f32, y as f32));
        let r = Tensor::from_fn(1, h, w, |_, y, x| tex(x as f32 + 3.0, y as f32));
        (l, r)
    }

    #[test]
    fn forward_produces_every_stage_with_the_right_shapes() {
        let m = Model::seeded(Config::DEFAULT, 3);
        let (l, r) = inputs(64, 48);
        let out = forward(&m, &l, &r, ForwardOptions::default());
        for (name, t) in &out.stages {
            assert!(t.data.iter().all(|v| v.is_finite()), "{name} has non-finite values");
        }
        let names: Vec<&str> = out.stages.iter().map(|(n, _)| n.as_str()).collect();
        for n in ["d16.init", "d16.iter1", "d8.pred", "u8", "d8.center", "d8.iter1", "d8.iter2", "d4.pred", "u4", "d4.center", "d4.iter2", "mono.raw", "mono.aligned", "mutual.stereo1", "mutual.mono1", "dem.slant", "disp.full", "unc.full"] {
            assert!(names.contains(&n), "missing stage {n}");
        }
        assert_eq!((out.disparity.h, out.disparity.w), (48, 64));
        assert_eq!((out.stage("d16.init").unwrap().h, out.stage("d16.init").unwrap().w), (3, 4));
        assert_eq!(out.stage("dem.slant").unwrap().c, 2);
        let d0 = out.stage("d16.init").unwrap();
        assert!(d0.data.iter().all(|&v| v >= 0.0 && v <= (Config::DEFAULT.d16() - 1) as f32));
        assert!(out.uncertainty.data.iter().all(|&u| (0.0..=1.0).contains(&u)));
    }

    #[test]
    fn zero_uncertainty_is_plain_coarse_to_fine() {
        let m = Model::seeded(Config::DEFAULT, 5);
        let (l, r) = inputs(64, 48);
        let ablation = forward(&m, &l, &r, ForwardOptions { zero_uncertainty: true });
        for f in [8, 4] {
            let pred = ablation.stage(&format!("d{f}.pred")).unwrap();
            assert_eq!(ablation.stage(&format!("d{f}.center")).unwrap(), pred);
        }
        // Plain coarse-to-fine built another way: offsets forced to zero by the weights.
        let mut no_offset = m.clone();
        for f in [8, 4] {
            for t in ["weight", "bias"] {
                no_offset.tensors.get_mut(&format!("ugrsm{f}.off.{t}")).unwrap().fill(0.0);
            }
        }
        let plain = forward(&no_offset, &l, &r, ForwardOptions::default());
        assert_eq!(plain.stage("d4.iter2"), ablation.stage("d4.iter2"));
        // The full model does move the centres, so the stages differ.
        let full = forward(&m, &l, &r, ForwardOptions::default());
        assert!(full.stage("d8.center").unwrap().max_abs_diff(full.stage("d8.pred").unwrap()) > 1e-4);
    }
}
