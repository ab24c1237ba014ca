//! `reins bench`: the machine's multiply-accumulate limit on one core, measured in the same
//! run as the runtime's step, so that "how far from the hardware is the step" is one ratio
//! of two figures taken in the same moments.
//!
//! [`MacProbe`] times the dense instruction of the kernel path the runtime chose on int16
//! activations (the exporter's default): `vpdpwssd` on 512 bits (AVX-512 VNNI: 32 MACs),
//! `vpmaddwd` on 256 (AVX2: 16, plus the add) or 128 bits (SSE2: 8), in twelve independent
//! accumulators (more than latency times throughput on the cores we know), operands in
//! registers. No step of the network can do its MACs faster on this core, so
//! `step / (MACs / peak)` is at least 1 and says how much of the step is not
//! multiply-accumulate at the machine's rate (loads, requantisation, tables). A shared VM's
//! speed moves within seconds, so `reins bench` samples the peak between windows of steps
//! and takes the ratio window by window ([`MacProbe::sample`]).

use std::time::Instant;

/// Instructions per timed repeat and accumulator.
const ITERS: usize = 20_000;
/// Repeats; the fastest counts.
const REPEATS: usize = 9;
/// Independent accumulators (chains) per loop iteration.
const CHAINS: usize = 12;

/// The timed loop of one kernel path's dense instruction.
#[derive(Clone, Copy, Debug)]
pub struct MacProbe {
    /// The instruction timed (`vpdpwssd zmm`, ...).
    pub instruction: &'static str,
    /// int16 MACs one instruction does.
    pub macs_per_instruction: u32,
    run: fn() -> i32,
}

impl MacProbe {
    /// The probe of `path` (`KernelPath::name`) on this core; `None` for a path without a SIMD
    /// dense instruction here (`portable`, or a non-x86_64 host).
    pub fn new(path: &str) -> Option<MacProbe> {
        let (instruction, macs_per_instruction, run) = x86::for_path(path)?;
        Some(MacProbe {
            instruction,
            macs_per_instruction,
            run,
        })
    }

    /// Billions of MACs a second in one timed repeat (240,000 instructions: about a tenth of
    /// a millisecond).
    pub fn sample(&self) -> f64 {
        let t = Instant::now();
        std::hint::black_box((self.run)());
        let macs = (ITERS * CHAINS) as f64 * f64::from(self.macs_per_instruction);
        macs / t.elapsed().as_secs_f64() / 1e9
    }

    /// The fastest of [`REPEATS`] samples.
    pub fn peak(&self) -> MacPeak {
        let gmacs = (0..REPEATS).map(|_| self.sample()).fold(0.0, f64::max);
        MacPeak {
            instruction: self.instruction,
            macs_per_instruction: self.macs_per_instruction,
            gmacs,
        }
    }
}

/// One core's multiply-accumulate peak on a kernel path.
#[derive(Clone, Debug, PartialEq)]
pub struct MacPeak {
    /// The instruction timed (`vpdpwssd zmm`, ...).
    pub instruction: &'static str,
    /// int16 MACs one instruction does.
    pub macs_per_instruction: u32,
    /// Billions of MACs a second, the fastest repeat.
    pub gmacs: f64,
}

impl MacPeak {
    /// Microseconds `macs` take at the peak.
    pub fn limit_us(&self, macs: u64) -> f64 {
        macs as f64 / (self.gmacs * 1e3)
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod x86 {
    use super::{CHAINS, ITERS};
    use std::arch::x86_64::*;
    use std::hint::black_box;

    type Entry = (&'static str, u32, fn() -> i32);

    /// The timed loop of `path`, if this CPU runs it.
    pub(super) fn for_path(path: &str) -> Option<Entry> {
        match path {
            "avx512-vnni"
                if is_x86_feature_detected!("avx512f")
                    && is_x86_feature_detected!("avx512vnni") =>
            {
                Some(("vpdpwssd zmm", 32, || {
                    // SAFETY: the CPU has AVX-512F and AVX-512 VNNI (checked above).
                    unsafe { vnni() }
                }))
            }
            "avx2" if is_x86_feature_detected!("avx2") => {
                Some(("vpmaddwd ymm + vpaddd", 16, || {
                    // SAFETY: the CPU has AVX2 (checked above).
                    unsafe { avx2() }
                }))
            }
            "sse2" => Some(("pmaddwd xmm + paddd", 8, || {
                // SAFETY: SSE2 is part of x86_64's baseline.
                unsafe { sse2() }
            })),
            _ => None,
        }
    }

    #[target_feature(enable = "avx512f,avx512vnni")]
    fn vnni() -> i32 {
        let (a, b) = (
            black_box(_mm512_set1_epi16(3)),
            black_box(_mm512_set1_epi16(-5)),
        );
        let mut acc = [_mm512_setzero_si512(); CHAINS];
        for _ in 0..ITERS {
            for r in acc.iter_mut() {
                *r = _mm512_dpwssd_epi32(*r, a, b);
            }
        }
        let s = acc
            .iter()
            .fold(_mm512_setzero_si512(), |s, &r| _mm512_add_epi32(s, r));
        _mm512_reduce_add_epi32(s)
    }

    #[target_feature(enable = "avx2")]
    fn avx2() -> i32 {
        let (a, b) = (
            black_box(_mm256_set1_epi16(3)),
            black_box(_mm256_set1_epi16(-5)),
        );
        let mut acc = [_mm256_setzero_si256(); CHAINS];
        for _ in 0..ITERS {
            for r in acc.iter_mut() {
                *r = _mm256_add_epi32(*r, _mm256_madd_epi16(a, b));
            }
        }
        let s = acc
            .iter()
            .fold(_mm256_setzero_si256(), |s, &r| _mm256_add_epi32(s, r));
        _mm256_extract_epi32::<0>(s)
    }

    #[target_feature(enable = "sse2")]
    fn sse2() -> i32 {
        let (a, b) = (black_box(_mm_set1_epi16(3)), black_box(_mm_set1_epi16(-5)));
        let mut acc = [_mm_setzero_si128(); CHAINS];
        for _ in 0..ITERS {
            for r in acc.iter_mut() {
                *r = _mm_add_epi32(*r, _mm_madd_epi16(a, b));
            }
        }
        let s = acc
            .iter()
            .fold(_mm_setzero_si128(), |s, &r| _mm_add_epi32(s, r));
        _mm_cvtsi128_si32(s)
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod x86 {
    pub(super) fn for_path(_: &str) -> Option<(&'static str, u32, fn() -> i32)> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_peak_of_the_detected_path_is_measured_and_positive() {
        let path = runtime::KernelPath::detect().name();
        match MacProbe::new(path).map(|p| p.peak()) {
            Some(p) => {
                // A loop the compiler folded away would report an impossible rate: no core
                // does 1,000 G int16 MACs a second (two 512-bit VNNI units at 5 GHz: 320).
                assert!(
                    p.gmacs.is_finite() && p.gmacs > 0.1 && p.gmacs < 1000.0,
                    "{p:?}"
                );
                assert!(p.limit_us(3_580_000) > 0.0);
            }
            None if cfg!(target_arch = "x86_64") => {
                panic!("x86_64 always has a dense instruction (SSE2 at least), path {path}")
            }
            None => eprintln!("SKIPPED: no SIMD dense instruction to time on this target"),
        }
    }

    #[test]
    fn a_path_without_a_dense_instruction_has_no_peak() {
        assert!(MacProbe::new("portable").is_none());
        assert!(MacProbe::new("arm-dsp").is_none());
    }
}
