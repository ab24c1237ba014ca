//! The BEV frame: the optimised renderer against the reference, and the
//! documented layout (ego at the centre, heading up, route ahead).
mod common;

use proptest::prelude::*;
use sim::bev::{self, BEV_SIZE, EGO_RGB, FRAME_BYTES, ROUTE_RGB};

fn mismatches(raster: &sim::map::Raster, pos: [f64; 2], yaw: f64) -> usize {
    let mut fast = bev::blank_frame();
    let mut reference = bev::blank_frame();
    bev::render_raster(raster, pos, 0.0, yaw, &mut fast);
    bev::render_raster_reference(raster, pos, 0.0, yaw, &mut reference);
    fast.chunks(3)
        .zip(reference.chunks(3))
        .filter(|(a, b)| a != b)
        .count()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    // Fixed point may round a pixel centre that lies within ~1e-4 m of a cell
    // edge into the neighbour cell; anything more is a bug.
    #[test]
    fn fast_renderer_matches_reference(x in -200.0f64..300.0, y in -60.0f64..260.0, yaw in -4.0f64..4.0) {
        let map = sim::Map::default_map();
        let bad = mismatches(map.raster(), [x, y], yaw);
        prop_assert!(bad <= 8, "{bad} of 4096 pixels differ at ({x}, {y}, {yaw})");
    }
}

#[test]
fn fast_renderer_matches_reference_off_the_raster_edge() {
    // Far off the map the checked path runs (corners outside the raster).
    let map = sim::Map::default_map();
    for (x, y) in [(-1e4, 0.0), (255.0, 270.0), (-232.0, -82.0)] {
        assert!(mismatches(map.raster(), [x, y], 0.3) <= 8);
    }
}

fn px(frame: &[u8; FRAME_BYTES], r: usize, c: usize) -> [u8; 3] {
    let i = (r * BEV_SIZE + c) * 3;
    [frame[i], frame[i + 1], frame[i + 2]]
}

#[test]
fn frame_is_ego_centred_heading_up_with_the_route_ahead() {
    let map = common::default_map();
    let routes = common::routes(&map);
    let mut env = common::env(&map);
    // Route D drives north up the middle road (x = 0, right lane at x = +1.75).
    let obs = env.reset(routes.get("D").unwrap(), 0);
    let f = &obs.frame;
    assert_eq!(px(f, 32, 32), EGO_RGB);
    assert_eq!(px(f, 31, 31), EGO_RGB);
    // Route ahead: green straight up from the car, none behind it.
    assert!((0..26).any(|r| px(f, r, 31) == ROUTE_RGB || px(f, r, 32) == ROUTE_RGB));
    assert!((40..64).all(|r| px(f, r, 31) != ROUTE_RGB && px(f, r, 32) != ROUTE_RGB));
    // The centre line (a marking) is 1.75 m = 3.5 px to the car's left, all the way up.
    let white = [255, 255, 255];
    for r in (0..20).step_by(4) {
        assert!(
            (27..31).any(|c| px(f, r, c) == white),
            "row {r}: no marking left of the car"
        );
    }
    // Sidewalk beyond the right lane edge, grass beyond that.
    assert_eq!(px(f, 10, 38), bev::PALETTE[1]); // 3.25 m right of the car: x = 5.0
    assert_eq!(px(f, 10, 63), bev::PALETTE[0]);
    // Heading-up: the same scene in world terms looks the same turned 90 degrees
    // (route G drives north too, on the west side; E drives south).
    let e = env.reset(routes.get("E").unwrap(), 0);
    assert_eq!(px(&e.frame, 32, 32), EGO_RGB);
    for r in (0..20).step_by(4) {
        assert!(
            (27..31).any(|c| px(&e.frame, r, c) == white),
            "row {r} of E"
        );
    }
}

#[test]
fn scalars_are_normalised_with_signed_offset_and_heading() {
    let map = common::default_map();
    let routes = common::routes(&map);
    let mut env = common::env(&map);
    let route = routes.get("I").unwrap();
    env.reset(route, 0);
    let mut seen_steer = false;
    let (mut seen_left, mut seen_right) = (false, false);
    sim::driver::drive_with(&mut env, route, 0, |s| {
        let [thr, v, steer, off, head] = s.obs.scalars;
        assert!((0.0..=1.0).contains(&thr) && (0.0..=1.0).contains(&v));
        assert!(
            (-1.0..=1.0).contains(&steer)
                && (-1.0..=1.0).contains(&off)
                && (-1.0..=1.0).contains(&head)
        );
        assert!((v - s.info.speed_kmh / 50.0).abs() < 1e-6);
        assert!((off - (s.info.lane_offset_m / 3.0).clamp(-1.0, 1.0)).abs() < 1e-6);
        assert!((head - s.info.heading_err_rad / std::f32::consts::PI).abs() < 1e-6);
        // Route I turns right at J2: the steer scalar goes positive.
        seen_steer |= steer > 0.2;
        seen_left |= off > 0.005;
        seen_right |= off < -0.005;
    });
    assert!(seen_steer);
    assert!(seen_left && seen_right, "the offset keeps its sign");
}

#[test]
fn route_band_is_as_wide_as_the_lane_less_its_margins() {
    let map = common::default_map();
    let routes = common::routes(&map);
    let mut env = common::env(&map);
    // Route D: north up the middle road, a 3.5 m lane: a band of 2.5 m = 5 pixels.
    let obs = env.reset(routes.get("D").unwrap(), 0);
    let f = &obs.frame;
    for r in [2, 8, 16, 24] {
        let green = (0..BEV_SIZE).filter(|&c| px(f, r, c) == ROUTE_RGB).count();
        assert!((4..=6).contains(&green), "row {r}: {green} route pixels");
    }
    // The centre marking beside the band stays visible.
    assert!((0..20).any(|r| (26..31).any(|c| px(f, r, c) == [255, 255, 255])));
}
