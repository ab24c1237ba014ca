//! The AVX2 entries of the fast kernels: each kernel body monomorphised for [`Avx2`] inside a
//! function compiled with AVX2 enabled, into which everything below it, the AVX2 inner
//! products included, is `#[inline(always)]` (and the compiler's own vectorisation of the
//! loops around them uses AVX2 too). Called only from [`super::Fast`], which holds an
//! [`Avx2`] only where the CPU has AVX2. Each gives the bits of the reference kernel, which
//! `conformance/tests/kernels_match.rs` checks on every CPU with AVX2.

use super::{Act, AddParams, Avx2, ChannelQuant, ConvShape, OutQuant};
use crate::kernels::reference;

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn conv<A: Act, B: Act>(
    i: Avx2,
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    super::conv::conv_x86(i, s, x, w, q, oq, out)
}

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn conv_packed<A: Act, B: Act>(
    i: Avx2,
    s: &ConvShape,
    x: &[A],
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    super::packed::conv(i, s, x, wt, q, oq, out)
}

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn depthwise<A: Act, B: Act>(
    i: Avx2,
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    super::depthwise::depthwise(i, s, x, w, q, oq, out)
}

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn depthwise_packed<A: Act, B: Act>(
    i: Avx2,
    s: &ConvShape,
    x: &[A],
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    // SAFETY: AVX2 by this function's contract, and this is an AVX2 entry.
    unsafe { super::depthwise_x86::depthwise(i, s, x, wt, q, oq, out) }
}

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn fc<A: Act, B: Act>(
    i: Avx2,
    n: usize,
    cout: usize,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    super::fc::fc(i, n, cout, x, w, q, oq, out)
}

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn fc_i32<A: Act>(
    i: Avx2,
    n: usize,
    cout: usize,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    in_zp: i32,
    out: &mut [u8],
) {
    super::fc::fc_i32(i, n, cout, x, w, q, in_zp, out)
}

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn add<A: Act>(_: Avx2, p: &AddParams, a: &[A], b: &[A], out: &mut [A]) {
    if let (Some(a16), Some(b16), Some(o16)) = (A::as_i16(a), A::as_i16(b), A::as_i16_mut(out)) {
        // SAFETY: AVX2 by this function's contract, and this is an AVX2 entry.
        return unsafe { super::add_x86::add16(p, a16, b16, o16) };
    }
    super::add::add(p, a, b, out)
}

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn lut(_: Avx2, table: &[u8; 256], x: &[i8], out: &mut [i8]) {
    reference::lut(table, x, out)
}

/// # Safety
/// The CPU must have AVX2 (the caller holds an [`Avx2`]).
#[target_feature(enable = "avx2")]
pub(super) unsafe fn lut16(_: Avx2, table: &[u8], x: &[i16], out: &mut [i16]) {
    // SAFETY: AVX2 by this function's contract, and this is an AVX2 entry.
    unsafe { super::lut_x86::lut16(table, x, out) }
}
