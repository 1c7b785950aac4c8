//! §1–2: the feature extractor (both images) and the per-scale context: dataflow only.

use crate::config::Scale;
use crate::engine::arena::Arena;
use crate::engine::band::scatter;
use crate::engine::blocks::{elems, head_mut, Blocks, Numeric};
use crate::engine::plan::*;
use crate::engine::{EngineError, Observer};
use crate::network::{context_layers, LayerId};

pub(crate) trait FeaturesStage: Blocks {
    /// The 1/4 trunk of one image into `trunk` (`t4 × H/4 × W/4`): the chain stem → down4 →
    /// res4 streamed from the image's rows through `chain` (waves of the plan's `feat_band`
    /// input rows); `report`: report the chain's sites (the first time per frame only).
    #[allow(clippy::too_many_arguments)]
    fn trunk4(&self, obs: &mut dyn Observer, image: &[u8], chain: &mut [Self::E], trunk: &mut [Self::E], band: usize, report: bool, scratch: &mut [i8]) -> Result<(), EngineError> {
        let c_in = self.cfg().c_in as usize;
        let (w1, h1) = self.shape().at(1);
        let (w4, h4) = self.shape().at(4);
        let t4 = self.cfg().stages[2].trunk as usize;
        let layers = [LayerId::FnetStem, LayerId::FnetDown4Dw, LayerId::FnetDown4Pw, LayerId::FnetRes4Dw, LayerId::FnetRes4Pw];
        let trunk = head_mut(trunk, t4 * h4 * w4, "1/4 trunk")?;
        self.chain_bands(
            obs,
            &layers,
            h1,
            w1,
            band,
            report,
            chain,
            scratch,
            |_, top, rows, dst| {
                let img = image.get(top * w1 * c_in..(top + rows) * w1 * c_in).ok_or(EngineError::Io { what: "image rows", expected: (top + rows) * w1 * c_in, actual: image.len() })?;
                self.load_input(img, c_in, rows * w1, dst);
                Ok(())
            },
            |_, y0, rows, out| {
                scatter(out, t4, rows * w4, trunk, h4 * w4, y0 * w4);
                Ok(())
            },
        )
    }

    /// §1 for one image (right first, then left, which keeps its 1/8 and 1/16 trunks for
    /// the context): the 1/4 trunk ([`Self::trunk4`]), then per scale 8, 16 the down block
    /// (dw stride 2 + pw), the res block (dw + pw) → trunk, and the head → features. The 1/4
    /// features come later ([`Self::features4_pass`]).
    fn features_pass(&self, arena: &mut Arena<'_>, image: &[u8], left: bool, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let band = arena.plan().feat_band;
        let (chain_id, t4_id, a_id, b_id) = if left { (INPUT_L, STEM_L, FEAT_A_L, FEAT_B_L) } else { (INPUT, STEM, FEAT_A, FEAT_B) };
        let ids = if left { [t4_id, TRUNK8L, TRUNK16L, F4L, F8L, F16L] } else { [t4_id, b_id, b_id, F4R, F8R, F16R] };
        {
            let ([chain, t4], scr) = arena.regions_s([chain_id, t4_id])?;
            self.trunk4(obs, image, elems(chain)?, elems(t4)?, band, true, scr)?;
        }
        use LayerId::*;
        let stages: [(LayerId, LayerId, LayerId, LayerId, LayerId, usize); 2] = [
            (FnetDown8Dw, FnetDown8Pw, FnetRes8Dw, FnetRes8Pw, FnetHead8, 8),
            (FnetDown16Dw, FnetDown16Pw, FnetRes16Dw, FnetRes16Pw, FnetHead16, 16),
        ];
        for (j, (down_dw, down_pw, res_dw, res_pw, head, f)) in stages.into_iter().enumerate() {
            let i = j + 1;
            let (wi, hi) = self.shape().at(f / 2);
            let (wo, ho) = self.shape().at(f);
            let src_id = ids[i - 1];
            let trunk_id = ids[i];
            // down.dw: src → A (src is the previous trunk).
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

    /// The 1/4 features of one image, computed again from the image just before the 1/4
    /// stage (so no 1/4 map lives through the 1/16 and 1/8 stages): the 1/4 trunk (its sites
    /// were reported by [`Self::features_pass`]) and head4 → F4; the left trunk stays for the
    /// 1/4 context (§2, [`Self::context_stage`], run next at the same step).
    fn features4_pass(&self, arena: &mut Arena<'_>, image: &[u8], left: bool, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let band = arena.plan().feat_band;
        let (w, h) = self.shape().at(4);
        let (chain_id, t4_id, f4) = if left { (F4_CHAIN, TRUNK4L, F4L) } else { (F4_CHAIN_R, TRUNK4R, F4R) };
        {
            let ([chain, t4], scr) = arena.regions_s([chain_id, t4_id])?;
            self.trunk4(obs, image, elems(chain)?, elems(t4)?, band, false, scr)?;
        }
        let ([t, out], scr) = arena.regions_s([t4_id, f4])?;
        self.conv(obs, LayerId::FnetHead4, h, w, elems(t)?, elems(out)?, scr)
    }

    /// §2: the context of one scale from its left trunk: a full conv stores
    /// `[h0 | cz | cr | cq]`; a separable block only its depthwise output (see
    /// [`Self::ctx_part`]). The 1/4 context reads the trunk [`Self::features4_pass`] left.
    fn context_stage(&self, arena: &mut Arena<'_>, s: Scale, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let trunk = [TRUNK16L, TRUNK8L, TRUNK4L][s.index()];
        self.context_of(arena, s, trunk, obs)
    }

    fn context_of(&self, arena: &mut Arena<'_>, s: Scale, trunk: BufId, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let ctx = ctx_buf(s);
        let st = *self.cfg().stage(s);
        let (w, h) = self.shape().at(s.factor());
        let ([t, c], scr) = arena.regions_s([trunk, ctx])?;
        let base = context_layers(s);
        let layer = if st.separable { base.dw } else { base.full };
        self.conv(obs, layer, h, w, elems(t)?, elems(c)?, scr)
    }

}

impl<T: Numeric> FeaturesStage for T {}
