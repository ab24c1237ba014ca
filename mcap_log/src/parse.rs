//! [`parse_record`]: `mcap::parse_record` behind checks of the length fields inside a record.
//!
//! mcap 0.26 trusts two of them. A string's `u32` length is reserved before its bytes are
//! read (binrw's `count`), so a header claiming 4 GiB allocates 4 GiB whatever the record
//! holds; and an attachment whose body ends before its CRC makes it slice
//! `body[header..len - 4]` with the start past the end, which panics. The records reins
//! reads (channel, metadata, attachment, the two index records) are walked field by field
//! here first, so every string fits in the record and an attachment has room for its CRC.

use mcap::records::{op, Record};
use mcap::McapError;

/// One field of a record's layout, as far as its length fields go.
#[derive(Clone, Copy)]
enum Field {
    /// Fixed-size integers.
    Fixed(usize),
    /// `u32` length, then that many bytes.
    Str,
    /// `u32` length in bytes, then string keys and values.
    Map,
}

use Field::{Fixed, Map, Str};

/// The fields up to the last length field of each record with one that mcap trusts.
fn layout(opcode: u8) -> &'static [Field] {
    match opcode {
        op::CHANNEL => &[Fixed(4), Str, Str, Map],
        op::METADATA => &[Str, Map],
        // log_time, create_time, name, media type, data length (the data and CRC follow).
        op::ATTACHMENT => &[Fixed(16), Str, Str, Fixed(8)],
        op::METADATA_INDEX => &[Fixed(16), Str],
        op::ATTACHMENT_INDEX => &[Fixed(40), Str, Str],
        _ => &[],
    }
}

/// Like `mcap::parse_record`, but a length field that overruns the record is an error
/// instead of an allocation of that size or a panic.
pub(crate) fn parse_record(opcode: u8, body: &[u8]) -> Result<Record<'_>, McapError> {
    let end = check_fields(body, layout(opcode))?;
    if opcode == op::ATTACHMENT {
        let data_len = u64::from_le_bytes(body[end - 8..end].try_into().expect("8 bytes"));
        let available = (body.len() - end) as u64;
        if available < 4 || data_len > available - 4 {
            return Err(McapError::BadAttachmentLength {
                header: data_len,
                available: available.saturating_sub(4),
            });
        }
    }
    mcap::parse_record(opcode, body)
}

/// Walks `fields` from the start of `body`; the offset after the last one.
fn check_fields(body: &[u8], fields: &[Field]) -> Result<usize, McapError> {
    let mut at = 0usize;
    for f in fields {
        match *f {
            Fixed(n) => at = take(body, at, n)?,
            Str => at = string(body, at)?,
            Map => {
                let len = u32_at(body, at)? as usize;
                let start = at + 4;
                let end = take(body, start, len)?;
                // mcap reads key and value strings while it is short of the map's end.
                at = start;
                while at < end {
                    at = string(body, string(body, at)?)?;
                }
            }
        }
    }
    Ok(at)
}

/// The offset after `n` bytes at `at`, if the body holds them.
fn take(body: &[u8], at: usize, n: usize) -> Result<usize, McapError> {
    match at.checked_add(n) {
        Some(end) if end <= body.len() => Ok(end),
        _ => Err(McapError::UnexpectedEoc),
    }
}

fn u32_at(body: &[u8], at: usize) -> Result<u32, McapError> {
    let end = take(body, at, 4)?;
    Ok(u32::from_le_bytes(
        body[at..end].try_into().expect("4 bytes"),
    ))
}

/// The offset after the length-prefixed string at `at`.
fn string(body: &[u8], at: usize) -> Result<usize, McapError> {
    let len = u32_at(body, at)? as usize;
    take(body, at + 4, len)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A metadata record body named `name` whose map claims `map_len` bytes.
    fn metadata(name: &str, map_len: u32, rest: &[u8]) -> Vec<u8> {
        let mut b = (name.len() as u32).to_le_bytes().to_vec();
        b.extend(name.as_bytes());
        b.extend(map_len.to_le_bytes());
        b.extend(rest);
        b
    }

    #[test]
    fn a_string_longer_than_its_record_is_an_error_not_an_allocation() {
        let mut body = 0xfdff_fffeu32.to_le_bytes().to_vec();
        body.extend(b"reins");
        assert!(matches!(
            parse_record(op::METADATA, &body),
            Err(McapError::UnexpectedEoc)
        ));
        // A map key that claims more than the record holds.
        let key = 0x8000_0000u32.to_le_bytes();
        let body = metadata("reins.run", 4, &key);
        assert!(matches!(
            parse_record(op::METADATA, &body),
            Err(McapError::UnexpectedEoc)
        ));
    }

    #[test]
    fn a_well_formed_metadata_record_still_parses() {
        let mut kv = Vec::new();
        for s in ["k", "v"] {
            kv.extend((s.len() as u32).to_le_bytes());
            kv.extend(s.as_bytes());
        }
        let body = metadata("reins.run", kv.len() as u32, &kv);
        match parse_record(op::METADATA, &body) {
            Ok(Record::Metadata(m)) => {
                assert_eq!(m.name, "reins.run");
                assert_eq!(m.metadata.get("k").map(String::as_str), Some("v"));
            }
            r => panic!("{r:?}"),
        }
    }

    /// An attachment body: times, name, media type, data length, `tail`.
    fn attachment(data_len: u64, tail: &[u8]) -> Vec<u8> {
        let mut b = vec![0u8; 16];
        for s in ["policy.rpol", "application/octet-stream"] {
            b.extend((s.len() as u32).to_le_bytes());
            b.extend(s.as_bytes());
        }
        b.extend(data_len.to_le_bytes());
        b.extend(tail);
        b
    }

    #[test]
    fn an_attachment_without_room_for_its_crc_is_an_error_not_a_panic() {
        for tail in [&[][..], &[0], &[0, 0, 0]] {
            assert!(matches!(
                parse_record(op::ATTACHMENT, &attachment(0, tail)),
                Err(McapError::BadAttachmentLength { .. })
            ));
        }
        // Data that would end inside the CRC.
        assert!(matches!(
            parse_record(op::ATTACHMENT, &attachment(2, &[1, 2, 0, 0, 0])),
            Err(McapError::BadAttachmentLength { .. })
        ));
        // Two bytes of data and a zero (unchecked) CRC.
        match parse_record(op::ATTACHMENT, &attachment(2, &[1, 2, 0, 0, 0, 0])) {
            Ok(Record::Attachment { data, .. }) => assert_eq!(&data[..], &[1, 2]),
            r => panic!("{r:?}"),
        }
    }
}
