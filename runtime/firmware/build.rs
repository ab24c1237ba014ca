//! Puts memory.x on the linker's path and chooses the policy file to embed: the
//! REINS_POLICY_FILE environment variable if set, else the golden tiny policy if it exists,
//! else the test-graph policy of fixtures/embedded/; and the input sequence:
//! REINS_INPUTS_FILE if set, else fixtures/embedded/inputs.bin.
use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    std::fs::copy("memory.x", out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");

    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap()).join("../..");
    let golden = root.join("fixtures/golden/tiny-rel-0.5.rpol");
    let fallback = root.join("fixtures/embedded/testgraph-rel-0.5.rpol");
    println!("cargo:rerun-if-env-changed=REINS_POLICY_FILE");
    println!("cargo:rerun-if-changed={}", golden.display());
    let policy = match std::env::var_os("REINS_POLICY_FILE") {
        Some(p) => PathBuf::from(p),
        None if golden.exists() => golden,
        None => fallback,
    };
    let policy = policy
        .canonicalize()
        .unwrap_or_else(|e| panic!("{}: {e}", policy.display()));
    println!("cargo:rerun-if-changed={}", policy.display());
    println!("cargo:rustc-env=REINS_POLICY={}", policy.display());
    println!("cargo:rerun-if-env-changed=REINS_INPUTS_FILE");
    let inputs = match std::env::var_os("REINS_INPUTS_FILE") {
        Some(p) => PathBuf::from(p),
        None => root.join("fixtures/embedded/inputs.bin"),
    };
    println!("cargo:rerun-if-changed={}", inputs.display());
    println!(
        "cargo:rustc-env=REINS_INPUTS={}",
        inputs.canonicalize().unwrap().display()
    );
}
