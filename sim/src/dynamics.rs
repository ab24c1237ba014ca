//! The reference vehicle step: a steering actuator with a rate limit, a
//! longitudinal force balance (no brake) and a kinematic bicycle about the
//! body centre, integrated at the midpoint heading.
//!
//! Sign convention: steer +1 is full right, as in CARLA and the paper; the map
//! frame is OpenDRIVE's (x east, y north, yaw counter-clockwise), so a right
//! turn decreases yaw.

use nalgebra::{Matrix2, Rotation2, Vector2};
use serde::{Deserialize, Serialize};

use crate::vehicle::VehicleParams;

/// Standard gravity (m/s²).
pub const GRAVITY: f32 = 9.81;

/// The car's dynamic state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleState {
    /// Body centre, map frame (m).
    pub position: [f64; 2],
    /// Heading (rad, counter-clockwise).
    pub yaw: f64,
    /// Forward speed (m/s), never negative.
    pub speed: f64,
    /// Actuated steer in [-1, 1] (the wheel angle over the steering limit).
    pub steer: f64,
    /// Throttle applied in the last step.
    pub throttle: f64,
}

impl VehicleState {
    /// At rest at `position`, heading `yaw`, wheels straight.
    pub fn at_rest(position: [f64; 2], yaw: f64) -> Self {
        VehicleState {
            position,
            yaw,
            speed: 0.0,
            steer: 0.0,
            throttle: 0.0,
        }
    }

    /// The footprint's corners (front-left, front-right, rear-right, rear-left),
    /// shrunk by `margin` on every side, in the map frame.
    pub fn corners(&self, v: &VehicleParams, margin: f64) -> [[f64; 2]; 4] {
        let rot = rotation(self.yaw);
        let c = Vector2::new(self.position[0], self.position[1]);
        let hl = f64::from(v.length_m) * 0.5 - margin;
        let hw = f64::from(v.width_m) * 0.5 - margin;
        [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)].map(|(f, l)| {
            let p = c + rot * Vector2::new(f, l);
            [p.x, p.y]
        })
    }
}

/// `Rotation2::new(angle)` with the sine and cosine from `crate::math` (nalgebra's own calls
/// the platform's C library, whose last bits differ between platforms).
fn rotation(angle: f64) -> Rotation2<f64> {
    let (s, c) = crate::math::sin_cos(angle);
    Rotation2::from_matrix_unchecked(Matrix2::new(c, -s, s, c))
}

/// Advances `s` by `dt` seconds under the command (steer in [-1, 1], throttle in [0, 1]).
pub fn step(s: &mut VehicleState, v: &VehicleParams, steer_cmd: f64, throttle: f64, dt: f64) {
    let lon = &v.longitudinal;
    let steer_cmd = if steer_cmd.is_finite() {
        steer_cmd.clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let throttle = if throttle.is_finite() {
        throttle.clamp(0.0, 1.0)
    } else {
        0.0
    };

    // Actuator: the wheels move toward the command at a bounded rate.
    let max_delta = f64::from(lon.steer_rate_per_s) * dt;
    s.steer = (s.steer + (steer_cmd - s.steer).clamp(-max_delta, max_delta)).clamp(-1.0, 1.0);
    s.throttle = throttle;

    // Longitudinal: semi-implicit Euler; speed cannot go negative (no reverse,
    // rolling resistance only opposes motion).
    let v0 = s.speed;
    let force = f64::from(v.net_force_n(throttle as f32, v0 as f32));
    let v1 = (v0 + force / f64::from(lon.mass_kg) * dt).max(0.0);
    s.speed = v1;

    // Kinematic bicycle about the body centre: slip angle beta at the centre.
    let delta = -s.steer * f64::from(v.steer_limit_rad); // right steer = negative (clockwise) wheel angle
    let lr = f64::from(v.rear_axle_to_centre_m);
    let wb = f64::from(v.wheelbase_m);
    let beta = crate::math::atan(lr / wb * crate::math::tan(delta));
    let v_avg = 0.5 * (v0 + v1);
    let dyaw = v_avg / lr * crate::math::sin(beta) * dt;
    let heading = s.yaw + beta + 0.5 * dyaw;
    let d = rotation(heading) * Vector2::new(v_avg * dt, 0.0);
    s.position = [s.position[0] + d.x, s.position[1] + d.y];
    s.yaw = crate::track::wrap(s.yaw + dyaw);
}
