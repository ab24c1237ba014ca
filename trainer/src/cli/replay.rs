//! `reins replay`: feed a log's observations to the runtime and compare every decision.
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use trainer::mcap_log::{replay, LogReader, ReplayOptions, ReplayReport};

/// Exit status: every decision matched and the log is complete.
pub const EXIT_IDENTICAL: u8 = 0;
/// Exit status: at least one decision differed.
pub const EXIT_DIVERGED: u8 = 1;
/// Exit status: unreadable log or policy, or a policy other than the log's.
pub const EXIT_UNREADABLE: u8 = 2;
/// Exit status: every complete decision matched, but the log was cut short.
pub const EXIT_CUT_SHORT: u8 = 3;

/// Shown by `--help` (the subcommand's one-line doc in main.rs replaces this struct's doc).
const AFTER_HELP: &str = "\
Feeds every logged frame and scalars (exact bytes and bits) to the runtime, resetting it at
each episode start, and compares every decision field bit for bit (action, steer, throttle,
mask, logits, value). The first divergence is printed with its step, field, logged and new
value; the rest are counted. The policy is the one attached to the log unless --policy names
another. The log is streamed, never read whole.

Exit status:
  0  every decision matched (the count is printed)
  1  at least one decision diverged
  2  unreadable log or policy, or a policy whose CRC differs from the log's (without --force)
  3  the log was cut short (a crash mid-write): every complete decision was replayed and
     matched, and where the log ends is printed";

/// Replay an MCAP log from `reins run` through the runtime: reset at each episode start,
/// feed every logged frame and scalars (exact bytes and bits), and compare every decision
/// field bit for bit (action, steer, throttle, mask, logits, value). The first divergence is
/// printed with its step, field, logged and new value; the rest are counted.
///
/// The policy is the one attached to the log unless --policy names another; one whose CRC
/// differs from the log's is refused unless --force. The log is streamed (memory bounded by
/// one MCAP record), never read whole.
///
/// Exit status:
///   0  every decision matched (the count is printed)
///   1  at least one decision diverged
///   2  unreadable log or policy, or a foreign policy without --force
///   3  the log was cut short (a crash mid-write): every complete decision was replayed
///      and matched, and the end is reported
#[derive(clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// The MCAP log.
    pub file: PathBuf,
    /// Replay with this policy file instead of the one attached to the log.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Compare even when --policy's CRC differs from the log's.
    #[arg(long)]
    pub force: bool,
}

pub fn run(a: Args) -> anyhow::Result<ExitCode> {
    let policy = match &a.policy {
        Some(p) => Some((
            p.clone(),
            std::fs::read(p).with_context(|| format!("cannot read policy file {}", p.display()))?,
        )),
        None => None,
    };
    let result = LogReader::open(&a.file).and_then(|reader| {
        replay(
            reader,
            ReplayOptions {
                policy,
                force: a.force,
            },
        )
    });
    let rep = match result {
        Ok(rep) => rep,
        Err(e) => {
            eprintln!("error: {:#}", anyhow::Error::from(e));
            return Ok(ExitCode::from(EXIT_UNREADABLE));
        }
    };
    print_report(&a.file, &rep);
    Ok(ExitCode::from(if rep.diverged > 0 {
        EXIT_DIVERGED
    } else if rep.cut.is_some() {
        EXIT_CUT_SHORT
    } else {
        EXIT_IDENTICAL
    }))
}

fn print_report(file: &std::path::Path, rep: &ReplayReport) {
    if let Some(m) = &rep.meta {
        println!(
            "log {}: {} policy CRC {:#010x} ({} bytes), map {} route {}, {} Hz, reins {}",
            file.display(),
            m.label,
            m.policy_crc,
            m.policy_len,
            m.map,
            m.route,
            m.hz,
            m.reins_version
        );
    }
    if !rep.policy_source.is_empty() {
        println!(
            "policy: {}{}",
            rep.policy_source,
            if rep.forced {
                " (CRC differs from the log's; compared anyway: --force)"
            } else {
                ""
            }
        );
    }
    if let Some(d) = rep.divergences.first() {
        println!(
            "first divergence: episode {} step {} (decision {} of the log): {}: logged {}, replayed {}",
            d.episode, d.index, d.step, d.field, d.logged, d.replayed
        );
    }
    println!(
        "{} decisions in {} episodes: {} matched, {} diverged",
        rep.decisions, rep.episodes, rep.matched, rep.diverged
    );
    if let Some(c) = &rep.cut {
        let after = match rep.last {
            Some((e, i)) => format!("after episode {e} step {i}"),
            None => "before the first decision".to_string(),
        };
        println!(
            "log cut short: it ends at byte {} {after} ({}); exit {EXIT_CUT_SHORT}",
            c.offset, c.reason
        );
    } else if let Some(s) = &rep.summary {
        let get = |k: &str| s.get(k).map(String::as_str).unwrap_or("?");
        println!(
            "recorded run: {} steps, {} deadline misses, runtime step p50 {} ns, p99 {} ns, max {} ns",
            get("steps"),
            get("deadline_misses"),
            get("compute_p50_ns"),
            get("compute_p99_ns"),
            get("compute_max_ns")
        );
    }
    if rep.identical() {
        println!("identical: all {} decisions matched", rep.matched);
    }
}
