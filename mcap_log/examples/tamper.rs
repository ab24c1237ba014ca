//! Copies a reins log, changing the logged action of one decision, so that replaying the copy
//! must report a divergence at exactly that decision (the Python package's replay test ships
//! such a copy). The chunks are compressed, so the copy is written anew through `LogWriter`.
//!
//! `cargo run -p mcap_log --example tamper -- IN.mcap OUT.mcap STEP` (STEP counts decisions
//! from 0 over all episodes).

use std::path::Path;
use std::process::ExitCode;

use mcap_log::read::Msg;
use mcap_log::{LogError, LogEvent, LogReader, LogWriter};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, output, step] = args.as_slice() else {
        eprintln!("usage: tamper IN.mcap OUT.mcap STEP");
        return ExitCode::from(2);
    };
    let Ok(step) = step.parse::<u64>() else {
        eprintln!("STEP: expected a decision number, found {step:?}");
        return ExitCode::from(2);
    };
    match tamper(Path::new(input), Path::new(output), step) {
        Ok(Some((was, now))) => {
            println!("{output}: decision {step}: action {was} -> {now}");
            ExitCode::SUCCESS
        }
        Ok(None) => {
            eprintln!("{input}: has no decision {step}");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(1)
        }
    }
}

/// Writes `output`; the decision `step` gets another valid-range action. Returns the old and
/// new action, or `None` when the log has fewer decisions.
fn tamper(input: &Path, output: &Path, step: u64) -> Result<Option<(u8, u8)>, LogError> {
    let mut r = LogReader::open(input)?;
    let (mut meta, mut policy, mut w) = (None, None, None);
    let mut decisions = 0u64;
    let mut changed = None;
    let mut searched = false;
    while let Some(ev) = r.next_event()? {
        match ev {
            LogEvent::Run(m) => meta = Some(m),
            LogEvent::Policy(p) => policy = Some(p),
            LogEvent::Message { log_time, mut msg } => {
                if w.is_none() {
                    if (meta.is_none() || policy.is_none()) && !searched {
                        // Another MCAP writer put them after the messages: find them, then
                        // read again from the start.
                        searched = true;
                        let head = r.find_head(policy.is_none())?.unwrap_or_default();
                        meta = meta.or(head.meta);
                        policy = policy.or(head.policy);
                        continue;
                    }
                    let (Some(m), Some(p)) = (&meta, &policy) else {
                        return Err(LogError::NotReinsLog {
                            file: input.to_path_buf(),
                            expected: "the run metadata and the policy".into(),
                            found: "not both anywhere in the file".into(),
                        });
                    };
                    w = Some(LogWriter::create(output, m, p)?);
                }
                if let Msg::Decision(d) = &mut msg {
                    if decisions == step {
                        let n = d.logits.len().max(1) as u8;
                        let was = d.action;
                        d.action = (was + 1) % n;
                        changed = Some((was, d.action));
                    }
                    decisions += 1;
                }
                let end = matches!(&msg, Msg::Episode(e) if e.event == "end");
                if let Some(w) = w.as_mut() {
                    w.write(log_time, &msg)?;
                    if end {
                        w.end_chunk()?;
                    }
                }
            }
            LogEvent::Summary(s) => {
                if let Some(w) = w.take() {
                    w.finish(s)?;
                }
            }
        }
    }
    Ok(changed)
}
