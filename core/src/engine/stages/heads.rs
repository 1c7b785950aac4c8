//! §6–7: the mono head, its alignment, the mutual refinement and the DEM.

use crate::config::Scale;
use crate::engine::arena::Arena;
use crate::engine::blocks::{ch, elems, numbered, Blocks, DispElem, Numeric};
use crate::engine::plan::*;
use crate::engine::{EngineError, Observer};

pub(crate) trait HeadStages: Blocks {
    /// §6 the mono head M (features only, so it runs before the 1/4 stage, and F8L is then
    /// free): input `[F4 | up2(F8)]`, then `MONO_IN → A → B → A → MONO_RAW`.
    fn mono_head_stage(&self, arena: &mut Arena<'_>, obs: &mut dyn Observer) -> Result<(), EngineError> {
        let (w, h) = self.shape().at(4);
        {
            let [fl4, fl8, mi] = arena.regions([F4L, F8L, MONO_IN])?;
            self.mono_input(obs, elems(fl4)?, elems(fl8)?, elems(mi)?)?;
        }
        let ([mi, a, b, raw], scr) = arena.regions_s([MONO_IN, MONO_A, MONO_B, MONO_RAW])?;
        let (a, b, raw) = (elems(a)?, elems(b)?, elems(raw)?);
        self.conv(obs, "mono.conv0", h, w, elems(mi)?, a, scr)?;
        self.conv(obs, "mono.conv1", h, w, a, b, scr)?;
        self.conv(obs, "mono.conv2", h, w, b, a, scr)?;
        self.conv(obs, "mono.out", h, w, a, raw, scr)?;
        self.probe_act(obs, "mono.raw", "mono.out", raw)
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
                self.conv(obs, "mutual.stereo0", h, w, inp, hid, scr)?;
                self.conv(obs, "mutual.stereo1", h, w, hid, ch(out, px, 0, 1)?, scr)?;
                self.conv(obs, "mutual.mono0", h, w, inp, hid, scr)?;
                self.conv(obs, "mutual.mono1", h, w, hid, ch(out, px, 1, 1)?, scr)?;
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
            self.conv(obs, "dem.conv0", h, w, elems(inp)?, hid, scr)?;
            self.conv(obs, "dem.slant", h, w, hid, elems(slant)?, scr)?;
        }
        let [slant, sd, ds, u4] = arena.regions([SLANT, SLANT_D, gru_buf(Scale::S4, G_DISP), gru_buf(Scale::S4, G_U)])?;
        self.dem_output(obs, elems(slant)?, elems(sd)?, elems(ds)?, elems(u4)?, disparity, uncertainty)
    }
}

impl<T: Numeric> HeadStages for T {}
