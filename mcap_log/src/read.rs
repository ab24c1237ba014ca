//! [`LogReader`]: streams a reins log record by record.
//!
//! Built on mcap's sans-io `LinearReader`, fed from any `Read` in the sizes it asks for, so
//! memory is bounded by one record (a chunk is decompressed as a stream; the largest single
//! record is a chunk's compressed bytes or the policy attachment), never by the file. A
//! record length above [`RECORD_LIMIT`] is refused rather than allocated.
//!
//! A file that ends early (a crash mid-write) yields every complete record and then
//! [`LogError::Truncated`]; bytes that are not MCAP give [`LogError::Corrupt`].
//!
//! Events come in file order. A reader made with [`LogReader::seekable`] (or
//! [`LogReader::open`]) can also find the run metadata and the policy where another MCAP
//! writer put them, after the messages ([`LogReader::find_head`], see [`crate::head`]).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use base64::Engine;
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::head::{self, Head};
use super::parse::parse_record;
use super::schema::{
    self, DecisionMsg, EpisodeMsg, FrameMsg, PoseMsg, RewardMsg, ScalarsMsg, FRAME_SIDE,
};
use super::{LogError, RunMeta};
use runtime::FRAME_BYTES;

/// The longest record the reader buffers (a corrupted length must not allocate gigabytes).
pub const RECORD_LIMIT: usize = 64 << 20;

/// One message of a step channel.
#[derive(Clone, Debug, PartialEq)]
pub enum Msg {
    Frame {
        episode: u32,
        index: u32,
        pixels: Box<[u8; FRAME_BYTES]>,
    },
    Scalars(ScalarsMsg),
    Decision(DecisionMsg),
    Reward(RewardMsg),
    Pose(PoseMsg),
    Episode(EpisodeMsg),
}

/// What the log holds, in file order.
#[derive(Clone, Debug, PartialEq)]
pub enum LogEvent {
    /// The `reins.run` metadata record.
    Run(RunMeta),
    /// The attached policy file.
    Policy(Vec<u8>),
    /// A message on one of the step channels, at `log_time` (ns of simulated time).
    Message { log_time: u64, msg: Msg },
    /// The `reins.summary` metadata record.
    Summary(BTreeMap<String, String>),
}

/// How a reader seeks its source, when it can: `<R as Seek>::seek`, kept as a function so
/// that [`crate::replay()`] stays generic over `Read` alone.
type SeekFn<R> = fn(&mut R, SeekFrom) -> std::io::Result<u64>;

/// Streams the events of one log.
pub struct LogReader<R> {
    file: PathBuf,
    src: R,
    lr: LinearReader,
    /// MCAP channel id -> index into [`schema::channels`].
    topics: HashMap<u16, usize>,
    /// Bytes handed to the MCAP reader so far.
    fed: u64,
    eof: bool,
    done: bool,
    seek: Option<SeekFn<R>>,
    /// Only metadata and attachments are wanted: chunks are passed over undecompressed and
    /// messages are not decoded.
    head_only: bool,
}

impl LogReader<File> {
    /// Opens `path` for streaming (seekable, so [`LogReader::find_head`] works).
    pub fn open(path: &Path) -> Result<LogReader<File>, LogError> {
        let f = File::open(path).map_err(|source| LogError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        Ok(LogReader::seekable(path, f))
    }
}

fn linear_reader(head_only: bool) -> LinearReader {
    let opts = LinearReaderOptions::default()
        .with_record_length_limit(RECORD_LIMIT)
        .with_emit_chunks(head_only);
    LinearReader::new_with_options(opts)
}

impl<R: Read + Seek> LogReader<R> {
    /// Reads a log from `src`, which holds it from byte 0 (the offsets in an MCAP summary
    /// are from the file's start); `name` is the file named in errors. Streams like
    /// [`LogReader::new`], and can also [find](LogReader::find_head) records out of order.
    pub fn seekable(name: &Path, src: R) -> LogReader<R> {
        let mut r = LogReader::new(name, src);
        r.seek = Some(<R as Seek>::seek);
        r
    }
}

impl<R: Read> LogReader<R> {
    /// Reads a log from `src` in one pass; `name` is the file named in errors.
    pub fn new(name: &Path, src: R) -> LogReader<R> {
        LogReader {
            file: name.to_path_buf(),
            src,
            lr: linear_reader(false),
            topics: HashMap::new(),
            fed: 0,
            eof: false,
            done: false,
            seek: None,
            head_only: false,
        }
    }

    /// A reader of metadata and attachments only (one pass for [`crate::head`]).
    pub(crate) fn head_pass(name: &Path, src: R) -> LogReader<R> {
        let mut r = LogReader::new(name, src);
        r.lr = linear_reader(true);
        r.head_only = true;
        r
    }

    /// The file named in errors.
    pub fn file(&self) -> &Path {
        &self.file
    }

    /// Whether [`LogReader::find_head`] can look past the current position.
    pub fn can_seek(&self) -> bool {
        self.seek.is_some()
    }

    /// Finds the `reins.run` metadata and, if `want_policy`, the policy attachment wherever
    /// they are in the file (via the summary's indexes, else one pass over the records; see
    /// [`crate::head`]), then rewinds: the next event is the file's first again.
    /// `Ok(None)` when the source cannot seek; after an error the reader yields no more.
    pub fn find_head(&mut self, want_policy: bool) -> Result<Option<Head>, LogError> {
        let Some(seek) = self.seek else {
            return Ok(None);
        };
        let mut src = Seeker {
            src: &mut self.src,
            seek,
        };
        let found = head::find(&self.file, &mut src, want_policy).and_then(|h| {
            src.seek(SeekFrom::Start(0))
                .map_err(|source| LogError::Io {
                    file: self.file.clone(),
                    source,
                })
                .map(|_| h)
        });
        // After an error the source is anywhere: the reader ends, as after a read error.
        let Ok(found) = found else {
            self.done = true;
            return found.map(Some);
        };
        self.lr = linear_reader(self.head_only);
        self.topics.clear();
        self.fed = 0;
        self.eof = false;
        self.done = false;
        Ok(Some(found))
    }

    /// Bytes read from the source so far.
    pub fn bytes_read(&self) -> u64 {
        self.fed
    }

    /// The next event; `Ok(None)` after the end magic of a complete file.
    pub fn next_event(&mut self) -> Result<Option<LogEvent>, LogError> {
        if self.done {
            return Ok(None);
        }
        let r = self.next_inner();
        if !matches!(r, Ok(Some(_))) {
            self.done = true;
        }
        r
    }

    fn next_inner(&mut self) -> Result<Option<LogEvent>, LogError> {
        loop {
            let (opcode, data) = match self.lr.next_event() {
                None => return Ok(None),
                Some(Err(e)) => return Err(self.classify(e)),
                Some(Ok(LinearReadEvent::ReadRequest(need))) => {
                    let buf = self.lr.insert(need);
                    let n = loop {
                        match self.src.read(buf) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(source) => {
                                return Err(LogError::Io {
                                    file: self.file.clone(),
                                    source,
                                })
                            }
                        }
                    };
                    self.eof |= n == 0;
                    self.fed += n as u64;
                    self.lr.notify_read(n);
                    continue;
                }
                Some(Ok(LinearReadEvent::Record { opcode, data })) => (opcode, data),
            };
            // Only the records read below are parsed: the MCAP framing has checked the others'
            // lengths, and parsing them would only add ways for bad bytes to cost memory.
            let wanted = match opcode {
                op::METADATA | op::ATTACHMENT => true,
                op::CHANNEL | op::MESSAGE => !self.head_only,
                _ => false,
            };
            if !wanted {
                continue;
            }
            let record = match parse_record(opcode, data) {
                Ok(r) => r,
                Err(source) => {
                    return Err(LogError::Corrupt {
                        file: self.file.clone(),
                        offset: self.fed,
                        source,
                    })
                }
            };
            // Records are decoded here, while `data` borrows the reader's buffer.
            let ev = match record {
                Record::Channel(c) => {
                    let known = schema::channels().iter().position(|(t, ..)| *t == c.topic);
                    if let Some(i) = known {
                        if c.message_encoding != "json" {
                            return Err(self.not_reins(
                                format!("json messages on {}", c.topic),
                                format!("{:?}", c.message_encoding),
                            ));
                        }
                        self.topics.insert(c.id, i);
                    }
                    None
                }
                Record::Message { header, data } => match self.topics.get(&header.channel_id) {
                    // A channel reins does not know (a later version's, or another tool's).
                    None => None,
                    Some(&t) => Some(LogEvent::Message {
                        log_time: header.log_time,
                        msg: decode(&self.file, t, header.sequence, &data)?,
                    }),
                },
                Record::Metadata(m) if m.name == schema::META_RUN => Some(LogEvent::Run(
                    RunMeta::from_map(&m.metadata)
                        .map_err(|(expected, found)| self.not_reins(expected, found))?,
                )),
                Record::Metadata(m) if m.name == schema::META_SUMMARY => {
                    Some(LogEvent::Summary(m.metadata))
                }
                Record::Attachment { header, data, .. }
                    if header.name == schema::ATTACHMENT_POLICY =>
                {
                    Some(LogEvent::Policy(data.into_owned()))
                }
                _ => None,
            };
            if let Some(ev) = ev {
                return Ok(Some(ev));
            }
        }
    }

    fn classify(&self, source: mcap::McapError) -> LogError {
        if self.eof {
            LogError::Truncated {
                file: self.file.clone(),
                offset: self.fed,
                reason: source.to_string(),
            }
        } else {
            LogError::Corrupt {
                file: self.file.clone(),
                offset: self.fed,
                source,
            }
        }
    }

    fn not_reins(&self, expected: String, found: String) -> LogError {
        LogError::NotReinsLog {
            file: self.file.clone(),
            expected,
            found,
        }
    }
}

/// A borrowed source with the seek function of its reader.
struct Seeker<'a, R> {
    src: &'a mut R,
    seek: SeekFn<R>,
}

impl<R: Read> Read for Seeker<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.src.read(buf)
    }
}

impl<R> Seek for Seeker<'_, R> {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        (self.seek)(self.src, pos)
    }
}

fn decode(file: &Path, topic: usize, sequence: u32, data: &[u8]) -> Result<Msg, LogError> {
    let bad = |reason: String| LogError::BadMessage {
        file: file.to_path_buf(),
        topic: schema::channels()[topic].0.to_string(),
        sequence,
        reason,
    };
    fn json<T: serde::de::DeserializeOwned>(d: &[u8]) -> Result<T, String> {
        serde_json::from_slice(d).map_err(|e| e.to_string())
    }
    Ok(match topic {
        0 => {
            let f: FrameMsg = json(data).map_err(bad)?;
            let shape = (f.width, f.height, f.step, f.encoding.as_str());
            if shape != (FRAME_SIDE, FRAME_SIDE, FRAME_SIDE * 3, "rgb8") {
                return Err(bad(format!(
                    "expected a 64x64 rgb8 frame with step 192, found {}x{} {} step {}",
                    f.width, f.height, f.encoding, f.step
                )));
            }
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(&f.data)
                .map_err(|e| bad(format!("frame data is not base64: {e}")))?;
            let n = bytes.len();
            let pixels: Box<[u8; FRAME_BYTES]> = bytes
                .into_boxed_slice()
                .try_into()
                .map_err(|_| bad(format!("expected {FRAME_BYTES} frame bytes, found {n}")))?;
            Msg::Frame {
                episode: f.episode,
                index: f.index,
                pixels,
            }
        }
        1 => Msg::Scalars(json(data).map_err(bad)?),
        2 => Msg::Decision(json(data).map_err(bad)?),
        3 => Msg::Reward(json(data).map_err(bad)?),
        4 => Msg::Pose(json(data).map_err(bad)?),
        _ => Msg::Episode(json(data).map_err(bad)?),
    })
}
