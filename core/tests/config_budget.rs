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

/// Executed MACs: the separable 1/4 context's pointwise conv is counted in gru4, once for
/// h0 and three parts per iteration; the banded depthwise convs of gru4 add their halo rows;
/// nothing else moves.
#[test]
fn executed_macs_count_recomputation_where_it_runs() {
    use urs_core::network::{executed_module_costs, find_layer, total_executed_macs};
    use urs_core::Scale;
    let cfg = Config::DEFAULT;
    assert!(cfg.stage(Scale::S4).separable && !cfg.stage(Scale::S8).separable && !cfg.stage(Scale::S16).separable);
    let shape = FrameShape::new(96, 64);
    let model = module_costs(&cfg, &shape);
    let exec = executed_module_costs(&cfg, &shape);
    let at = |m: Module| Module::ALL.iter().position(|x| *x == m).unwrap();
    let (w, h) = shape.at(4);
    let px = (w * h) as u64;
    let st = cfg.stage(Scale::S4);
    let (trunk, hd, it) = (st.trunk as u64, st.hidden as u64, st.iters as u64);
    let pw = px * trunk * 4 * hd;
    assert_eq!(find_layer(&cfg, "cnet4.pw").unwrap().macs(&cfg, &shape), pw);
    assert_eq!(exec[at(Module::Context)].macs, model[at(Module::Context)].macs - pw);
    // h = 16 rows at 1/4 of 64, bands of 4 with a 1-row halo: 5 + 6 + 6 + 5 = 22 rows.
    assert_eq!(h, 16);
    let dw_rows = 22u64;
    let mut dw_model = 0u64;
    for_each_layer(&cfg, |l| {
        if l.module == Module::Gru4 && l.name.ends_with(".dw") {
            dw_model += l.macs(&cfg, &shape);
        }
    });
    assert!(dw_model > 0);
    let dw_exec = dw_model / h as u64 * dw_rows;
    assert_eq!(exec[at(Module::Gru4)].macs, model[at(Module::Gru4)].macs + px * trunk * hd * (1 + 3 * it) + dw_exec - dw_model);
    for m in Module::ALL {
        if m != Module::Context && m != Module::Gru4 {
            assert_eq!(exec[at(m)], model[at(m)], "{}", m.name());
        }
        assert_eq!(exec[at(m)].params, model[at(m)].params);
    }
    assert_eq!(total_executed_macs(&cfg, &shape), exec.iter().map(|c| c.macs).sum::<u64>());

    // Without separable stages the executed MACs are the model's.
    let mut full = cfg;
    full.stages[2].separable = false;
    assert_eq!(executed_module_costs(&full, &shape), module_costs(&full, &shape));
}
