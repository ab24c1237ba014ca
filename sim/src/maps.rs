//! Finding maps by name: `default` and the feature maps ([`FEATURE_MAPS`])
//! are the project's own and embedded; `town01`, `town02` and `town07` are
//! CARLA's and live in `$REINS_SHARED/maps/` (default `<workspace>/../shared`),
//! never copied into the project.

use std::path::{Path, PathBuf};

use crate::error::SimError;
use crate::map::Map;

/// The folder holding CARLA's maps: `$REINS_SHARED/maps`, else
/// `<workspace>/../shared/maps`.
pub fn shared_maps_dir() -> PathBuf {
    match std::env::var_os("REINS_SHARED") {
        Some(p) => PathBuf::from(p).join("maps"),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/maps"),
    }
}

/// The CARLA town names this resolves.
pub const TOWNS: [(&str, &str); 3] = [
    ("town01", "Town01.xodr"),
    ("town02", "Town02.xodr"),
    ("town07", "Town07.xodr"),
];

/// The project's feature maps (`fixtures/maps/features/`, written by
/// `fixtures/maps/gen_features.py`): one small map per road feature of the
/// larger CARLA towns, each with routes in `fixtures/routes/<name>.toml`.
pub const FEATURE_MAPS: [(&str, &str); 4] = [
    (
        "overpass",
        include_str!("../../fixtures/maps/features/overpass.xodr"),
    ),
    (
        "widening",
        include_str!("../../fixtures/maps/features/widening.xodr"),
    ),
    (
        "roundabout",
        include_str!("../../fixtures/maps/features/roundabout.xodr"),
    ),
    (
        "parking",
        include_str!("../../fixtures/maps/features/parking.xodr"),
    ),
];

/// Loads `default`, a feature map's name, a town name, or a path to a `.xodr`.
pub fn load(name_or_path: &str) -> Result<Map, SimError> {
    load_in(name_or_path, &shared_maps_dir())
}

/// As [`load`], looking for the towns in `maps_dir`.
pub fn load_in(name_or_path: &str, maps_dir: &Path) -> Result<Map, SimError> {
    let key = name_or_path.to_ascii_lowercase();
    if key == "default" {
        return Ok(Map::default_map());
    }
    if let Some((name, xml)) = FEATURE_MAPS.iter().find(|(n, _)| *n == key) {
        let source = format!("embedded:fixtures/maps/features/{name}.xodr");
        return Map::from_source(xml, name, Path::new(&source));
    }
    if let Some((_, file)) = TOWNS.iter().find(|(n, _)| *n == key) {
        let path = maps_dir.join(file);
        if !path.is_file() {
            return Err(SimError::MapNotFound {
                name: name_or_path.to_string(),
                looked: path,
            });
        }
        return Map::load(&path);
    }
    Map::load(Path::new(name_or_path))
}
