//! §1–2: the feature extractor (both images) and the per-scale context: dataflow only.

use crate::config::Scale;
use crate::engine::arena::Arena;
use crate::engine::blocks::{cnet_name, elems, name, Blocks, Numeric};
use crate::engine::plan::*;
use crate::engine::{EngineError, Observer};

pub(crate) trait FeaturesStage: Blocks {
    /// §1 for one image (right first, then left, which keeps its trunks for the context):
    /// the stem, then per scale 4, 8, 16 the down block (dw stride 2 + pw), the res block
    /// (dw + pw) → trunk, and the head → features.
    fn features_pass(&self, arena: &mut Arena<'_>, image: &[u8], left: bool, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let c_in = self.cfg().c_in as usize;
        let (w1, h1) = self.shape().at(1);
        // Each image has its own input, stem and ping-pong buffers, so each is live only
        // during its own pass.
        let (input_id, stem_id, a_id, b_id) = if left { (INPUT_L, STEM_L, FEAT_A_L, FEAT_B_L) } else { (INPUT, STEM, FEAT_A, FEAT_B) };
        let ids = if left { [TRUNK4L, TRUNK8L, TRUNK16L, F4L, F8L, F16L] } else { [b_id, b_id, b_id, F4R, F8R, F16R] };
        {
            let ([inp, stem], scr) = arena.regions_s([input_id, stem_id])?;
            let inp = elems(inp)?;
            self.load_input(image, c_in, h1 * w1, inp);
            self.conv(obs, "fnet.stem", h1, w1, inp, elems(stem)?, scr)?;
        }
        let stages: [(&str, &str, &str, &str, &str, usize); 3] = [
            ("fnet.down4.dw", "fnet.down4.pw", "fnet.res4.dw", "fnet.res4.pw", "fnet.head4", 4),
            ("fnet.down8.dw", "fnet.down8.pw", "fnet.res8.dw", "fnet.res8.pw", "fnet.head8", 8),
            ("fnet.down16.dw", "fnet.down16.pw", "fnet.res16.dw", "fnet.res16.pw", "fnet.head16", 16),
        ];
        for (i, (down_dw, down_pw, res_dw, res_pw, head, f)) in stages.into_iter().enumerate() {
            let (wi, hi) = self.shape().at(f / 2);
            let (wo, ho) = self.shape().at(f);
            let src_id = if i == 0 { stem_id } else { ids[i - 1] };
            let trunk_id = ids[i];
            // down.dw: src → A (src is the previous trunk, or the stem).
            if src_id == b_id {
                let ([a, b], scr) = arena.regions_s([a_id, b_id])?;
                self.conv(obs, down_dw, hi, wi, elems(b)?, elems(a)?, scr)?;
            } else {
                let ([src, a], scr) = arena.regions_s([src_id, a_id])?;
                self.conv(obs, down_dw, hi, wi, elems(src)?, elems(a)?, scr)?;
            }
            {
                let ([a, b], scr) = arena.regions_s([a_id, b_id])?;
                let (a, b) = (elems(a)?, elems(b)?);
                self.conv(obs, down_pw, ho, wo, a, b, scr)?;
                self.conv(obs, res_dw, ho, wo, b, a, scr)?;
                if trunk_id == b_id {
                    self.conv(obs, res_pw, ho, wo, a, b, scr)?;
                }
            }
            if trunk_id != b_id {
                let ([a, t], scr) = arena.regions_s([a_id, trunk_id])?;
                self.conv(obs, res_pw, ho, wo, elems(a)?, elems(t)?, scr)?;
            }
            let ([t, out], scr) = arena.regions_s([trunk_id, ids[3 + i]])?;
            self.conv(obs, head, ho, wo, elems(t)?, elems(out)?, scr)?;
        }
        Ok(())
    }

    /// §2: the context of one scale from its left trunk: a full conv stores
    /// `[h0 | cz | cr | cq]`; a separable block only its depthwise output (see
    /// [`Self::ctx_part`]).
    fn context_stage(&self, arena: &mut Arena<'_>, s: Scale, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let trunk = [TRUNK16L, TRUNK8L, TRUNK4L][s.index()];
        let ctx = [CTX16, CTX8, CTX4][s.index()];
        let st = *self.cfg().stage(s);
        let (w, h) = self.shape().at(s.factor());
        let ([t, c], scr) = arena.regions_s([trunk, ctx])?;
        let base = cnet_name(s);
        let layer = if st.separable { name(base, ".dw") } else { name(base, "") };
        self.conv(obs, &layer, h, w, elems(t)?, elems(c)?, scr)
    }

}

impl<T: Numeric> FeaturesStage for T {}
