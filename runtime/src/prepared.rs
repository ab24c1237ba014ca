//! Weights repacked once, when a policy is loaded, into the layout of the kernel path that
//! runs them: TFLite Micro's "prepare" into the persistent arena, XNNPACK's packed weights.
//!
//! On x86_64 each dense convolution whose receptive field fits (the stem, every pointwise
//! layer, the short Conv1d) gets its `[cout][field]` int8 rows transposed into int16 input
//! pairs with 16 output channels side by side (`kernels::fast::prepare`), which the SSE2 and
//! AVX2 kernels sweep with one broadcast and one `pmaddwd` per 8 channels and no horizontal
//! sums; each depthwise one's taps go in pairs interleaved as the AVX2 kernel's
//! `vpmaddwd` reads them. Where the CPU has AVX-512 VNNI, every dense layer (the convolutions,
//! and every fully connected layer with an activation output, as `[1, n]`:
//! `kernels::fast::prepare_fc`) also gets its int8 rows 16 channels side by side in groups of
//! four inputs, as `vpdpbusd` reads them, after its channels' weight sums (`fast/vnni.rs`),
//! and every depthwise one its taps in channel-ordered pairs after its sums
//! (`fast/depthwise_avx512.rs`).
//! Repacking on every step instead would cost as much as the layer. The region
//! follows the activations in the caller's arena, op after op in file order, and
//! [`crate::Policy::arena_bytes`] counts it. Other targets prepare nothing: their kernels
//! read the file's rows, and their arena is the file's.

use crate::exec::{conv_weights, fc_weights};
use crate::kernels::fast::{prepare, prepare_fc, prepared_fc_len, prepared_len};
#[cfg(target_arch = "x86_64")]
use model_format::MAX_OPS;
use model_format::{Op, PolicyFile};

/// The prepared entries (i16) of `op`: 0 for an op with nothing to prepare.
pub(crate) fn op_len(op: &Op<'_>, pf: &PolicyFile<'_>) -> usize {
    if let Some((s, _, dw)) = conv_weights(op, pf.tensors()) {
        return prepared_len(&s, dw);
    }
    match fc_weights(op, pf.tensors()) {
        Some((n, cout, _)) => prepared_fc_len(n, cout),
        None => 0,
    }
}

/// The prepared entries of every op of `pf`.
pub(crate) fn total_len(pf: &PolicyFile<'_>) -> usize {
    pf.op_slots()
        .iter()
        .flatten()
        .map(|op| op_len(op, pf))
        .sum()
}

/// Bytes the region needs in an arena of any alignment: its entries and one byte to make
/// its start even.
pub(crate) fn bytes(pf: &PolicyFile<'_>) -> usize {
    match total_len(pf) {
        0 => 0,
        n => 2 * n + 1,
    }
}

/// Where each op slot's prepared weights start (entries), and after the last where they end:
/// slot `i` owns `[at[i], at[i + 1])`. Computed once by `Policy::new`, so a step looks its
/// ops' slices up instead of deriving their shapes again. x86_64 only: nothing is prepared
/// elsewhere.
#[cfg(target_arch = "x86_64")]
pub(crate) fn offsets(pf: &PolicyFile<'_>) -> [u32; MAX_OPS + 1] {
    let mut at = [0u32; MAX_OPS + 1];
    let mut n = 0usize;
    for (i, op) in pf.op_slots().iter().enumerate().take(MAX_OPS) {
        n += op.as_ref().map_or(0, |op| op_len(op, pf));
        at[i + 1] = u32::try_from(n).unwrap_or(u32::MAX);
    }
    // Slots past the file's ops own nothing.
    let last = at[pf.op_slots().len().min(MAX_OPS)];
    for a in at.iter_mut().skip(pf.op_slots().len().min(MAX_OPS) + 1) {
        *a = last;
    }
    at
}

/// Writes every op's prepared weights into `out` ([`total_len`] entries), in file order.
pub(crate) fn fill(pf: &PolicyFile<'_>, out: &mut [i16]) {
    let mut at = 0;
    for op in pf.op_slots().iter().flatten() {
        if let Some((s, w, dw)) = conv_weights(op, pf.tensors()) {
            let n = prepared_len(&s, dw);
            if n > 0 && at + n <= out.len() {
                prepare(&s, dw, w, &mut out[at..at + n]);
            }
            at += n;
        } else if let Some((n_in, cout, w)) = fc_weights(op, pf.tensors()) {
            let n = prepared_fc_len(n_in, cout);
            if n > 0 && at + n <= out.len() {
                prepare_fc(n_in, cout, w, &mut out[at..at + n]);
            }
            at += n;
        }
    }
}
