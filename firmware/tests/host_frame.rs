//! The firmware's frame path on the host: the embedded model and pair, `static` buffers,
//! the stage probe with a counting pin and a mock counter; checks the digest against a
//! direct engine run and that the pin framed every stage.
use urs_core::kernels::Disp;
use urs_firmware::cell::Aligned;
use urs_firmware::probe::STAGES;
use urs_firmware::{run_frame, CountingPin, CycleCounter, StageProbe, StaticCell, ARENA_BYTES, HEIGHT, PIXELS, WIDTH};

static MODEL: &[u8] = urs_core::include_blob!("../../models/default.int8.urs");
static LEFT: &[u8] = include_bytes!("../data/left.raw");
static RIGHT: &[u8] = include_bytes!("../data/right.raw");
static ARENA: StaticCell<Aligned<ARENA_BYTES>> = StaticCell::new(Aligned::zeroed());

struct Ticks(u32);
impl CycleCounter for Ticks {
    fn cycles(&mut self) -> u32 {
        self.0 = self.0.wrapping_add(7);
        self.0
    }
}

#[test]
fn frame_runs_from_static_arena_with_probe() {
    assert_eq!(LEFT.len(), PIXELS);
    assert_eq!(RIGHT.len(), PIXELS);
    let arena = ARENA.take().expect("arena");
    let mut disp = vec![Disp::ZERO; PIXELS];
    let mut unc = vec![0u8; PIXELS];
    let mut probe = StageProbe::new(Ticks(0), CountingPin::default());
    let d = run_frame(MODEL, LEFT, RIGHT, &mut arena.0, &mut disp, &mut unc, &mut probe).expect("frame");
    // Every stage once, except the context: once per scale, just before that scale's GRU.
    let ctx = urs_firmware::probe::stage_index(urs_core::engine::Stage::Context);
    let reports = STAGES as u32 - 1 + urs_core::Scale::ALL.len() as u32;
    assert_eq!(probe.pin.edges, 2 * reports);
    assert!(!probe.pin.high);
    assert!(probe.cycles.iter().enumerate().all(|(i, &c)| c == if i == ctx { 7 * urs_core::Scale::ALL.len() as u32 } else { 7 }));

    // The same frame straight through the engine, on a heap arena.
    let blob = urs_core::blob::Blob::parse(MODEL).unwrap();
    let mut heap = vec![0u8; ARENA_BYTES];
    let (mut d2, mut u2) = (vec![Disp::ZERO; PIXELS], vec![0u8; PIXELS]);
    urs_core::engine::int8::Int8Engine::new(blob, WIDTH, HEIGHT, &mut heap).unwrap().run(LEFT, RIGHT, &mut d2, &mut u2).unwrap();
    assert_eq!(d, urs_firmware::digest(&d2, &u2));
    println!("{d}");
    assert!(disp.iter().any(|v| *v != Disp::ZERO));
    assert!(ARENA.take().is_none());
}

#[test]
fn default_config_is_the_blobs() {
    let blob = urs_core::blob::Blob::parse(MODEL).unwrap();
    assert_eq!(blob.config(), urs_core::Config::DEFAULT, "ARENA_BYTES is sized for Config::DEFAULT");
}
