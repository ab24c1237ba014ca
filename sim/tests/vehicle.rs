//! The car from URDF + TOML, and the longitudinal/steering behaviour the
//! reward depends on.
mod common;

use std::path::Path;

use sim::dynamics::{self, VehicleState};
use sim::{SimError, VehicleParams};

const URDF: &str = include_str!("../../fixtures/vehicle/car.urdf");
const TOML: &str = include_str!("../../fixtures/vehicle/car.toml");

#[test]
fn embedded_car_geometry_comes_from_the_urdf() {
    let v = VehicleParams::default();
    assert!((v.wheelbase_m - 2.875).abs() < 1e-6, "{v:?}");
    assert!((v.track_m - 1.6).abs() < 1e-6);
    assert!((v.wheel_radius_m - 0.34).abs() < 1e-6);
    assert!((v.steer_limit_rad - 1.2217).abs() < 1e-6);
    assert!((v.length_m - 4.7).abs() < 1e-6 && (v.width_m - 1.85).abs() < 1e-6);
    assert!((v.rear_axle_to_centre_m - 1.4375).abs() < 1e-6);
}

#[test]
fn from_urdf_reads_the_toml_beside_it() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("car.urdf"), URDF).unwrap();
    std::fs::write(
        d.path().join("car.toml"),
        TOML.replace("mass_kg = 1845.0", "mass_kg = 1500.0"),
    )
    .unwrap();
    let v = VehicleParams::from_urdf(&d.path().join("car.urdf")).unwrap();
    assert_eq!(v.longitudinal.mass_kg, 1500.0);
    // Missing TOML: an Io error naming the TOML.
    std::fs::remove_file(d.path().join("car.toml")).unwrap();
    match VehicleParams::from_urdf(&d.path().join("car.urdf")) {
        Err(SimError::Io { path, .. }) => assert!(path.ends_with("car.toml")),
        other => panic!("expected Io error, got {other:?}"),
    }
}

#[test]
fn malformed_urdf_xml_names_file_line_and_column() {
    let bad = URDF.replacen("<link name=\"base_link\">", "<link name=\"base_link\"", 1);
    let err = VehicleParams::from_strs(
        &bad,
        Path::new("cars/bad.urdf"),
        TOML,
        Path::new("car.toml"),
    )
    .unwrap_err();
    match &err {
        SimError::Xml {
            path, line, column, ..
        } => {
            assert_eq!(path, Path::new("cars/bad.urdf"));
            assert!(*line > 1 && *column > 0, "{err}");
        }
        other => panic!("expected Xml, got {other:?}"),
    }
    assert!(err.to_string().starts_with("cars/bad.urdf:"), "{err}");
}

#[test]
fn urdf_without_steering_or_with_bad_limit_names_the_element() {
    let no_steer = URDF.replace("type=\"revolute\"", "type=\"fixed\"");
    let err = VehicleParams::from_strs(&no_steer, Path::new("a.urdf"), TOML, Path::new("a.toml"))
        .unwrap_err();
    assert!(
        matches!(&err, SimError::Urdf { element, .. } if element.contains("revolute")),
        "{err}"
    );

    let bad_limit = URDF.replacen(
        "lower=\"-1.2217\" upper=\"1.2217\"",
        "lower=\"0.5\" upper=\"1.2217\"",
        1,
    );
    let err = VehicleParams::from_strs(&bad_limit, Path::new("a.urdf"), TOML, Path::new("a.toml"))
        .unwrap_err();
    match &err {
        SimError::Urdf { element, found, .. } => {
            assert!(element.contains("front_left_steer"), "{err}");
            assert!(found.contains("0.5"), "{err}");
        }
        other => panic!("expected Urdf, got {other:?}"),
    }

    let three_wheels = URDF.replacen("type=\"continuous\"", "type=\"fixed\"", 1);
    let err = VehicleParams::from_strs(
        &three_wheels,
        Path::new("a.urdf"),
        TOML,
        Path::new("a.toml"),
    )
    .unwrap_err();
    assert!(
        matches!(&err, SimError::Urdf { found, .. } if found.contains("1 front")),
        "{err}"
    );
}

#[test]
fn malformed_vehicle_toml_names_file_line_and_key() {
    let syntax = TOML.replace("rolling_coeff = 0.010", "rolling_coeff = = 0.010");
    let err = VehicleParams::from_strs(URDF, Path::new("a.urdf"), &syntax, Path::new("v/car.toml"))
        .unwrap_err();
    match &err {
        SimError::Toml { path, line, .. } => {
            assert_eq!(path, Path::new("v/car.toml"));
            let want = TOML
                .lines()
                .position(|l| l.starts_with("rolling_coeff"))
                .unwrap()
                + 1;
            assert_eq!(*line, want, "{err}");
        }
        other => panic!("expected Toml, got {other:?}"),
    }
    let negative = TOML.replace("mass_kg = 1845.0", "mass_kg = -3.0");
    let err = VehicleParams::from_strs(URDF, Path::new("a.urdf"), &negative, Path::new("car.toml"))
        .unwrap_err();
    assert!(
        matches!(&err, SimError::BadValue { key, found, .. } if key == "mass_kg" && found == "-3"),
        "{err}"
    );
    let unknown = format!("{TOML}\nbrake_force_n = 1.0\n");
    let err = VehicleParams::from_strs(URDF, Path::new("a.urdf"), &unknown, Path::new("car.toml"))
        .unwrap_err();
    assert!(err.to_string().contains("brake_force_n"), "{err}");
}

fn run(throttle: f64, steer: f64, steps: usize, from_speed: f64) -> VehicleState {
    let v = VehicleParams::default();
    let mut s = VehicleState::at_rest([0.0, 0.0], 0.0);
    s.speed = from_speed;
    for _ in 0..steps {
        dynamics::step(&mut s, &v, steer, throttle, 0.1);
    }
    s
}

#[test]
fn throttle_0_2_settles_inside_the_reward_band() {
    let s = run(0.2, 0.0, 600, 0.0);
    let kmh = s.speed * 3.6;
    assert!((1.0..=25.0).contains(&kmh), "settled at {kmh} km/h");
    let analytic = f64::from(VehicleParams::default().steady_speed_mps(0.2)) * 3.6;
    assert!(
        (kmh - analytic).abs() < 0.05,
        "sim {kmh} vs analytic {analytic}"
    );
    // It gets going quickly: above 1 km/h within a second.
    assert!(run(0.2, 0.0, 10, 0.0).speed * 3.6 > 1.0);
}

#[test]
fn throttle_0_coasts_to_a_stop_and_never_reverses() {
    let s = run(0.0, 0.0, 300, 5.0);
    assert_eq!(s.speed, 0.0);
    let x = s.position[0];
    assert!(x > 10.0, "coasted {x} m");
    let later = {
        let v = VehicleParams::default();
        let mut t = s;
        for _ in 0..50 {
            dynamics::step(&mut t, &v, 0.0, 0.0, 0.1);
        }
        t
    };
    assert_eq!(later.position, s.position, "a stopped car stays put");
}

#[test]
fn steering_is_rate_limited_and_positive_steer_turns_right() {
    let v = VehicleParams::default();
    let mut s = VehicleState::at_rest([0.0, 0.0], 0.0);
    s.speed = 5.0;
    dynamics::step(&mut s, &v, 1.0, 0.2, 0.1);
    assert!(
        (s.steer - 0.2).abs() < 1e-12,
        "one step moves 0.2, got {}",
        s.steer
    );
    for _ in 0..10 {
        dynamics::step(&mut s, &v, 1.0, 0.2, 0.1);
    }
    assert_eq!(s.steer, 1.0);
    assert!(s.yaw < 0.0, "right turn decreases yaw, got {}", s.yaw);
    // Garbage commands are clamped / zeroed, not propagated.
    dynamics::step(&mut s, &v, f64::NAN, f64::INFINITY, 0.1);
    assert!(s.steer.is_finite() && s.speed.is_finite());
}

#[test]
fn bicycle_turn_radius_matches_geometry() {
    // Full steady lock at low speed: radius of the rear axle = wheelbase / tan(delta).
    let v = VehicleParams::default();
    let mut s = VehicleState::at_rest([0.0, 0.0], 0.0);
    s.speed = 2.0;
    s.steer = -0.3;
    let yaw0 = s.yaw;
    let mut dist = 0.0;
    for _ in 0..50 {
        let (x, y) = (s.position[0], s.position[1]);
        dynamics::step(&mut s, &v, -0.3, 0.0, 0.01);
        dist += ((s.position[0] - x).powi(2) + (s.position[1] - y).powi(2)).sqrt();
    }
    let delta = 0.3 * f64::from(v.steer_limit_rad);
    let lr = f64::from(v.rear_axle_to_centre_m);
    let r_rear = f64::from(v.wheelbase_m) / sim::math::tan(delta);
    let r_centre = (r_rear * r_rear + lr * lr).sqrt();
    let r_sim = dist / (s.yaw - yaw0);
    assert!(
        (r_sim - r_centre).abs() / r_centre < 0.01,
        "sim {r_sim} vs {r_centre}"
    );
}
