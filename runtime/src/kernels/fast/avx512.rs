//! The AVX-512 VNNI entries of the fast kernels: the dense ones (convolutions, fully
//! connected) monomorphised for [`Avx512`] inside functions compiled with AVX-512F/BW/VNNI
//! (and AVX2) enabled, into which the `vpdpwssd` inner products (`dot/avx512.rs`) are
//! `#[inline(always)]`, and the prepared depthwise one (AVX2's tap pairs, two taps of 16
//! channels per `vpdpwssd`, `depthwise_avx512.rs`). The other kernels of the path are
//! AVX2's entries (`avx2.rs`), called with the [`Avx512`]'s [`crate::kernels::dot::Avx2`].
//! Called only from [`super::Fast`], which holds an [`Avx512`] only where the CPU has those;
//! each gives the reference's bits (`conformance/tests/kernels_match.rs` on every CPU that
//! has them).

use super::{Act, AddParams, Avx512, ChannelQuant, ConvShape, OutQuant};

/// # Safety
/// The CPU must have AVX-512F/BW/VNNI and AVX2 (the caller holds an [`Avx512`]).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn conv<A: Act, B: Act>(
    i: Avx512,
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
/// The CPU must have AVX-512F/BW/VNNI and AVX2 (the caller holds an [`Avx512`]).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn conv_packed<A: Act, B: Act>(
    i: Avx512,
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
/// The CPU must have AVX-512F/BW/VNNI and AVX2 (the caller holds an [`Avx512`]).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn fc<A: Act, B: Act>(
    i: Avx512,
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
/// The CPU must have AVX-512F/BW/VNNI and AVX2 (the caller holds an [`Avx512`]).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn fc_i32<A: Act>(
    i: Avx512,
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

/// The depthwise convolution on AVX-512's tap pairs `w5` (`depthwise_avx512.rs`), or where
/// it does not take `s` on AVX2's `w2`.
///
/// # Safety
/// The CPU must have AVX-512F/BW/VNNI and AVX2 (the caller holds an [`Avx512`]).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn depthwise_packed<A: Act, B: Act>(
    i: Avx512,
    s: &ConvShape,
    x: &[A],
    w2: &[i16],
    w5: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    // SAFETY: AVX-512F/BW/VNNI and AVX2 by this function's contract, and this is such an
    // entry.
    unsafe {
        if !super::depthwise_avx512::depthwise(i, s, x, w5, q, oq, out) {
            super::depthwise_x86::depthwise(i, s, x, w2, q, oq, out)
        }
    }
}

/// # Safety
/// The CPU must have AVX-512F/BW/VNNI and AVX2 (the caller holds an [`Avx512`]).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn conv_vnni<A: Act, B: Act>(
    i: Avx512,
    s: &ConvShape,
    x: &[A],
    wt: &[i16],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) -> bool {
    // SAFETY: AVX-512F/BW/VNNI by this function's contract, and this is such an entry.
    unsafe {
        super::vnni::conv(i, s, x, wt, q, oq, out)
            || super::vnni_window::conv(i, s, x, wt, q, oq, out)
    }
}

/// TFLite's ADD: 16 elements a step (`add_x86.rs`) where its rescalings allow, AVX2's
/// otherwise.
///
/// # Safety
/// The CPU must have AVX-512F/BW/VNNI and AVX2 (the caller holds an [`Avx512`]).
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vnni")]
pub(super) unsafe fn add<A: Act>(i: Avx512, p: &AddParams, a: &[A], b: &[A], out: &mut [A]) {
    // SAFETY: AVX-512F/BW and AVX2 by this function's contract, and this is such an entry.
    if unsafe { super::add_x86::add_avx512(p, a, b, out) } {
        return;
    }
    // SAFETY: AVX2 by this function's contract.
    unsafe { super::avx2::add(i.avx2(), p, a, b, out) }
}

/// The int8 table lookup with VBMI byte permutes (`lut_x86.rs`), 64 codes a step.
///
/// # Safety
/// The CPU must have AVX-512F/BW and AVX-512 VBMI (the caller holds an [`Avx512`] whose
/// `vbmi()` is true).
#[target_feature(enable = "avx512f,avx512bw,avx512vbmi")]
pub(super) unsafe fn lut_vbmi(_: Avx512, table: &[u8; 256], x: &[i8], out: &mut [i8]) {
    // SAFETY: AVX-512F/BW/VBMI by this function's contract, and this is such an entry.
    unsafe { super::lut_x86::lut8_vbmi(table, x, out) }
}

/// The int16 table lookup with byte permutes (`lut_x86.rs`), 64 elements a step.
///
/// # Safety
/// The CPU must have AVX-512F/BW and AVX-512 VBMI (the caller holds an [`Avx512`] whose
/// `vbmi()` is true).
#[target_feature(enable = "avx512f,avx512bw,avx512vbmi")]
pub(super) unsafe fn lut16_vbmi(_: Avx512, table: &[u8], x: &[i16], out: &mut [i16]) {
    // SAFETY: AVX-512F/BW/VBMI by this function's contract, and this is such an entry.
    unsafe { super::lut_x86::lut16_vbmi(table, x, out) }
}
