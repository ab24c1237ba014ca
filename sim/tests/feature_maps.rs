//! The feature maps (`fixtures/maps/features/`, written by
//! `fixtures/maps/gen_features.py`): one small OpenDRIVE map per road feature
//! of the larger CARLA towns. Each test pins what the simulator must do with
//! its feature: the reference driver completes the map's routes and random
//! lane-graph routes without a collision, and the raster paints each lane
//! type, width polynomial, lane offset and level as documented in
//! `sim::map` (the lane-type table in its raster module).
//!
//! A failure names the map and the place; regenerate the maps with
//! `python3 fixtures/maps/gen_features.py` only when the generator changed.
mod common;

use std::sync::Arc;

use sim::bev::{self, PALETTE};
use sim::map::{class_of_lane, Class, LAYERED};
use sim::random_route::{RandomRouteConfig, RandomRoutes};
use sim::{Map, Termination};

const FEATURE_MAPS: [&str; 4] = ["overpass", "widening", "roundabout", "parking"];

fn load(name: &str) -> Arc<Map> {
    Arc::new(sim::maps::load(name).unwrap_or_else(|e| panic!("{name} loads: {e}")))
}

#[test]
fn every_feature_map_route_is_driven_to_its_goal() {
    for name in FEATURE_MAPS {
        let map = load(name);
        let routes = common::routes(&map);
        assert!(!routes.routes().is_empty(), "{name} ships routes");
        let mut env = common::env(&map);
        for r in routes.routes() {
            let rep = sim::driver::drive(&mut env, r, 0);
            assert_eq!(
                rep.termination,
                Termination::GoalReached,
                "{name} route {}: {rep:?}",
                r.name
            );
            assert_eq!(rep.lane_invasions, 0, "{name} route {}", r.name);
        }
    }
}

#[test]
fn random_routes_on_feature_maps_complete_without_collisions() {
    for name in FEATURE_MAPS {
        let map = load(name);
        let picker = RandomRoutes::new(map.clone(), RandomRouteConfig::default());
        let mut env = common::env(&map);
        let n = 40;
        let mut done = 0;
        for seed in 0..n {
            let route = picker
                .route(seed)
                .unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"));
            let rep = sim::driver::drive(&mut env, &route, seed);
            assert_ne!(
                rep.termination,
                Termination::Collision,
                "{name} seed {seed}: {:?}",
                route.lanes
            );
            done += u32::from(rep.success);
        }
        assert_eq!(done, n as u32, "{name}: {done}/{n} random routes completed");
    }
}

#[test]
fn flat_towns_have_no_levels_so_their_frames_do_not_change() {
    for file in ["Town01.xodr", "Town02.xodr", "Town07.xodr"] {
        let map = Map::load(&common::shared_map_path(file)).expect("town loads");
        let r = map.raster();
        assert!(
            r.levels.is_empty() && !r.cells.contains(&LAYERED),
            "{file}: {} layered cells",
            r.levels.len()
        );
    }
}

/// Road 1 runs from (-40, -40) at 45 degrees at height 0; road 3, the
/// bridge, runs at 135 degrees over it at 7 m; both pass (0, 0).
#[test]
fn the_overpass_keeps_the_bridge_and_the_street_below_apart() {
    let map = load("overpass");
    let r = map.raster();
    assert!(!r.levels.is_empty(), "the crossing holds two levels");
    // On the bridge's left border strip, which lies over road 1's centre line.
    let border = {
        let d = 4.0 / std::f64::consts::SQRT_2;
        [-d, -d]
    };
    assert!(r.class_at_height(border[0], border[1], 0.0).is_drivable());
    assert_eq!(
        r.class_at_height(border[0], border[1], 7.0),
        Class::Sidewalk
    );
    assert_eq!(
        r.class_at(border[0], border[1]),
        Class::Sidewalk,
        "from above"
    );
    // Near a level its surface; between the levels nothing to stand on.
    assert_eq!(
        r.class_at_height(border[0], border[1], 4.8),
        Class::Sidewalk
    );
    assert_eq!(r.class_at_height(border[0], border[1], 3.5), Class::OffRoad);
    assert_eq!(
        r.class_at_height(border[0], border[1], 12.0),
        Class::OffRoad
    );

    // The frame of a car on road 1 before the crossing shows its own road
    // where the bridge's border passes over it, and the bridge's from above.
    let pos = [-8.0, -8.0];
    let yaw = std::f64::consts::FRAC_PI_4;
    let (row, col) = bev::world_to_pixel(pos, yaw, border).expect("in the frame");
    let px = |z: f64| {
        let mut f = bev::blank_frame();
        bev::render_raster(r, pos, z, yaw, &mut f);
        let mut reference = bev::blank_frame();
        bev::render_raster_reference(r, pos, z, yaw, &mut reference);
        let bad = f
            .chunks(3)
            .zip(reference.chunks(3))
            .filter(|(a, b)| a != b)
            .count();
        assert!(
            bad <= 8,
            "fast and reference renderers differ in {bad} pixels"
        );
        let i = (row * bev::BEV_SIZE + col) * 3;
        [f[i], f[i + 1], f[i + 2]]
    };
    assert_ne!(px(0.0), PALETTE[Class::Sidewalk as usize]);
    assert_eq!(px(7.0), PALETTE[Class::Sidewalk as usize]);

    // The route's height follows the profile: 0 on road 1, 7 m on the bridge.
    let lap = common::routes(&map).get("lap").expect("lap").clone();
    let heights: Vec<f64> = (0..=2000)
        .map(|k| {
            lap.path
                .height_at(lap.path.length() * f64::from(k) / 2000.0)
        })
        .collect();
    let top = heights.iter().copied().fold(f64::MIN, f64::max);
    assert!((top - 7.0).abs() < 0.05, "bridge top {top}");
    assert!(heights[0].abs() < 1e-6);
}

/// Road 1 runs east from (0, 0). Its lane -2 widens from 0 to 3.5 m over
/// s = 40..80, stays to 120 and merges away by 160; a lane offset moves the
/// cross-section 1.5 m left over s = 0..60 and back over 140..200.
#[test]
fn the_widening_lane_and_the_lane_offset_are_painted_where_they_are() {
    let map = load("widening");
    let r = map.raster();
    // At s = 100 (offset 1.5): lane -1 spans y -2..1.5, the added lane -5.5..-2.
    assert_eq!(r.class_at(100.0, -4.0), Class::Road, "the added lane");
    assert_eq!(r.class_at(100.0, -6.5), Class::Sidewalk, "its sidewalk");
    // At s = 20 (offset 0.39) there is no added lane: -4 is sidewalk.
    assert_eq!(r.class_at(20.0, -4.0), Class::Sidewalk);
    assert_eq!(r.class_at(20.0, -6.5), Class::OffRoad);
    // The centre line moved with the offset.
    assert_eq!(r.class_at(100.0, 1.5), Class::Marking);
    assert_eq!(r.class_at(100.0, 0.5), Class::Road);
    // Half way through the widening, the lane is half wide.
    let added: Vec<usize> = map.find_lanes("1", -2).collect();
    let driving: Vec<&sim::map::MapLane> = added
        .iter()
        .map(|&i| &map.lanes()[i])
        .filter(|l| l.is_drivable())
        .collect();
    assert_eq!(
        driving.len(),
        3,
        "lane -2 is a driving lane in three sections"
    );
    let widening = driving
        .iter()
        .find(|l| l.widths[0] < 0.1)
        .expect("a section starting at width 0");
    let mid = widening.widths[widening.widths.len() / 2];
    assert!((mid - 1.75).abs() < 0.3, "half way: {mid} m");
}

/// Every lane of the parking map, sampled at its centre half way along, has
/// the class the lane-type table gives it, and every type the table names
/// for a CARLA town is there.
#[test]
fn every_lane_type_is_painted_by_the_documented_rule() {
    use xodr::LaneType as T;
    let map = load("parking");
    let r = map.raster();
    let mut seen = std::collections::BTreeSet::new();
    for l in map.lanes().iter().filter(|l| !l.in_junction) {
        let k = l.points.len() / 2;
        if l.widths[k] < 0.3 {
            continue;
        }
        let [x, y] = l.points[k];
        let want = class_of_lane(l.kind).unwrap_or(Class::OffRoad);
        let got = r.class_at(x, y);
        assert_eq!(got, want, "road {} lane {} ({})", l.road, l.lane, l.kind);
        seen.insert(l.kind.as_str());
    }
    for kind in [
        T::Driving,
        T::Bidirectional,
        T::Parking,
        T::Curb,
        T::Sidewalk,
        T::Shoulder,
        T::Border,
        T::None,
        T::Median,
    ] {
        assert!(seen.contains(kind.as_str()), "no {kind} lane sampled");
    }
    assert_eq!(class_of_lane(T::Bidirectional), Some(Class::Road));
    assert_eq!(class_of_lane(T::Median), Some(Class::Sidewalk));
    assert_eq!(class_of_lane(T::None), None);
}

/// The roundabout's entries and exits are paramPoly3 connectors: each
/// route's junction passes are the entry, the ring and the exit.
#[test]
fn the_roundabout_routes_pass_their_junctions_as_drawn() {
    let map = load("roundabout");
    let routes = common::routes(&map);
    for (name, passes) in [("first-exit", 2), ("second-exit", 3), ("third-exit", 4)] {
        let r = routes.get(name).expect("route");
        assert_eq!(r.junctions().len(), passes, "{name}");
    }
}

/// Seed 270 on the widening map once started in the added lane where it was
/// 0.15 m wide and collided at once; no random route drives a lane where a
/// car does not fit.
#[test]
fn random_routes_never_drive_a_lane_narrower_than_a_car() {
    use sim::random_route::MIN_LANE_WIDTH_M;
    let map = load("widening");
    let picker = RandomRoutes::new(map.clone(), RandomRouteConfig::default());
    let mut env = common::env(&map);
    let r = picker.route(270).expect("seed 270");
    assert_eq!(
        sim::driver::drive(&mut env, &r, 270).termination,
        Termination::GoalReached
    );
    for seed in 0..300 {
        let r = picker.route(seed).expect("a route");
        assert!(
            r.path.min_width() >= MIN_LANE_WIDTH_M,
            "seed {seed}: {:.2} m",
            r.path.min_width()
        );
    }
}
