//! Executed MACs (issue #10, accounting): what `host-sim info` / `bench` and
//! docs/PERFORMANCE.md report per stage is what the engines count while they run, and the
//! recomputation of the banded schedule stays within its budget.

use host_sim::engine::host::AlignedBlob;
use host_sim::eval::audit::{counted_conv_macs, executed_module_costs, nominal_conv_macs};
use host_sim::model::DEFAULT_INT8_BLOB;
use urs_core::blob::Blob;
use urs_core::engine::int8::Int8Engine;
use urs_core::engine::{arena_size_banded, default_band_rows, Precision};
use urs_core::kernels::Disp;
use urs_core::network::{module_costs, Module};
use urs_core::{Config, FrameShape};

/// The int8 engine runs the schedule the fp16 engine counts: the same conv MACs per stage.
#[test]
fn int8_engine_executes_the_counted_macs() {
    let aligned = AlignedBlob::new(DEFAULT_INT8_BLOB);
    let blob = Blob::parse(aligned.bytes()).unwrap();
    let cfg = blob.config();
    let (w, h) = (96, 64);
    let band = default_band_rows(&cfg, w, h);
    let mut arena = vec![0u8; arena_size_banded(&cfg, w, h, Precision::Int8, band)];
    let mut e = Int8Engine::with_band_rows(blob, w, h, Some(band), &mut arena).unwrap();
    let img = vec![100u8; w * h * cfg.c_in as usize];
    let (mut d, mut u) = (vec![Disp::ZERO; w * h], vec![0u8; w * h]);
    e.run(&img, &img, &mut d, &mut u).unwrap();
    assert_eq!(e.conv_macs(), counted_conv_macs(&cfg, w, h, None).unwrap());
}

/// Executed = the model's costs with the layer table's conv MACs replaced by the counted
/// ones: the non-conv work is unchanged, every stage executes at least its layer table, and
/// the total recomputation (halos, the 1/4 trunk run again) stays within 15 % at QVGA.
#[test]
fn executed_costs_are_the_model_costs_plus_recomputation() {
    let cfg = Config::DEFAULT;
    for (w, h) in [(96, 64), (320, 240)] {
        let shape = FrameShape::new(w, h);
        let model = module_costs(&cfg, &shape);
        let exec = executed_module_costs(&cfg, w, h).unwrap();
        let nominal = nominal_conv_macs(&cfg, &shape);
        let counted = counted_conv_macs(&cfg, w, h, None).unwrap();
        for (i, m) in Module::ALL.iter().enumerate() {
            assert!(counted[i] >= nominal[i], "{w}x{h} {}: counted {} < layer table {}", m.name(), counted[i], nominal[i]);
            assert_eq!(exec[i].macs - counted[i], model[i].macs - nominal[i], "{w}x{h} {}: non-conv MACs moved", m.name());
            assert_eq!(exec[i].params, model[i].params);
        }
        let (e, n): (u64, u64) = (exec.iter().map(|c| c.macs).sum(), model.iter().map(|c| c.macs).sum());
        assert!(e > n, "{w}x{h}: the banded schedule recomputes something");
        if (w, h) == (320, 240) {
            assert!((e as f64) <= 1.15 * n as f64, "{w}x{h}: executed {e} vs model {n} MACs");
        }
    }
}
