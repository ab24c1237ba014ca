//! The reins policy file: one compact, versioned, checksummed file per trained policy.
//!
//! Layout: `MAGIC` (4 bytes), [`FORMAT_VERSION`] (u16 LE), body length (u32 LE), a postcard
//! body, CRC-32 (u32 LE)
//! over everything before it. The body is one [`Header`], then `tensor_count` [`Tensor`]
//! records, then `op_count` [`Op`] records, each a postcard value (see `FORMAT.md`).
//!
//! Principal types: [`PolicyFile`] (zero-copy decoding plus validation of everything a runtime
//! will index), [`Header`], [`Tensor`], [`Op`], and [`FormatError`]. With the `alloc` feature,
//! [`build`] plans the arena, counts MACs and writes a file, and [`owned`] holds ops with
//! owned blobs and lays out lookup tables for whoever builds one. This crate does no arithmetic on
//! the network: it describes and checks; `runtime` computes.
#![cfg_attr(not(feature = "std"), no_std)]
// The decoder is zero-copy through safe slices alone: no unsafe anywhere in it.
#![forbid(unsafe_code)]

#[cfg(feature = "alloc")]
extern crate alloc;

mod check;
mod decode;
#[cfg(feature = "alloc")]
mod encode;
mod error;
#[cfg(feature = "alloc")]
pub mod owned;
mod plan;
mod types;

pub use check::{check_op, op_io, op_name, OpIo};
pub use decode::{PolicyFile, PREFIX_LEN, TRAILER_LEN};
#[cfg(feature = "alloc")]
pub use encode::{build, encode, encode_unchecked, reseal};
pub use error::{FormatError, Record};
pub use plan::{check_arena, lifetimes, plan_arena, Lifetime};
pub use types::*;

/// The first four bytes of every policy file.
pub const MAGIC: [u8; 4] = *b"RPOL";
/// The wire format version this build reads and writes. Any change to the layout bumps it.
/// Version 2 added int16 activations (`DType::I16`, 16-bit clamp bounds, the interpolated
/// int16 lookup table); version 3 the observation's `features` byte (route band, signed
/// scalars). Older files are refused with a message to re-export.
pub const FORMAT_VERSION: u16 = 3;

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// CRC-32 (ISO-HDLC, the zlib/PNG one) of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    CRC.checksum(bytes)
}

/// Reads little-endian i16 number `i` of a blob validated by [`PolicyFile::parse`].
#[inline]
pub fn le_i16(blob: &[u8], i: usize) -> i16 {
    i16::from_le_bytes([blob[2 * i], blob[2 * i + 1]])
}

/// Bytes of an int16 lookup table (513 LE samples).
pub const LUT16_BYTES: usize = 2 * 513;

/// Reads little-endian i32 number `i` of a blob validated by [`PolicyFile::parse`].
#[inline]
pub fn le_i32(blob: &[u8], i: usize) -> i32 {
    let b = &blob[4 * i..4 * i + 4];
    i32::from_le_bytes([b[0], b[1], b[2], b[3]])
}
