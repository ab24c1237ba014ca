//! Chooses the Cortex-M DSP kernels (`src/kernels/arm_dsp.rs`: SMLAD, SXTB16) for the targets
//! whose instruction set has them: ARMv7E-M (`thumbv7em-*`, the Cortex-M4/M7) and ARMv7-A/R
//! (`armv7*`). Other ARM targets (`thumbv6m-*`, `thumbv7m-*`, `thumbv8m.base-*`, and
//! `thumbv8m.main-*`, where the DSP extension is optional) take the portable kernels, which
//! give the same bits. A target name, not `target_feature`: stable Rust exposes no `dsp`
//! feature to `cfg`.
fn main() {
    println!("cargo::rustc-check-cfg=cfg(reins_arm_dsp)");
    println!("cargo::rerun-if-env-changed=TARGET");
    let target = std::env::var("TARGET").unwrap_or_default();
    if target.starts_with("thumbv7em") || target.starts_with("armv7") {
        println!("cargo::rustc-cfg=reins_arm_dsp");
    }
}
