//! Loading maps: the embedded default map, CARLA's Town07 from ../shared, and
//! typed errors for bad OpenDRIVE.
mod common;

use std::path::Path;

use sim::map::Class;
use sim::{Map, SimError};

#[test]
fn default_map_has_roads_junctions_and_a_raster() {
    let m = Map::default_map();
    assert_eq!(m.name(), "default");
    let junction_roads: std::collections::BTreeSet<&str> = m
        .lanes()
        .iter()
        .filter(|l| l.in_junction)
        .map(|l| l.road.as_str())
        .collect();
    assert_eq!(
        junction_roads.len(),
        3 * 6 + 5 * 6 + 3 * 12,
        "eight T-junctions of six connectors each, three crossings of twelve"
    );
    let r = m.raster();
    // Middle road (x = 0, heading north): lanes either side of the centre line,
    // a marking on it, sidewalks outside, nothing 20 m away.
    assert_eq!(r.class_at(1.75, 100.0), Class::Road);
    assert_eq!(r.class_at(-1.75, 100.0), Class::Road);
    assert_eq!(r.class_at(0.0, 100.0), Class::Marking);
    assert_eq!(r.class_at(4.5, 100.0), Class::Sidewalk);
    assert_eq!(r.class_at(20.0, 100.0), Class::OffRoad);
    assert_eq!(r.class_at(1e9, -1e9), Class::OffRoad);
    assert_eq!(r.class_at(f64::NAN, 0.0), Class::OffRoad);
    // Inside a junction: road, and no markings across it.
    assert_eq!(r.class_at(0.0, 0.0), Class::Road);
}

#[test]
fn junction_pass_bound_counts_half_the_arms_of_every_junction() {
    // Default map: eight T-junctions (one pass each) and three crossings (two each).
    assert_eq!(
        sim::junction::max_junction_passes(&Map::default_map()),
        8 + 3 * 2
    );
}

#[test]
fn town07_loads_from_shared_maps() {
    let m = common::town07();
    assert_eq!(m.name(), "town07");
    assert!(m.lanes().iter().filter(|l| l.is_drivable()).count() > 300);
    let b = m.bounds();
    assert!(b[2] - b[0] > 280.0 && b[3] - b[1] > 350.0, "{b:?}");
    let cells = &m.raster().cells;
    let road = cells.iter().filter(|&&c| c == Class::Road as u8).count() as f64 * 0.0625;
    assert!(road > 20_000.0, "{road} m² of road");
}

#[test]
fn named_maps_resolve_and_missing_towns_say_where_they_looked() {
    assert_eq!(sim::maps::load("default").unwrap().name(), "default");
    assert_eq!(sim::maps::load("Town07").unwrap().name(), "town07");
    // A folder without the maps: the error names where it looked.
    let d = tempfile::tempdir().unwrap();
    let err = sim::maps::load_in("town02", d.path()).unwrap_err();
    match &err {
        SimError::MapNotFound { looked, .. } => assert!(looked.starts_with(d.path()), "{err}"),
        other => panic!("expected MapNotFound, got {other:?}"),
    }
}

#[test]
fn malformed_opendrive_names_the_file_and_the_place() {
    let (_d, p) = common::tmp("broken.xodr");
    std::fs::write(
        &p,
        "<?xml version=\"1.0\"?>\n<OpenDRIVE>\n  <road id=\"1\" length=\"10\">\n</OpenDRIVE>\n",
    )
    .unwrap();
    let err = Map::load(&p).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, SimError::OpenDrive { .. }), "{msg}");
    assert!(msg.starts_with(&p.display().to_string()), "{msg}");
    assert!(
        msg.contains("at 4:1"),
        "names line 4 where </OpenDRIVE> closes <road>: {msg}"
    );
}

#[test]
fn opendrive_without_driving_lanes_is_an_error() {
    let xml =
        "<?xml version=\"1.0\"?><OpenDRIVE><header revMajor=\"1\" revMinor=\"4\"/></OpenDRIVE>";
    let err = Map::from_str(xml, "empty.xodr").unwrap_err();
    assert!(
        matches!(&err, SimError::OpenDrive { path, .. } | SimError::NoDrivingLanes { path, .. } if path == Path::new("empty.xodr")),
        "{err}"
    );
}

#[test]
fn missing_map_file_is_an_io_error_naming_it() {
    let err = Map::load(Path::new("/nonexistent/x.xodr")).unwrap_err();
    assert!(
        matches!(&err, SimError::Io { path, .. } if path == Path::new("/nonexistent/x.xodr")),
        "{err}"
    );
}

#[test]
fn all_three_carla_towns_load() {
    for (name, file) in sim::maps::TOWNS {
        let m = Map::load(&common::shared_map_path(file)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(m.name(), name);
        assert!(
            m.lanes().iter().filter(|l| l.is_drivable()).count() > 100,
            "{name}"
        );
    }
}

#[test]
fn maps_and_envs_can_move_across_threads() {
    fn send_sync<T: Send + Sync>() {}
    fn send<T: Send>() {}
    send_sync::<Map>();
    send_sync::<sim::RouteSet>();
    send::<sim::Env>();
}
