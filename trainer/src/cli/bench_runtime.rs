//! `reins bench`: the runtime's cost per step, on one core, as a distribution.
//!
//! [`runtime_bench`] loads a policy file into a fresh arena, warms up, then times `steps`
//! single steps with `std::time::Instant` (one thread, the caller's, pinned to the CPU it runs
//! on for the duration: `runtime_pinned_cpu`). Frames and scalars
//! cycle through a few fixed pseudo-random inputs, so the timing covers varied data; the
//! runtime's cost does not depend on the data, which the spread of the distribution shows.
//! A second pass with `Policy::step_observed` times every op and sums the medians per op
//! kind (stem, pointwise, depthwise, FC, Conv1D, tables, ...), the host's counterpart of the
//! embedded check's instructions per op kind.
//! [`RuntimeBench::json_fields`] gives the keys `reins bench --json` prints, the kernel path
//! the policy chose for this CPU (`runtime_kernel_path`: `avx2`, `sse2`, ...) among them,
//! and that path's multiply-accumulate limit on the same core in the same minutes
//! ([`super::bench_peak`]): `runtime_mac_limit_us` (the step's MACs at the fastest peak
//! sample) and `runtime_step_over_mac_limit` (the step over its limit, window by window).
use std::time::Instant;

use runtime::{Policy, FRAME_BYTES};

use super::bench_peak::{MacPeak, MacProbe};

/// Steps run before timing (caches, branch predictors, frequency ramp-up).
const WARMUP: usize = 100;
/// Distinct inputs cycled through.
const INPUTS: usize = 8;
/// Steps between two samples of the MAC peak.
const WINDOW: usize = 25;

/// The step-time distribution of one policy file.
#[derive(Clone, Debug, PartialEq)]
pub struct RuntimeBench {
    /// The kernel path the policy chose on this CPU (`Policy::kernel_path`).
    pub kernel_path: &'static str,
    /// The CPU the timed steps were pinned to (`None`: pinning unavailable here).
    pub pinned_cpu: Option<usize>,
    pub step_us_p50: f64,
    pub step_us_p99: f64,
    pub step_us_max: f64,
    /// Arena the file needs (what a device must reserve).
    pub arena_bytes: usize,
    pub policy_file_bytes: usize,
    pub macs_per_step: u64,
    /// Timed steps.
    pub steps: usize,
    /// Median microseconds a step spends in each op kind, in the file's op order.
    pub op_kind_us: Vec<(&'static str, f64)>,
    /// The kernel path's multiply-accumulate peak on the pinned core (`None`: no SIMD dense
    /// instruction on this path).
    pub mac_peak: Option<MacPeak>,
    /// The median over windows of [`WINDOW`] steps of the window's median step over the MAC
    /// limit of a peak sample taken right after it: how far the step is from the core's
    /// multiply-accumulate rate, with the VM's moving speed in both figures alike.
    pub step_over_mac_limit: Option<f64>,
}

impl RuntimeBench {
    /// `(key, value)` pairs for `reins bench --json`.
    pub fn json_fields(&self) -> serde_json::Map<String, serde_json::Value> {
        let mut m = serde_json::Map::new();
        let mut put = |k: &str, v: serde_json::Value| {
            m.insert(k.to_string(), v);
        };
        put("runtime_kernel_path", self.kernel_path.into());
        put("runtime_pinned_cpu", self.pinned_cpu.into());
        put("runtime_step_us_p50", self.step_us_p50.into());
        put("runtime_step_us_p99", self.step_us_p99.into());
        put("runtime_step_us_max", self.step_us_max.into());
        put("runtime_arena_bytes", self.arena_bytes.into());
        put("policy_file_bytes", self.policy_file_bytes.into());
        put("runtime_macs_per_step", self.macs_per_step.into());
        put("runtime_steps_timed", self.steps.into());
        for (kind, us) in &self.op_kind_us {
            put(&format!("runtime_op_us_{kind}"), (*us).into());
        }
        if let Some(p) = &self.mac_peak {
            let limit = p.limit_us(self.macs_per_step);
            put("runtime_mac_instruction", p.instruction.into());
            put("runtime_mac_peak_gmacs", p.gmacs.into());
            put("runtime_mac_limit_us", limit.into());
            put(
                "runtime_step_over_mac_limit",
                self.step_over_mac_limit.into(),
            );
        }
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

    // On one CPU for the timings (and the per-op pass); the affinity comes back at the end.
    let pin = super::pin::Pinned::current_cpu();
    for i in 0..WARMUP {
        std::hint::black_box(policy.step(&frames[i % INPUTS], &scalars[i % INPUTS]));
    }
    let steps = steps.max(1);
    let probe = MacProbe::new(policy.kernel_path().name());
    let mut us = Vec::with_capacity(steps);
    // Per window of steps: its median step over the MAC limit of the peak sampled after it.
    let mut over_limit = Vec::with_capacity(steps / WINDOW + 1);
    for i in 0..steps {
        let (f, s) = (&frames[i % INPUTS], &scalars[i % INPUTS]);
        let t = Instant::now();
        std::hint::black_box(policy.step(std::hint::black_box(f), s));
        us.push(t.elapsed().as_secs_f64() * 1e6);
        if i % 1000 == 999 {
            policy.reset(); // episodes end; the first step after a reset is timed too
        }
        if let Some(p) = probe.filter(|_| i % WINDOW == WINDOW - 1 || i + 1 == steps) {
            let mut w = us[i - i % WINDOW..].to_vec();
            w.sort_by(f64::total_cmp);
            over_limit.push(w[w.len() / 2] * p.sample() * 1e3 / macs_per_step.max(1) as f64);
        }
    }
    us.sort_by(f64::total_cmp);
    over_limit.sort_by(f64::total_cmp);
    let pct = |p: f64| us[((us.len() - 1) as f64 * p).round() as usize];
    let op_kind_us = op_kinds(&mut policy, &frames, &scalars, steps.min(500));
    let mac_peak = probe.map(|p| p.peak());
    let step_over_mac_limit = over_limit.get(over_limit.len() / 2).copied();
    let pinned_cpu = pin.cpu;
    drop(pin);
    Ok(RuntimeBench {
        kernel_path: policy.kernel_path().name(),
        pinned_cpu,
        step_us_p50: pct(0.50),
        step_us_p99: pct(0.99),
        step_us_max: us[us.len() - 1],
        arena_bytes,
        policy_file_bytes: policy_bytes.len(),
        macs_per_step,
        steps,
        op_kind_us,
        mac_peak,
        step_over_mac_limit,
    })
}

/// The kind of every op of the file (`Conv2d` is the stem: the only dense 3x3 conv).
fn kind_names(policy: &Policy) -> Vec<&'static str> {
    policy
        .file()
        .ops()
        .map(|op| match model_format::op_name(op) {
            "Conv2d" => "Stem",
            k => k,
        })
        .collect()
}

/// Median time per op over `steps` observed steps, summed per op kind (microseconds).
fn op_kinds(
    policy: &mut Policy,
    frames: &[[u8; FRAME_BYTES]],
    scalars: &[[f32; 5]],
    steps: usize,
) -> Vec<(&'static str, f64)> {
    let kinds = kind_names(policy);
    let mut per_op: Vec<Vec<f64>> = vec![Vec::with_capacity(steps); kinds.len()];
    for i in 0..steps.max(1) {
        let mut last = Instant::now();
        policy.step_observed(&frames[i % INPUTS], &scalars[i % INPUTS], |op| {
            let now = Instant::now();
            if let Some(v) = per_op.get_mut(op) {
                v.push((now - last).as_secs_f64() * 1e6);
            }
            last = now;
        });
    }
    let mut out: Vec<(&'static str, f64)> = Vec::new();
    for (kind, mut v) in kinds.into_iter().zip(per_op) {
        if v.is_empty() {
            continue;
        }
        v.sort_by(f64::total_cmp);
        let median = v[v.len() / 2];
        match out.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, t)) => *t += median,
            None => out.push((kind, median)),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_step_is_slower_than_its_mac_limit_window_by_window() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fixtures/embedded/paper-rel-0.5.rpol"
        );
        let file = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let b = runtime_bench(&file, 60).expect("the fixture loads");
        let fields = b.json_fields();
        assert_eq!(b.steps, 60);
        match (&b.mac_peak, b.step_over_mac_limit) {
            (Some(p), Some(over)) => {
                // A step faster than the core's MAC rate: the probe counts MACs it does not
                // do, or a window's ratio is taken upside down.
                assert!(over > 1.0, "step over MAC limit {over}, peak {p:?}");
                assert!(fields.contains_key("runtime_mac_limit_us"));
            }
            (None, None) if cfg!(target_arch = "x86_64") => {
                panic!("x86_64 has a dense instruction on every kernel path it picks")
            }
            (None, None) => eprintln!("SKIPPED: no MAC limit on this target's kernel path"),
            other => panic!("a peak without its ratio, or the reverse: {other:?}"),
        }
    }
}
