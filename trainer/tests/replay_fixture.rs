//! Regression: the fixture log `fixtures/logs/tiny-rel-0.5.mcap`, recorded with the
//! golden policy, must replay identically; a changed frame byte must diverge at exactly its
//! step; a log cut at any byte must never panic and must replay its complete prefix.
//!
//! The fixture was made with (from the workspace root):
//!
//! ```text
//! cargo run -p trainer --bin reins -- run fixtures/golden/tiny-rel-0.5.rpol --route B4 \
//!     --episodes 2 --max-steps 40 --log fixtures/logs/tiny-rel-0.5.mcap
//! ```
//!
//! If `fixture_matches_golden_policy` fails, the golden policy file changed (a format or
//! quantization change): rerun that command and commit the new log. If only
//! `fixture_replays_identically` fails, the runtime now decides differently on the same
//! input: that is the regression this file exists to catch.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use trainer::mcap_log::read::Msg;
use trainer::mcap_log::{replay, LogError, LogEvent, LogReader, LogWriter, ReplayOptions};

/// Decisions in the fixture (2 episodes x 40 steps, unless an episode ended earlier).
const FIXTURE_DECISIONS: u64 = 80;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn fixture() -> Vec<u8> {
    let p = root().join("fixtures/logs/tiny-rel-0.5.mcap");
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn replay_bytes(bytes: &[u8]) -> Result<trainer::mcap_log::ReplayReport, LogError> {
    replay(
        LogReader::new(Path::new("fixture"), Cursor::new(bytes)),
        ReplayOptions::default(),
    )
}

/// Reads `bytes` and writes every event back through [`LogWriter`], letting `edit` change
/// messages on the way: the only way to change a frame, since the chunks are compressed.
fn rewrite(bytes: &[u8], mut edit: impl FnMut(&mut Msg)) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("edited.mcap");
    let mut r = LogReader::new(Path::new("fixture"), Cursor::new(bytes));
    let (mut meta, mut policy, mut w) = (None, None, None);
    while let Some(ev) = r.next_event().unwrap() {
        match ev {
            LogEvent::Run(m) => meta = Some(m),
            LogEvent::Policy(p) => policy = Some(p),
            LogEvent::Message { log_time, mut msg } => {
                let w = w.get_or_insert_with(|| {
                    LogWriter::create(&out, meta.as_ref().unwrap(), policy.as_ref().unwrap())
                        .unwrap()
                });
                edit(&mut msg);
                w.write(log_time, &msg).unwrap();
            }
            LogEvent::Summary(s) => w.take().unwrap().finish(s).unwrap(),
        }
    }
    assert!(w.is_none(), "the fixture ends with its summary record");
    std::fs::read(&out).unwrap()
}

#[test]
fn fixture_matches_golden_policy() {
    let golden = std::fs::read(root().join("fixtures/golden/tiny-rel-0.5.rpol")).unwrap();
    let crc = model_format::PolicyFile::parse(&golden).unwrap().crc;
    let rep = replay_bytes(&fixture()).unwrap();
    let meta = rep.meta.unwrap();
    assert_eq!(
        (
            meta.policy_crc,
            meta.policy_len as usize,
            meta.label.as_str()
        ),
        (crc, golden.len(), "rel-0.5"),
        "the fixture was recorded with another golden file: regenerate it (module docs)"
    );
}

#[test]
fn fixture_replays_identically() {
    let rep = replay_bytes(&fixture()).unwrap();
    assert_eq!(rep.divergences, vec![], "first divergences");
    assert_eq!(rep.decisions, FIXTURE_DECISIONS);
    assert_eq!(rep.matched, FIXTURE_DECISIONS);
    assert_eq!(rep.episodes, 2);
    assert!(rep.cut.is_none());
    assert!(rep.identical());
    let summary = rep.summary.expect("the fixture has its latency summary");
    assert_eq!(summary["steps"], FIXTURE_DECISIONS.to_string());
}

#[test]
fn same_log_with_the_golden_file_given_explicitly_replays_identically() {
    let path = root().join("fixtures/golden/tiny-rel-0.5.rpol");
    let bytes = std::fs::read(&path).unwrap();
    let fixture = fixture();
    let rep = replay(
        LogReader::new(Path::new("fixture"), Cursor::new(&fixture[..])),
        ReplayOptions {
            policy: Some((path, bytes)),
            force: false,
        },
    )
    .unwrap();
    assert_eq!((rep.matched, rep.diverged), (FIXTURE_DECISIONS, 0));
}

#[test]
fn rewriting_unchanged_keeps_it_identical() {
    let rep = replay_bytes(&rewrite(&fixture(), |_| {})).unwrap();
    assert_eq!((rep.matched, rep.diverged), (FIXTURE_DECISIONS, 0));
}

/// A logged step's input: frame and scalars.
type Input = (Box<[u8; runtime::FRAME_BYTES]>, [f32; 5]);

/// The attached policy and the logged inputs of one episode, in step order.
fn episode_inputs(bytes: &[u8], episode: u32) -> (Vec<u8>, Vec<Input>) {
    let mut r = LogReader::new(Path::new("fixture"), Cursor::new(bytes));
    let (mut policy, mut frame, mut steps) = (None, None, Vec::new());
    while let Some(ev) = r.next_event().unwrap() {
        match ev {
            LogEvent::Policy(p) => policy = Some(p),
            LogEvent::Message { msg, .. } => match msg {
                Msg::Frame {
                    episode: e, pixels, ..
                } if e == episode => frame = Some(pixels),
                Msg::Scalars(s) if s.episode == episode => {
                    steps.push((frame.take().unwrap(), s.values()))
                }
                _ => {}
            },
            _ => {}
        }
    }
    (policy.unwrap(), steps)
}

/// The first byte (scanning the frame's centre row) whose flip changes the runtime's decision
/// at step `k` of the episode. Most one-byte changes do not: the int8 encoder averages one
/// pixel away often enough that about two thirds of flips leave every logit as it was.
fn a_byte_that_matters(policy: &[u8], steps: &[Input], k: usize) -> usize {
    let mut arena = vec![0u8; runtime::Policy::arena_bytes(policy).unwrap()];
    let mut p = runtime::Policy::new(policy, &mut arena).unwrap();
    let mut decide = |flip: Option<usize>| {
        p.reset();
        let mut last = None;
        for (i, (f, s)) in steps[..=k].iter().enumerate() {
            let mut f = f.clone();
            if let (true, Some(b)) = (i == k, flip) {
                f[b] ^= 0xff;
            }
            last = Some(p.step(&f, s));
        }
        last.unwrap()
    };
    let logged = decide(None);
    let row = 32 * 64 * 3;
    (row..row + 64 * 3)
        .find(|&b| decide(Some(b)) != logged)
        .expect("some byte of the centre row changes the decision")
}

#[test]
fn one_changed_frame_byte_diverges_at_exactly_that_step() {
    let fixture = fixture();
    let (episode, index) = (1u32, 12u32);
    let (policy, steps) = episode_inputs(&fixture, episode);
    let byte = a_byte_that_matters(&policy, &steps, index as usize);
    let edited = rewrite(&fixture, |m| {
        if let Msg::Frame {
            episode: e,
            index: i,
            pixels,
        } = m
        {
            if (*e, *i) == (episode, index) {
                pixels[byte] ^= 0xff;
            }
        }
    });
    let rep = replay_bytes(&edited).unwrap();
    let first = rep
        .divergences
        .first()
        .expect("a changed frame must diverge");
    assert_eq!((first.episode, first.index), (episode, index), "{first:?}");
    // Every decision before it matched (40 steps of episode 0, 12 of episode 1).
    assert_eq!(first.step, 52);
    assert!(rep.matched >= 52 && rep.diverged >= 1);
    assert_eq!(rep.matched + rep.diverged, FIXTURE_DECISIONS);
    assert!(rep.cut.is_none() && !rep.identical());
}

/// Decisions per chunk, counted by mcap's own indexed reader (independent of reins'
/// streaming reader), with each chunk's end offset.
fn decisions_per_chunk(full: &[u8]) -> Vec<(u64, u64)> {
    let summary = mcap::Summary::read(full)
        .unwrap()
        .expect("a summary section");
    summary
        .chunk_indexes
        .iter()
        .map(|ci| {
            let n = summary
                .stream_chunk(full, ci)
                .unwrap()
                .filter(|m| m.as_ref().unwrap().channel.topic == "/decision")
                .count() as u64;
            (ci.chunk_start_offset + ci.chunk_length, n)
        })
        .collect()
}

#[test]
fn truncated_at_many_offsets_never_panics_and_replays_the_complete_prefix() {
    let full = fixture();
    let chunks = decisions_per_chunk(&full);
    assert!(chunks.len() >= 2, "the fixture should span several chunks");
    let mut offsets: Vec<usize> = (0..full.len()).step_by(full.len() / 150 + 1).collect();
    for (end, _) in &chunks {
        let e = *end as usize;
        offsets.extend([e - 1, e, e + 1]);
    }
    offsets.extend(full.len() - 40..full.len());
    offsets.sort_unstable();
    offsets.dedup();
    let mut last = 0u64;
    for &k in &offsets {
        match replay_bytes(&full[..k]) {
            Ok(rep) => {
                let cut = rep
                    .cut
                    .as_ref()
                    .unwrap_or_else(|| panic!("cut at {k}: not reported"));
                assert_eq!(cut.offset, k as u64, "cut at {k}: the end reported");
                assert_eq!(rep.diverged, 0, "cut at {k}");
                assert!(
                    rep.decisions >= last,
                    "cut at {k}: fewer decisions than a shorter cut"
                );
                assert!(rep.decisions <= FIXTURE_DECISIONS);
                // Everything in the chunks that end at or before the cut was replayed.
                let whole: u64 = chunks
                    .iter()
                    .filter(|(end, _)| *end as usize <= k)
                    .map(|(_, n)| n)
                    .sum();
                assert!(
                    rep.decisions >= whole,
                    "cut at {k}: {} < {whole}",
                    rep.decisions
                );
                last = rep.decisions;
            }
            // Only a log cut before its metadata record is refused outright.
            Err(LogError::Truncated { offset, .. }) => {
                assert_eq!(offset, k as u64);
                assert_eq!(
                    last, 0,
                    "cut at {k}: refused after a longer prefix replayed"
                );
            }
            Err(e) => panic!("cut at {k}: {e}"),
        }
    }
    // The whole file minus its last byte still replays every decision.
    assert_eq!(last, FIXTURE_DECISIONS);
}
