//! Shared helpers for the sim tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::Arc;

use sim::{Env, EnvConfig, Map, RouteSet, VehicleParams};

/// `../shared/maps/<file>` (or `$REINS_SHARED/maps`). Panics, never skips,
/// when it is missing: these tests are part of the "done".
pub fn shared_map_path(file: &str) -> PathBuf {
    let p = sim::maps::shared_maps_dir().join(file);
    assert!(
        p.is_file(),
        "{file} is needed by this test and is missing: looked for {} (set REINS_SHARED to the folder holding maps/)",
        p.display()
    );
    p
}

pub fn town07_path() -> PathBuf {
    shared_map_path("Town07.xodr")
}

pub fn town07() -> Arc<Map> {
    Arc::new(Map::load(&town07_path()).expect("Town07 loads"))
}

pub fn default_map() -> Arc<Map> {
    Arc::new(Map::default_map())
}

pub fn routes(map: &Map) -> RouteSet {
    RouteSet::default_for(map).expect("embedded routes resolve")
}

pub fn env(map: &Arc<Map>) -> Env {
    Env::new(map.clone(), VehicleParams::default(), EnvConfig::default())
}

/// A path under the test's own temp dir.
pub fn tmp(name: &str) -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().expect("tempdir");
    let p = d.path().join(name);
    (d, p)
}
