//! Writing a policy file (needs `alloc`). Every file written is parsed back before it is
//! returned, so nothing this module emits can be refused by the runtime.

use alloc::vec::Vec;

use crate::check::check_op;
use crate::decode::{PolicyFile, PREFIX_LEN};
use crate::error::FormatError;
use crate::plan::plan_arena;
use crate::types::{Header, Op, Tensor};
use crate::{crc32, FORMAT_VERSION, MAGIC};

/// Plans the arena, counts MACs, fills the header's counts and encodes the file.
/// `tensors` get their arena offsets assigned.
pub fn build(
    mut header: Header<'_>,
    tensors: &mut [Tensor],
    ops: &[Op<'_>],
) -> Result<Vec<u8>, FormatError> {
    header.tensor_count = u16::try_from(tensors.len()).map_err(|_| FormatError::Encode {
        reason: "more than 65535 tensors",
    })?;
    header.op_count = u16::try_from(ops.len()).map_err(|_| FormatError::Encode {
        reason: "more than 65535 ops",
    })?;
    header.arena_bytes = plan_arena(tensors, ops, &header.io)?;
    let mut macs = 0;
    for (i, op) in ops.iter().enumerate() {
        macs += check_op(i as u16, op, tensors)?;
    }
    header.macs_per_step = macs;
    encode(&header, tensors, ops)
}

/// Encodes exactly what it is given (counts, arena and MACs as they are), then validates.
pub fn encode(
    header: &Header<'_>,
    tensors: &[Tensor],
    ops: &[Op<'_>],
) -> Result<Vec<u8>, FormatError> {
    let bytes = encode_unchecked(header, tensors, ops)?;
    PolicyFile::parse(&bytes)?;
    Ok(bytes)
}

/// Encodes without validating: for tests that need a well-formed but invalid file.
pub fn encode_unchecked(
    header: &Header<'_>,
    tensors: &[Tensor],
    ops: &[Op<'_>],
) -> Result<Vec<u8>, FormatError> {
    let err = |_| FormatError::Encode {
        reason: "postcard serialisation failed",
    };
    let mut out = Vec::new();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&[0; 4]); // body length, filled in below
    out.extend_from_slice(&postcard::to_allocvec(header).map_err(err)?);
    for t in tensors {
        out.extend_from_slice(&postcard::to_allocvec(t).map_err(err)?);
    }
    for op in ops {
        out.extend_from_slice(&postcard::to_allocvec(op).map_err(err)?);
    }
    let body_len = u32::try_from(out.len() - PREFIX_LEN).map_err(|_| FormatError::Encode {
        reason: "body larger than 4 GiB",
    })?;
    out[6..10].copy_from_slice(&body_len.to_le_bytes());
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(out)
}

/// Recomputes the CRC of a file whose body was edited (tests of validation past the CRC).
pub fn reseal(bytes: &mut [u8]) {
    if bytes.len() < 4 {
        return;
    }
    let split = bytes.len() - 4;
    let crc = crc32(&bytes[..split]);
    bytes[split..].copy_from_slice(&crc.to_le_bytes());
}
