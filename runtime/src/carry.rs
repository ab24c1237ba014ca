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
//! op keeps its own copy past the file's activation arena (the bytes [`plan`] counts).

use crate::exec::{
    as_i8, channel_quant, conv1d_shape, each_pair, out_quant, range, view, view_mut, In, Kernels,
    Out, Split,
};
use crate::kernels::fast::Fast;
use crate::kernels::reference;
use model_format::{op_io, Op, PolicyFile, Tensor, TensorId};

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

/// Runs the Conv1d `op` (no padding; stride 1, as every Conv1d) for its last `rows` output
/// rows only, from the last `kernel + rows - 1` rows of its input: the rows a step cannot
/// carry over from the previous one (see the module doc). Same kernels and bits as [`crate::exec::run`] on
/// those rows. Returns false for any other op, a padded one, or tensors that did not resolve
/// (never for what [`plan`] picks from a validated file).
pub(crate) fn run_last_rows(
    op: &Op<'_>,
    tensors: &[Tensor],
    arena: &mut [u8],
    k: Kernels,
    f: Fast,
    wt: &[i16],
    rows: usize,
) -> bool {
    let Op::Conv1d {
        input,
        output,
        kernel,
        pad: 0,
        act,
        ref params,
    } = *op
    else {
        return false;
    };
    let (Some(i), Some(o)) = (tensors.get(input as usize), tensors.get(output as usize)) else {
        return false;
    };
    let Some(sp) = Split::new(arena, o) else {
        return false;
    };
    let Some(xb) = sp.input(i) else {
        return false;
    };
    let mut s = conv1d_shape(i, o, kernel, 0);
    if rows == 0 || rows > s.ho {
        return false;
    }
    // Output rows `ho - rows..` read input rows `ho - rows..h` (stride 1, no padding).
    let (x0, y0) = (
        (s.ho - rows) * s.cin * i.dtype.size() as usize,
        (s.ho - rows) * s.cout * o.dtype.size() as usize,
    );
    (s.h, s.ho) = (s.h - (s.ho - rows), rows);
    let (Some(xb), Some(yb)) = (xb.get(x0..), sp.out.get_mut(y0..)) else {
        return false;
    };
    let (Some(x), Some(y)) = (view(xb, i.dtype), view_mut(yb, o.dtype)) else {
        return false;
    };
    let (w, q, oq) = (
        as_i8(params.weights),
        channel_quant(params),
        out_quant(i, o, act),
    );
    let fast = (k == Kernels::Fast).then_some(f);
    each_pair!(x, y, |a, b| match fast {
        Some(f) => f.conv_prepared(&s, a, w, wt, &q, &oq, b),
        None => reference::conv(&s, a, w, &q, &oq, b),
    });
    true
}
