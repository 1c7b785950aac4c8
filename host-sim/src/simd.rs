//! Run-time choice of the int8 kernels' instruction-set variant ([`urs_core::kernels::simd`]).
//!
//! Core has no `std`, so it cannot ask the CPU which features it has; this module can
//! (`is_x86_feature_detected!`) and is the only place that calls the unsafe
//! `urs_core::kernels::simd::select`, always after checking the CPU supports the variant.

use urs_core::kernels::simd::{self, Simd};

use crate::error::HostError;

/// Whether this build has code for `v` and the running CPU supports it.
pub fn supported(v: Simd) -> bool {
    if !v.compiled() {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    {
        v.x86_features().iter().all(|f| match *f {
            "avx2" => std::arch::is_x86_feature_detected!("avx2"),
            "avx512f" => std::arch::is_x86_feature_detected!("avx512f"),
            "avx512bw" => std::arch::is_x86_feature_detected!("avx512bw"),
            "avx512vnni" => std::arch::is_x86_feature_detected!("avx512vnni"),
            _ => false,
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        v.x86_features().is_empty()
    }
}

/// Every variant this process can run, portable first, best last.
pub fn available() -> Vec<Simd> {
    Simd::ALL.into_iter().filter(|&v| supported(v)).collect()
}

/// The best variant this process can run.
pub fn best() -> Simd {
    available().last().copied().unwrap_or(Simd::Portable)
}

/// Selects `v` for every kernel call that follows, if the CPU supports it.
pub fn select(v: Simd) -> Result<(), HostError> {
    if !supported(v) {
        return Err(HostError::Input(format!(
            "kernel variant `{}` is not supported here (available: {})",
            v.name(),
            available().iter().map(|s| s.name()).collect::<Vec<_>>().join(", ")
        )));
    }
    // SAFETY: `supported` checked every CPU feature the variant needs.
    unsafe { simd::select(v) };
    Ok(())
}

/// Parses a variant name (`portable`, `avx2`, `avx512vnni`, or `best`).
pub fn parse(name: &str) -> Result<Simd, HostError> {
    if name == "best" {
        return Ok(best());
    }
    Simd::from_name(name).ok_or_else(|| {
        HostError::Input(format!(
            "unknown kernel variant `{name}` (one of best, {})",
            Simd::ALL.iter().map(|s| s.name()).collect::<Vec<_>>().join(", ")
        ))
    })
}

/// Selects the best variant (what `host-sim` does at startup); returns it.
pub fn select_best() -> Simd {
    let b = best();
    // `best()` is supported by construction.
    let _ = select(b);
    b
}
