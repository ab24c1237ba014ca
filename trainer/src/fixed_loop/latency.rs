//! Deadline accounting of the fixed-rate loop: per-step compute time of `Policy::step`,
//! the whole cycle's time, deadline misses, and a latency histogram.
//!
//! A step *misses* its deadline when its cycle (observation in hand -> runtime step -> sim
//! step -> log write) ends more than one period after the cycle's scheduled start: the
//! strict reading, since on a vehicle the command must be out before the next frame. With
//! `--realtime` the schedule is the wall clock; without, each cycle is judged on its own
//! duration (simulated time waits for nobody).

use std::collections::BTreeMap;
use std::fmt::Write as _;

/// Upper bounds (exclusive, µs) of the histogram buckets; one more bucket takes the rest.
pub const BUCKETS_US: [u64; 12] = [
    10, 20, 50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000, 20_000, 100_000,
];

/// Running latency figures of one `reins run`.
#[derive(Clone, Debug)]
pub struct Latency {
    period_ns: u64,
    /// Compute time of every step (ns); kept whole for exact percentiles (8 bytes a step).
    compute_ns: Vec<u64>,
    cycle_max_ns: u64,
    cycle_sum_ns: u128,
    misses: u64,
}

/// The figures a run prints and stores.
#[derive(Clone, Debug, PartialEq)]
pub struct LatencySummary {
    pub hz: f64,
    pub period_ns: u64,
    pub steps: u64,
    pub misses: u64,
    pub compute_min_ns: u64,
    pub compute_mean_ns: u64,
    pub compute_p50_ns: u64,
    pub compute_p90_ns: u64,
    pub compute_p99_ns: u64,
    pub compute_max_ns: u64,
    pub cycle_mean_ns: u64,
    pub cycle_max_ns: u64,
    /// Step counts per bucket of [`BUCKETS_US`] (one longer: the last is "above").
    pub histogram: Vec<u64>,
}

impl Latency {
    pub fn new(hz: f64) -> Latency {
        Latency {
            period_ns: (1e9 / hz).round() as u64,
            compute_ns: Vec::new(),
            cycle_max_ns: 0,
            cycle_sum_ns: 0,
            misses: 0,
        }
    }

    /// The control period (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Records one step: the runtime's compute time, the whole cycle's time, and whether the
    /// step missed its deadline (the caller knows the schedule).
    pub fn record(&mut self, compute_ns: u64, cycle_ns: u64, missed: bool) {
        self.compute_ns.push(compute_ns);
        self.cycle_max_ns = self.cycle_max_ns.max(cycle_ns);
        self.cycle_sum_ns += u128::from(cycle_ns);
        self.misses += u64::from(missed);
    }

    pub fn summary(&self) -> LatencySummary {
        let mut s = self.compute_ns.clone();
        s.sort_unstable();
        let n = s.len() as u64;
        // Nearest-rank percentile: the smallest sample with at least p% at or below it.
        let pct = |p: u64| -> u64 {
            if s.is_empty() {
                return 0;
            }
            let rank = (p * n).div_ceil(100).max(1);
            s[(rank - 1) as usize]
        };
        let mut histogram = vec![0u64; BUCKETS_US.len() + 1];
        for &x in &s {
            let b = BUCKETS_US
                .iter()
                .position(|&hi| x < hi * 1000)
                .unwrap_or(BUCKETS_US.len());
            histogram[b] += 1;
        }
        let sum: u128 = s.iter().map(|&x| u128::from(x)).sum();
        let mean = |total: u128| {
            if n == 0 {
                0
            } else {
                (total / u128::from(n)) as u64
            }
        };
        LatencySummary {
            hz: 1e9 / self.period_ns as f64,
            period_ns: self.period_ns,
            steps: n,
            misses: self.misses,
            compute_min_ns: s.first().copied().unwrap_or(0),
            compute_mean_ns: mean(sum),
            compute_p50_ns: pct(50),
            compute_p90_ns: pct(90),
            compute_p99_ns: pct(99),
            compute_max_ns: s.last().copied().unwrap_or(0),
            cycle_mean_ns: mean(self.cycle_sum_ns),
            cycle_max_ns: self.cycle_max_ns,
            histogram,
        }
    }
}

/// `[lo, hi)` label of histogram bucket `i`, in µs.
pub fn bucket_label(i: usize) -> String {
    let lo = if i == 0 { 0 } else { BUCKETS_US[i - 1] };
    match BUCKETS_US.get(i) {
        Some(hi) => format!("{lo}-{hi} us"),
        None => format!(">= {lo} us"),
    }
}

fn us(ns: u64) -> String {
    format!("{:.1} us", ns as f64 / 1000.0)
}

impl LatencySummary {
    /// The `reins.summary` record's entries.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        for (k, v) in [
            ("steps", self.steps),
            ("deadline_misses", self.misses),
            ("period_ns", self.period_ns),
            ("compute_min_ns", self.compute_min_ns),
            ("compute_mean_ns", self.compute_mean_ns),
            ("compute_p50_ns", self.compute_p50_ns),
            ("compute_p90_ns", self.compute_p90_ns),
            ("compute_p99_ns", self.compute_p99_ns),
            ("compute_max_ns", self.compute_max_ns),
            ("cycle_mean_ns", self.cycle_mean_ns),
            ("cycle_max_ns", self.cycle_max_ns),
        ] {
            m.insert(k.to_string(), v.to_string());
        }
        m.insert("hz".into(), self.hz.to_string());
        // An array in bucket order (a JSON object's keys would sort as text).
        let hist: Vec<serde_json::Value> = (0..self.histogram.len())
            .filter(|&i| self.histogram[i] > 0)
            .map(|i| {
                serde_json::json!({
                    "from_us": if i == 0 { 0 } else { BUCKETS_US[i - 1] },
                    "to_us": BUCKETS_US.get(i),
                    "steps": self.histogram[i],
                })
            })
            .collect();
        m.insert(
            "compute_histogram".into(),
            serde_json::Value::Array(hist).to_string(),
        );
        m
    }

    /// The text `reins run` prints at the end.
    pub fn render(&self) -> String {
        let mut o = String::new();
        let _ = writeln!(
            o,
            "deadline: {} Hz ({} period): {} of {} steps missed ({:.2}%)",
            self.hz,
            us(self.period_ns),
            self.misses,
            self.steps,
            if self.steps == 0 {
                0.0
            } else {
                100.0 * self.misses as f64 / self.steps as f64
            }
        );
        let _ = writeln!(
            o,
            "runtime step: min {}  mean {}  p50 {}  p90 {}  p99 {}  max {}",
            us(self.compute_min_ns),
            us(self.compute_mean_ns),
            us(self.compute_p50_ns),
            us(self.compute_p90_ns),
            us(self.compute_p99_ns),
            us(self.compute_max_ns)
        );
        let _ = writeln!(
            o,
            "whole cycle (runtime + sim + log): mean {}  max {}",
            us(self.cycle_mean_ns),
            us(self.cycle_max_ns)
        );
        let top = self.histogram.iter().copied().max().unwrap_or(0).max(1);
        let first = self.histogram.iter().position(|&c| c > 0).unwrap_or(0);
        let last = self.histogram.iter().rposition(|&c| c > 0).unwrap_or(0);
        let _ = writeln!(o, "runtime step latency histogram:");
        for i in first..=last {
            let c = self.histogram[i];
            let bar = "#".repeat(((c * 40).div_ceil(top)) as usize);
            let _ = writeln!(o, "  {:>16} {:>7}  {bar}", bucket_label(i), c);
        }
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_histogram_and_misses() {
        let mut l = Latency::new(10.0);
        assert_eq!(l.period_ns(), 100_000_000);
        for i in 1..=100u64 {
            // 1..100 µs of compute; the last cycle overran.
            l.record(i * 1000, i * 2000, i == 100);
        }
        let s = l.summary();
        assert_eq!(s.steps, 100);
        assert_eq!(s.misses, 1);
        assert_eq!(
            (
                s.compute_min_ns,
                s.compute_p50_ns,
                s.compute_p99_ns,
                s.compute_max_ns
            ),
            (1000, 50_000, 99_000, 100_000)
        );
        assert_eq!(s.compute_mean_ns, 50_500);
        assert_eq!(s.cycle_max_ns, 200_000);
        // 1..9 µs in [0,10), 10..19 in [10,20), 20..49, 50..99, and 100 in [100,200).
        assert_eq!(&s.histogram[..5], &[9, 10, 30, 50, 1]);
        assert_eq!(s.histogram.iter().sum::<u64>(), 100);
        let m = s.to_map();
        assert_eq!(m["deadline_misses"], "1");
        assert!(m["compute_histogram"].starts_with(r#"[{"from_us":0,"steps":9,"to_us":10},"#));
        assert!(s.render().contains("1 of 100 steps missed"));
    }

    #[test]
    fn empty_run_has_zero_figures() {
        let s = Latency::new(10.0).summary();
        assert_eq!((s.steps, s.compute_p99_ns, s.compute_mean_ns), (0, 0, 0));
        assert!(s.render().contains("0 of 0 steps"));
    }
}
