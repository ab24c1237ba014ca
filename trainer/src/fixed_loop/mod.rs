//! The fixed-rate control loop of `reins run`: the simulator driven by the integer runtime
//! (`runtime::Policy`, never the trainer's float network), one decision per period.
//!
//! Each cycle: `Policy::step(newest frame, scalars)` -> the decision's absolute steer and
//! throttle go to `Env::step` -> the [`Recorder`] gets the step (observation, decision,
//! compute time, reward, pose). The simulator's `dt` should be the period (the CLI sets it),
//! so simulated time and the control rate agree. [`latency`] keeps the deadline figures.
//!
//! A `stop` flag (Ctrl-C) is checked once per cycle: the episode in progress ends as
//! `interrupted` and the loop returns normally, so the caller can finish the log.

pub mod latency;
pub mod log_sink;
pub mod session;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use runtime::{Decision, Policy};
use sim::{Command, Env, Route, Step};

pub use latency::{Latency, LatencySummary};

/// How `reins run` runs.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopConfig {
    /// Control rate (Hz).
    pub hz: f64,
    pub episodes: u32,
    /// Cut an episode after this many steps (ending `max_steps`).
    pub max_steps: Option<u32>,
    /// Wait for each step's wall-clock deadline instead of running flat out.
    pub realtime: bool,
    /// Episode `e` resets the simulator with `seed + e`.
    pub seed: u64,
}

/// One cycle, as handed to the [`Recorder`].
pub struct StepView<'a> {
    pub episode: u32,
    pub index: u32,
    /// Simulated time at the observation (ns since the run began).
    pub log_time: u64,
    /// What the runtime was given.
    pub frame: &'a [u8; runtime::FRAME_BYTES],
    pub scalars: &'a [f32; 5],
    pub decision: &'a Decision,
    pub compute_ns: u64,
    /// What the simulator returned for the decision.
    pub step: &'a Step,
    /// Why the episode ends at this step, if it does.
    pub ending: Option<&'a str>,
}

/// How an episode ended.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeEnd {
    pub episode: u32,
    pub steps: u32,
    /// `sim::Termination::name`, `max_steps` or `interrupted`.
    pub ending: String,
    pub episode_return: f32,
    /// Simulated time after the last step (ns since the run began).
    pub log_time: u64,
}

/// Where the loop's steps go (the MCAP log, or nowhere).
pub trait Recorder {
    type Error;
    fn episode_start(
        &mut self,
        log_time: u64,
        episode: u32,
        route: &str,
        seed: u64,
    ) -> Result<(), Self::Error>;
    fn step(&mut self, s: &StepView<'_>) -> Result<(), Self::Error>;
    fn episode_end(&mut self, e: &EpisodeEnd, route: &str, seed: u64) -> Result<(), Self::Error>;
}

/// A recorder that keeps nothing (a run without `--log`).
pub struct NoLog;

impl Recorder for NoLog {
    type Error = std::convert::Infallible;
    fn episode_start(&mut self, _: u64, _: u32, _: &str, _: u64) -> Result<(), Self::Error> {
        Ok(())
    }
    fn step(&mut self, _: &StepView<'_>) -> Result<(), Self::Error> {
        Ok(())
    }
    fn episode_end(&mut self, _: &EpisodeEnd, _: &str, _: u64) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct LoopReport {
    pub episodes: Vec<EpisodeEnd>,
    pub latency: Latency,
    /// The stop flag ended the run early.
    pub interrupted: bool,
}

/// Runs `cfg.episodes` episodes of `route`. `progress(total steps so far, episode)` is called
/// after every step (cheap; the caller decides how often to draw).
pub fn run_loop<R: Recorder>(
    env: &mut Env,
    route: &Route,
    policy: &mut Policy<'_>,
    cfg: &LoopConfig,
    stop: &AtomicBool,
    rec: &mut R,
    mut progress: impl FnMut(u64, u32),
) -> Result<LoopReport, R::Error> {
    let mut latency = Latency::new(cfg.hz);
    let period_ns = latency.period_ns();
    let period = Duration::from_nanos(period_ns);
    let mut report_eps = Vec::new();
    let mut tick: u64 = 0;
    let mut interrupted = false;
    // Realtime schedule: cycle k of the run starts at `start + k * period`.
    let mut next_start = Instant::now();
    for episode in 0..cfg.episodes {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        let seed = cfg.seed.wrapping_add(u64::from(episode));
        rec.episode_start(tick * period_ns, episode, &route.name, seed)?;
        let mut obs = env.reset(route, seed);
        policy.reset();
        let mut ret = 0.0f32;
        let mut index: u32 = 0;
        let ending = loop {
            let cycle_start = if cfg.realtime {
                let now = Instant::now();
                if next_start > now {
                    std::thread::sleep(next_start - now);
                }
                next_start
            } else {
                Instant::now()
            };
            let t0 = Instant::now();
            let decision = policy.step(&obs.frame, &obs.scalars);
            let compute_ns = t0.elapsed().as_nanos() as u64;
            let step = env.step(Command {
                steer: decision.steer,
                throttle: decision.throttle,
            });
            ret += step.reward.total;
            let stopping = stop.load(Ordering::Relaxed);
            let ending: Option<String> = match (step.done, stopping) {
                (Some(t), _) => Some(t.name().to_string()),
                (None, true) => Some("interrupted".to_string()),
                (None, false) if cfg.max_steps.is_some_and(|m| index + 1 >= m) => {
                    Some("max_steps".to_string())
                }
                _ => None,
            };
            rec.step(&StepView {
                episode,
                index,
                log_time: tick * period_ns,
                frame: &obs.frame,
                scalars: &obs.scalars,
                decision: &decision,
                compute_ns,
                step: &step,
                ending: ending.as_deref(),
            })?;
            let done_at = Instant::now();
            let cycle_ns = done_at.duration_since(t0).as_nanos() as u64;
            let missed = if cfg.realtime {
                done_at > cycle_start + period
            } else {
                cycle_ns > period_ns
            };
            latency.record(compute_ns, cycle_ns, missed);
            if cfg.realtime {
                // After an overrun, skip the periods already gone rather than bursting to
                // catch up: the next cycle starts at the next period boundary.
                next_start = cycle_start + period;
                while next_start < done_at {
                    next_start += period;
                }
            }
            tick += 1;
            index += 1;
            progress(tick, episode);
            if let Some(e) = ending {
                interrupted |= stopping;
                break e;
            }
            obs = step.obs;
        };
        let end = EpisodeEnd {
            episode,
            steps: index,
            ending,
            episode_return: ret,
            log_time: tick * period_ns,
        };
        rec.episode_end(&end, &route.name, seed)?;
        report_eps.push(end);
        if interrupted {
            break;
        }
    }
    Ok(LoopReport {
        episodes: report_eps,
        latency,
        interrupted,
    })
}
