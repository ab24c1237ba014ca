//! Optimised kernels, bit-identical to [`super::reference`].
//!
//! Everything weighted becomes matrix-vector work on a widened activation vector: the
//! activations a group of outputs shares are converted once to `x - zp` in i16 (the padding
//! as 0, which is exactly "padding contributes nothing"), then swept against contiguous
//! weight rows four at a time by the path's `dot4` (`super::dot`). No im2col buffer: the
//! vector is one output pixel's receptive field (at most [`PATCH`] values, on the stack) or
//! a chunk of a fully connected layer's input.
//!
//! One file per op: `conv.rs` (dense convolutions: the windowed KxK ones, the stem and
//! Conv1d among them, and the choice of strategy), `pointwise.rs`, `depthwise.rs`, `fc.rs`,
//! `add.rs` (the table lookups are the reference's own code, compiled per path); `rows.rs` holds what they share (the scratch, the row sweeps). This file holds
//! [`Fast`], the kernels bound to one [`KernelPath`], and the dispatch to each path.
//!
//! Each kernel body is generic over the path's instruction set (`dot::Isa`) and
//! `#[inline(always)]` down to the inner products, so a path's kernel is one function with
//! that path's loops inside; AVX2's entries (`avx2.rs`) are
//! `#[target_feature(enable = "avx2")]`, which the inlined code then shares.

mod add;
#[cfg(target_arch = "x86_64")]
mod avx2;
mod conv;
mod depthwise;
mod fc;
mod pointwise;
mod rows;

#[cfg(reins_arm_dsp)]
use super::dot::ArmDsp;
#[cfg(not(reins_arm_dsp))]
use super::dot::Portable;
#[cfg(target_arch = "x86_64")]
use super::dot::{Avx2, Sse2};
use super::requant::BLOCK;
use super::{reference, Act, AddParams, ChannelQuant, ConvShape, KernelPath, OutQuant};

/// Output channels accumulated together (an i32 array on the stack).
const ACC: usize = BLOCK;
/// Activations widened at a time for a fully connected layer.
const CHUNK: usize = 512;
/// Largest receptive field (`kh * kw * cin`) the convolution keeps on the stack; larger ones
/// fall back to the reference kernel (same bits, slower). 2048 covers 3x3 up to 227 input
/// channels and the temporal Conv1d (k = 2) up to 1024.
pub const PATCH: usize = 2048;
/// Channels a depthwise step accumulates together.
const DW: usize = 64;

/// The optimised kernels bound to a [`KernelPath`] this CPU can run: [`Fast::new`] refuses
/// any other, so holding a `Fast` is what makes its AVX2 code safe to call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fast(Token);

/// The instruction-set marker of each path this build compiles (the device's has one).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Token {
    #[cfg(not(reins_arm_dsp))]
    Portable(Portable),
    #[cfg(target_arch = "x86_64")]
    Sse2(Sse2),
    #[cfg(target_arch = "x86_64")]
    Avx2(Avx2),
    #[cfg(reins_arm_dsp)]
    ArmDsp(ArmDsp),
}

impl Fast {
    /// The kernels of `path`, or `None` where this build or CPU lacks it (AVX2 on a CPU
    /// without it, or without `std` in a build that does not enable it; ARM DSP off the
    /// targets that have it; portable on those targets, whose flash holds one path).
    pub fn new(path: KernelPath) -> Option<Fast> {
        let token = match path {
            #[cfg(not(reins_arm_dsp))]
            KernelPath::Portable => Token::Portable(Portable),
            #[cfg(target_arch = "x86_64")]
            KernelPath::Sse2 => Token::Sse2(Sse2),
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx2 => Token::Avx2(Avx2::new()?),
            #[cfg(reins_arm_dsp)]
            KernelPath::ArmDsp => Token::ArmDsp(ArmDsp),
            _ => return None,
        };
        Some(Fast(token))
    }

    /// The fastest path available: AVX2 where the CPU has it (detected at run time with
    /// `std`, else where the build enables it), else SSE2 on x86_64; ARM DSP on the targets
    /// `build.rs` marks; portable elsewhere.
    pub fn detect() -> Fast {
        #[cfg(target_arch = "x86_64")]
        let token = match Avx2::new() {
            Some(a) => Token::Avx2(a),
            None => Token::Sse2(Sse2),
        };
        #[cfg(reins_arm_dsp)]
        let token = Token::ArmDsp(ArmDsp);
        #[cfg(not(any(target_arch = "x86_64", reins_arm_dsp)))]
        let token = Token::Portable(Portable);
        Fast(token)
    }

    /// The path these kernels run.
    pub fn path(self) -> KernelPath {
        match self.0 {
            #[cfg(not(reins_arm_dsp))]
            Token::Portable(_) => KernelPath::Portable,
            #[cfg(target_arch = "x86_64")]
            Token::Sse2(_) => KernelPath::Sse2,
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(_) => KernelPath::Avx2,
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(_) => KernelPath::ArmDsp,
        }
    }

    /// Dense convolution (pointwise, 3x3, Conv1d). Same contract and bits as
    /// [`super::reference::conv`].
    pub fn conv<A: Act, B: Act>(
        self,
        s: &ConvShape,
        x: &[A],
        w: &[i8],
        q: &ChannelQuant<'_>,
        oq: &OutQuant,
        out: &mut [B],
    ) {
        match self.0 {
            #[cfg(not(reins_arm_dsp))]
            Token::Portable(i) => conv::conv(i, s, x, w, q, oq, out),
            #[cfg(target_arch = "x86_64")]
            Token::Sse2(i) => conv::conv_x86(i, s, x, w, q, oq, out),
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(i) => {
                // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
                // (run time with `std`, the build's target features without): this CPU has it.
                unsafe { avx2::conv(i, s, x, w, q, oq, out) }
            }
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(i) => conv::conv(i, s, x, w, q, oq, out),
        }
    }

    /// Depthwise convolution. Same contract and bits as [`super::reference::depthwise`].
    pub fn depthwise<A: Act, B: Act>(
        self,
        s: &ConvShape,
        x: &[A],
        w: &[i8],
        q: &ChannelQuant<'_>,
        oq: &OutQuant,
        out: &mut [B],
    ) {
        match self.0 {
            #[cfg(not(reins_arm_dsp))]
            Token::Portable(i) => depthwise::depthwise(i, s, x, w, q, oq, out),
            #[cfg(target_arch = "x86_64")]
            Token::Sse2(i) => depthwise::depthwise(i, s, x, w, q, oq, out),
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(i) => {
                // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
                // (run time with `std`, the build's target features without): this CPU has it.
                unsafe { avx2::depthwise(i, s, x, w, q, oq, out) }
            }
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(i) => depthwise::depthwise(i, s, x, w, q, oq, out),
        }
    }

    /// Fully connected, activation output. Same contract and bits as
    /// [`super::reference::fc`].
    #[allow(clippy::too_many_arguments)]
    pub fn fc<A: Act, B: Act>(
        self,
        n: usize,
        cout: usize,
        x: &[A],
        w: &[i8],
        q: &ChannelQuant<'_>,
        oq: &OutQuant,
        out: &mut [B],
    ) {
        match self.0 {
            #[cfg(not(reins_arm_dsp))]
            Token::Portable(i) => fc::fc(i, n, cout, x, w, q, oq, out),
            #[cfg(target_arch = "x86_64")]
            Token::Sse2(i) => fc::fc(i, n, cout, x, w, q, oq, out),
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(i) => {
                // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
                // (run time with `std`, the build's target features without): this CPU has it.
                unsafe { avx2::fc(i, n, cout, x, w, q, oq, out) }
            }
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(i) => fc::fc(i, n, cout, x, w, q, oq, out),
        }
    }

    /// Fully connected, int32 output. Same contract and bits as
    /// [`super::reference::fc_i32`].
    #[allow(clippy::too_many_arguments)]
    pub fn fc_i32<A: Act>(
        self,
        n: usize,
        cout: usize,
        x: &[A],
        w: &[i8],
        q: &ChannelQuant<'_>,
        in_zp: i32,
        out: &mut [u8],
    ) {
        match self.0 {
            #[cfg(not(reins_arm_dsp))]
            Token::Portable(i) => fc::fc_i32(i, n, cout, x, w, q, in_zp, out),
            #[cfg(target_arch = "x86_64")]
            Token::Sse2(i) => fc::fc_i32(i, n, cout, x, w, q, in_zp, out),
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(i) => {
                // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
                // (run time with `std`, the build's target features without): this CPU has it.
                unsafe { avx2::fc_i32(i, n, cout, x, w, q, in_zp, out) }
            }
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(i) => fc::fc_i32(i, n, cout, x, w, q, in_zp, out),
        }
    }

    /// TFLite's ADD. Same contract and bits as [`super::reference::add`]: one implementation
    /// (table lookups and scalar requantization), compiled with AVX2 on that path.
    pub fn add<A: Act>(self, p: &AddParams, a: &[A], b: &[A], out: &mut [A]) {
        match self.0 {
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(i) => {
                // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
                // (run time with `std`, the build's target features without): this CPU has it.
                unsafe { avx2::add(i, p, a, b, out) }
            }
            _ => add::add(p, a, b, out),
        }
    }

    /// Elementwise int8 lookup: [`super::reference::lut`] itself (a lookup per element),
    /// compiled with AVX2 on that path.
    pub fn lut(self, table: &[u8; 256], x: &[i8], out: &mut [i8]) {
        lut(Some(self), table, x, out)
    }

    /// Elementwise int16 lookup with interpolation: [`super::reference::lut16`] itself,
    /// compiled with AVX2 on that path (where the compiler vectorises it).
    pub fn lut16(self, table: &[u8], x: &[i16], out: &mut [i16]) {
        lut16(Some(self), table, x, out)
    }
}

/// [`Fast::lut`] on `fast`, or the reference for `None`: one call to the reference's code
/// except on AVX2 (so the policy's op loop keeps a single call where the paths agree).
#[inline(always)]
pub(crate) fn lut(fast: Option<Fast>, table: &[u8; 256], x: &[i8], out: &mut [i8]) {
    #[cfg(target_arch = "x86_64")]
    if let Some(Fast(Token::Avx2(i))) = fast {
        // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
        // (run time with `std`, the build's target features without): this CPU has it.
        return unsafe { avx2::lut(i, table, x, out) };
    }
    let _ = fast;
    reference::lut(table, x, out)
}

/// [`Fast::lut16`] on `fast`, or the reference for `None` (as [`lut`]).
#[inline(always)]
pub(crate) fn lut16(fast: Option<Fast>, table: &[u8], x: &[i16], out: &mut [i16]) {
    #[cfg(target_arch = "x86_64")]
    if let Some(Fast(Token::Avx2(i))) = fast {
        // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
        // (run time with `std`, the build's target features without): this CPU has it.
        return unsafe { avx2::lut16(i, table, x, out) };
    }
    let _ = fast;
    reference::lut16(table, x, out)
}

/// [`Fast::conv`] on the path [`Fast::detect`] picks.
pub fn conv<A: Act, B: Act>(
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    Fast::detect().conv(s, x, w, q, oq, out)
}

/// [`Fast::depthwise`] on the path [`Fast::detect`] picks.
pub fn depthwise<A: Act, B: Act>(
    s: &ConvShape,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    Fast::detect().depthwise(s, x, w, q, oq, out)
}

/// [`Fast::fc`] on the path [`Fast::detect`] picks.
pub fn fc<A: Act, B: Act>(
    n: usize,
    cout: usize,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    oq: &OutQuant,
    out: &mut [B],
) {
    Fast::detect().fc(n, cout, x, w, q, oq, out)
}

/// [`Fast::fc_i32`] on the path [`Fast::detect`] picks.
pub fn fc_i32<A: Act>(
    n: usize,
    cout: usize,
    x: &[A],
    w: &[i8],
    q: &ChannelQuant<'_>,
    in_zp: i32,
    out: &mut [u8],
) {
    Fast::detect().fc_i32(n, cout, x, w, q, in_zp, out)
}

/// [`Fast::add`] on the path [`Fast::detect`] picks.
pub fn add<A: Act>(p: &AddParams, a: &[A], b: &[A], out: &mut [A]) {
    Fast::detect().add(p, a, b, out)
}
