//! Zero-copy decoding and whole-file validation.

use crate::check::check_op;
use crate::error::{FormatError, Record};
use crate::plan::{check_arena, lifetimes};
use crate::types::{DType, Header, Op, Tensor, MAX_OPS, MAX_TENSORS};
use crate::{crc32, FORMAT_VERSION, MAGIC};

/// Bytes before the body: magic, version and the body length.
pub const PREFIX_LEN: usize = 10;
/// Bytes after the body: the CRC-32.
pub const TRAILER_LEN: usize = 4;

/// A validated policy file, borrowing its blobs from the bytes it was parsed from.
#[derive(Clone, Debug)]
pub struct PolicyFile<'a> {
    pub header: Header<'a>,
    tensors: [Tensor; MAX_TENSORS],
    ops: [Option<Op<'a>>; MAX_OPS],
    /// The CRC-32 stored in (and verified against) the file.
    pub crc: u32,
    /// The file's length in bytes.
    pub len: u32,
}

const EMPTY_TENSOR: Tensor = Tensor {
    shape: [0; 3],
    rank: 0,
    dtype: DType::I8,
    scale: 0.0,
    zero_point: 0,
    offset: 0,
};

impl<'a> PolicyFile<'a> {
    /// Decodes and validates `bytes`. Never panics; every refusal is a [`FormatError`].
    pub fn parse(bytes: &'a [u8]) -> Result<PolicyFile<'a>, FormatError> {
        let min = (PREFIX_LEN + TRAILER_LEN) as u64;
        if (bytes.len() as u64) < min {
            // Still say what the magic was, if there is one: that is the likelier mistake.
            if bytes.len() >= 4 && bytes[..4] != MAGIC {
                return Err(bad_magic(bytes));
            }
            return Err(FormatError::Truncated {
                needed: min,
                available: bytes.len() as u64,
            });
        }
        if bytes[..4] != MAGIC {
            return Err(bad_magic(bytes));
        }
        let version = u16::from_le_bytes([bytes[4], bytes[5]]);
        if version != FORMAT_VERSION {
            return Err(FormatError::UnsupportedVersion {
                found: version,
                supported: FORMAT_VERSION,
            });
        }
        // The body length comes before the CRC check so that a cut file says "truncated"
        // with the numbers, not just "corrupted".
        let body_len = u32::from_le_bytes([bytes[6], bytes[7], bytes[8], bytes[9]]) as u64;
        let needed = PREFIX_LEN as u64 + body_len + TRAILER_LEN as u64;
        if (bytes.len() as u64) < needed {
            return Err(FormatError::Truncated {
                needed,
                available: bytes.len() as u64,
            });
        }
        if (bytes.len() as u64) > needed {
            return Err(FormatError::TrailingBytes {
                count: bytes.len() as u64 - needed,
            });
        }
        let split = bytes.len() - TRAILER_LEN;
        let stored = u32::from_le_bytes([
            bytes[split],
            bytes[split + 1],
            bytes[split + 2],
            bytes[split + 3],
        ]);
        let computed = crc32(&bytes[..split]);
        if stored != computed {
            return Err(FormatError::CrcMismatch { stored, computed });
        }
        let body = &bytes[PREFIX_LEN..split];
        let mut rest = body;
        let at = |rest: &[u8]| (body.len() - rest.len()) as u64;

        let (header, r): (Header<'a>, _) =
            postcard::take_from_bytes(rest).map_err(|_| FormatError::Malformed {
                record: Record::Header,
                offset: 0,
            })?;
        rest = r;
        let (nt, no) = (header.tensor_count as usize, header.op_count as usize);
        if nt > MAX_TENSORS {
            return Err(FormatError::TooMany {
                what: "tensors",
                found: nt as u32,
                max: MAX_TENSORS as u32,
            });
        }
        if no > MAX_OPS || no == 0 {
            return Err(FormatError::TooMany {
                what: "ops (or none at all)",
                found: no as u32,
                max: MAX_OPS as u32,
            });
        }
        let mut tensors = [EMPTY_TENSOR; MAX_TENSORS];
        for (i, slot) in tensors.iter_mut().enumerate().take(nt) {
            let (t, r) =
                postcard::take_from_bytes::<Tensor>(rest).map_err(|_| FormatError::Malformed {
                    record: Record::Tensor(i as u16),
                    offset: at(rest),
                })?;
            *slot = t;
            rest = r;
        }
        let mut ops: [Option<Op<'a>>; MAX_OPS] = [None; MAX_OPS];
        for (i, slot) in ops.iter_mut().enumerate().take(no) {
            let (op, r) =
                postcard::take_from_bytes::<Op<'a>>(rest).map_err(|_| FormatError::Malformed {
                    record: Record::Op(i as u16),
                    offset: at(rest),
                })?;
            *slot = Some(op);
            rest = r;
        }
        if !rest.is_empty() {
            return Err(FormatError::TrailingBytes {
                count: rest.len() as u64,
            });
        }
        let file = PolicyFile {
            header,
            tensors,
            ops,
            crc: stored,
            len: bytes.len() as u32,
        };
        file.validate()?;
        Ok(file)
    }

    /// The tensor table.
    pub fn tensors(&self) -> &[Tensor] {
        &self.tensors[..self.header.tensor_count as usize]
    }

    /// The op at `i` (every slot below `op_count` is filled after `parse`).
    pub fn ops(&self) -> impl Iterator<Item = &Op<'a>> + '_ {
        self.ops[..self.header.op_count as usize].iter().flatten()
    }

    /// Ops as a slice of options (the runtime iterates these without allocation).
    pub fn op_slots(&self) -> &[Option<Op<'a>>] {
        &self.ops[..self.header.op_count as usize]
    }

    fn validate(&self) -> Result<(), FormatError> {
        let h = &self.header;
        validate_specs(h)?;
        for (i, t) in self.tensors().iter().enumerate() {
            validate_tensor(i as u16, t)?;
        }
        if h.io.encoder_ops == 0 || h.io.encoder_ops >= h.op_count {
            return Err(FormatError::BadIo {
                reason: "encoder_ops must leave at least one op in each stage",
            });
        }
        // Lifetimes need a plain slice of ops; the slots are all Some after parse.
        let mut dense = [DUMMY_OP; MAX_OPS];
        let mut macs = 0u64;
        for (i, (d, op)) in dense.iter_mut().zip(self.ops()).enumerate() {
            macs += check_op(i as u16, op, self.tensors())?;
            *d = *op;
        }
        validate_io(h, self.tensors())?;
        let ops = &dense[..h.op_count as usize];
        let life = lifetimes(self.tensors(), ops, &h.io)?;
        check_arena(self.tensors(), &life, h.arena_bytes)?;
        if macs != h.macs_per_step {
            return Err(FormatError::MacMismatch {
                stored: h.macs_per_step,
                computed: macs,
            });
        }
        Ok(())
    }
}

const DUMMY_OP: Op<'static> = Op::Lut {
    input: 0,
    output: 0,
    table: &[],
};

fn bad_magic(bytes: &[u8]) -> FormatError {
    let mut found = [0u8; 4];
    found.copy_from_slice(&bytes[..4]);
    FormatError::BadMagic {
        expected: MAGIC,
        found,
    }
}

fn validate_specs(h: &Header<'_>) -> Result<(), FormatError> {
    let o = &h.observation;
    if o.stack == 0 || o.stack > 16 {
        return Err(FormatError::BadObservation {
            reason: "stack depth must be 1..=16",
        });
    }
    if o.scalar_count != 5 {
        return Err(FormatError::BadObservation {
            reason: "scalar count must be 5",
        });
    }
    let mut seen = [false; 5];
    for &k in &o.scalar_order {
        if k >= 5 || seen[k as usize] {
            return Err(FormatError::BadObservation {
                reason: "scalar order must be a permutation of the five scalars",
            });
        }
        seen[k as usize] = true;
    }
    if o.features & !crate::obs_features::ALL != 0 {
        return Err(FormatError::BadObservation {
            reason: "observation features hold bits this version does not define",
        });
    }
    let a = &h.action_space;
    if a.steer_count == 0 || a.actions != a.steer_count as u16 * 2 || a.actions > 64 {
        return Err(FormatError::BadActionSpace {
            reason: "actions must be steer_count x 2 throttle values, at most 64",
        });
    }
    Ok(())
}

fn validate_tensor(i: u16, t: &Tensor) -> Result<(), FormatError> {
    let bad = |reason| Err(FormatError::BadTensor { tensor: i, reason });
    if t.rank == 0 || t.rank as usize > 3 {
        return bad("rank must be 1..=3");
    }
    if t.dims().contains(&0) || t.shape[t.rank as usize..].iter().any(|d| *d != 0) {
        return bad("dimensions must be non-zero and unused ones zero");
    }
    if !(t.scale.is_finite() && t.scale > 0.0) {
        return bad("scale must be finite and positive");
    }
    if t.dtype == DType::I8 && !(-128..=127).contains(&t.zero_point) {
        return bad("int8 zero point must be in -128..=127");
    }
    if t.dtype == DType::I32 && t.zero_point != 0 {
        return bad("int32 tensors have zero point 0");
    }
    // Symmetric int16 (as TFLite's 16x8 scheme): `q - zp` then never leaves i16.
    if t.dtype == DType::I16 && t.zero_point != 0 {
        return bad("int16 tensors have zero point 0");
    }
    if t.dtype == DType::I16 && !t.offset.is_multiple_of(2) {
        return bad("int16 tensors lie at even arena offsets");
    }
    if t.elements() > 1 << 20 {
        return bad("more than 2^20 elements");
    }
    Ok(())
}

fn validate_io(h: &Header<'_>, tensors: &[Tensor]) -> Result<(), FormatError> {
    let io = &h.io;
    let get = |id: u16| tensors.get(id as usize);
    let bad = |reason| Err(FormatError::BadIo { reason });
    let (Some(frame), Some(latent), Some(hist), Some(sc), Some(lg), Some(v)) = (
        get(io.frame),
        get(io.latent),
        get(io.history),
        get(io.scalars),
        get(io.logits),
        get(io.value),
    ) else {
        return bad("an io tensor id is past the tensor table");
    };
    let o = &h.observation;
    if frame.dims() != [o.frame_height, o.frame_width, o.frame_channels] || frame.dtype != DType::I8
    {
        return bad("frame tensor must be int8 [H, W, C] of the observation spec");
    }
    // The frame is fed as q = u8 - 128: scale 1/255, zero point -128, exactly.
    if frame.zero_point != -128 || frame.scale != 1.0 / 255.0 {
        return bad("frame tensor must have scale 1/255 and zero point -128");
    }
    if latent.rank != 1 || !latent.dtype.is_activation() {
        return bad("latent must be int8 or int16 [D]");
    }
    if hist.dims() != [o.stack as u16, latent.shape[0]]
        || hist.dtype != latent.dtype
        || hist.scale != latent.scale
        || hist.zero_point != latent.zero_point
    {
        return bad("history must be [stack, D] of the latent's type and quantization");
    }
    if sc.dims() != [o.scalar_count as u16] || !sc.dtype.is_activation() {
        return bad("scalars tensor must be int8 or int16 [5]");
    }
    if lg.dims() != [h.action_space.actions] || lg.dtype != DType::I32 {
        return bad("logits must be int32 [actions]");
    }
    if v.dims() != [1] || v.dtype != DType::I32 {
        return bad("value must be int32 [1]");
    }
    let ids = [
        io.frame, io.latent, io.history, io.scalars, io.logits, io.value,
    ];
    for i in 0..ids.len() {
        for j in i + 1..ids.len() {
            if ids[i] == ids[j] {
                return bad("io tensors must be distinct");
            }
        }
    }
    Ok(())
}
