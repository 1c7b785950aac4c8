//! Row bands of a separable block (depthwise k×k, stride 1, then 1×1), shared by both
//! executors: the depthwise output exists only for a few rows at a time, never for the
//! whole frame.
//!
//! Each band's depthwise conv runs on the band's rows plus a halo of `k/2` rows on either
//! side, clipped at the frame edges (where the sub-image's zero padding is the frame's own).
//! Every kept output therefore sees exactly the taps of the whole-frame conv, summed in the
//! same order, so the results are bit-identical to the unbanded block (int8 and fp16).

/// Output rows of a band.
pub const BAND_ROWS: usize = 4;

/// Elements of the band buffer for a block with `c_in` → `c_out` channels, depthwise
/// kernel `k`, at width `w`: band input, depthwise output (both with halo), block output.
pub const fn band_len(c_in: usize, c_out: usize, k: usize, w: usize) -> usize {
    let rows_in = BAND_ROWS + 2 * (k / 2);
    // Saturating, like the plan's sizes (an absurd frame is refused, never wrapped).
    c_in.saturating_mul(2 * rows_in).saturating_add(c_out.saturating_mul(BAND_ROWS)).saturating_mul(w)
}

/// One band: output rows `[y0, y0 + rows)`, computed from input rows `[top, top + n)`.
#[derive(Clone, Copy)]
pub struct Band {
    pub y0: usize,
    pub rows: usize,
    pub top: usize,
    pub n: usize,
}

/// The bands covering `h` rows with a halo of `halo` rows.
pub fn bands(h: usize, halo: usize) -> impl Iterator<Item = Band> {
    (0..h).step_by(BAND_ROWS).map(move |y0| {
        let rows = BAND_ROWS.min(h - y0);
        let top = y0.saturating_sub(halo);
        let bot = (y0 + rows + halo).min(h);
        Band { y0, rows, top, n: bot - top }
    })
}

/// Copies `len` elements from offset `from` of each of `c` planes of `plane` elements
/// (CHW) into `dst`, densely packed (`c × len`).
pub fn gather<T: Copy>(src: &[T], c: usize, plane: usize, from: usize, len: usize, dst: &mut [T]) {
    for i in 0..c {
        dst[i * len..][..len].copy_from_slice(&src[i * plane + from..][..len]);
    }
}

/// In place: keeps `len` elements from offset `from` of each of `c` planes of `plane`
/// elements, packed to `c × len` at the start of `buf` (destinations never pass sources).
pub fn compact<T: Copy>(buf: &mut [T], c: usize, plane: usize, from: usize, len: usize) {
    for i in 0..c {
        buf.copy_within(i * plane + from..i * plane + from + len, i * len);
    }
}

/// Writes a packed `c × len` band into offset `at` of each of the `c` planes of `dst`.
pub fn scatter<T: Copy>(band: &[T], c: usize, len: usize, dst: &mut [T], plane: usize, at: usize) {
    for i in 0..c {
        dst[i * plane + at..][..len].copy_from_slice(&band[i * len..][..len]);
    }
}
