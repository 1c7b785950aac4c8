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
