//! Fuzzes reading and replaying a reins log from memory: the streaming reader, the search
//! for the run metadata and policy through the summary's indexes (or one pass), and replay
//! through the runtime of whatever policy survives. Nothing may panic on any bytes, and
//! memory stays bounded: a record is capped by `mcap_log::read::RECORD_LIMIT` (64 MiB),
//! never sized by the file, so libFuzzer's RSS and malloc limits hold.
//!
//! Run from this folder: `mkdir -p corpus/replay && cp ../fixtures/logs/*.mcap corpus/replay/`
//! (optionally add the fixture rewritten without chunks or compression, which reaches the
//! message decoding sooner: `cargo run -p mcap_log --example relayout --
//! ../fixtures/logs/tiny-rel-0.5.mcap corpus/replay/plain.mcap plain`), then
//! `cargo +nightly fuzz run replay corpus/replay -- -max_total_time=600 -rss_limit_mb=512
//! -malloc_limit_mb=512`.
#![no_main]
use std::io::Cursor;
use std::path::Path;

use libfuzzer_sys::fuzz_target;
use mcap_log::{replay, LogReader, ReplayOptions};

fuzz_target!(|data: &[u8]| {
    let name = Path::new("fuzz.mcap");
    let _ = replay(
        LogReader::seekable(name, Cursor::new(data)),
        ReplayOptions::default(),
    );
    // The summary path on every input (replay looks only when the head is out of order),
    // then every event in one pass.
    let mut r = LogReader::seekable(name, Cursor::new(data));
    let _ = r.find_head(true);
    while let Ok(Some(_)) = r.next_event() {}
});
