//! Measuring: accuracy against ground truth (`metrics`, `stages`), uncertainty
//! quality (`sparsification`, and other signals scored the same way: `unc_signals`),
//! quantised paths against
//! the reference (`compare`), speed (`bench`) and the engine's memory plan (`audit`).
pub mod audit;
pub mod bench;
pub mod compare;
pub mod metrics;
pub mod sparsification;
pub mod stages;
pub mod unc_signals;
