//! §3: the full 1/16 cost volume, its 3D regularisation and the soft-argmin.

use crate::config::Scale;
use crate::engine::arena::Arena;
use crate::engine::blocks::{elems, Blocks, DispElem, Numeric};
use crate::engine::plan::*;
use crate::engine::{EngineError, Observer};
use crate::network::LayerId;

pub(crate) trait Volume16Stage: Blocks {
    /// §3 full volume, 3D regularisation, softmax regression.
    fn volume16_stage(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        {
            let [l, r, v] = arena.regions([F16L, F16R, VOL16])?;
            self.full_volume(obs, elems(l)?, elems(r)?, elems(v)?)?;
        }
        {
            let [v, a, b, lg] = arena.regions([VOL16, REG_A, REG_B, LOGITS])?;
            let (a, b, lg) = (elems(a)?, elems(b)?, elems(lg)?);
            self.conv3d(LayerId::Reg16Conv0, elems(v)?, a)?;
            self.report_conv(obs, LayerId::Reg16Conv0, a)?;
            self.conv3d(LayerId::Reg16Conv1, a, b)?;
            self.report_conv(obs, LayerId::Reg16Conv1, b)?;
            self.conv3d(LayerId::Reg16Cls, b, lg)?;
            self.report_conv(obs, LayerId::Reg16Cls, lg)?;
        }
        let [lg, d] = arena.regions([LOGITS, gru_buf(Scale::S16, G_DISP)])?;
        let d = elems(d)?;
        self.softmax(elems(lg)?, d)?;
        obs.tensor("d16.init", Self::D::probe(d));
        Ok(())
    }

}

impl<T: Numeric> Volume16Stage for T {}
