//! Measuring: accuracy against ground truth (`metrics`, `stages`), quantised paths against
//! the reference (`compare`), speed (`bench`) and the engine's memory plan (`audit`).
pub mod audit;
pub mod bench;
pub mod compare;
pub mod metrics;
pub mod stages;
