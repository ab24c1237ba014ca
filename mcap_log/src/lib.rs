//! MCAP logs of `reins run`: recording ([`LogWriter`]), streaming reading ([`LogReader`])
//! and bit-exact replay through the runtime ([`replay`](replay::replay)).
//!
//! Principal types:
//! - [`LogWriter`]: creates a log, writes its metadata, policy attachment and step messages;
//! - [`LogReader`]: streams a log as [`LogEvent`]s (the step channels as [`read::Msg`]), with
//!   memory bounded by one record; a seekable one also finds the run metadata and policy
//!   where another MCAP writer put them ([`head`]);
//! - [`replay()`] with [`ReplayOptions`]: feeds a log's observations to `runtime::Policy` and
//!   compares every decision, giving a [`ReplayReport`] and its [`Divergence`]s;
//! - [`RunMeta`]: the run a log records; [`LogError`]: every way writing, reading or
//!   replaying fails, naming the file;
//! - [`schema`]: the channels' message structs and JSON schemas.
//!
//! Inside reins it depends on `runtime` and `model_format` only, not on the trainer, so the
//! Python package and other tools read and replay logs without building the trainer.
//!
//! A log is one MCAP file with zstd chunks:
//! - a metadata record `reins.run` ([`RunMeta`]: policy CRC and length, action-space label,
//!   map, route, seed, rate, reins version), written first (readers also accept it, and the
//!   policy attachment, after the messages, where the MCAP spec allows other writers to put
//!   them);
//! - the policy file itself as the attachment `policy.rpol`, so a log replays on its own;
//! - per step, on six JSON channels with JSON schemas ([`schema`]): the BEV frame as
//!   `foxglove.RawImage`, the scalars, the decision, the reward terms, the pose, and an
//!   `/episode` message at each episode's start and end;
//! - a metadata record `reins.summary` (steps, deadline misses, latency distribution),
//!   written by [`LogWriter::finish`].
//!
//! The log is written straight to its final path, not to a temp file: a run that crashes
//! should leave every finished chunk readable, and replay reports where such a log ends.
//! The writer finishes the current chunk at every episode end, so a crash loses at most the
//! episode in progress (or one chunk of it).
#![forbid(unsafe_code)]

pub mod head;
mod parse;
pub mod read;
pub mod record;
pub mod replay;
pub mod schema;

use std::collections::BTreeMap;
use std::path::PathBuf;

pub use head::Head;
pub use read::{LogEvent, LogReader};
pub use record::LogWriter;
pub use replay::{replay, Divergence, ReplayOptions, ReplayReport};

/// Everything that can go wrong writing, reading or replaying a log.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{}: I/O error", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The MCAP writer refused (should not happen for what reins writes).
    #[error("{}: writing MCAP", file.display())]
    Write {
        file: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    /// The file ends before its MCAP end magic: every complete record before `offset` was read.
    #[error("{}: log cut short: it ends at byte {offset} inside an incomplete record ({reason})", file.display())]
    Truncated {
        file: PathBuf,
        offset: u64,
        reason: String,
    },
    /// The bytes are not a well-formed MCAP file (bad magic, CRC, record).
    #[error("{}: not a readable MCAP file (at byte {offset})", file.display())]
    Corrupt {
        file: PathBuf,
        offset: u64,
        #[source]
        source: mcap::McapError,
    },
    /// An MCAP file, but not one `reins run` wrote (or from an incompatible version).
    #[error("{}: not a reins log: expected {expected}, found {found}", file.display())]
    NotReinsLog {
        file: PathBuf,
        expected: String,
        found: String,
    },
    /// A complete message whose content is not what its channel promises.
    #[error("{}: bad {topic} message (MCAP sequence {sequence}): {reason}", file.display())]
    BadMessage {
        file: PathBuf,
        topic: String,
        sequence: u32,
        reason: String,
    },
    /// Well-formed messages in an order `reins run` never writes (a step's frame, scalars
    /// and decision must come together, steps in order).
    #[error("{}: episode {episode}, step {index}: expected {expected}, found {found}", file.display())]
    OutOfOrder {
        file: PathBuf,
        episode: u32,
        index: u32,
        expected: String,
        found: String,
    },
    /// The policy replay was given differs from the one the log was recorded with.
    #[error(
        "{} was recorded with policy CRC {log_crc:#010x} ({log_len} bytes); {} has CRC \
         {policy_crc:#010x} ({policy_len} bytes). Pass --force to compare anyway.",
        log.display(),
        policy.display()
    )]
    ForeignPolicy {
        log: PathBuf,
        log_crc: u32,
        log_len: u32,
        policy: PathBuf,
        policy_crc: u32,
        policy_len: u32,
    },
    /// Replay needs a policy: the log has no attachment and none was given.
    #[error("{}: the log holds no policy file; pass --policy", file.display())]
    NoPolicy { file: PathBuf },
    #[error("{}: cannot load the policy", file.display())]
    Policy {
        file: PathBuf,
        #[source]
        source: runtime::Error,
    },
}

/// The run a log records (the `reins.run` metadata record).
#[derive(Clone, Debug, PartialEq)]
pub struct RunMeta {
    pub policy_crc: u32,
    pub policy_len: u32,
    /// Action-space label from the policy's provenance, e.g. `rel-0.5`.
    pub label: String,
    pub map: String,
    pub route: String,
    /// Episode `e` is reset with seed `seed + e`.
    pub seed: u64,
    pub hz: f64,
    pub episodes: u32,
    pub max_steps: Option<u32>,
    pub realtime: bool,
    pub reins_version: String,
}

impl RunMeta {
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_string(), v);
        };
        put("format", schema::LOG_FORMAT.to_string());
        put("policy_crc", format!("{:#010x}", self.policy_crc));
        put("policy_len", self.policy_len.to_string());
        put("label", self.label.clone());
        put("map", self.map.clone());
        put("route", self.route.clone());
        put("seed", self.seed.to_string());
        put("hz", self.hz.to_string());
        put("episodes", self.episodes.to_string());
        put(
            "max_steps",
            self.max_steps.map_or("none".into(), |n| n.to_string()),
        );
        put("realtime", self.realtime.to_string());
        put("reins_version", self.reins_version.clone());
        m
    }

    /// Parses what [`RunMeta::to_map`] wrote; the error names the first bad key.
    pub fn from_map(m: &BTreeMap<String, String>) -> Result<RunMeta, (String, String)> {
        let get = |k: &str| -> Result<&str, (String, String)> {
            m.get(k)
                .map(String::as_str)
                .ok_or_else(|| (format!("key {k}"), "nothing".to_string()))
        };
        fn num<T: std::str::FromStr>(k: &str, v: &str) -> Result<T, (String, String)> {
            v.parse()
                .map_err(|_| (format!("a number for {k}"), format!("{v:?}")))
        }
        let format = get("format")?;
        if format != schema::LOG_FORMAT {
            return Err((
                format!("format {}", schema::LOG_FORMAT),
                format!("format {format:?}"),
            ));
        }
        let crc = get("policy_crc")?;
        let policy_crc = crc
            .strip_prefix("0x")
            .and_then(|h| u32::from_str_radix(h, 16).ok())
            .ok_or_else(|| ("a hex policy_crc".to_string(), format!("{crc:?}")))?;
        let max_steps = match get("max_steps")? {
            "none" => None,
            v => Some(num("max_steps", v)?),
        };
        Ok(RunMeta {
            policy_crc,
            policy_len: num("policy_len", get("policy_len")?)?,
            label: get("label")?.to_string(),
            map: get("map")?.to_string(),
            route: get("route")?.to_string(),
            seed: num("seed", get("seed")?)?,
            hz: num("hz", get("hz")?)?,
            episodes: num("episodes", get("episodes")?)?,
            max_steps,
            realtime: num("realtime", get("realtime")?)?,
            reins_version: get("reins_version")?.to_string(),
        })
    }
}
