//! §5: UGRSM at 1/8 and 1/4 — D_pred, uncertainty and offset, moved centre, local volume.

use crate::config::Scale;
use crate::engine::arena::Arena;
use crate::engine::blocks::{elems, Blocks, DispElem, Numeric};
use crate::engine::plan::*;
use crate::engine::{EngineError, Observer};
use crate::network::ugrsm_layers;

pub(crate) trait UgrsmStage: Blocks {
    /// §5 UGRSM at scale `s` (1/8, 1/4): D_pred, the uncertainty and offset heads, the moved
    /// centre, the local volume.
    fn ugrsm_stage(&self, arena: &mut Arena<'_>, s: Scale, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let (w, h) = self.shape().at(s.factor());
        let coarser = if s == Scale::S8 { Scale::S16 } else { Scale::S8 };
        let (fl_id, fr_id) = if s == Scale::S8 { (F8L, F8R) } else { (F4L, F4R) };
        let ul = ugrsm_layers(s);
        {
            let [prev, pred] = arena.regions([gru_buf(coarser, G_DISP), gru_buf(s, G_PRED)])?;
            let pred = elems(pred)?;
            Self::D::upsample2(h, w, elems(prev)?, pred)?;
            obs.tensor(if s == Scale::S8 { "d8.pred" } else { "d4.pred" }, Self::D::probe(pred));
        }
        {
            let ([fl, pred, uin, uhid], scr) = arena.regions_s([fl_id, gru_buf(s, G_PRED), gru_buf(s, G_UIN), gru_buf(s, G_UHID)])?;
            let uin = elems(uin)?;
            self.ugrsm_input(obs, s, elems(fl)?, elems(pred)?, uin)?;
            self.conv(obs, ul.conv, h, w, uin, elems(uhid)?, scr)?;
        }
        {
            let ([uhid, u, off, pred, center, disp], scr) =
                arena.regions_s([gru_buf(s, G_UHID), gru_buf(s, G_U), gru_buf(s, G_OFF), gru_buf(s, G_PRED), gru_buf(s, G_CENTER), gru_buf(s, G_DISP)])?;
            let (uhid, u, off) = (elems(uhid)?, elems(u)?, elems(off)?);
            self.conv(obs, ul.unc, h, w, uhid, u, scr)?;
            self.conv(obs, ul.off, h, w, uhid, off, scr)?;
            self.ugrsm_centre(obs, s, u, off, elems(pred)?, elems(center)?, elems(disp)?)?;
        }
        if arena.plan().gru_band_at(s).is_some() {
            // The banded ConvGRU samples its local volume band by band.
            return Ok(());
        }
        let [fl, fr, center, lv] = arena.regions([fl_id, fr_id, gru_buf(s, G_CENTER), gru_buf(s, G_LV)])?;
        self.local_volume(obs, s, h, Some((0, h)), elems(fl)?, elems(fr)?, elems(center)?, elems(lv)?)
    }

}

impl<T: Numeric> UgrsmStage for T {}
