//! §4: the ConvGRU iterations of one scale (h0, lookup, motion encoder, gates, head); the
//! gates' numerics and their precision-specific buffers are each backend's
//! ([`crate::engine::Steps`]).

use crate::config::Scale;
use crate::engine::arena::Arena;
use crate::engine::blocks::{ch, ch_ref, elems, name, numbered, Blocks, DispElem};
use crate::engine::plan::*;
use crate::engine::{EngineError, Observer, Steps};

/// The sizes and buffers of one ConvGRU scale, computed once by [`gru_stage`].
#[derive(Clone, Copy)]
pub(crate) struct GruScale {
    pub s: Scale,
    pub st: crate::config::StageConfig,
    pub w: usize,
    pub h: usize,
    pub px: usize,
    pub hd: usize,
    pub m: usize,
    pub prefix: &'static str,
    pub ctx_id: u8,
    pub dw_id: u8,
}

/// §4 the ConvGRU iterations of one scale: h0, then per iteration the lookup, the motion
/// encoder, the backend's gates and update, and the disparity head.
pub(crate) fn gru_stage<S: Steps>(e: &S, arena: &mut Arena<'_>, s: Scale, obs: &mut dyn Observer) -> Result<(), EngineError> {
    let st = *e.cfg().stage(s);
    let f = s.factor();
    let (w, h) = e.shape().at(f);
    let px = w * h;
    let (hd, m) = (st.hidden as usize, st.motion as usize);
    let p = crate::engine::sites::gru_prefix(s);
    let ctx_id = [CTX16, CTX8, CTX4][s.index()];
    let vol_id = if s == Scale::S16 { VOL16 } else { gru_buf(s, G_LV) };
    let dw_id = gru_buf(s, G_DWTMP);
    let g = GruScale { s, st, w, h, px, hd, m, prefix: p, ctx_id, dw_id };
    {
        let ([ctx, hx, band], scr) = arena.regions_s([ctx_id, gru_buf(s, G_HX), dw_id])?;
        e.gru_h0(obs, s, elems(ctx)?, elems(band)?, scr, elems(hx)?)?;
    }
    for it in 1..=st.iters as usize {
        if s != Scale::S16 {
            let [disp, pos, center] = arena.regions([gru_buf(s, G_DISP), gru_buf(s, G_POS), gru_buf(s, G_CENTER)])?;
            e.lookup_positions(s, elems(disp)?, elems(center)?, elems(pos)?);
        }
        {
            let [vol, pos, geodn, disp] = arena.regions([vol_id, gru_buf(s, G_POS), gru_buf(s, G_GEODN), gru_buf(s, G_DISP)])?;
            let (disp, pos) = (elems(disp)?, elems(pos)?);
            if s == Scale::S16 {
                pos.copy_from_slice(disp);
            }
            e.geometry(obs, s, elems(vol)?, pos, disp, elems(geodn)?)?;
        }
        {
            let ([geodn, hx, disp], scr) = arena.regions_s([gru_buf(s, G_GEODN), gru_buf(s, G_HX), gru_buf(s, G_DISP)])?;
            let (geodn, hx) = (elems(geodn)?, elems(hx)?);
            e.conv(obs, &name(p, ".enc"), h, w, geodn, ch(hx, px, hd, m)?, scr)?;
            e.dn_hx(s, elems(disp)?, geodn, ch(hx, px, hd + m, 1)?)?;
        }
        e.gru_gates(arena, &g, it, obs)?;
        // +6 ΔD = head2(relu(head1(h))), D += ΔD.
        {
            let ([hx, head, dd, disp, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_HEAD), gru_buf(s, G_DD), gru_buf(s, G_DISP), dw_id])?;
            let (head, dd, disp) = (elems(head)?, elems(dd)?, elems(disp)?);
            e.block(obs, &name(p, ".head1"), st.separable, h, w, ch_ref(elems(hx)?, px, 0, hd)?, elems(dw)?, head, scr)?;
            e.conv(obs, &name(p, ".head2"), h, w, head, dd, scr)?;
            e.head_update(s, dd, disp);
            obs.tensor(&numbered("d", f, &numbered(".iter", it, "")), <S::D as DispElem>::probe(disp));
        }
    }
    Ok(())
}
