//! Prints the arena budget table, the 320×240 int8 plan and live bytes per step.
use urs_core::engine::plan::{plan, Precision, STEP_COUNT};
fn main() {
    let cfg = urs_core::Config::DEFAULT;
    let pl = plan(&cfg, 320, 240, Precision::Int8);
    for s in 0..STEP_COUNT {
        let live: Vec<_> = pl.entries().iter().filter(|e| e.first_step <= s && s <= e.last_step).collect();
        let sum: usize = live.iter().map(|e| e.bytes).sum();
        if sum > 0 {
            let mut big: Vec<_> = live.iter().map(|e| (e.bytes, host_sim::eval::audit::buffer_label(e.id))).collect();
            big.sort_by(|a, b| b.0.cmp(&a.0));
            println!("step {s:2}: {:7.1} KiB  {:?}", sum as f64 / 1024.0, &big[..big.len().min(5)]);
        }
    }
}
