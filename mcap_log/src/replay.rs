//! [`replay`]: feeds a log's observations to the runtime and compares every decision.
//!
//! At each episode start the runtime is reset; each step's logged frame and scalars (the
//! exact bytes and bit patterns) go to `Policy::step`, and the new decision is compared
//! field by field with the logged one ([`DecisionMsg::first_difference`]). After a
//! divergence the runtime's steering state is set to the logged decision's, so later steps
//! are judged on their own and one divergence is not counted again at every later step (the
//! frame history never drifts: it is rebuilt from logged frames).

use std::collections::BTreeMap;
use std::io::Read;
use std::path::PathBuf;

use runtime::actions::SteerState;
use runtime::Policy;

use super::read::Msg;
use super::schema::{DecisionMsg, ScalarsMsg};
use super::{LogError, LogEvent, LogReader, RunMeta};
use runtime::FRAME_BYTES;

/// How much of the divergence list a report keeps (the count is always exact).
pub const KEPT_DIVERGENCES: usize = 100;

/// Which policy to replay with.
#[derive(Default)]
pub struct ReplayOptions {
    /// A policy file (path for messages, bytes); `None` uses the one attached to the log.
    pub policy: Option<(PathBuf, Vec<u8>)>,
    /// Compare even when the given policy's CRC differs from the log's.
    pub force: bool,
}

/// One decision that came out differently.
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    pub episode: u32,
    pub index: u32,
    /// Decisions replayed before this one, over all episodes.
    pub step: u64,
    pub field: &'static str,
    pub logged: String,
    pub replayed: String,
}

/// Where a log cut short ended.
#[derive(Clone, Debug, PartialEq)]
pub struct Cut {
    /// Bytes the file held.
    pub offset: u64,
    pub reason: String,
}

/// What a replay found.
#[derive(Clone, Debug, Default)]
pub struct ReplayReport {
    /// `None` only for a log cut before its metadata.
    pub meta: Option<RunMeta>,
    /// Where the policy came from (`attached to the log` or the path given).
    pub policy_source: String,
    /// The policy's CRC differed from the log's and `force` was set.
    pub forced: bool,
    pub decisions: u64,
    pub matched: u64,
    /// Every divergence is counted here; the first [`KEPT_DIVERGENCES`] are in `divergences`.
    pub diverged: u64,
    pub divergences: Vec<Divergence>,
    /// Episodes that had at least one decision.
    pub episodes: u32,
    /// The last decision replayed, as (episode, index).
    pub last: Option<(u32, u32)>,
    /// The log ended before its end magic.
    pub cut: Option<Cut>,
    /// The run's `reins.summary` record, if the log got that far.
    pub summary: Option<BTreeMap<String, String>>,
}

impl ReplayReport {
    /// Every decision matched and the log was complete.
    pub fn identical(&self) -> bool {
        self.diverged == 0 && self.cut.is_none()
    }
}

/// Replays the whole log from `reader`. A cut-short log is not an error: the report says
/// where it ended. Errors: unreadable or foreign input, or a policy that will not load.
///
/// A reins log holds its run metadata and policy before the first message and is read in
/// one pass. When they are not there (another MCAP writer put them after the messages) and
/// the reader can seek, they are found wherever they are ([`LogReader::find_head`]) and the
/// log is then replayed from its start; a reader that cannot seek refuses such a log.
pub fn replay<R: Read>(
    mut reader: LogReader<R>,
    opts: ReplayOptions,
) -> Result<ReplayReport, LogError> {
    let mut rep = ReplayReport::default();
    let mut attached: Option<Vec<u8>> = None;
    let mut searched = false;
    // Head: metadata and attachment before the first message.
    let first = loop {
        match next(&mut reader, &mut rep)? {
            // Cut before the metadata: nothing identifies the run, so it is unreadable.
            None if rep.meta.is_none() && rep.cut.is_some() => {
                let c = rep.cut.take().expect("checked");
                return Err(cut_before_meta(&reader, c));
            }
            None => return Ok(rep),
            Some(LogEvent::Run(m)) => rep.meta = Some(m),
            Some(LogEvent::Policy(p)) => attached = Some(p),
            Some(LogEvent::Summary(s)) => rep.summary = Some(s),
            Some(LogEvent::Message { msg, .. }) => {
                let want_policy = opts.policy.is_none() && attached.is_none();
                if searched || !(rep.meta.is_none() || want_policy) {
                    break msg;
                }
                let Some(head) = reader.find_head(want_policy)? else {
                    break msg;
                };
                // The reader is back at the file's start; this message comes again.
                searched = true;
                if let (None, None, Some(c)) = (&rep.meta, &head.meta, head.cut) {
                    return Err(cut_before_meta(&reader, c));
                }
                rep.meta = rep.meta.take().or(head.meta);
                attached = attached.or(head.policy);
            }
        }
    };
    let file = reader.file().to_path_buf();
    let Some(meta) = rep.meta.clone() else {
        let (expected, found) = if searched {
            ("a reins.run metadata record", "none in the file")
        } else {
            (
                "the reins.run metadata record before the first message",
                "a message",
            )
        };
        return Err(LogError::NotReinsLog {
            file,
            expected: expected.into(),
            found: found.into(),
        });
    };
    let (policy_path, bytes) = choose_policy(&file, &meta, attached, opts, &mut rep)?;
    let load_err = |source| LogError::Policy {
        file: policy_path.clone(),
        source,
    };
    let mut arena = vec![0u8; Policy::arena_bytes(&bytes).map_err(load_err)?];
    let mut policy = Policy::new(&bytes, &mut arena).map_err(load_err)?;

    let mut st = StepState::default();
    let mut msg = Some(first);
    loop {
        if let Some(m) = msg.take() {
            st.take(&file, m, &mut policy, &mut rep)?;
        }
        match next(&mut reader, &mut rep)? {
            None => break,
            Some(LogEvent::Message { msg: m, .. }) => msg = Some(m),
            Some(LogEvent::Summary(s)) => rep.summary = Some(s),
            Some(LogEvent::Run(_)) | Some(LogEvent::Policy(_)) => {}
        }
    }
    Ok(rep)
}

fn cut_before_meta<R: Read>(reader: &LogReader<R>, c: Cut) -> LogError {
    LogError::Truncated {
        file: reader.file().to_path_buf(),
        offset: c.offset,
        reason: format!("before the reins.run metadata record: {}", c.reason),
    }
}

/// The next event; a cut-short log ends the stream and is noted in the report.
fn next<R: Read>(
    reader: &mut LogReader<R>,
    rep: &mut ReplayReport,
) -> Result<Option<LogEvent>, LogError> {
    match reader.next_event() {
        Err(LogError::Truncated { offset, reason, .. }) => {
            rep.cut = Some(Cut { offset, reason });
            Ok(None)
        }
        r => r,
    }
}

fn choose_policy(
    file: &std::path::Path,
    meta: &RunMeta,
    attached: Option<Vec<u8>>,
    opts: ReplayOptions,
    rep: &mut ReplayReport,
) -> Result<(PathBuf, Vec<u8>), LogError> {
    match opts.policy {
        Some((path, bytes)) => {
            let pf = model_format::PolicyFile::parse(&bytes).map_err(|e| LogError::Policy {
                file: path.clone(),
                source: e.into(),
            })?;
            if (pf.crc, pf.len) != (meta.policy_crc, meta.policy_len) {
                if !opts.force {
                    return Err(LogError::ForeignPolicy {
                        log: file.to_path_buf(),
                        log_crc: meta.policy_crc,
                        log_len: meta.policy_len,
                        policy: path,
                        policy_crc: pf.crc,
                        policy_len: pf.len,
                    });
                }
                rep.forced = true;
            }
            rep.policy_source = path.display().to_string();
            Ok((path, bytes))
        }
        None => {
            let bytes = attached.ok_or_else(|| LogError::NoPolicy {
                file: file.to_path_buf(),
            })?;
            let name = file.join("policy.rpol");
            let crc = model_format::PolicyFile::parse(&bytes)
                .map_err(|e| LogError::Policy {
                    file: name.clone(),
                    source: e.into(),
                })?
                .crc;
            if crc != meta.policy_crc {
                return Err(LogError::NotReinsLog {
                    file: file.to_path_buf(),
                    expected: format!("an attached policy with CRC {:#010x}", meta.policy_crc),
                    found: format!("CRC {crc:#010x}"),
                });
            }
            rep.policy_source = "attached to the log".into();
            Ok((name, bytes))
        }
    }
}

/// The step being assembled from its frame, scalars and decision messages.
#[derive(Default)]
struct StepState {
    episode: Option<u32>,
    /// The index the next step of this episode must have.
    next_index: u32,
    frame: Option<(u32, u32, Box<[u8; FRAME_BYTES]>)>,
    scalars: Option<ScalarsMsg>,
}

impl StepState {
    fn start_episode(&mut self, e: u32, policy: &mut Policy<'_>, rep: &mut ReplayReport) {
        if self.episode != Some(e) {
            policy.reset();
            self.episode = Some(e);
            self.next_index = 0;
            rep.episodes += 1;
        }
    }

    fn take(
        &mut self,
        file: &std::path::Path,
        m: Msg,
        policy: &mut Policy<'_>,
        rep: &mut ReplayReport,
    ) -> Result<(), LogError> {
        let order = |episode, index, expected: String, found: String| LogError::OutOfOrder {
            file: file.to_path_buf(),
            episode,
            index,
            expected,
            found,
        };
        match m {
            Msg::Episode(e) if e.event == "start" => self.start_episode(e.episode, policy, rep),
            Msg::Frame {
                episode,
                index,
                pixels,
            } => {
                self.start_episode(episode, policy, rep);
                if index != self.next_index {
                    let want = format!("step {}", self.next_index);
                    return Err(order(
                        episode,
                        index,
                        want,
                        format!("frame of step {index}"),
                    ));
                }
                self.frame = Some((episode, index, pixels));
                self.scalars = None;
            }
            Msg::Scalars(s) => self.scalars = Some(s),
            Msg::Decision(logged) => {
                let (e, i) = (logged.episode, logged.index);
                let (Some((fe, fi, frame)), Some(s)) = (self.frame.take(), self.scalars.take())
                else {
                    return Err(order(
                        e,
                        i,
                        "its frame and scalars first".into(),
                        "a decision alone".into(),
                    ));
                };
                if (fe, fi) != (e, i) || (s.episode, s.index) != (e, i) {
                    let found = format!("frame of {fe}/{fi}, scalars of {}/{}", s.episode, s.index);
                    return Err(order(
                        e,
                        i,
                        "frame and scalars of the same step".into(),
                        found,
                    ));
                }
                let d = policy.step(&frame, &s.values());
                let new = DecisionMsg::new(e, i, &d, 0);
                match logged.first_difference(&new) {
                    None => rep.matched += 1,
                    Some((field, was, now)) => {
                        if rep.divergences.len() < KEPT_DIVERGENCES {
                            rep.divergences.push(Divergence {
                                episode: e,
                                index: i,
                                step: rep.decisions,
                                field,
                                logged: was,
                                replayed: now,
                            });
                        }
                        rep.diverged += 1;
                        policy.set_steer_state(SteerState {
                            steer_tenths: logged.steer_tenths,
                        });
                    }
                }
                rep.decisions += 1;
                rep.last = Some((e, i));
                self.next_index = i + 1;
            }
            Msg::Reward(_) | Msg::Pose(_) | Msg::Episode(_) => {}
        }
        Ok(())
    }
}
