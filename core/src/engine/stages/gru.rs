//! §4: the ConvGRU iterations of one scale (h0, lookup, motion encoder, gates, head); the
//! gates' numerics and their precision-specific buffers are each backend's
//! ([`crate::engine::Steps`]).

use crate::config::Scale;
use crate::engine::arena::Arena;
use crate::engine::blocks::{ch, ch_ref, elems, gather_rows, head, head_mut, numbered, Blocks, DispElem};
use crate::engine::band::scatter;
use crate::engine::plan::*;
use crate::engine::{EngineError, Observer, Steps};
use crate::network::{gru_layers, GruLayers};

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
    /// The scale's ConvGRU layers.
    pub layers: GruLayers,
    pub ctx_id: BufId,
    pub dw_id: BufId,
}

/// §4 the ConvGRU iterations of one scale: h0, then per iteration the lookup, the motion
/// encoder, the backend's gates and update, and the disparity head.
pub(crate) fn gru_stage<S: Steps>(e: &S, arena: &mut Arena<'_>, s: Scale, obs: &mut dyn Observer) -> Result<(), EngineError> {
    let st = *e.cfg().stage(s);
    let f = s.factor();
    let (w, h) = e.shape().at(f);
    let px = w * h;
    let (hd, m) = (st.hidden as usize, st.motion as usize);
    let p = gru_layers(s);
    let ctx_id = ctx_buf(s);
    let vol_id = if s == Scale::S16 { VOL16 } else { gru_buf(s, G_LV) };
    let dw_id = gru_buf(s, G_DWTMP);
    let g = GruScale { s, st, w, h, px, hd, m, layers: p, ctx_id, dw_id };
    {
        let ([ctx, hx, band], scr) = arena.regions_s([ctx_id, gru_buf(s, G_HX), dw_id])?;
        e.gru_h0(obs, s, elems(ctx)?, elems(band)?, scr, elems(hx)?)?;
    }
    if let Some(rows) = arena.plan().gru_band_at(s) {
        for it in 1..=st.iters as usize {
            gru_gates_banded(e, arena, &g, rows, it, obs)?;
            gru_head_banded(e, arena, &g, rows, it, obs)?;
        }
        return Ok(());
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
            e.geometry(obs, s, h, (0, h), elems(vol)?, pos, disp, elems(geodn)?)?;
        }
        {
            let ([geodn, hx, disp], scr) = arena.regions_s([gru_buf(s, G_GEODN), gru_buf(s, G_HX), gru_buf(s, G_DISP)])?;
            let (geodn, hx) = (elems(geodn)?, elems(hx)?);
            e.conv(obs, p.enc, h, w, geodn, ch(hx, px, hd, m)?, scr)?;
            let geo = e.cfg().geo_channels(s);
            e.dn_hx(s, elems(disp)?, ch_ref(geodn, px, geo, 1)?, ch(hx, px, hd + m, 1)?)?;
        }
        e.gru_gates(arena, &g, it, obs)?;
        // +6 ΔD = head2(relu(head1(h))), D += ΔD.
        {
            let ([hx, head, dd, disp, dw], scr) = arena.regions_s([gru_buf(s, G_HX), gru_buf(s, G_HEAD), gru_buf(s, G_DD), gru_buf(s, G_DISP), dw_id])?;
            let (head, dd, disp) = (elems(head)?, elems(dd)?, elems(disp)?);
            e.block(obs, p.head1, st.separable, h, w, ch_ref(elems(hx)?, px, 0, hd)?, elems(dw)?, head, scr)?;
            e.conv(obs, p.head2, h, w, head, dd, scr)?;
            e.head_update(s, dd, disp);
            obs.tensor(&numbered("d", f, &numbered(".iter", it, "")), <S::D as DispElem>::probe(disp));
        }
    }
    Ok(())
}

/// The rows of one band and of its halos (each clipped to the map): output rows
/// `[y0, y0 + rows)`; the lookup and motion encoder cover `[ta, ta + na)`, the gates' input
/// `[h | x]` `[t2, t2 + n2)`, r ⊙ h `[t1, t1 + n1)`.
#[derive(Clone, Copy)]
struct Spans {
    y0: usize,
    rows: usize,
    ta: usize,
    na: usize,
    t2: usize,
    n2: usize,
    t1: usize,
    n1: usize,
}

/// `buf` split at `at`, or the region error (a plan/schedule mismatch, never a panic).
fn split<E>(buf: &mut [E], at: usize) -> Result<(&mut [E], &mut [E]), EngineError> {
    let available = buf.len();
    buf.split_at_mut_checked(at).ok_or(EngineError::Region { what: "ConvGRU band region", needed: at, available })
}

fn spans(y0: usize, rows: usize, h: usize, a: usize) -> Spans {
    let span = |halo: usize| {
        let t = y0.saturating_sub(halo);
        (t, (y0 + rows + halo).min(h) - t)
    };
    let ((ta, na), (t2, n2), (t1, n1)) = (span(a), span(2), span(1));
    Spans { y0, rows, ta, na, t2, n2, t1, n1 }
}

/// +0 … +5 of one banded ConvGRU iteration: per band of `band` rows, the lookup (local
/// volume sampled for the band's rows), the motion encoder and the gates, with the halos
/// the 3×3 convs need recomputed; only h is a whole map. A band's new h waits in `pending`
/// until the next band has read the old h rows of its halo.
///
/// Band region layout (elements; sizes at the largest band, `plan::gru_band_len`):
/// `pending (hd × B) | X = [h | m | Dn] (gin × n2) | T`, T being, for the lookup,
/// `lv | fl, fr` then `lv | geodn | m`, and for the gates `conv / context rows | z | q | [r ⊙ h | x]`.
#[allow(clippy::type_complexity)]
fn gru_gates_banded<S: Steps>(e: &S, arena: &mut Arena<'_>, g: &GruScale, band: usize, it: usize, obs: &mut dyn Observer) -> Result<(), EngineError> {
    let GruScale { s, st, w, h, px, hd, m, layers: p, ctx_id, dw_id } = *g;
    let cfg = *e.cfg();
    let (fl_id, fr_id) = if s == Scale::S8 { (F8L, F8R) } else { (F4L, F4R) };
    let (feat, gin) = (st.feat as usize, hd + m + 1);
    let (geo, gk) = (cfg.geo_channels(s), st.groups as usize * cfg.candidates(s));
    let a = 2 + st.motion_kernel as usize / 2;
    let (na_max, n2_max, n1_max) = gru_band_spans(&cfg, s, band, h);
    let ([hx, ctx, region, pos, disp, center, fl, fr], scr) =
        arena.regions_s([gru_buf(s, G_HX), ctx_id, dw_id, gru_buf(s, G_POS), gru_buf(s, G_DISP), gru_buf(s, G_CENTER), fl_id, fr_id])?;
    let (hx, ctx, region): (&mut [S::E], &[S::E], &mut [S::E]) = (elems(hx)?, elems(ctx)?, elems(region)?);
    let (pos, disp, center): (&mut [S::D], &[S::D], &[S::D]) = (elems(pos)?, elems(disp)?, elems(center)?);
    let (fl, fr): (&[S::E], &[S::E]) = (elems(fl)?, elems(fr)?);
    let (pending, rest) = split(region, hd * band * w)?;
    let (xbuf, t) = split(rest, gin * n2_max * w)?;
    let mut waiting: Option<(usize, usize)> = None;
    let (enc, convz, convr, convq) = (p.enc, p.convz, p.convr, p.convq);
    let first = it == 1;
    for y0 in (0..h).step_by(band) {
        let b = spans(y0, band.min(h - y0), h, a);
        let (rows, own_a) = (b.rows, b.y0 - b.ta);
        // Lookup: positions, the local volume and the geometry over the motion encoder's rows.
        {
            let (lv, rest) = split(t, gk * na_max * w)?;
            let lv = &mut lv[..gk * b.na * w];
            {
                let (flb, rest) = split(rest, feat * na_max * w)?;
                let frb = head_mut(rest, feat * b.na * w, "band features")?;
                let flb = &mut flb[..feat * b.na * w];
                gather_rows(fl, feat, px, b.ta * w, b.na * w, flb);
                gather_rows(fr, feat, px, b.ta * w, b.na * w, frb);
                let c = &center[b.ta * w..][..b.na * w];
                e.local_volume(obs, s, b.na, if first { Some((own_a, rows)) } else { None }, flb, frb, c, lv)?;
            }
            let (geodn, mt) = split(rest, (geo + 1) * na_max * w)?;
            let geodn = &mut geodn[..(geo + 1) * b.na * w];
            let d = &disp[b.ta * w..][..b.na * w];
            let pos = &mut pos[..b.na * w];
            e.lookup_positions(s, d, &center[b.ta * w..][..b.na * w], pos);
            e.geometry(obs, s, b.na, (own_a, rows), lv, pos, d, geodn)?;
            // m = enc(geodn) over the lookup rows, kept for the gates' rows.
            let mt = head_mut(mt, m * b.na * w, "band motion")?;
            e.conv_range(enc, None, b.na, w, geodn, mt, scr)?;
            e.report_rows(obs, enc, mt, b.na * w, own_a * w, rows * w)?;
            let x = &mut xbuf[..gin * b.n2 * w];
            let off = (b.t2 - b.ta) * w;
            gather_rows(mt, m, b.na * w, off, b.n2 * w, &mut x[hd * b.n2 * w..]);
            let geo_dn = &geodn[geo * b.na * w + off..][..b.n2 * w];
            e.dn_hx(s, &disp[b.t2 * w..][..b.n2 * w], geo_dn, &mut x[(hd + m) * b.n2 * w..][..b.n2 * w])?;
            gather_rows(hx, hd, px, b.t2 * w, b.n2 * w, x);
        }
        // The previous band's new h: its rows are no longer read as old h.
        if let Some((py, pr)) = waiting.take() {
            scatter(&pending[..hd * pr * w], hd, pr * w, hx, px, py * w);
        }
        let x = &xbuf[..gin * b.n2 * w];
        // Conv outputs and context rows share the front of T (each consumed before the next;
        // the context is asked for r ⊙ h's rows at most).
        let conv_len = gin.max(hd).max(cfg.head as usize) * n2_max * w;
        let ctx_len = if st.separable { st.trunk as usize + hd } else { hd } * n1_max * w;
        let (ct, rest) = split(t, conv_len.max(ctx_len))?;
        let (zb, rest) = split(rest, hd * band * w)?;
        let (qc, qin) = split(rest, hd * band * w)?;
        let (zb, qc) = (&mut zb[..hd * rows * w], &mut qc[..hd * rows * w]);
        let qin = head_mut(qin, gin * b.n1 * w, "band convq input")?;
        // z over the band's rows.
        e.block_sub(obs, convz, st.separable, b.n2, w, x, ct, b.y0 - b.t2, rows, zb, (0, rows), scr)?;
        let cz = e.ctx_band(obs, s, 1, first.then_some((0, rows)), ctx, ct, scr, b.y0, rows)?;
        e.band_z(obs, s, zb, cz);
        // r ⊙ h over the band and one halo row either side, then [r ⊙ h | x] for convq.
        let own1 = b.y0 - b.t1;
        {
            let (rh, xq) = split(qin, hd * b.n1 * w)?;
            e.block_sub(obs, convr, st.separable, b.n2, w, x, ct, b.t1 - b.t2, b.n1, rh, (own1, rows), scr)?;
            let cr = e.ctx_band(obs, s, 2, first.then_some((own1, rows)), ctx, ct, scr, b.t1, b.n1)?;
            e.band_rh(obs, s, b.n1 * w, (own1 * w, rows * w), rh, cr, x, b.n2 * w, (b.t1 - b.t2) * w);
            gather_rows(&x[hd * b.n2 * w..], m + 1, b.n2 * w, (b.t1 - b.t2) * w, b.n1 * w, xq);
        }
        // q and the update over the band's rows, into `pending`.
        e.block_sub(obs, convq, st.separable, b.n1, w, qin, ct, own1, rows, qc, (0, rows), scr)?;
        let cq = e.ctx_band(obs, s, 3, first.then_some((0, rows)), ctx, ct, scr, b.y0, rows)?;
        e.band_update(obs, s, qc, cq, zb, x, b.n2 * w, (b.y0 - b.t2) * w, &mut pending[..hd * rows * w]);
        waiting = Some((b.y0, rows));
    }
    if let Some((py, pr)) = waiting {
        scatter(&pending[..hd * pr * w], hd, pr * w, hx, px, py * w);
    }
    Ok(())
}

/// +6 of one banded iteration: ΔD = head2(relu(head1(h))) band by band (head1 over the
/// band and one halo row either side), D += ΔD.
#[allow(clippy::type_complexity)]
fn gru_head_banded<S: Steps>(e: &S, arena: &mut Arena<'_>, g: &GruScale, band: usize, it: usize, obs: &mut dyn Observer) -> Result<(), EngineError> {
    let GruScale { s, st, w, h, px, hd, layers: p, dw_id, .. } = *g;
    let head_c = e.cfg().head as usize;
    let (_, n2_max, n1_max) = gru_band_spans(e.cfg(), s, band, h);
    let ([hx, region, disp], scr) = arena.regions_s([gru_buf(s, G_HX), dw_id, gru_buf(s, G_DISP)])?;
    let (hx, region, disp): (&[S::E], &mut [S::E], &mut [S::D]) = (elems(hx)?, elems(region)?, elems(disp)?);
    let (hin, rest) = split(region, hd * n2_max * w)?;
    let (ct, rest) = split(rest, hd.max(head_c) * n2_max * w)?;
    let (h1, dd) = split(rest, head_c * n1_max * w)?;
    let (head1, head2) = (p.head1, p.head2);
    for y0 in (0..h).step_by(band) {
        let b = spans(y0, band.min(h - y0), h, 2);
        let own1 = b.y0 - b.t1;
        let hin = &mut hin[..hd * b.n2 * w];
        gather_rows(hx, hd, px, b.t2 * w, b.n2 * w, hin);
        let h1 = &mut h1[..head_c * b.n1 * w];
        e.block_sub(obs, head1, st.separable, b.n2, w, hin, ct, b.t1 - b.t2, b.n1, h1, (own1, b.rows), scr)?;
        let dd = head_mut(dd, b.n1 * w, "band disparity update")?;
        e.conv_range(head2, None, b.n1, w, h1, dd, scr)?;
        let own = &dd[own1 * w..][..b.rows * w];
        e.report_conv(obs, head2, own)?;
        e.head_update(s, own, &mut disp[b.y0 * w..][..b.rows * w]);
    }
    let _ = head(disp, px, "disparity")?;
    obs.tensor(&numbered("d", s.factor(), &numbered(".iter", it, "")), <S::D as DispElem>::probe(disp));
    Ok(())
}
