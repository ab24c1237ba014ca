//! Determinism: the same route and seed give the same trajectory bit for bit,
//! and a snapshot restores exactly.
//!
//! `trajectory_digest_is_pinned` hashes (FNV-1a 64) every step's pose, speed,
//! scalars, reward terms, termination and frame bytes over 400 steps of the
//! reference driver with a scripted weave, start noise on. If it fails, the simulator's behaviour changed: the
//! dynamics, a reward term, the raster, the BEV layout, the route geometry or
//! the RNG use. If the change was intended, say so in the commit and update
//! `PINNED` to the value the failure prints (run
//! `cargo test -p sim --test determinism -- --nocapture`). The simulator's
//! trigonometry is the `libm` crate's (`sim::math`), not the platform's, so the
//! digest does not depend on the C library, except through the map import: the
//! `xodr` crate bakes the default map's arcs with the platform's functions.
mod common;

use std::sync::Arc;

use sim::{Command, Env, EnvConfig, Map, Step, VehicleParams};

const PINNED: u64 = 0x6109_7130_7254_0cae;

struct Fnv(u64);
impl Fnv {
    fn eat(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }
    fn step(&mut self, s: &Step) {
        let i = &s.info;
        for v in [i.pose.x, i.pose.y, i.pose.yaw] {
            self.eat(&v.to_bits().to_le_bytes());
        }
        let r = &s.reward;
        for v in [
            i.speed_kmh,
            i.lane_offset_m,
            r.lane,
            r.heading,
            r.speed,
            r.lane_invasion,
            r.goal_progress,
            r.total,
        ] {
            self.eat(&v.to_bits().to_le_bytes());
        }
        for v in s.obs.scalars {
            self.eat(&v.to_bits().to_le_bytes());
        }
        self.eat(format!("{:?}", s.done).as_bytes());
        self.eat(&s.obs.frame[..]);
    }
}

/// The reference driver with a scripted weave on top, so the drive stays on
/// the road but exercises offsets, heading errors and throttle changes.
fn command(env: &Env, k: u32) -> Command {
    let route = env.route().unwrap();
    let base = sim::driver::PurePursuit::new(route).command(env);
    Command {
        steer: base.steer + 0.05 * sim::math::sin(k as f64 * 0.07) as f32,
        throttle: if (k / 40).is_multiple_of(2) {
            base.throttle
        } else {
            0.2
        },
    }
}

fn noisy_env(map: &Arc<Map>) -> Env {
    Env::new(
        map.clone(),
        VehicleParams::default(),
        EnvConfig {
            start_noise: true,
            ..EnvConfig::default()
        },
    )
}

fn digest(map: &Arc<Map>, seed: u64, steps: u32) -> (u64, u32) {
    let routes = common::routes(map);
    let route = routes.get("A").unwrap();
    let mut env = noisy_env(map);
    env.reset(route, seed);
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    let mut n = 0;
    for k in 0..steps {
        let s = env.step(command(&env, k));
        h.step(&s);
        n += 1;
        if s.done.is_some() {
            break;
        }
    }
    (h.0, n)
}

#[test]
fn same_seed_same_trajectory_other_seed_other_start() {
    let map = common::default_map();
    let a = digest(&map, 7, 300);
    assert_eq!(a, digest(&map, 7, 300));
    assert_ne!(
        a.0,
        digest(&map, 8, 300).0,
        "start noise depends on the seed"
    );
}

#[test]
fn trajectory_digest_is_pinned() {
    let map = common::default_map();
    let (d, n) = digest(&map, 42, 400);
    println!("digest {d:#018x} over {n} steps");
    assert_eq!(n, 400, "the scripted drive stays on the road for 400 steps");
    assert_eq!(
        d, PINNED,
        "trajectory digest changed: {d:#018x} (see the module doc)"
    );
}

#[test]
fn snapshot_restore_continues_bit_for_bit() {
    let map = common::default_map();
    let routes = common::routes(&map);
    let route = routes.get("C").unwrap();
    let mut env = noisy_env(&map);
    env.reset(route, 3);
    for k in 0..120 {
        env.step(command(&env, k));
    }
    let snap = env.state();
    // Through JSON, as a checkpoint on disk would go.
    let json = serde_json::to_string(&snap).unwrap();
    let back: sim::EnvState = serde_json::from_str(&json).unwrap();
    assert_eq!(back, snap);
    let first: Vec<Step> = (120..260).map(|k| env.step(command(&env, k))).collect();
    // A fresh env (as in a new process) resumes from the snapshot.
    let mut other = noisy_env(&map);
    other.resume(route, &back);
    let second: Vec<Step> = (120..260).map(|k| other.step(command(&other, k))).collect();
    assert!(first.iter().all(|s| s.done.is_none()), "still driving");
    // restore() on a running env rewinds it exactly too.
    other.restore(&back);
    let third: Vec<Step> = (120..260).map(|k| other.step(command(&other, k))).collect();
    assert_eq!(first, third);
    assert_eq!(first, second);
}
