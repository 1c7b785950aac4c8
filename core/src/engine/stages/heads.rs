//! §6–7: the mono head, its alignment, the mutual refinement and the DEM.

use crate::config::Scale;
use crate::engine::arena::Arena;
use crate::engine::blocks::{ch, elems, mono_input_tmp, numbered, Blocks, DispElem, Numeric};
use crate::engine::plan::*;
use crate::engine::{EngineError, Observer};
use crate::network::LayerId;

pub(crate) trait HeadStages: Blocks {
    /// §6 the mono head M (features only, so it runs before the 1/4 stage, and F8L is then
    /// free): input `[F4 | up2(F8)]`, then `conv0 → conv1 → conv2 → out`, streamed through
    /// line buffers in waves of the plan's band rows (one wave in the whole-frame schedule)
    /// into `MONO_RAW`.
    #[allow(clippy::type_complexity)]
    fn mono_head_stage(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let (w, h) = self.shape().at(4);
        let band = arena.plan().mono_band;
        let c8 = self.cfg().stages[1].feat as usize;
        let ([fl4, fl8, buf, raw], scr) = arena.regions_s([F4L, F8L, MONO_IN, MONO_RAW])?;
        let (fl4, fl8, buf, raw): (&[Self::E], &[Self::E], &mut [Self::E], &mut [Self::E]) = (elems(fl4)?, elems(fl8)?, elems(buf)?, elems(raw)?);
        let (chain, tmp) = buf.split_at_mut(buf.len() - mono_input_tmp(c8, band, h, w).min(buf.len()));
        let layers = [LayerId::MonoConv0, LayerId::MonoConv1, LayerId::MonoConv2, LayerId::MonoOut];
        self.chain_bands(
            obs,
            &layers,
            h,
            w,
            band,
            true,
            chain,
            scr,
            |obs, y0, rows, mi| self.mono_input(obs, y0, rows, fl4, fl8, mi, tmp),
            |_, y0, rows, out| {
                raw.get_mut(y0 * w..(y0 + rows) * w).ok_or(EngineError::Region { what: "mono output", needed: (y0 + rows) * w, available: h * w })?.copy_from_slice(out);
                Ok(())
            },
        )?;
        self.probe_act(obs, "mono.raw", LayerId::MonoOut, raw)
    }

    /// §6 second half: mutual refinement of the stereo and mono disparities; per iteration
    /// the input, `MUT_IN → HID → OUT[0]` (stereo) and `→ OUT[1]` (mono), the update.
    fn mutual_stage(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let (w, h) = self.shape().at(4);
        let px = w * h;
        for t in 1..=self.cfg().mutual_iters as usize {
            {
                let [fl, fr, ds, dm, inp] = arena.regions([F4L, F4R, gru_buf(Scale::S4, G_DISP), DISP_MONO, MUT_IN])?;
                self.mutual_input(obs, elems(fl)?, elems(fr)?, elems(ds)?, elems(dm)?, elems(inp)?)?;
            }
            {
                let ([inp, hid, out], scr) = arena.regions_s([MUT_IN, MUT_HID, MUT_OUT])?;
                let (inp, hid, out) = (elems(inp)?, elems(hid)?, elems(out)?);
                self.conv(obs, LayerId::MutualStereo0, h, w, inp, hid, scr)?;
                self.conv(obs, LayerId::MutualStereo1, h, w, hid, ch(out, px, 0, 1)?, scr)?;
                self.conv(obs, LayerId::MutualMono0, h, w, inp, hid, scr)?;
                self.conv(obs, LayerId::MutualMono1, h, w, hid, ch(out, px, 1, 1)?, scr)?;
            }
            let [out, ds, dm] = arena.regions([MUT_OUT, gru_buf(Scale::S4, G_DISP), DISP_MONO])?;
            let (ds, dm) = (elems(ds)?, elems(dm)?);
            self.mutual_update(elems(out)?, ds, dm)?;
            obs.tensor(&numbered("mutual.stereo", t, ""), Self::D::probe(ds));
            obs.tensor(&numbered("mutual.mono", t, ""), Self::D::probe(dm));
        }
        Ok(())
    }

    /// §6 first half, end: the mono output aligned to the stereo disparity.
    fn mono_stage(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let [raw, d4, u4, dm, tmp] = arena.regions([MONO_RAW, gru_buf(Scale::S4, G_DISP), gru_buf(Scale::S4, G_U), DISP_MONO, MUT_IN])?;
        let dm = elems(dm)?;
        self.mono_fit(elems(raw)?, elems(d4)?, elems(u4)?, dm, tmp)?;
        obs.tensor("mono.aligned", Self::D::probe(dm));
        Ok(())
    }

    /// §7 the DEM: input, `DEM_IN → HID → SLANT`, slants, 4×4 expansion, full-resolution
    /// uncertainty.
    fn dem_stage(&self, arena: &mut Arena<'_>, disparity: &mut [crate::kernels::Disp], uncertainty: &mut [u8], obs: &mut dyn Observer) -> Result<(), EngineError> {
        let (w, h) = self.shape().at(4);
        {
            let [fl, ds, inp] = arena.regions([F4L, gru_buf(Scale::S4, G_DISP), DEM_IN])?;
            self.dem_input(obs, elems(fl)?, elems(ds)?, elems(inp)?)?;
        }
        {
            let ([inp, hid, slant], scr) = arena.regions_s([DEM_IN, DEM_HID, SLANT])?;
            let hid = elems(hid)?;
            self.conv(obs, LayerId::DemConv0, h, w, elems(inp)?, hid, scr)?;
            self.conv(obs, LayerId::DemSlant, h, w, hid, elems(slant)?, scr)?;
        }
        let [slant, sd, ds, u4] = arena.regions([SLANT, SLANT_D, gru_buf(Scale::S4, G_DISP), gru_buf(Scale::S4, G_U)])?;
        self.dem_output(obs, elems(slant)?, elems(sd)?, elems(ds)?, elems(u4)?, disparity, uncertainty)
    }
}

impl<T: Numeric> HeadStages for T {}
