//! The machine a figure was measured on, recorded beside every benchmark figure.

use serde_json::json;

/// One line naming the machine, printed with every benchmark.
pub fn machine() -> serde_json::Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| info.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown".into());
    json!({"cores": praxis_coordinator::spec::available_cores(), "cpu": cpu, "numerics": numeric_identity()})
}

/// The variable that overrides [`numeric_identity`]: to check how the tests behave on a
/// machine without recorded fixtures, or to name a machine whose identity is known.
pub const NUMERIC_IDENTITY_VAR: &str = "PRAXIS_NUMERIC_IDENTITY";

/// What decides the bits of a fixed-seed run on this machine, as a folder name: the
/// architecture, the SIMD level burn-flex's element-wise kernels dispatch on (macerator),
/// the matrix product's micro-kernel and the three cache levels whose sizes, ways and
/// line lengths set the product's blocking (gemm). Two machines with one identity run the
/// same instructions in the same order; the CPU's model name decides none of it.
/// [`NUMERIC_IDENTITY_VAR`] overrides it.
pub fn numeric_identity() -> String {
    match std::env::var_os(NUMERIC_IDENTITY_VAR) {
        Some(id) => id.to_string_lossy().into_owned(),
        None => identity_of_this_machine(),
    }
}

/// [`numeric_identity`] as measured, whatever [`NUMERIC_IDENTITY_VAR`] says.
pub fn identity_of_this_machine() -> String {
    let caches = *gemm_common::cache::CACHE_INFO;
    identity_of(
        std::env::consts::ARCH,
        &format!("{:?}", macerator::Arch::detect()),
        gemm_kernel(),
        &caches.map(|c| (c.cache_bytes, c.associativity, c.cache_line_bytes)),
    )
}

/// [`numeric_identity`] from its parts; caches as (bytes, ways, line bytes) per level.
pub fn identity_of(arch: &str, simd: &str, gemm: &str, caches: &[(usize, usize, usize)]) -> String {
    let mut id = format!("{arch}-simd_{}-gemm_{gemm}", simd.to_ascii_lowercase());
    for (level, (bytes, ways, line)) in caches.iter().enumerate() {
        id += &format!("-l{}_{}k_{ways}w_{line}b", level + 1, bytes / 1024);
    }
    id
}

/// The micro-kernel gemm picks for f32 (its `init_gemm_fn`, without the `x86-v4` feature,
/// which nothing here enables).
fn gemm_kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("fma") { "fma" } else { "scalar" }
    }
    #[cfg(target_arch = "aarch64")]
    {
        if std::arch::is_aarch64_feature_detected!("neon") { "neon" } else { "scalar" }
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        "scalar"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_identity_names_every_part_that_decides_the_bits() {
        let id = identity_of("x86_64", "V3", "fma", &[(32 * 1024, 8, 64), (512 * 1024, 8, 64), (32 << 20, 16, 64)]);
        assert_eq!(id, "x86_64-simd_v3-gemm_fma-l1_32k_8w_64b-l2_512k_8w_64b-l3_32768k_16w_64b");
        // Another L2 is another identity: the product's blocking reads it.
        assert_ne!(id, identity_of("x86_64", "V3", "fma", &[(32 * 1024, 8, 64), (1024 * 1024, 8, 64), (32 << 20, 16, 64)]));
    }

    #[test]
    fn this_machines_identity_is_a_folder_name() {
        let id = numeric_identity();
        assert!(id.starts_with(std::env::consts::ARCH) || std::env::var_os(NUMERIC_IDENTITY_VAR).is_some(), "{id}");
        assert!(id.chars().all(|c| c.is_ascii_alphanumeric() || "-_".contains(c)), "{id}");
    }
}
