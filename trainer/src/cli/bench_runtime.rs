//! `reins bench`: the runtime's cost per step, on one core, as a distribution.
//!
//! [`runtime_bench`] loads a policy file into a fresh arena, warms up, then times `steps`
//! single steps with `std::time::Instant` (one thread, the caller's). Frames and scalars
//! cycle through a few fixed pseudo-random inputs, so the timing covers varied data; the
//! runtime's cost does not depend on the data, which the spread of the distribution shows.
//! [`RuntimeBench::json_fields`] gives the keys `reins bench --json` prints.
use std::time::Instant;

use runtime::{Policy, FRAME_BYTES};

/// Steps run before timing (caches, branch predictors, frequency ramp-up).
const WARMUP: usize = 100;
/// Distinct inputs cycled through.
const INPUTS: usize = 8;

/// The step-time distribution of one policy file.
#[derive(Clone, Debug, PartialEq)]
pub struct RuntimeBench {
    pub step_us_p50: f64,
    pub step_us_p99: f64,
    pub step_us_max: f64,
    /// Arena the file needs (what a device must reserve).
    pub arena_bytes: usize,
    pub policy_file_bytes: usize,
    pub macs_per_step: u64,
    /// Timed steps.
    pub steps: usize,
}

impl RuntimeBench {
    /// `(key, value)` pairs for `reins bench --json`.
    pub fn json_fields(&self) -> serde_json::Map<String, serde_json::Value> {
        let mut m = serde_json::Map::new();
        let mut put = |k: &str, v: serde_json::Value| {
            m.insert(k.to_string(), v);
        };
        put("runtime_step_us_p50", self.step_us_p50.into());
        put("runtime_step_us_p99", self.step_us_p99.into());
        put("runtime_step_us_max", self.step_us_max.into());
        put("runtime_arena_bytes", self.arena_bytes.into());
        put("policy_file_bytes", self.policy_file_bytes.into());
        put("runtime_macs_per_step", self.macs_per_step.into());
        put("runtime_steps_timed", self.steps.into());
        m
    }
}

/// Times `steps` steps (at least 1) of the policy in `policy_bytes`. Fails only if the file
/// does not load.
pub fn runtime_bench(policy_bytes: &[u8], steps: usize) -> Result<RuntimeBench, runtime::Error> {
    let arena_bytes = Policy::arena_bytes(policy_bytes)?;
    let mut arena = vec![0u8; arena_bytes];
    let mut policy = Policy::new(policy_bytes, &mut arena)?;
    let macs_per_step = policy.file().header.macs_per_step;

    // Fixed pseudo-random inputs (xorshift), including a NaN scalar now and then.
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut frames = vec![[0u8; FRAME_BYTES]; INPUTS];
    for f in frames.iter_mut() {
        f.iter_mut().for_each(|b| *b = next() as u8);
    }
    let scalars: Vec<[f32; 5]> = (0..INPUTS)
        .map(|i| {
            let mut s = [0f32; 5];
            s.iter_mut()
                .for_each(|v| *v = (next() % 2001) as f32 / 1000.0 - 1.0);
            if i == 3 {
                s[1] = f32::NAN;
            }
            s
        })
        .collect();

    for i in 0..WARMUP {
        std::hint::black_box(policy.step(&frames[i % INPUTS], &scalars[i % INPUTS]));
    }
    let steps = steps.max(1);
    let mut us = Vec::with_capacity(steps);
    for i in 0..steps {
        let (f, s) = (&frames[i % INPUTS], &scalars[i % INPUTS]);
        let t = Instant::now();
        std::hint::black_box(policy.step(std::hint::black_box(f), s));
        us.push(t.elapsed().as_secs_f64() * 1e6);
        if i % 1000 == 999 {
            policy.reset(); // episodes end; the first step after a reset is timed too
        }
    }
    us.sort_by(f64::total_cmp);
    let pct = |p: f64| us[((us.len() - 1) as f64 * p).round() as usize];
    Ok(RuntimeBench {
        step_us_p50: pct(0.50),
        step_us_p99: pct(0.99),
        step_us_max: us[us.len() - 1],
        arena_bytes,
        policy_file_bytes: policy_bytes.len(),
        macs_per_step,
        steps,
    })
}
