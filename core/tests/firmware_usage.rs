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
    // A textured pair shifted by 8 px.
    let tex = |x: usize, y: usize| ((x * 37 + y * 91 + (x * y) % 13 * 17) % 251) as u8;
    let left: Vec<u8> = (0..W * H).map(|i| tex(i % W + 8, i / W)).collect();
    let right: Vec<u8> = (0..W * H).map(|i| tex(i % W, i / W)).collect();
    let mut disp = vec![Disp::ZERO; W * H];
    let mut unc = vec![0u8; W * H];
    frame(arena, &left, &right, &mut disp, &mut unc).unwrap();
    assert!(disp.iter().any(|d| *d != Disp::ZERO));
}
