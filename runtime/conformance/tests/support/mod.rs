//! Shared test support: the random-weight graphs (the `testgraph` crate) and the kernel
//! paths to test.
#![allow(dead_code, unused_imports)]

pub use testgraph;

use std::io::Write;

use runtime::kernels::fast::Fast;
use runtime::KernelPath;

/// The fast kernels of every path this build and CPU can run, to be tested one by one
/// against the reference. The first call reports, once per test binary, what runs and each
/// path that does not ("!! SKIPPED"), straight to the stderr file descriptor: the test
/// harness captures `eprintln!` and shows it only for failing tests, so a skip would pass
/// unseen.
pub fn kernel_paths() -> Vec<Fast> {
    static REPORT: std::sync::Once = std::sync::Once::new();
    REPORT.call_once(|| {
        let mut err = std::io::stderr().lock();
        let run: Vec<&str> = KernelPath::ALL
            .into_iter()
            .filter(|p| p.is_available())
            .map(KernelPath::name)
            .collect();
        let _ = writeln!(err, "== kernel paths tested against the reference: {run:?}");
        for p in KernelPath::ALL.into_iter().filter(|p| !p.is_available()) {
            let _ = writeln!(err, "!! SKIPPED: {} {}", p.name(), why_not(p));
        }
    });
    KernelPath::ALL.into_iter().filter_map(Fast::new).collect()
}

/// Why `path` is not available here.
fn why_not(path: KernelPath) -> &'static str {
    match path {
        KernelPath::Avx2 if cfg!(target_arch = "x86_64") => {
            "not available on this CPU (is_x86_feature_detected!(\"avx2\") is false): its kernels \
             were not tested against the reference"
        }
        KernelPath::Avx512Vnni if cfg!(target_arch = "x86_64") => {
            "not available on this CPU (AVX-512F, AVX-512BW or AVX-512 VNNI not detected): its \
             kernels were not tested against the reference"
        }
        KernelPath::ArmDsp => {
            "not available on this CPU (not an ARMv7E-M build): scripts/embedded-check.sh runs it \
             on a Cortex-M4 under QEMU against the host's decisions"
        }
        _ => "not compiled for this target: its kernels were not tested against the reference",
    }
}
