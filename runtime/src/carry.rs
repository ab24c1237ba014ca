//! Rows the head's temporal convolutions carry over from one step to the next.
//!
//! The history moves up a row a step (oldest first, the newest latent last: `Policy::step`),
//! so a Conv1d over it with no padding (stride 1, as every Conv1d) sees at step `t + 1` in
//! its rows `0..T - 1` exactly what it saw at step `t` in rows `1..T`: its output rows
//! `0..To - 1` are the previous step's rows `1..To`, the same function of the same inputs,
//! bit for bit. The same holds for such a Conv1d over one of these. A step then copies those
//! rows from the op's [`Carried`] copy of its last output and computes the last row only:
//! the paper's 4 x 512 -> 3 x 128 layer a third of its work, the 3 x 128 -> 2 x 128 one half.
//!
//! The cost stays fixed: every step after the first of an episode does the same (the first,
//! which fills the history, computes every row, as the cost check reports apart). The arena
//! the activations share may reuse an output's bytes before the next step, so each carried
//! op keeps its own copy past the file's activation arena ([`bytes`]).

use crate::exec::range;
use model_format::{op_io, Op, PolicyFile, TensorId};

/// Most Conv1d ops carried over (the paper's head has two).
pub(crate) const MAX_CARRIED: usize = 4;

/// One carried Conv1d: its op slot, its output's byte range in the arena, the bytes of one
/// output row, and where its copy of the last output starts (past the activations).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Carried {
    pub op: usize,
    pub out: (usize, usize),
    pub row: usize,
    pub copy: usize,
}

/// The carried ops of `pf` in op order, how many, and the bytes their copies take, laid out
/// from the arena's byte `pf.header.arena_bytes` on: each Conv1d without padding whose input
/// is the history (a row of it one latent) or a carried op's output, whose output has at
/// least two rows, and whose input and output no other op writes.
pub(crate) fn plan(pf: &PolicyFile<'_>) -> ([Carried; MAX_CARRIED], usize, usize) {
    let mut carried = [Carried::default(); MAX_CARRIED];
    let (mut n, mut bytes) = (0, 0);
    let mut moving: [TensorId; MAX_CARRIED + 1] = [pf.header.io.history; MAX_CARRIED + 1];
    let mut n_moving = 1;
    let tensors = pf.tensors();
    let writers = |id: TensorId| pf.ops().filter(|op| op_io(op).output == id).count();
    for (slot, op) in pf.op_slots().iter().enumerate() {
        let Some(Op::Conv1d {
            input,
            output,
            pad: 0,
            ..
        }) = *op
        else {
            continue;
        };
        let (Some(i), Some(o)) = (tensors.get(input as usize), tensors.get(output as usize)) else {
            continue;
        };
        // The history moves by one latent a step: a row of the input must be one.
        let latent = tensors.get(pf.header.io.latent as usize).map(|t| t.bytes());
        let step_is_row = input != pf.header.io.history
            || (i.shape[0] > 0 && latent == Some(i.bytes() / i.shape[0] as u64));
        let rows = o.shape[0] as usize;
        let fits = n < MAX_CARRIED && rows >= 2;
        let input_moves = moving[..n_moving].contains(&input);
        // The history has no writer among the ops; a carried output has its own op only.
        let own = writers(input) == usize::from(input != pf.header.io.history);
        if !(fits && input_moves && step_is_row && own && writers(output) == 1) {
            continue;
        }
        let out = range(o);
        carried[n] = Carried {
            op: slot,
            out,
            row: (out.1 - out.0) / rows,
            copy: pf.header.arena_bytes as usize + bytes,
        };
        bytes += out.1 - out.0;
        n += 1;
        moving[n_moving] = output;
        n_moving += 1;
    }
    (carried, n, bytes)
}
