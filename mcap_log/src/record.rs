//! [`LogWriter`]: writes a reins log (see the [crate docs](crate)).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use base64::Engine;

use super::read::Msg;
use super::schema::{self, FrameMsg, Time, FRAME_SIDE};
use super::{LogError, RunMeta};
use runtime::FRAME_BYTES;

/// Target uncompressed chunk size. Smaller than mcap's 1 MiB default so a crash loses less
/// and replay's buffer (one chunk at most) stays small; ~16 steps of frames per chunk.
const CHUNK_BYTES: u64 = 256 * 1024;

/// An open log. Call [`LogWriter::finish`] to write the summary; dropping it without
/// finishing still closes the MCAP file properly (mcap's writer finishes on drop), only
/// without the `reins.summary` record.
pub struct LogWriter {
    path: PathBuf,
    w: mcap::Writer<BufWriter<File>>,
    /// Channel ids in [`schema::channels`] order.
    ids: Vec<u16>,
    seq: u32,
}

impl LogWriter {
    /// Creates `path` (replacing it) and writes the run metadata and the policy attachment.
    pub fn create(path: &Path, meta: &RunMeta, policy: &[u8]) -> Result<LogWriter, LogError> {
        let io = |source| LogError::Io {
            file: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io)?;
        let wr = |source| LogError::Write {
            file: path.to_path_buf(),
            source,
        };
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_BYTES))
            // Compress on the loop's thread: worker threads would compete with the control
            // loop for the cores, and one thread gives the same bytes on every machine.
            .compression_threads(0)
            .profile("")
            .library(format!("reins {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(wr)?;
        w.write_metadata(&mcap::records::Metadata {
            name: schema::META_RUN.to_string(),
            metadata: meta.to_map(),
        })
        .map_err(wr)?;
        w.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: schema::ATTACHMENT_POLICY.to_string(),
            media_type: "application/octet-stream".to_string(),
            data: policy.into(),
        })
        .map_err(wr)?;
        let mut ids = Vec::new();
        for (topic, schema_name, json) in schema::channels() {
            let data = serde_json::to_vec(&json).expect("a serde_json::Value always serializes");
            let sid = w.add_schema(schema_name, "jsonschema", &data).map_err(wr)?;
            ids.push(
                w.add_channel(sid, topic, "json", &BTreeMap::new())
                    .map_err(wr)?,
            );
        }
        Ok(LogWriter {
            path: path.to_path_buf(),
            w,
            ids,
            seq: 0,
        })
    }

    fn wr(&self, source: mcap::McapError) -> LogError {
        LogError::Write {
            file: self.path.clone(),
            source,
        }
    }

    fn put(&mut self, topic: usize, log_time: u64, data: &[u8]) -> Result<(), LogError> {
        let header = mcap::records::MessageHeader {
            channel_id: self.ids[topic],
            sequence: self.seq,
            log_time,
            publish_time: log_time,
        };
        self.seq = self.seq.wrapping_add(1);
        self.w
            .write_to_known_channel(&header, data)
            .map_err(|e| self.wr(e))
    }

    fn put_json<T: serde::Serialize>(
        &mut self,
        topic: usize,
        log_time: u64,
        v: &T,
    ) -> Result<(), LogError> {
        let data = serde_json::to_vec(v).expect("reins' message structs always serialize");
        self.put(topic, log_time, &data)
    }

    /// Writes one BEV frame as `foxglove.RawImage` (rgb8, base64) at `log_time` (ns).
    pub fn write_frame(
        &mut self,
        log_time: u64,
        episode: u32,
        index: u32,
        frame: &[u8; FRAME_BYTES],
    ) -> Result<(), LogError> {
        let msg = FrameMsg {
            timestamp: Time::from_ns(log_time),
            frame_id: "ego".to_string(),
            width: FRAME_SIDE,
            height: FRAME_SIDE,
            encoding: "rgb8".to_string(),
            step: FRAME_SIDE * 3,
            data: base64::engine::general_purpose::STANDARD.encode(frame),
            episode,
            index,
        };
        self.put_json(0, log_time, &msg)
    }

    /// Writes one message at `log_time` (ns of simulated time).
    pub fn write(&mut self, log_time: u64, msg: &Msg) -> Result<(), LogError> {
        match msg {
            Msg::Frame {
                episode,
                index,
                pixels,
            } => self.write_frame(log_time, *episode, *index, pixels),
            Msg::Scalars(m) => self.put_json(1, log_time, m),
            Msg::Decision(m) => self.put_json(2, log_time, m),
            Msg::Reward(m) => self.put_json(3, log_time, m),
            Msg::Pose(m) => self.put_json(4, log_time, m),
            Msg::Episode(m) => self.put_json(5, log_time, m),
        }
    }

    /// Closes the current chunk and flushes it to the file (at each episode end), so a crash
    /// after this point leaves everything so far readable.
    pub fn end_chunk(&mut self) -> Result<(), LogError> {
        self.w.flush().map_err(|e| self.wr(e))
    }

    /// Writes the `reins.summary` record, the MCAP summary section and the end magic.
    pub fn finish(mut self, summary: BTreeMap<String, String>) -> Result<(), LogError> {
        self.w
            .write_metadata(&mcap::records::Metadata {
                name: schema::META_SUMMARY.to_string(),
                metadata: summary,
            })
            .map_err(|e| self.wr(e))?;
        self.w.finish().map_err(|e| self.wr(e))?;
        let path = self.path.clone();
        let buf = self.w.into_inner();
        let file = buf.into_inner().map_err(|e| LogError::Io {
            file: path.clone(),
            source: e.into_error(),
        })?;
        file.sync_all()
            .map_err(|source| LogError::Io { file: path, source })
    }
}
