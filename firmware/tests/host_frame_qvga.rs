//! The QVGA firmware frame (issue #12) on the host: the 320×240 pair of `data/qvga/` through
//! the firmware's frame path on a `static` arena of `qvga::ARENA_BYTES` (at most 512 KiB),
//! against a direct engine run; and the digest the QEMU boards must print.
use urs_core::kernels::Disp;
use urs_firmware::cell::Aligned;
use urs_firmware::qvga::{ARENA_BYTES, ARENA_LIMIT, HEIGHT, PIXELS, WIDTH};
use urs_firmware::{run_frame_sized, CountingPin, CycleCounter, StageProbe, StaticCell};

static MODEL: &[u8] = urs_core::include_blob!("../../models/default.int8.urs");
static LEFT: &[u8] = include_bytes!("../data/qvga/left.raw");
static RIGHT: &[u8] = include_bytes!("../data/qvga/right.raw");
static ARENA: StaticCell<Aligned<ARENA_BYTES>> = StaticCell::new(Aligned::zeroed());

struct Ticks(u32);
impl CycleCounter for Ticks {
    fn cycles(&mut self) -> u32 {
        self.0 = self.0.wrapping_add(1);
        self.0
    }
}

#[test]
fn qvga_frame_runs_from_a_512k_static_arena() {
    assert_eq!((LEFT.len(), RIGHT.len()), (PIXELS, PIXELS));
    assert!(ARENA_BYTES <= ARENA_LIMIT);
    let blob = urs_core::blob::Blob::parse(MODEL).unwrap();
    assert_eq!(blob.config(), urs_core::Config::DEFAULT, "qvga::ARENA_BYTES is sized for Config::DEFAULT");
    // The compile-time size is the engine's own figure for this frame.
    assert_eq!(ARENA_BYTES, urs_core::engine::arena_size(&blob.config(), WIDTH, HEIGHT, urs_core::engine::Precision::Int8));

    let arena = ARENA.take().expect("arena");
    let mut disp = vec![Disp::ZERO; PIXELS];
    let mut unc = vec![0u8; PIXELS];
    let mut probe = StageProbe::new(Ticks(0), CountingPin::default());
    let d = run_frame_sized(WIDTH, HEIGHT, MODEL, LEFT, RIGHT, &mut arena.0, &mut disp, &mut unc, &mut probe).expect("frame");
    assert!(!probe.pin.high);
    assert!(probe.pin.edges > 0);

    let mut heap = vec![0u8; ARENA_BYTES];
    let (mut d2, mut u2) = (vec![Disp::ZERO; PIXELS], vec![0u8; PIXELS]);
    urs_core::engine::int8::Int8Engine::new(blob, WIDTH, HEIGHT, &mut heap).unwrap().run(LEFT, RIGHT, &mut d2, &mut u2).unwrap();
    assert_eq!(d, urs_firmware::digest(&d2, &u2));
    assert!(disp.iter().any(|v| *v != Disp::ZERO));
    println!("{d}");
}
