//! Empty: cargo resolves `[build-dependencies]` (here: syn's features, see Cargo.toml) only
//! for a package with a build script.
fn main() {}
