//! `sim`: a fast 2-D driving simulator on OpenDRIVE maps (CARLA's Town01/02/07
//! or the project's own default map), with a URDF vehicle, bird's-eye-view
//! frames and the paper's reward. It knows nothing of action spaces or
//! networks: it takes a continuous [`Command`] (steer in [-1, 1], throttle in
//! [0, 1]) and returns an [`Observation`], the [`RewardTerms`] and a
//! [`Termination`].
//!
//! Principal types:
//! - [`Map`]: an OpenDRIVE file baked by `xodr` into travel-direction lanes and
//!   a semantic [`map::Raster`] of the whole town (built once at load; one
//!   surface per level where roads cross at different heights); [`maps`]
//!   finds the built-in default and feature maps and CARLA's towns by name;
//! - [`RouteSet`] / [`Route`]: named routes from a TOML file per map, resolved
//!   in the map's lane graph ([`RouteCategory`] as in the paper's tables);
//! - [`VehicleParams`]: wheelbase, track, wheel radius, steering limit and
//!   footprint from a URDF, mass and longitudinal constants from a TOML;
//! - [`Env`]: `reset(route, seed)` / `step(command)` with [`EnvConfig`];
//!   deterministic, with an exact [`EnvState`] snapshot;
//! - [`driver`]: the reference pure-pursuit driver; [`picture`]: map and frame
//!   PNGs; [`bench`](mod@bench): the steps-per-second figure for `reins bench`.
//! - [`junction_outcome`]: what a driver did at each junction of a route
//!   (route exit, other exit, left the road, stopped, not reached);
//! - [`random_route`]: seeded random routes through the lane graph, for
//!   training a generalist policy.
//!
//! Frames: [`bev`] documents the colours, the scale (0.5 m per pixel, 32 m
//! across) and the layout (ego-centred, heading up).
//!
//! Choices where the paper is silent (each a named setting or constant):
//! - steer +1 is full right (CARLA's sign), scaled by the URDF steering limit
//!   (70 degrees, CARLA's default); the actuator is rate-limited to 2.0/s;
//! - no brake; throttle 0.2 settles at about 17 km/h, throttle 0 coasts to a
//!   stop ([`vehicle`] documents the force balance);
//! - the distance to goal is measured along the route (progress on a winding
//!   route is then monotone), the goal radius is straight-line;
//! - collision: a footprint corner, moved 0.3 m inward, off the drivable
//!   raster (road, shoulder, parking, markings; the lane-type table is in
//!   [`map`]'s raster), read at the car's level; there are no obstacles;
//! - lane invasion: the footprint's lateral extent crosses the route lane's
//!   edge, counted once per crossing, not inside junctions (no markings);
//! - excessive offset 3 m, overspeed 50 km/h, start noise ±0.5 m / ±0.1 rad
//!   when enabled ([`EnvConfig`]).
#![forbid(unsafe_code)]

pub mod bench;
pub mod bev;
pub mod driver;
pub mod dynamics;
pub mod env;
pub mod error;
pub mod junction;
pub mod junction_outcome;
pub mod map;
pub mod maps;
pub mod math;
#[cfg(feature = "pictures")]
pub mod picture;
#[cfg(feature = "pictures")]
pub mod picture_junction;
pub mod random_route;
pub mod reward;
pub mod route;
pub mod track;
pub mod vehicle;

pub use env::{Command, Env, EnvConfig, EnvState, Observation, Step, StepInfo};
pub use error::SimError;
pub use map::Map;
pub use reward::{RewardTerms, Termination};
pub use route::{Pose, Route, RouteCategory, RouteSet};
pub use vehicle::VehicleParams;
