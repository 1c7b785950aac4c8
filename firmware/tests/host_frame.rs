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
    // Every stage once, except the features (both images, then each image's 1/4 features
    // again before the 1/4 stage), the context (once per scale, just before that scale's
    // GRU) and the mono stage (its head before the 1/4 stage, its fit after).
    use urs_core::engine::Stage;
    let times = |s: Stage| match s {
        Stage::Features => 3,
        Stage::Context => urs_core::Scale::ALL.len() as u32,
        Stage::Mono => 2,
        _ => 1,
    };
    let reports: u32 = Stage::ALL.iter().map(|&s| times(s)).sum();
    assert_eq!(probe.pin.edges, 2 * reports);
    assert!(!probe.pin.high);
    assert!(Stage::ALL.iter().all(|&s| probe.cycles[urs_firmware::probe::stage_index(s)] == 7 * times(s)));
    assert_eq!(probe.cycles.len(), STAGES);
    // The last instruction-count mark closes the run (the plugin's span of the frame).
    assert_eq!(urs_firmware::probe::last_insn_mark(), urs_firmware::probe::MARK_RUN_END);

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
