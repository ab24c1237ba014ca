//! Records whose inner length fields lie, as the `replay` fuzz target made them: reading
//! and replaying never allocates by a claimed length (a counting allocator checks the
//! largest single allocation) and never panics; what reins reads gives a typed error.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use mcap::records::op;
use mcap_log::{replay, LogError, LogReader, ReplayOptions};

/// The system allocator, remembering the largest allocation since the last reset.
struct Largest;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static ALLOC: Largest = Largest;

/// No allocation here needs more than this (the files are a few hundred bytes).
const SMALL: usize = 1 << 20;

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend((body.len() as u64).to_le_bytes());
    r.extend(body);
    r
}

fn string(s: &[u8], claimed: u32) -> Vec<u8> {
    let mut b = claimed.to_le_bytes().to_vec();
    b.extend(s);
    b
}

/// An MCAP file: magic, `records`, data end, a footer without a summary, magic.
fn file(records: &[Vec<u8>]) -> Vec<u8> {
    let mut f = mcap::MAGIC.to_vec();
    for r in records {
        f.extend(r);
    }
    f.extend(record(op::DATA_END, &[0; 4]));
    f.extend(record(op::FOOTER, &[0; 20]));
    f.extend(mcap::MAGIC);
    f
}

/// Replays `bytes` from a seekable source, and checks the largest allocation.
fn replay_small(what: &str, bytes: &[u8]) -> Result<mcap_log::ReplayReport, LogError> {
    LARGEST.store(0, Ordering::Relaxed);
    let r = replay(
        LogReader::seekable(Path::new(what), Cursor::new(bytes)),
        ReplayOptions::default(),
    );
    let largest = LARGEST.load(Ordering::Relaxed);
    assert!(
        largest <= SMALL,
        "{what}: allocated {largest} bytes at once"
    );
    r
}

fn header(profile_claimed: u32) -> Vec<u8> {
    let mut body = string(b"reins", profile_claimed);
    body.extend(string(b"", 0));
    record(op::HEADER, &body)
}

/// One test, so that no other test's allocations land between a reset and its check.
#[test]
fn lying_length_fields_neither_allocate_by_their_claim_nor_panic() {
    // A header whose profile string claims ~4 GiB: reins does not read the header.
    let rep = replay_small("header", &file(&[header(0xfdff_fffe)])).unwrap();
    assert!(rep.meta.is_none() && rep.decisions == 0);

    // A reins.run metadata record whose first map key claims 2 GiB.
    let mut body = string(b"reins.run", 9);
    body.extend(8u32.to_le_bytes());
    body.extend(string(b"format", 0x8000_0000));
    let meta = record(op::METADATA, &body);
    match replay_small("metadata", &file(&[header(5), meta])) {
        Err(LogError::Corrupt { .. }) => {}
        r => panic!("metadata: expected Corrupt, got {r:?}"),
    }

    // The policy attachment with no room for its CRC (mcap 0.26 panics slicing it).
    let mut body = vec![0u8; 16];
    body.extend(string(b"policy.rpol", 11));
    body.extend(string(b"x", 1));
    body.extend(0u64.to_le_bytes());
    let att = record(op::ATTACHMENT, &body);
    match replay_small("attachment", &file(&[header(5), att])) {
        Err(LogError::Corrupt { .. }) => {}
        r => panic!("attachment: expected Corrupt, got {r:?}"),
    }

    // A summary whose metadata index names a ~4 GiB string: the index is passed over.
    let mut f = mcap::MAGIC.to_vec();
    f.extend(header(5));
    f.extend(record(op::DATA_END, &[0; 4]));
    let summary_start = f.len() as u64;
    let mut index = vec![0u8; 16];
    index.extend(string(b"reins.run", 0xffff_fff0));
    f.extend(record(op::METADATA_INDEX, &index));
    let mut footer = summary_start.to_le_bytes().to_vec();
    footer.extend([0; 12]);
    f.extend(record(op::FOOTER, &footer));
    f.extend(mcap::MAGIC);
    LARGEST.store(0, Ordering::Relaxed);
    let mut r = LogReader::seekable(Path::new("index"), Cursor::new(&f[..]));
    let head = r.find_head(true).unwrap().expect("seekable");
    assert!(LARGEST.load(Ordering::Relaxed) <= SMALL);
    assert_eq!((head.meta, head.policy), (None, None));
}
