use urs_core::network::{for_each_layer, module_costs, total_macs, total_params, Module};
use urs_core::{Config, FrameShape};

#[test]
fn default_config_is_valid_and_within_budget() {
    let cfg = Config::DEFAULT;
    cfg.validate().unwrap();
    let shape = FrameShape::new(320, 240);
    let macs = total_macs(&cfg, &shape);
    for (m, c) in Module::ALL.iter().zip(module_costs(&cfg, &shape)) {
        std::println!("{:10} params {:7} MMAC {:8.2}", m.name(), c.params, c.macs as f64 / 1e6);
    }
    std::println!("total {} params, {:.3} GMAC", total_params(&cfg), macs as f64 / 1e9);
    assert!(macs <= 600_000_000, "default config needs {macs} MAC at 320x240");
    assert!(macs > 100_000_000, "implausibly small network: {macs} MAC");
}

#[test]
fn layer_names_are_unique() {
    let mut names = std::vec::Vec::new();
    for_each_layer(&Config::DEFAULT, |l| names.push(l.name));
    let n = names.len();
    names.sort();
    names.dedup();
    assert_eq!(n, names.len());
}

#[test]
fn invalid_configs_are_rejected() {
    let mut c = Config::DEFAULT;
    c.dmax = 100;
    assert!(c.validate().is_err());
    let mut c = Config::DEFAULT;
    c.stages[1].groups = 5;
    assert!(c.validate().is_err());
    let mut c = Config::DEFAULT;
    c.c_in = 2;
    assert!(c.validate().is_err());
    let mut c = Config::DEFAULT;
    c.stages[2].lookup_radius = 4;
    assert!(c.validate().is_err());
}

/// Issue #12: the banded schedule's int8 arena for a QVGA frame fits a 512 KiB static (the
/// spec's budget), and is a `const` (firmware sizes its static with it).
#[test]
fn qvga_int8_arena_fits_a_512_kib_static() {
    use urs_core::engine::{arena_size, plan::plan, Precision};
    const QVGA: usize = arena_size(&Config::DEFAULT, 320, 240, Precision::Int8);
    assert!(QVGA <= 512 * 1024, "QVGA int8 arena {QVGA} bytes");
    for (w, h) in [(320, 240), (640, 480), (1248, 384), (320, 960)] {
        let p = plan(&Config::DEFAULT, w, h, Precision::Int8);
        assert!(p.arena_bytes as f64 <= 1.15 * p.lower_bound as f64, "{w}x{h}: arena {} vs lower bound {}", p.arena_bytes, p.lower_bound);
    }
}

/// An absurd frame saturates instead of wrapping: the banded plan reports overflow.
#[test]
fn banded_arena_size_of_an_absurd_frame_is_an_error_value() {
    use urs_core::engine::{arena_size_banded, try_arena_size_banded, Precision};
    assert_eq!(arena_size_banded(&Config::DEFAULT, 1 << 40, 1 << 40, Precision::Int8, 6), usize::MAX);
    assert!(try_arena_size_banded(&Config::DEFAULT, 8192, 8192, Precision::Int8, 6).is_err());
}
