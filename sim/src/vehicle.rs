//! The car: geometry from a URDF (`urdf-rs`), mass and longitudinal constants
//! from a small TOML beside it.
//!
//! What is read from the URDF:
//! - steering joints: `revolute` joints about z; their limit is the steering
//!   limit (steer = ±1 maps to ±limit);
//! - wheels: the child links of `continuous` joints, positioned by summing the
//!   joint origins down from `base_link`; front wheels have x > 0;
//! - wheel radius: the wheels' collision (or visual) cylinder;
//! - footprint: `base_link`'s collision box.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::SimError;

const EMBEDDED_URDF: &str = include_str!("../../fixtures/vehicle/car.urdf");
const EMBEDDED_TOML: &str = include_str!("../../fixtures/vehicle/car.toml");

/// Longitudinal and actuator constants (the TOML beside the URDF).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Longitudinal {
    /// Vehicle mass (kg).
    pub mass_kg: f32,
    /// Drive force at throttle 1 (N).
    pub max_drive_force_n: f32,
    /// Rolling resistance coefficient (dimensionless).
    pub rolling_coeff: f32,
    /// Linear driveline drag (N per m/s).
    pub driveline_damping_n_per_mps: f32,
    /// Drag coefficient times frontal area (m²).
    pub drag_area_m2: f32,
    /// Air density (kg/m³).
    pub air_density_kg_m3: f32,
    /// Steering actuator rate limit (normalised steer per second).
    pub steer_rate_per_s: f32,
}

/// Everything the dynamics need about the car.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleParams {
    /// Front axle to rear axle (m).
    pub wheelbase_m: f32,
    /// Left to right wheel centres (m).
    pub track_m: f32,
    /// Wheel radius (m).
    pub wheel_radius_m: f32,
    /// Front-wheel angle at steer = ±1 (rad).
    pub steer_limit_rad: f32,
    /// Body length (m).
    pub length_m: f32,
    /// Body width (m).
    pub width_m: f32,
    /// Body centre ahead of the rear axle (m); the pose is the body centre.
    pub rear_axle_to_centre_m: f32,
    /// Mass and longitudinal constants.
    pub longitudinal: Longitudinal,
}

impl Default for VehicleParams {
    /// The embedded car (`fixtures/vehicle/car.urdf` + `car.toml`).
    fn default() -> Self {
        let urdf = Path::new("embedded:fixtures/vehicle/car.urdf");
        let toml = Path::new("embedded:fixtures/vehicle/car.toml");
        Self::from_strs(EMBEDDED_URDF, urdf, EMBEDDED_TOML, toml)
            .expect("the embedded vehicle fixture is valid (tested)")
    }
}

impl VehicleParams {
    /// Reads `path` (a URDF) and the TOML of the same stem beside it
    /// (`car.urdf` -> `car.toml`).
    pub fn from_urdf(path: &Path) -> Result<Self, SimError> {
        let toml_path = path.with_extension("toml");
        let urdf = read(path)?;
        let toml = read(&toml_path)?;
        Self::from_strs(&urdf, path, &toml, &toml_path)
    }

    /// As [`Self::from_urdf`], from text; the paths only name the sources in errors.
    pub fn from_strs(
        urdf: &str,
        urdf_path: &Path,
        toml_text: &str,
        toml_path: &Path,
    ) -> Result<Self, SimError> {
        let geometry = parse_urdf(urdf, urdf_path)?;
        let longitudinal: Longitudinal =
            toml::from_str(toml_text).map_err(|e| SimError::toml(toml_path, toml_text, &e))?;
        check_longitudinal(&longitudinal, toml_path)?;
        Ok(VehicleParams {
            longitudinal,
            ..geometry
        })
    }

    /// Steady-state speed (m/s) at a constant throttle: where drive force
    /// equals resistance (bisection; the resistance is monotone in speed).
    pub fn steady_speed_mps(&self, throttle: f32) -> f32 {
        let (mut lo, mut hi) = (0.0f32, 200.0f32);
        if self.net_force_n(throttle, 0.0) <= 0.0 {
            return 0.0;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if self.net_force_n(throttle, mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// Drive force minus resistance at speed `v` (m/s), v >= 0.
    pub fn net_force_n(&self, throttle: f32, v: f32) -> f32 {
        let l = &self.longitudinal;
        let drive = throttle.clamp(0.0, 1.0) * l.max_drive_force_n;
        drive - self.resistance_n(v)
    }

    /// Rolling + driveline + aerodynamic resistance at speed `v` (m/s).
    pub fn resistance_n(&self, v: f32) -> f32 {
        let l = &self.longitudinal;
        l.rolling_coeff * l.mass_kg * crate::dynamics::GRAVITY
            + l.driveline_damping_n_per_mps * v
            + 0.5 * l.air_density_kg_m3 * l.drag_area_m2 * v * v
    }
}

fn read(path: &Path) -> Result<String, SimError> {
    std::fs::read_to_string(path).map_err(|source| SimError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn check_longitudinal(l: &Longitudinal, path: &Path) -> Result<(), SimError> {
    let fields = [
        ("mass_kg", l.mass_kg, false),
        ("max_drive_force_n", l.max_drive_force_n, false),
        ("rolling_coeff", l.rolling_coeff, true),
        (
            "driveline_damping_n_per_mps",
            l.driveline_damping_n_per_mps,
            true,
        ),
        ("drag_area_m2", l.drag_area_m2, true),
        ("air_density_kg_m3", l.air_density_kg_m3, true),
        ("steer_rate_per_s", l.steer_rate_per_s, false),
    ];
    for (key, v, zero_ok) in fields {
        let ok = v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0));
        if !ok {
            return Err(SimError::BadValue {
                path: path.to_path_buf(),
                key: key.to_string(),
                expected: if zero_ok {
                    "a finite number >= 0"
                } else {
                    "a finite number > 0"
                }
                .to_string(),
                found: v.to_string(),
            });
        }
    }
    Ok(())
}

fn urdf_err(
    path: &Path,
    element: impl Into<String>,
    expected: &str,
    found: impl Into<String>,
) -> SimError {
    SimError::Urdf {
        path: PathBuf::from(path),
        element: element.into(),
        expected: expected.to_string(),
        found: found.into(),
    }
}

/// The geometry part of [`VehicleParams`] (longitudinal left zeroed).
fn parse_urdf(text: &str, path: &Path) -> Result<VehicleParams, SimError> {
    // urdf-rs reports no position for syntax errors; roxmltree does.
    if let Err(e) = roxmltree::Document::parse(text) {
        let pos = e.pos();
        return Err(SimError::Xml {
            path: path.to_path_buf(),
            line: pos.row,
            column: pos.col,
            message: e.to_string(),
        });
    }
    let robot = urdf_rs::read_from_string(text)
        .map_err(|e| urdf_err(path, "<robot>", "a URDF robot", e.to_string()))?;

    let base = robot
        .links
        .iter()
        .find(|l| l.name == "base_link")
        .ok_or_else(|| urdf_err(path, "link \"base_link\"", "a link named base_link", "none"))?;
    let (length_m, width_m, body_x) = base
        .collision
        .iter()
        .find_map(|c| match &c.geometry {
            urdf_rs::Geometry::Box { size } => Some((size.0[0], size.0[1], c.origin.xyz.0[0])),
            _ => None,
        })
        .ok_or_else(|| {
            urdf_err(
                path,
                "link \"base_link\"",
                "a <collision> <box> giving the footprint",
                "none",
            )
        })?;

    // Position of a link in base_link's frame: sum of joint origins up the tree.
    let position = |link: &str| -> Result<[f64; 3], SimError> {
        let mut p = [0.0; 3];
        let mut at = link.to_string();
        for _ in 0..robot.joints.len() + 1 {
            if at == "base_link" {
                return Ok(p);
            }
            let j = robot
                .joints
                .iter()
                .find(|j| j.child.link == at)
                .ok_or_else(|| {
                    urdf_err(
                        path,
                        format!("link {at:?}"),
                        "a joint chain up to base_link",
                        "no parent joint",
                    )
                })?;
            for (k, v) in p.iter_mut().enumerate() {
                *v += j.origin.xyz.0[k];
            }
            at = j.parent.link.clone();
        }
        Err(urdf_err(
            path,
            format!("link {link:?}"),
            "a tree",
            "a joint cycle",
        ))
    };

    let mut steer_limit: Option<f64> = None;
    for j in &robot.joints {
        if j.joint_type == urdf_rs::JointType::Revolute && j.axis.xyz.0[2].abs() > 0.9 {
            let lim = j.limit.upper.min(-j.limit.lower);
            if !(lim.is_finite() && lim > 0.0 && lim < 1.5) {
                return Err(urdf_err(
                    path,
                    format!("joint {:?} <limit>", j.name),
                    "lower < 0 < upper, |limit| in (0, 1.5) rad",
                    format!("lower {} upper {}", j.limit.lower, j.limit.upper),
                ));
            }
            steer_limit = Some(steer_limit.map_or(lim, |s: f64| s.min(lim)));
        }
    }
    let steer_limit = steer_limit.ok_or_else(|| {
        urdf_err(
            path,
            "<joint type=\"revolute\">",
            "steering joints (revolute about z)",
            "none",
        )
    })?;

    let mut wheels = Vec::new();
    for j in robot
        .joints
        .iter()
        .filter(|j| j.joint_type == urdf_rs::JointType::Continuous)
    {
        let link = robot
            .links
            .iter()
            .find(|l| l.name == j.child.link)
            .ok_or_else(|| {
                urdf_err(
                    path,
                    format!("joint {:?}", j.name),
                    "a child link that exists",
                    j.child.link.clone(),
                )
            })?;
        let radius = link
            .collision
            .iter()
            .map(|c| &c.geometry)
            .chain(link.visual.iter().map(|v| &v.geometry))
            .find_map(|g| match g {
                urdf_rs::Geometry::Cylinder { radius, .. } => Some(*radius),
                _ => None,
            })
            .ok_or_else(|| {
                urdf_err(
                    path,
                    format!("link {:?}", link.name),
                    "a wheel <cylinder>",
                    "none",
                )
            })?;
        wheels.push((position(&link.name)?, radius));
    }
    let front: Vec<_> = wheels.iter().filter(|w| w.0[0] > 0.0).collect();
    let rear: Vec<_> = wheels.iter().filter(|w| w.0[0] <= 0.0).collect();
    if front.len() != 2 || rear.len() != 2 {
        return Err(urdf_err(
            path,
            "<joint type=\"continuous\">",
            "two front (x > 0) and two rear wheels",
            format!("{} front, {} rear", front.len(), rear.len()),
        ));
    }
    let mean_x = |ws: &[&([f64; 3], f64)]| ws.iter().map(|w| w.0[0]).sum::<f64>() / ws.len() as f64;
    let (fx, rx) = (mean_x(&front), mean_x(&rear));
    let track = (front[0].0[1] - front[1].0[1]).abs();
    let wheelbase = fx - rx;
    if !(wheelbase > 0.5 && track > 0.3) {
        return Err(urdf_err(
            path,
            "wheel joint origins",
            "wheelbase > 0.5 m and track > 0.3 m",
            format!("wheelbase {wheelbase} m, track {track} m"),
        ));
    }
    Ok(VehicleParams {
        wheelbase_m: wheelbase as f32,
        track_m: track as f32,
        wheel_radius_m: front[0].1 as f32,
        steer_limit_rad: steer_limit as f32,
        length_m: length_m as f32,
        width_m: width_m as f32,
        rear_axle_to_centre_m: (body_x - rx) as f32,
        longitudinal: Longitudinal {
            mass_kg: 0.0,
            max_drive_force_n: 0.0,
            rolling_coeff: 0.0,
            driveline_damping_n_per_mps: 0.0,
            drag_area_m2: 0.0,
            air_density_kg_m3: 0.0,
            steer_rate_per_s: 0.0,
        },
    })
}
