//! Safe access to several planned regions of the arena at once.

use super::plan::{BufId, Plan, ALIGN};
use super::EngineError;

/// The arena, aligned to [`ALIGN`], with the plan that carves it. The conv scratch (live
/// at every step, placed last by the plan) is split off so it can be lent beside any regions.
pub struct Arena<'a> {
    bytes: &'a mut [u8],
    scratch: &'a mut [u8],
    plan: Plan,
    /// The schedule steps of the running stage (debug builds refuse a buffer not live in
    /// them: a schedule that uses a buffer outside its planned lifetime could share its
    /// bytes with another live buffer).
    steps: (u16, u16),
}

impl<'a> Arena<'a> {
    /// Aligns the start and checks the plan fits.
    pub fn new(raw: &'a mut [u8], plan: Plan) -> Result<Arena<'a>, EngineError> {
        let skip = raw.as_ptr().align_offset(ALIGN);
        let needed = plan.arena_bytes.saturating_add(ALIGN - 1);
        if plan.overflowed() || skip > raw.len() || raw.len() - skip < plan.arena_bytes {
            return Err(EngineError::ArenaTooSmall { needed, provided: raw.len() });
        }
        let (_, rest) = raw.split_at_mut(skip);
        let (bytes, scratch) = match plan.entry(super::plan::SCRATCH) {
            Some(e) => {
                let (b, s) = rest.split_at_mut(e.offset);
                (b, &mut s[..e.len])
            }
            None => (rest, &mut [][..]),
        };
        Ok(Arena { bytes, scratch, plan, steps: (0, u16::MAX) })
    }

    /// Enters the stage running at plan steps `[first, last]`.
    pub(crate) fn enter(&mut self, first: u16, last: u16) {
        self.steps = (first, last);
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Like [`Arena::regions`], plus the conv scratch.
    pub fn regions_s<const N: usize>(&mut self, ids: [BufId; N]) -> Result<([&mut [u8]; N], &mut [i8]), EngineError> {
        let Arena { bytes, scratch, plan, steps } = self;
        let regions = Self::split(bytes, plan, *steps, ids)?;
        Ok((regions, bytemuck::cast_slice_mut(&mut **scratch)))
    }

    /// Disjoint mutable regions for the given buffer ids, in the order asked.
    /// Two requested buffers that share bytes (a schedule/plan mismatch) are an error.
    pub fn regions<const N: usize>(&mut self, ids: [BufId; N]) -> Result<[&mut [u8]; N], EngineError> {
        Self::split(&mut *self.bytes, &self.plan, self.steps, ids)
    }

    fn split<'b, const N: usize>(bytes: &'b mut [u8], plan: &Plan, steps: (u16, u16), ids: [BufId; N]) -> Result<[&'b mut [u8]; N], EngineError> {
        let _ = steps;
        let mut ranges = [(0usize, 0usize, 0usize); N]; // (offset, len, request index)
        for (i, id) in ids.iter().enumerate() {
            let e = plan.entry(*id).ok_or(EngineError::MissingBuffer(*id))?;
            #[cfg(debug_assertions)]
            if e.last_step < steps.0 || steps.1 < e.first_step {
                return Err(EngineError::BufferLifetime { id: *id, first: steps.0, last: steps.1 });
            }
            ranges[i] = (e.offset, e.len, i);
        }
        ranges.sort_unstable_by_key(|r| r.0);
        for w in ranges.windows(2) {
            if w[0].0 + w[0].1 > w[1].0 {
                return Err(EngineError::PlanConflict(ids[w[0].2], ids[w[1].2]));
            }
        }
        let mut out: [Option<&mut [u8]>; N] = [const { None }; N];
        let mut rest: &mut [u8] = bytes;
        let mut consumed = 0;
        for (off, len, idx) in ranges {
            let tail = core::mem::take(&mut rest);
            let (_, tail) = tail.split_at_mut(off - consumed);
            if tail.len() < len {
                return Err(EngineError::MissingBuffer(ids[idx]));
            }
            let (region, tail) = tail.split_at_mut(len);
            out[idx] = Some(region);
            rest = tail;
            consumed = off + len;
        }
        Ok(core::array::from_fn(|i| out[i].take().unwrap_or(&mut [])))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::plan::{plan, Precision, F4L, STEP_FEAT_R, STEP_F4_L, STEP_DEM};
    use crate::Config;

    /// A buffer asked for in a stage outside its planned lifetime is refused in debug
    /// builds (F4L lives from its recompute before the 1/4 stage to the DEM).
    #[test]
    fn buffers_are_refused_outside_their_lifetime_in_debug_builds() {
        const BYTES: usize = crate::engine::arena_size(&Config::DEFAULT, 64, 48, Precision::Int8);
        let p = plan(&Config::DEFAULT, 64, 48, Precision::Int8);
        let mut raw = [0u8; BYTES];
        let mut a = Arena::new(&mut raw, p).unwrap();
        a.enter(STEP_F4_L, STEP_DEM);
        assert!(a.regions([F4L]).is_ok());
        a.enter(STEP_FEAT_R, STEP_FEAT_R + 2);
        let r = a.regions([F4L]).map(|_| ());
        if cfg!(debug_assertions) {
            assert_eq!(r, Err(EngineError::BufferLifetime { id: F4L, first: STEP_FEAT_R, last: STEP_FEAT_R + 2 }));
        } else {
            assert!(r.is_ok());
        }
    }
}
