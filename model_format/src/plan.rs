//! Tensor lifetimes and the arena plan.
//!
//! Time runs in positions: 0 is "before op 0" (the frame is written), op `i` runs at `i + 1`,
//! and the boundary between encoder and head (latent pushed into history, scalars quantized)
//! sits at position `encoder_ops`, i.e. with the last encoder op. History, logits and value
//! stay live to the end. Two tensors whose lifetimes meet must not share arena bytes; the
//! validator checks exactly what the planner guarantees.

use crate::check::op_io;
use crate::error::FormatError;
use crate::types::{IoSpec, Op, Tensor, MAX_TENSORS};

/// Inclusive lifetime `[birth, death]` in positions; `None` for an unused tensor.
pub type Lifetime = Option<(u32, u32)>;

/// Computes every tensor's lifetime, checking that each input is written before it is read
/// and that no tensor is written twice.
pub fn lifetimes(
    tensors: &[Tensor],
    ops: &[Op<'_>],
    io: &IoSpec,
) -> Result<[Lifetime; MAX_TENSORS], FormatError> {
    let mut life: [Lifetime; MAX_TENSORS] = [None; MAX_TENSORS];
    let n = tensors.len();
    if n > MAX_TENSORS {
        return Err(FormatError::TooMany {
            what: "tensors",
            found: n as u32,
            max: MAX_TENSORS as u32,
        });
    }
    let end = ops.len() as u32 + 1;
    let enc = io.encoder_ops as u32;
    let birth = |t: u16, at: u32, op: u16, life: &mut [Lifetime; MAX_TENSORS]| {
        let slot = &mut life[t as usize];
        if slot.is_some() {
            return Err(FormatError::WrittenTwice { op, tensor: t });
        }
        *slot = Some((at, at));
        Ok(())
    };
    for t in [
        io.frame, io.history, io.scalars, io.latent, io.logits, io.value,
    ] {
        if t as usize >= n {
            return Err(FormatError::BadIo {
                reason: "an io tensor id is past the tensor table",
            });
        }
    }
    birth(io.frame, 0, 0, &mut life)?;
    birth(io.history, 0, 0, &mut life)?;
    birth(io.scalars, enc, io.encoder_ops, &mut life)?;
    for (i, op) in ops.iter().enumerate() {
        let at = i as u32 + 1;
        let oi = op_io(op);
        for &t in oi.inputs() {
            let ok = match life.get_mut(t as usize) {
                Some(Some((b, d))) if *b <= at => {
                    *d = (*d).max(at);
                    true
                }
                _ => false,
            };
            // The encoder stage may read only the frame and its own results.
            let stage_ok = i >= enc as usize || (t != io.history && t != io.scalars);
            if !ok || !stage_ok {
                return Err(FormatError::UseBeforeWrite {
                    op: i as u16,
                    tensor: t,
                });
            }
        }
        if oi.output as usize >= n {
            return Err(FormatError::BadTensorId {
                op: i as u16,
                id: oi.output,
                count: n as u16,
            });
        }
        birth(oi.output, at, i as u16, &mut life)?;
    }
    // The latent is copied into history at the boundary; outputs are read after the last op.
    for (t, until) in [
        (io.latent, enc),
        (io.history, end),
        (io.logits, end),
        (io.value, end),
    ] {
        match &mut life[t as usize] {
            Some((b, d)) if *b <= until => *d = (*d).max(until),
            _ => {
                return Err(FormatError::BadIo {
                    reason: "latent, logits or value is not written by its stage",
                })
            }
        }
    }
    Ok(life)
}

fn meet(a: (u32, u32), b: (u32, u32)) -> bool {
    a.0 <= b.1 && b.0 <= a.1
}

fn disjoint(a: &Tensor, b: &Tensor) -> bool {
    let (a0, a1) = (a.offset as u64, a.offset as u64 + a.bytes());
    let (b0, b1) = (b.offset as u64, b.offset as u64 + b.bytes());
    a1 <= b0 || b1 <= a0
}

/// Checks that every tensor fits the arena and live tensors never share bytes.
pub fn check_arena(
    tensors: &[Tensor],
    life: &[Lifetime; MAX_TENSORS],
    arena: u32,
) -> Result<(), FormatError> {
    for (i, t) in tensors.iter().enumerate() {
        let end = t.offset as u64 + t.bytes();
        if life[i].is_some() && end > arena as u64 {
            return Err(FormatError::ArenaOverflow {
                tensor: i as u16,
                end,
                arena,
            });
        }
    }
    for i in 0..tensors.len() {
        for j in i + 1..tensors.len() {
            if let (Some(a), Some(b)) = (life[i], life[j]) {
                if meet(a, b) && !disjoint(&tensors[i], &tensors[j]) {
                    return Err(FormatError::ArenaOverlap {
                        a: i as u16,
                        b: j as u16,
                    });
                }
            }
        }
    }
    Ok(())
}

/// Places every tensor (first fit, largest first, 4-byte aligned) and returns the arena size.
/// Deterministic: ties are broken by tensor index.
pub fn plan_arena(tensors: &mut [Tensor], ops: &[Op<'_>], io: &IoSpec) -> Result<u32, FormatError> {
    let life = lifetimes(tensors, ops, io)?;
    let n = tensors.len();
    let mut order = [0usize; MAX_TENSORS];
    for (i, o) in order.iter_mut().enumerate().take(n) {
        *o = i;
    }
    let order = &mut order[..n];
    // Insertion sort by (bytes desc, index): small n, no allocation, stable.
    for i in 1..n {
        let mut j = i;
        while j > 0 && tensors[order[j - 1]].bytes() < tensors[order[j]].bytes() {
            order.swap(j - 1, j);
            j -= 1;
        }
    }
    let mut placed = [false; MAX_TENSORS];
    let mut arena = 0u64;
    for k in 0..n {
        let t = order[k];
        let Some(lt) = life[t] else { continue };
        let size = tensors[t].bytes().div_ceil(4) * 4;
        let mut offset = 0u64;
        // Bump past every placed, simultaneously live tensor that collides, until none does.
        loop {
            let mut moved = false;
            for &u in order[..k].iter() {
                if !placed[u] {
                    continue;
                }
                let (Some(lu), tu) = (life[u], &tensors[u]) else {
                    continue;
                };
                let (u0, u1) = (tu.offset as u64, tu.offset as u64 + tu.bytes());
                if meet(lt, lu) && offset < u1 && u0 < offset + size {
                    offset = u1.div_ceil(4) * 4;
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
        if offset + size > u32::MAX as u64 {
            return Err(FormatError::Encode {
                reason: "arena larger than 4 GiB",
            });
        }
        tensors[t].offset = offset as u32;
        placed[t] = true;
        arena = arena.max(offset + size);
    }
    Ok(arena as u32)
}
