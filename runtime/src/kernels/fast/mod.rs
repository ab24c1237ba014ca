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
//! Conv1d among them, and the choice of strategy), `packed.rs` (x86_64: dense convolutions
//! against weights prepared in channels-in-lanes order; `strip.rs`, its stem by input
//! rows), `depthwise_x86.rs` (AVX2 against taps prepared in pairs; `depthwise_avx512.rs`,
//! two taps of 16 channels per `vpdpwssd` on a zero-point-padded copy of the input),
//! `vnni.rs` (AVX-512 VNNI: the fully connected layers and the Conv1d, unsigned activation
//! bytes by `vpdpbusd` against int8 weights prepared 16 channels side by side;
//! `vnni_window.rs`, the windowed ones on int8 activations, the stem among them),
//! `pointwise.rs`, `depthwise.rs` (on the
//! Cortex-M4 by tap pairs, `dot/arm_dw_pairs.rs`), `fc.rs`, `add.rs`, `lut.rs` (the int16
//! table lookup by word loads, the Cortex-M4's int8 one four a word; `lut_x86.rs`, by
//! gathers on AVX2 and byte permutes with AVX-512 VBMI);
//! `rows.rs` holds what they share (the scratch, the row sweeps). This file holds
//! [`Fast`], the kernels bound to one [`KernelPath`], and the dispatch to each path.
//!
//! Each kernel body is generic over the path's instruction set (`dot::Isa`) and
//! `#[inline(always)]` down to the inner products, so a path's kernel is one function with
//! that path's loops inside; AVX2's entries (`avx2.rs`) are
//! `#[target_feature(enable = "avx2")]`, which the inlined code then shares.

mod add;
#[cfg(target_arch = "x86_64")]
mod add_x86;
#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod conv;
mod depthwise;
#[cfg(target_arch = "x86_64")]
mod depthwise_avx512;
#[cfg(target_arch = "x86_64")]
mod depthwise_x86;
mod fc;
mod lut;
#[cfg(target_arch = "x86_64")]
mod lut_x86;
#[cfg(target_arch = "x86_64")]
mod packed;
mod pointwise;
mod rows;
#[cfg(target_arch = "x86_64")]
mod strip;
#[cfg(target_arch = "x86_64")]
mod vnni;
#[cfg(target_arch = "x86_64")]
mod vnni_window;

#[cfg(reins_arm_dsp)]
use super::dot::ArmDsp;
#[cfg(not(reins_arm_dsp))]
use super::dot::Portable;
#[cfg(target_arch = "x86_64")]
use super::dot::{Avx2, Avx512, Sse2};
use super::requant::BLOCK;
use super::{reference, Act, AddParams, ChannelQuant, ConvShape, KernelPath, OutQuant};

/// Output channels accumulated together (an i32 array on the stack).
const ACC: usize = BLOCK;
/// Activations widened at a time for a fully connected layer. On the Cortex-M4 the paper
/// network's widest input (1,280) in one chunk: every chunk costs a pass of four-row calls
/// over all the layer's rows (about 130 instructions each), more than the 1.5 KiB more
/// stack and zeroing.
#[cfg(not(reins_arm_dsp))]
const CHUNK: usize = 512;
#[cfg(reins_arm_dsp)]
const CHUNK: usize = 1280;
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
    #[cfg(target_arch = "x86_64")]
    Avx512(Avx512),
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
            #[cfg(target_arch = "x86_64")]
            KernelPath::Avx512Vnni => Token::Avx512(Avx512::new()?),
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
        let token = match (Avx512::new(), Avx2::new()) {
            (Some(a), _) => Token::Avx512(a),
            (None, Some(a)) => Token::Avx2(a),
            (None, None) => Token::Sse2(Sse2),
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
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(_) => KernelPath::Avx512Vnni,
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
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(i) => {
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW/VNNI and AVX2: this CPU has them.
                unsafe { avx512::conv(i, s, x, w, q, oq, out) }
            }
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(i) => conv::conv(i, s, x, w, q, oq, out),
        }
    }

    /// [`Fast::conv`] with the weights also prepared by [`prepare`] (`wt`, [`prepared_len`]
    /// entries): the x86_64 paths run the channels-in-lanes kernel on them, the others (and
    /// a `wt` too short for `s`) the file's rows `w`. Same bits.
    #[allow(clippy::too_many_arguments)]
    pub fn conv_prepared<A: Act, B: Act>(
        self,
        s: &ConvShape,
        x: &[A],
        w: &[i8],
        wt: &[i16],
        q: &ChannelQuant<'_>,
        oq: &OutQuant,
        out: &mut [B],
    ) {
        #[cfg(target_arch = "x86_64")]
        let n = packed::entries(s);
        #[cfg(not(target_arch = "x86_64"))]
        let n = 0;
        #[cfg(target_arch = "x86_64")]
        if let Token::Avx512(i) = self.0 {
            // The VNNI layout follows the packed one (`prepare`).
            let v = wt.get(n..).unwrap_or(&[]);
            // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
            // AVX-512F/BW/VNNI and AVX2: this CPU has them.
            if vnni::entries(s) > 0 && unsafe { avx512::conv_vnni(i, s, x, v, q, oq, out) } {
                return;
            }
        }
        if n == 0 || wt.len() < n {
            return self.conv(s, x, w, q, oq, out);
        }
        match self.0 {
            #[cfg(target_arch = "x86_64")]
            Token::Sse2(i) => packed::conv(i, s, x, wt, q, oq, out),
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(i) => {
                // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
                // (run time with `std`, the build's target features without): this CPU has it.
                unsafe { avx2::conv_packed(i, s, x, wt, q, oq, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(i) => {
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW/VNNI and AVX2: this CPU has them.
                unsafe { avx512::conv_packed(i, s, x, wt, q, oq, out) }
            }
            #[allow(unreachable_patterns)]
            _ => self.conv(s, x, w, q, oq, out),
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
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(i) => {
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW/VNNI and AVX2: this CPU has them.
                unsafe { avx2::depthwise(i.avx2(), s, x, w, q, oq, out) }
            }
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(i) => depthwise::depthwise(i, s, x, w, q, oq, out),
        }
    }

    /// [`Fast::depthwise`] with the weights also prepared by [`prepare`] (`wt`): AVX2 runs
    /// the tap-pair kernel on them (`depthwise_x86.rs`), AVX-512 VNNI its own
    /// (`depthwise_avx512.rs`), the other paths (and a `wt` too
    /// short for `s`) the file's weights `w`. Same bits.
    #[allow(clippy::too_many_arguments)]
    pub fn depthwise_prepared<A: Act, B: Act>(
        self,
        s: &ConvShape,
        x: &[A],
        w: &[i8],
        wt: &[i16],
        q: &ChannelQuant<'_>,
        oq: &OutQuant,
        out: &mut [B],
    ) {
        #[cfg(target_arch = "x86_64")]
        let n = depthwise_x86::entries(s);
        #[cfg(not(target_arch = "x86_64"))]
        let _ = wt;
        match self.0 {
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(i) if n > 0 && wt.len() >= n => {
                // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
                // (run time with `std`, the build's target features without): this CPU has it.
                unsafe { avx2::depthwise_packed(i, s, x, wt, q, oq, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(i) if n > 0 && wt.len() >= n => {
                // The AVX-512 layout follows AVX2's (`prepare`).
                let (w2, w5) = wt.split_at(n);
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW/VNNI and AVX2: this CPU has them.
                unsafe { avx512::depthwise_packed(i, s, x, w2, w5, q, oq, out) }
            }
            _ => self.depthwise(s, x, w, q, oq, out),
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
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(i) => {
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW/VNNI and AVX2: this CPU has them.
                unsafe { avx512::fc(i, n, cout, x, w, q, oq, out) }
            }
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(i) => fc::fc(i, n, cout, x, w, q, oq, out),
        }
    }

    /// [`Fast::fc`] with the weights also prepared by [`prepare_fc`] (`wt`,
    /// [`prepared_fc_len`] entries): AVX-512 VNNI runs them 16 channels a `vpdpbusd`
    /// (`vnni.rs`), the other paths (and a `wt` too short) the file's rows `w`. Same bits.
    #[allow(clippy::too_many_arguments)]
    pub fn fc_prepared<A: Act, B: Act>(
        self,
        n: usize,
        cout: usize,
        x: &[A],
        w: &[i8],
        wt: &[i16],
        q: &ChannelQuant<'_>,
        oq: &OutQuant,
        out: &mut [B],
    ) {
        #[cfg(target_arch = "x86_64")]
        if let Token::Avx512(i) = self.0 {
            let s = fc_shape(n, cout);
            // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
            // AVX-512F/BW/VNNI and AVX2: this CPU has them.
            if vnni::entries(&s) > 0 && unsafe { avx512::conv_vnni(i, &s, x, wt, q, oq, out) } {
                return;
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = wt;
        self.fc(n, cout, x, w, q, oq, out)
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
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(i) => {
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW/VNNI and AVX2: this CPU has them.
                unsafe { avx512::fc_i32(i, n, cout, x, w, q, in_zp, out) }
            }
            #[cfg(reins_arm_dsp)]
            Token::ArmDsp(i) => fc::fc_i32(i, n, cout, x, w, q, in_zp, out),
        }
    }

    /// TFLite's ADD. Same contract and bits as [`super::reference::add`]: int8 through
    /// per-call tables (`add.rs`), int16 8 elements a step on the AVX2 path and 16 on the
    /// AVX-512 one (`add_x86.rs`), the reference formula elsewhere.
    pub fn add<A: Act>(self, p: &AddParams, a: &[A], b: &[A], out: &mut [A]) {
        match self.0 {
            #[cfg(target_arch = "x86_64")]
            Token::Avx2(i) => {
                // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
                // (run time with `std`, the build's target features without): this CPU has it.
                unsafe { avx2::add(i, p, a, b, out) }
            }
            #[cfg(target_arch = "x86_64")]
            Token::Avx512(i) => {
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW/VNNI and AVX2: this CPU has them.
                unsafe { avx512::add(i, p, a, b, out) }
            }
            _ => add::add(p, a, b, out),
        }
    }

    /// Elementwise int8 lookup: 64 codes a step by byte permutes where the CPU has AVX-512
    /// VBMI (`lut_x86.rs`), otherwise [`super::reference::lut`] itself (a lookup per
    /// element), compiled with AVX2 on the x86 paths.
    pub fn lut(self, table: &[u8; 256], x: &[i8], out: &mut [i8]) {
        lut(Some(self), table, x, out)
    }

    /// Elementwise int16 lookup with interpolation: [`super::reference::lut16`]'s formula
    /// with both samples read as one word (`lut.rs`), on the AVX2 path (and AVX-512 without
    /// VBMI) a gather of both per element, with AVX-512 VBMI byte permutes (`lut_x86.rs`).
    pub fn lut16(self, table: &[u8], x: &[i16], out: &mut [i16]) {
        lut16(Some(self), table, x, out)
    }
}

/// [`Fast::lut`] on `fast`, or the reference for `None`: AVX-512 VBMI's byte permutes where
/// the CPU has them (`lut_x86.rs`, 64 codes a step), otherwise one call to the reference's
/// code (compiled with AVX2 on the x86 paths, so the policy's op loop keeps a single call
/// where the paths agree).
#[inline(always)]
pub(crate) fn lut(fast: Option<Fast>, table: &[u8; 256], x: &[i8], out: &mut [i8]) {
    #[cfg(target_arch = "x86_64")]
    {
        if let Some(Fast(Token::Avx512(i))) = fast {
            if i.vbmi() {
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW (and VNNI, AVX2), and its `vbmi()` is true only where it also
                // detected AVX-512 VBMI: this CPU has them.
                return unsafe { avx512::lut_vbmi(i, table, x, out) };
            }
        }
        let avx2 = match fast {
            Some(Fast(Token::Avx2(i))) => Some(i),
            Some(Fast(Token::Avx512(i))) => Some(i.avx2()),
            _ => None,
        };
        if let Some(i) = avx2 {
            // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
            // (run time with `std`, the build's target features without): this CPU has it.
            return unsafe { avx2::lut(i, table, x, out) };
        }
    }
    #[cfg(reins_arm_dsp)]
    if fast.is_some() {
        return lut::lut8(table, x, out);
    }
    let _ = fast;
    reference::lut(table, x, out)
}

/// [`Fast::lut16`] on `fast` (byte permutes with AVX-512 VBMI, a gather on AVX2, `lut.rs`'s
/// word loads elsewhere), or the reference for `None`.
#[inline(always)]
pub(crate) fn lut16(fast: Option<Fast>, table: &[u8], x: &[i16], out: &mut [i16]) {
    #[cfg(target_arch = "x86_64")]
    {
        if let Some(Fast(Token::Avx512(i))) = fast {
            if i.vbmi() {
                // SAFETY: `i` is an `Avx512`, which `Avx512::new` returns only after detecting
                // AVX-512F/BW (and VNNI, AVX2), and its `vbmi()` is true only where it also
                // detected AVX-512 VBMI: this CPU has them.
                return unsafe { avx512::lut16_vbmi(i, table, x, out) };
            }
        }
        let avx2 = match fast {
            Some(Fast(Token::Avx2(i))) => Some(i),
            Some(Fast(Token::Avx512(i))) => Some(i.avx2()),
            _ => None,
        };
        if let Some(i) = avx2 {
            // SAFETY: `i` is an `Avx2`, which `Avx2::new` returns only after detecting AVX2
            // (run time with `std`, the build's target features without): this CPU has it.
            return unsafe { avx2::lut16(i, table, x, out) };
        }
    }
    match fast {
        Some(_) => lut::lut16(table, x, out),
        None => reference::lut16(table, x, out),
    }
}

/// The i16 entries [`prepare`] writes for the convolution `s` (`depthwise` or dense): on
/// x86_64 its weights in the order the SIMD kernels read them (a dense one's transposed into
/// input pairs, `packed.rs`, where its receptive field is at most `packed::FIELD`; a
/// depthwise one's taps in pairs, `depthwise_x86.rs`); 0 elsewhere (nothing to prepare).
pub fn prepared_len(s: &ConvShape, depthwise: bool) -> usize {
    #[cfg(target_arch = "x86_64")]
    return match depthwise {
        true => depthwise_x86::entries(s) + avx512_dw_len(s),
        false => packed::entries(s) + vnni_len(s),
    };
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (s, depthwise);
        0
    }
}

/// The VNNI layout's entries for the dense layer `s` (`vnni.rs`), where this CPU has
/// AVX-512 VNNI: prepared for that path only, so other CPUs' arenas do not hold them.
#[cfg(target_arch = "x86_64")]
fn vnni_len(s: &ConvShape) -> usize {
    match Avx512::new() {
        Some(_) => vnni::entries(s),
        None => 0,
    }
}

/// The AVX-512 depthwise layout's entries for `s` (`depthwise_avx512.rs`), where this CPU
/// has AVX-512 VNNI.
#[cfg(target_arch = "x86_64")]
fn avx512_dw_len(s: &ConvShape) -> usize {
    match Avx512::new() {
        Some(_) => depthwise_avx512::entries(s),
        None => 0,
    }
}

/// A fully connected layer as the one-row, one-column convolution it is (`[1, n]` to
/// `[1, cout]`).
#[cfg(target_arch = "x86_64")]
fn fc_shape(n: usize, cout: usize) -> ConvShape {
    ConvShape {
        h: 1,
        w: 1,
        cin: n,
        ho: 1,
        wo: 1,
        cout,
        kh: 1,
        kw: 1,
        stride: 1,
        pad_h: 0,
        pad_w: 0,
    }
}

/// The i16 entries [`prepare_fc`] writes for a fully connected layer of `n` inputs and
/// `cout` outputs: on x86_64 with AVX-512 VNNI its weights 16 channels side by side
/// (`vnni.rs`); 0 elsewhere (the kernels read the file's rows).
pub fn prepared_fc_len(n: usize, cout: usize) -> usize {
    #[cfg(target_arch = "x86_64")]
    return vnni_len(&fc_shape(n, cout));
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (n, cout);
        0
    }
}

/// Writes the prepared weights of a fully connected layer (the file's rows `w`,
/// `[cout][n]`) into `out` ([`prepared_fc_len`] entries), for [`Fast::fc_prepared`].
pub fn prepare_fc(n: usize, cout: usize, w: &[i8], out: &mut [i16]) {
    #[cfg(target_arch = "x86_64")]
    if vnni_len(&fc_shape(n, cout)) > 0 {
        vnni::prepare(&fc_shape(n, cout), w, out);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (n, cout, w, out);
}

/// Writes the prepared weights of the convolution `s` (the file's weights `w`) into `out`
/// ([`prepared_len`] entries), for [`Fast::conv_prepared`] and [`Fast::depthwise_prepared`].
pub fn prepare(s: &ConvShape, depthwise: bool, w: &[i8], out: &mut [i16]) {
    #[cfg(target_arch = "x86_64")]
    match depthwise {
        true => {
            let n = depthwise_x86::entries(s);
            depthwise_x86::prepare(s, w, &mut out[..n]);
            let m = avx512_dw_len(s);
            if m > 0 {
                depthwise_avx512::prepare(s, w, &mut out[n..n + m]);
            }
        }
        false => {
            let n = packed::entries(s);
            packed::prepare(s, w, &mut out[..n]);
            let m = vnni_len(s);
            if m > 0 {
                vnni::prepare(s, w, &mut out[n..n + m]);
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (s, depthwise, w, out);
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
