//! Every way a policy file can be refused, with the numbers that show why.

use crate::types::TensorId;

/// Which record of the body failed to decode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Record {
    Header,
    Tensor(u16),
    Op(u16),
}

/// A policy file was refused. Names what was expected and what was found.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FormatError {
    #[error("truncated: needed at least {needed} bytes, only {available} available")]
    Truncated { needed: u64, available: u64 },
    #[error("not a reins policy file: expected magic {expected:?}, found {found:?}")]
    BadMagic { expected: [u8; 4], found: [u8; 4] },
    #[error(
        "unsupported format version {found} (this build reads version {supported}; re-export the policy with this release's `reins export`)"
    )]
    UnsupportedVersion { found: u16, supported: u16 },
    #[error(
        "CRC-32 mismatch: stored {stored:#010x}, computed {computed:#010x} (the file is corrupted)"
    )]
    CrcMismatch { stored: u32, computed: u32 },
    #[error("{record:?} does not decode at body byte {offset}")]
    Malformed { record: Record, offset: u64 },
    #[error("{count} unexpected bytes after the declared end of the file or body")]
    TrailingBytes { count: u64 },
    #[error("too many {what}: {found} (at most {max})")]
    TooMany {
        what: &'static str,
        found: u32,
        max: u32,
    },
    #[error("op {op} refers to tensor {id}, but the file has {count} tensors")]
    BadTensorId { op: u16, id: TensorId, count: u16 },
    #[error("tensor {tensor}: {reason}")]
    BadTensor {
        tensor: TensorId,
        reason: &'static str,
    },
    #[error("op {op}: {what} shape mismatch: expected {expected}, found {found}")]
    ShapeMismatch {
        op: u16,
        what: &'static str,
        expected: u64,
        found: u64,
    },
    #[error("op {op}: {blob} blob has {found} bytes, its shape needs {expected}")]
    BlobLength {
        op: u16,
        blob: &'static str,
        expected: u64,
        found: u64,
    },
    #[error("op {op}: tensor {tensor} must be {expected}")]
    WrongDType {
        op: u16,
        tensor: TensorId,
        expected: &'static str,
    },
    #[error("op {op}: parameter {param} = {value} is out of range")]
    BadParam {
        op: u16,
        param: &'static str,
        value: i64,
    },
    #[error("tensor {tensor} ends at arena byte {end}, past the arena of {arena} bytes")]
    ArenaOverflow {
        tensor: TensorId,
        end: u64,
        arena: u32,
    },
    #[error("tensors {a} and {b} are live at the same time but share arena bytes")]
    ArenaOverlap { a: TensorId, b: TensorId },
    #[error("op {op} reads tensor {tensor} before anything writes it")]
    UseBeforeWrite { op: u16, tensor: TensorId },
    #[error("tensor {tensor} is written twice (by op {op} again)")]
    WrittenTwice { op: u16, tensor: TensorId },
    #[error("MAC count mismatch: header says {stored}, the ops need {computed}")]
    MacMismatch { stored: u64, computed: u64 },
    #[error("input/output spec: {reason}")]
    BadIo { reason: &'static str },
    #[error("observation spec: {reason}")]
    BadObservation { reason: &'static str },
    #[error("action-space spec: {reason}")]
    BadActionSpace { reason: &'static str },
    #[error("cannot encode: {reason}")]
    Encode { reason: &'static str },
}
