//! Logs rewritten by another MCAP writer, with the run metadata and the policy attachment
//! after the messages (where the MCAP spec allows them), replay like the original: found
//! through the summary's indexes when there is a summary, by one pass over the records when
//! there is none. reins' own logs still stream in one pass, and a log with no policy or no
//! run metadata anywhere is still refused with the error that says so.
//!
//! The original is a real reins log: the fixture `fixtures/logs/tiny-rel-0.5.mcap` written
//! anew through [`LogWriter`]. The rewrites use only the `mcap` crate's own reader and writer.

use std::cell::Cell;
use std::io::{Cursor, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::rc::Rc;

use mcap::records::Record;
use mcap_log::{replay, LogError, LogEvent, LogReader, LogWriter, ReplayOptions, ReplayReport};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A log written by [`LogWriter`]: every event of the fixture, in its order.
fn reins_log() -> Vec<u8> {
    let p = root().join("fixtures/logs/tiny-rel-0.5.mcap");
    let fixture = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("reins.mcap");
    let mut r = LogReader::new(&p, Cursor::new(fixture));
    let (mut meta, mut policy, mut w) = (None, None, None);
    while let Some(ev) = r.next_event().unwrap() {
        match ev {
            LogEvent::Run(m) => meta = Some(m),
            LogEvent::Policy(p) => policy = Some(p),
            LogEvent::Message { log_time, msg } => {
                let w = w.get_or_insert_with(|| {
                    LogWriter::create(&out, meta.as_ref().unwrap(), policy.as_ref().unwrap())
                        .unwrap()
                });
                w.write(log_time, &msg).unwrap();
            }
            LogEvent::Summary(s) => w.take().unwrap().finish(s).unwrap(),
        }
    }
    assert!(w.is_none(), "the fixture ends with its summary record");
    std::fs::read(&out).unwrap()
}

/// How the other writer lays the file out.
#[derive(Clone, Copy, Debug)]
enum Layout {
    /// zstd chunks, a summary section with metadata and attachment indexes, summary offsets.
    Summary,
    /// zstd chunks, no summary section (the footer's summary start is 0).
    NoSummary,
    /// Messages outside chunks, no summary section.
    Unchunked,
}

/// What to carry over from the original's metadata and attachments.
#[derive(Clone, Copy)]
struct Keep {
    run: bool,
    policy: bool,
}

const ALL: Keep = Keep {
    run: true,
    policy: true,
};

/// Rewrites `log` with mcap's `Writer`: every message first (same schemas, channels, times,
/// sequences and bytes), then the metadata records and the attachments, in their order.
fn rewrite(log: &[u8], layout: Layout, keep: Keep) -> Vec<u8> {
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .library("another writer");
    let opts = match layout {
        Layout::Summary => opts,
        Layout::NoSummary => opts.emit_summary_records(false).emit_summary_offsets(false),
        Layout::Unchunked => opts
            .use_chunks(false)
            .emit_summary_records(false)
            .emit_summary_offsets(false),
    };
    let mut w = opts.create(Cursor::new(Vec::new())).unwrap();
    for m in mcap::MessageStream::new(log).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    for rec in mcap::read::LinearReader::new(log).unwrap() {
        match rec.unwrap() {
            Record::Metadata(m) if m.name != "reins.run" || keep.run => {
                w.write_metadata(&m).unwrap()
            }
            Record::Attachment { header, data, .. }
                if header.name != "policy.rpol" || keep.policy =>
            {
                w.attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })
                .unwrap()
            }
            _ => {}
        }
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

fn replay_seekable(
    name: &str,
    bytes: &[u8],
    opts: ReplayOptions,
) -> Result<ReplayReport, LogError> {
    replay(
        LogReader::seekable(Path::new(name), Cursor::new(bytes)),
        opts,
    )
}

/// Everything a report holds (it has no `PartialEq`: its `Debug` text stands in).
fn report(r: &ReplayReport) -> String {
    format!("{r:#?}")
}

/// Every message of a log, as reins reads it.
fn messages(bytes: &[u8]) -> Vec<LogEvent> {
    let mut r = LogReader::new(Path::new("log"), Cursor::new(bytes));
    let mut out = Vec::new();
    while let Some(ev) = r.next_event().unwrap() {
        if let LogEvent::Message { .. } = ev {
            out.push(ev);
        }
    }
    out
}

/// Checks the rewrite is what the test means: messages first, and the summary as asked.
fn check_layout(bytes: &[u8], layout: Layout) {
    let first = LogReader::new(Path::new("rewritten"), Cursor::new(bytes))
        .next_event()
        .unwrap();
    assert!(
        matches!(first, Some(LogEvent::Message { .. })),
        "{layout:?}: the rewrite should start with a message, found {first:?}"
    );
    let footer = mcap::read::footer(bytes).unwrap();
    match layout {
        Layout::Summary => {
            let s = mcap::Summary::read(bytes).unwrap().expect("a summary");
            assert!(s.metadata_indexes.iter().any(|m| m.name == "reins.run"));
            assert!(s.attachment_indexes.iter().any(|a| a.name == "policy.rpol"));
        }
        Layout::NoSummary | Layout::Unchunked => assert_eq!(footer.summary_start, 0),
    }
}

#[test]
fn metadata_and_policy_after_the_messages_replay_like_the_original() {
    let original = reins_log();
    let want = replay_seekable("log", &original, ReplayOptions::default()).unwrap();
    assert!(want.identical() && want.decisions == 80, "{want:?}");
    for layout in [Layout::Summary, Layout::NoSummary, Layout::Unchunked] {
        let other = rewrite(&original, layout, ALL);
        check_layout(&other, layout);
        assert_eq!(messages(&other), messages(&original), "{layout:?}");
        let got = replay_seekable("log", &other, ReplayOptions::default())
            .unwrap_or_else(|e| panic!("{layout:?}: {e}"));
        assert_eq!(report(&got), report(&want), "{layout:?}");
    }
}

#[test]
fn a_rewritten_file_replays_when_opened_by_path() {
    let original = reins_log();
    let want = replay_seekable("log", &original, ReplayOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for layout in [Layout::Summary, Layout::NoSummary] {
        let p = dir.path().join(format!("{layout:?}.mcap"));
        std::fs::write(&p, rewrite(&original, layout, ALL)).unwrap();
        let got = replay(LogReader::open(&p).unwrap(), ReplayOptions::default()).unwrap();
        assert_eq!(report(&got), report(&want), "{layout:?}");
    }
}

#[test]
fn a_source_that_cannot_seek_refuses_metadata_after_the_messages() {
    let other = rewrite(&reins_log(), Layout::Summary, ALL);
    let r = LogReader::new(Path::new("piped"), Cursor::new(&other[..]));
    assert!(!r.can_seek());
    match replay(r, ReplayOptions::default()) {
        Err(LogError::NotReinsLog {
            expected, found, ..
        }) => {
            assert_eq!(
                (expected.as_str(), found.as_str()),
                (
                    "the reins.run metadata record before the first message",
                    "a message"
                )
            );
        }
        r => panic!("expected NotReinsLog, got {r:?}"),
    }
}

/// A seekable source that counts the bytes read from it.
struct Counting<'a> {
    inner: Cursor<&'a [u8]>,
    read: Rc<Cell<u64>>,
}

impl Read for Counting<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read.set(self.read.get() + n as u64);
        Ok(n)
    }
}

impl Seek for Counting<'_> {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

fn counting(bytes: &[u8]) -> (LogReader<Counting<'_>>, Rc<Cell<u64>>) {
    let read = Rc::new(Cell::new(0));
    let src = Counting {
        inner: Cursor::new(bytes),
        read: read.clone(),
    };
    (LogReader::seekable(Path::new("counted"), src), read)
}

#[test]
fn a_reins_log_is_read_in_one_pass_even_when_the_source_can_seek() {
    let log = reins_log();
    let (r, read) = counting(&log);
    let rep = replay(r, ReplayOptions::default()).unwrap();
    assert!(rep.identical());
    assert_eq!(read.get(), log.len() as u64, "bytes read = the file, once");
}

#[test]
fn with_a_summary_the_head_is_found_through_its_indexes_without_reading_the_messages() {
    let original = reins_log();
    let policy_len = replay_seekable("log", &original, ReplayOptions::default())
        .unwrap()
        .meta
        .unwrap()
        .policy_len as u64;
    let indexed = rewrite(&original, Layout::Summary, ALL);
    let (mut r, read) = counting(&indexed);
    let head = r.find_head(true).unwrap().expect("a seekable reader");
    assert!(
        head.meta.is_some() && head.policy.as_ref().map(|p| p.len() as u64) == Some(policy_len)
    );
    // The policy attachment, its index and the footer, not the ~20 KB of messages.
    assert!(
        read.get() < policy_len + 2048,
        "{} bytes read for a {policy_len}-byte policy in a {}-byte file",
        read.get(),
        indexed.len()
    );
    // Without a summary the one pass reads up to the records, past every message.
    let plain = rewrite(&original, Layout::NoSummary, ALL);
    let (mut r, read) = counting(&plain);
    let head2 = r.find_head(true).unwrap().unwrap();
    assert_eq!(head2, head);
    assert!(read.get() > (plain.len() as u64) / 2, "{}", read.get());
    // After either, the reader is back at the start.
    assert!(matches!(
        r.next_event().unwrap(),
        Some(LogEvent::Message { .. })
    ));
}

#[test]
fn no_policy_attachment_anywhere_is_still_no_policy() {
    let original = reins_log();
    let keep = Keep {
        run: true,
        policy: false,
    };
    for layout in [Layout::Summary, Layout::NoSummary, Layout::Unchunked] {
        let other = rewrite(&original, layout, keep);
        match replay_seekable("nopolicy", &other, ReplayOptions::default()) {
            Err(e @ LogError::NoPolicy { .. }) => assert_eq!(
                e.to_string(),
                "nopolicy: the log holds no policy file; pass --policy"
            ),
            r => panic!("{layout:?}: expected NoPolicy, got {r:?}"),
        }
    }
}

#[test]
fn no_policy_attachment_replays_with_the_policy_given() {
    let path = root().join("fixtures/golden/tiny-rel-0.5.rpol");
    let bytes = std::fs::read(&path).unwrap();
    let keep = Keep {
        run: true,
        policy: false,
    };
    let other = rewrite(&reins_log(), Layout::NoSummary, keep);
    let rep = replay_seekable(
        "nopolicy",
        &other,
        ReplayOptions {
            policy: Some((path, bytes)),
            force: false,
        },
    )
    .unwrap();
    assert!(rep.identical() && rep.matched == 80, "{rep:?}");
}

#[test]
fn no_run_metadata_anywhere_is_not_a_reins_log() {
    let keep = Keep {
        run: false,
        policy: true,
    };
    for layout in [Layout::Summary, Layout::NoSummary] {
        let other = rewrite(&reins_log(), layout, keep);
        match replay_seekable("nometa", &other, ReplayOptions::default()) {
            Err(e @ LogError::NotReinsLog { .. }) => assert_eq!(
                e.to_string(),
                "nometa: not a reins log: expected a reins.run metadata record, found none in \
                 the file"
            ),
            r => panic!("{layout:?}: expected NotReinsLog, got {r:?}"),
        }
    }
}
