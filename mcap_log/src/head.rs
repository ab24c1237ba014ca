//! Finding a log's `reins.run` metadata and policy attachment wherever they are.
//!
//! [`LogWriter`](crate::LogWriter) writes both before the first message, so reins' own logs
//! stream in one pass and never come here. The MCAP spec lets a writer put metadata and
//! attachments anywhere in the data section, and other libraries rewriting a log put them
//! after the messages. With a summary section, its metadata and attachment indexes give the
//! records' offsets; whatever they do not lead to is looked for in one pass over the records,
//! chunks passed over undecompressed.
//!
//! Memory stays bounded by one record: the footer, the summary offsets and the index records
//! are read one at a time here, because mcap's `Summary::read` wants the whole file in memory
//! and its sans-io `SummaryReader` keeps every chunk index and channel of the summary.
//! The summary is only an index: one that is malformed or points elsewhere is passed over,
//! and the pass over the records decides.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use mcap::records::{op, Record};

use super::parse::parse_record;
use super::read::RECORD_LIMIT;
use super::replay::Cut;
use super::schema;
use super::{LogError, LogEvent, LogReader, RunMeta};

/// What identifies a run, found anywhere in its log.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Head {
    /// The `reins.run` metadata record.
    pub meta: Option<RunMeta>,
    /// The attached policy file (looked for only when wanted).
    pub policy: Option<Vec<u8>>,
    /// The file ended before its end magic during the pass over the records.
    pub cut: Option<Cut>,
}

impl Head {
    fn complete(&self, want_policy: bool) -> bool {
        self.meta.is_some() && (self.policy.is_some() || !want_policy)
    }
}

/// Footer record (opcode, length, 20-byte body) and the end magic.
const FOOTER_AND_MAGIC: u64 = 1 + 8 + 20 + 8;
/// Opcode and length before every record's body.
const RECORD_HEAD: u64 = 1 + 8;
/// Index records hold two offsets and short strings; a longer one is not an index.
const INDEX_LIMIT: u64 = 1 << 16;

/// Finds the run metadata and, if `want_policy`, the policy attachment in `src`, which holds
/// the log from byte 0. Leaves `src` anywhere. Errors: I/O, or what the pass over the records
/// meets (a corrupt record, a `reins.run` record that does not parse).
pub fn find<R: Read + Seek>(name: &Path, src: &mut R, want_policy: bool) -> Result<Head, LogError> {
    let io = |source| LogError::Io {
        file: name.to_path_buf(),
        source,
    };
    let mut head = Head::default();
    from_summary(src, &mut head, want_policy).map_err(io)?;
    if head.complete(want_policy) {
        return Ok(head);
    }
    src.seek(SeekFrom::Start(0)).map_err(io)?;
    let mut r = LogReader::head_pass(name, &mut *src);
    let (mut meta, mut policy) = (None, None);
    loop {
        match r.next_event() {
            Ok(None) => break,
            Ok(Some(LogEvent::Run(m))) => {
                meta.get_or_insert(m);
            }
            Ok(Some(LogEvent::Policy(p))) if want_policy => {
                policy.get_or_insert(p);
            }
            Ok(Some(_)) => {}
            Err(LogError::Truncated { offset, reason, .. }) => {
                head.cut = Some(Cut { offset, reason });
                break;
            }
            Err(e) => return Err(e),
        }
        if meta.is_some() && (policy.is_some() || !want_policy) {
            break;
        }
    }
    // What the indexes found stands; the pass fills in the rest.
    head.meta = head.meta.or(meta);
    head.policy = head.policy.or(policy);
    Ok(head)
}

/// Fills in what the summary's indexes lead to; leaves `head` as it was where there is no
/// summary or it does not lead to the records. Errors: I/O only.
fn from_summary<R: Read + Seek>(
    src: &mut R,
    head: &mut Head,
    want_policy: bool,
) -> std::io::Result<()> {
    let len = src.seek(SeekFrom::End(0))?;
    if len < mcap::MAGIC.len() as u64 + FOOTER_AND_MAGIC {
        return Ok(());
    }
    let footer_at = len - FOOTER_AND_MAGIC;
    let mut buf = [0u8; FOOTER_AND_MAGIC as usize];
    src.seek(SeekFrom::Start(footer_at))?;
    src.read_exact(&mut buf)?;
    if buf[29..] != *mcap::MAGIC || buf[0] != op::FOOTER {
        return Ok(());
    }
    let Ok(Record::Footer(footer)) = parse_record(op::FOOTER, &buf[9..29]) else {
        return Ok(());
    };
    let start = footer.summary_start;
    if start == 0 || start > footer_at {
        return Ok(());
    }
    let offsets = footer.summary_offset_start;
    let summary_end = if (start..=footer_at).contains(&offsets) {
        offsets
    } else {
        footer_at
    };
    // The index groups, from the summary offset records when there are any.
    let mut groups = Vec::new();
    if summary_end < footer_at {
        scan(
            src,
            summary_end,
            footer_at,
            &[op::SUMMARY_OFFSET],
            |_, body| {
                if let Ok(Record::SummaryOffset(o)) = parse_record(op::SUMMARY_OFFSET, body) {
                    if [op::METADATA_INDEX, op::ATTACHMENT_INDEX].contains(&o.group_opcode) {
                        let end = o.group_start.saturating_add(o.group_length);
                        groups.push((o.group_start.max(start), end.min(summary_end)));
                    }
                }
            },
        )?;
    }
    if groups.is_empty() {
        groups.push((start, summary_end));
    }
    let (mut meta_at, mut policy_at) = (None, None);
    for (from, to) in groups {
        let wanted = [op::METADATA_INDEX, op::ATTACHMENT_INDEX];
        scan(src, from, to, &wanted, |opcode, body| {
            match parse_record(opcode, body) {
                Ok(Record::MetadataIndex(m)) if m.name == schema::META_RUN => {
                    meta_at.get_or_insert(m.offset);
                }
                Ok(Record::AttachmentIndex(a)) if a.name == schema::ATTACHMENT_POLICY => {
                    policy_at.get_or_insert(a.offset);
                }
                _ => {}
            }
        })?;
    }
    if let (None, Some(at)) = (&head.meta, meta_at) {
        if let Some((op::METADATA, body)) = record_at(src, at, footer_at)? {
            if let Ok(Record::Metadata(m)) = parse_record(op::METADATA, &body) {
                if m.name == schema::META_RUN {
                    head.meta = RunMeta::from_map(&m.metadata).ok();
                }
            }
        }
    }
    if let (None, Some(at), true) = (&head.policy, policy_at, want_policy) {
        if let Some((op::ATTACHMENT, body)) = record_at(src, at, footer_at)? {
            if let Ok(Record::Attachment { header, data, .. }) = parse_record(op::ATTACHMENT, &body)
            {
                if header.name == schema::ATTACHMENT_POLICY {
                    head.policy = Some(data.into_owned());
                }
            }
        }
    }
    Ok(())
}

/// Calls `f(opcode, body)` for each record in `[from, to)` whose opcode is in `wanted`,
/// reading only the others' opcode and length. Stops at a record that overruns `to`.
fn scan<R: Read + Seek>(
    src: &mut R,
    from: u64,
    to: u64,
    wanted: &[u8],
    mut f: impl FnMut(u8, &[u8]),
) -> std::io::Result<()> {
    let mut at = from;
    let mut body = Vec::new();
    while at.saturating_add(RECORD_HEAD) <= to {
        let mut rh = [0u8; RECORD_HEAD as usize];
        src.seek(SeekFrom::Start(at))?;
        src.read_exact(&mut rh)?;
        let len = u64::from_le_bytes(rh[1..].try_into().expect("8 bytes"));
        let end = match at.checked_add(RECORD_HEAD).and_then(|b| b.checked_add(len)) {
            Some(end) if end <= to => end,
            _ => break,
        };
        if wanted.contains(&rh[0]) && len <= INDEX_LIMIT {
            body.resize(len as usize, 0);
            src.read_exact(&mut body)?;
            f(rh[0], &body);
        }
        at = end;
    }
    Ok(())
}

/// The record at `at` as (opcode, body), if it ends before `end` and is no longer than
/// [`RECORD_LIMIT`].
fn record_at<R: Read + Seek>(
    src: &mut R,
    at: u64,
    end: u64,
) -> std::io::Result<Option<(u8, Vec<u8>)>> {
    if at.saturating_add(RECORD_HEAD) > end {
        return Ok(None);
    }
    let mut rh = [0u8; RECORD_HEAD as usize];
    src.seek(SeekFrom::Start(at))?;
    src.read_exact(&mut rh)?;
    let len = u64::from_le_bytes(rh[1..].try_into().expect("8 bytes"));
    let fits = at
        .checked_add(RECORD_HEAD)
        .and_then(|b| b.checked_add(len))
        .is_some_and(|e| e <= end);
    if !fits || len > RECORD_LIMIT as u64 {
        return Ok(None);
    }
    let mut body = vec![0u8; len as usize];
    src.read_exact(&mut body)?;
    Ok(Some((rh[0], body)))
}
