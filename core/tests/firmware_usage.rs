//! The README's "On a device" snippet, compiled and run: a blob embedded with
//! `include_blob!`, an arena sized by the `const fn`, one frame.

use urs_core::{blob::Blob, engine::{arena_size, int8::Int8Engine, Precision}, kernels::Disp, Config};
const W: usize = 320;
const H: usize = 240;
static MODEL: &[u8] = urs_core::include_blob!("../../models/default.int8.urs");
const ARENA: usize = arena_size(&Config::DEFAULT, W, H, Precision::Int8);

fn frame(arena: &mut [u8; ARENA], left: &[u8], right: &[u8], disp: &mut [Disp], unc: &mut [u8]) -> Result<(), urs_core::engine::EngineError> {
    let blob = Blob::parse(MODEL)?;
    let mut engine = Int8Engine::new(blob, W, H, arena)?;
    engine.run(left, right, disp, unc)
}

#[test]
fn readme_snippet_runs_a_frame() {
    let mut arena = vec![0u8; ARENA].into_boxed_slice();
    let arena: &mut [u8; ARENA] = (&mut *arena).try_into().unwrap();
    // A textured fronto-parallel pair at 8 px disparity: left(x) matches right(x − 8).
    let tex = |x: usize, y: usize| ((x * 37 + y * 91 + (x * y) % 13 * 17) % 251) as u8;
    let left: Vec<u8> = (0..W * H).map(|i| tex(i % W, i / W)).collect();
    let right: Vec<u8> = (0..W * H).map(|i| tex(i % W + 8, i / W)).collect();
    let mut disp = vec![Disp::ZERO; W * H];
    let mut unc = vec![0u8; W * H];
    frame(arena, &left, &right, &mut disp, &mut unc).unwrap();
    // Away from the borders (the first 8 columns have no match) the plane must come out.
    let mut inner: Vec<f32> = (16..H - 16)
        .flat_map(|y| (32..W - 16).map(move |x| (x, y)))
        .map(|(x, y)| disp[y * W + x].to_num::<f32>())
        .collect();
    inner.sort_by(f32::total_cmp);
    let median = inner[inner.len() / 2];
    let within = inner.iter().filter(|d| (**d - 8.0).abs() < 1.0).count() as f32 / inner.len() as f32;
    assert!((median - 8.0).abs() < 0.5, "median disparity {median} px on an 8 px plane");
    assert!(within > 0.8, "only {:.1} % of inner pixels within 1 px of 8", within * 100.0);
}
