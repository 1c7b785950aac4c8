//! Shared by the kernel tests: which instruction-set variants this CPU runs natively.

use urs_core::kernels::simd::Simd;

/// Whether this build has code for `v` and the running CPU has its features (the check
/// `host-sim` makes before `simd::select`).
pub fn cpu_runs(v: Simd) -> bool {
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
