//! int8 and int16 kernels (TFLite's int8 and 16x8 schemes: int8 weights, activations of
//! either type, generic over [`Act`]): the plain [`reference`](mod@reference) kernels, which define the bits, and
//! the [`fast`] ones the policy runs, which must produce the same bits for every input (the
//! property test `conformance/tests/kernels_match.rs` checks this over random shapes, values and
//! quantization parameters, on every [`KernelPath`] the CPU has).
//!
//! Laid out as TFLite Micro and CMSIS-NN are: one file per op for the fast kernels
//! (`fast/`), one file per instruction set for the inner products (`dot/`) and for the
//! requantization's SIMD groups (`requant/`).
//!
//! Kernel paths ([`KernelPath`]): on x86_64 every build has the portable, SSE2 and AVX2
//! kernels; with the `std` feature a policy picks AVX2 at construction when
//! `is_x86_feature_detected!("avx2")` says the CPU has it, else SSE2. Without `std` (the
//! device) the choice is made at compile time: AVX2 where the build enables it, else SSE2;
//! the ARM DSP kernels on the targets `build.rs` marks `reins_arm_dsp` (their only path);
//! portable elsewhere. AVX-512 (BW/VNNI): not implemented.
//!
//! Accumulation is wrapping i32 arithmetic everywhere. Sums in real files never come near
//! 2^31, but a file may be crafted to make them, and wrapping is what keeps every summation
//! order (scalar, blocked, AVX2, SMLAD) bit-identical even then.
//!
//! Contract of every kernel: the slices are at least as long as the shape says (the policy
//! only passes tensors and blobs whose lengths `model_format` validated). Each kernel asserts
//! this once on entry, which also lets the compiler drop the bounds checks inside; a caller
//! that breaks the contract gets that panic, never a wrong answer.

pub mod dot;
pub mod fast;
pub mod reference;
pub mod requant;

/// An implementation of the fast kernels, by instruction set. Every path gives the same
/// bits; they differ in speed and in the CPUs that can run them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KernelPath {
    /// Plain loops, any CPU (the targets without another path; forcible on x86_64).
    Portable,
    /// x86_64's baseline SIMD.
    Sse2,
    /// x86_64 with AVX2 (Haswell and later, Zen and later).
    Avx2,
    /// x86_64 with AVX-512F, AVX-512BW and AVX-512 VNNI (Ice Lake, Sapphire Rapids and later;
    /// Zen 4 and later): `vpdpwssd` for the dense layers, AVX2 for the rest.
    Avx512Vnni,
    /// The Cortex-M4's DSP extension (ARMv7E-M; ARMv7-A/R).
    ArmDsp,
}

impl KernelPath {
    /// Every path, slowest first.
    pub const ALL: [KernelPath; 5] = [
        KernelPath::Portable,
        KernelPath::Sse2,
        KernelPath::Avx2,
        KernelPath::Avx512Vnni,
        KernelPath::ArmDsp,
    ];

    /// The name benches and logs print: `portable`, `sse2`, `avx2`, `avx512-vnni`,
    /// `arm-dsp`.
    pub const fn name(self) -> &'static str {
        match self {
            KernelPath::Portable => "portable",
            KernelPath::Sse2 => "sse2",
            KernelPath::Avx2 => "avx2",
            KernelPath::Avx512Vnni => "avx512-vnni",
            KernelPath::ArmDsp => "arm-dsp",
        }
    }

    /// Whether this build has the path and this CPU can run it ([`fast::Fast::new`]).
    pub fn is_available(self) -> bool {
        fast::Fast::new(self).is_some()
    }

    /// The path a [`crate::Policy`] picks: [`fast::Fast::detect`].
    pub fn detect() -> KernelPath {
        fast::Fast::detect().path()
    }
}

impl core::fmt::Display for KernelPath {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for i8 {}
    impl Sealed for i16 {}
}

/// An activation element type: `i8` or `i16` (int16 tensors are symmetric: zero point 0,
/// which `model_format` validates). The kernels are generic over their input and output
/// types; every method is the same arithmetic for both, so one kernel body serves all four
/// combinations and the fast kernels keep a single proof of equality with the reference.
pub trait Act: Copy + Default + sealed::Sealed + 'static {
    /// Lowest and highest code.
    const MIN: i32;
    const MAX: i32;
    /// The code as i32.
    fn get(self) -> i32;
    /// The code of `v`, which the caller has clamped into `MIN..=MAX`.
    fn put(v: i32) -> Self;
    /// `x[i] - zp` as i16 into `out` (int8: exact, within ±255; int16: `zp` is 0).
    fn widen(x: &[Self], zp: i32, out: &mut [i16]);
    /// `self - zp` as i16 (the same value [`Act::widen`] writes).
    fn widen1(self, zp: i32) -> i16;
    /// One depthwise tap for [`dot::DW_GROUP`] channels: `r[j] += (x[j] - zp) * w[j]`.
    fn dw_mac(r: &mut [i32; dot::DW_GROUP], x: &[Self], w: &[i8], zp: i32);
    /// The slice as int8, when it is (the int8-only SIMD paths).
    fn as_i8(s: &[Self]) -> Option<&[i8]>;
    /// The slice as int8, mutably, when it is.
    fn as_i8_mut(s: &mut [Self]) -> Option<&mut [i8]>;
    /// The slice as int16, when it is (the Cortex-M4's pair widening).
    fn as_i16(s: &[Self]) -> Option<&[i16]>;
    /// The slice as int16, mutably, when it is.
    fn as_i16_mut(s: &mut [Self]) -> Option<&mut [i16]>;
}

impl Act for i8 {
    const MIN: i32 = -128;
    const MAX: i32 = 127;
    #[inline(always)]
    fn get(self) -> i32 {
        self as i32
    }
    #[inline(always)]
    fn put(v: i32) -> i8 {
        v as i8
    }
    #[inline(always)]
    fn widen(x: &[i8], zp: i32, out: &mut [i16]) {
        dot::widen(x, zp, out)
    }
    #[inline(always)]
    fn widen1(self, zp: i32) -> i16 {
        (self as i16).wrapping_sub(zp as i16)
    }
    #[inline(always)]
    fn dw_mac(r: &mut [i32; dot::DW_GROUP], x: &[i8], w: &[i8], zp: i32) {
        dot::dw_mac(r, x, w, zp)
    }
    #[inline(always)]
    fn as_i8(s: &[i8]) -> Option<&[i8]> {
        Some(s)
    }
    #[inline(always)]
    fn as_i8_mut(s: &mut [i8]) -> Option<&mut [i8]> {
        Some(s)
    }
    #[inline(always)]
    fn as_i16(_: &[i8]) -> Option<&[i16]> {
        None
    }
    #[inline(always)]
    fn as_i16_mut(_: &mut [i8]) -> Option<&mut [i16]> {
        None
    }
}

impl Act for i16 {
    const MIN: i32 = -32768;
    const MAX: i32 = 32767;
    #[inline(always)]
    fn get(self) -> i32 {
        self as i32
    }
    #[inline(always)]
    fn put(v: i32) -> i16 {
        v as i16
    }
    #[inline(always)]
    fn widen(x: &[i16], zp: i32, out: &mut [i16]) {
        // zp is 0 for every validated int16 tensor: a copy. The subtraction keeps the
        // formula the reference's for any zero point that does not overflow.
        let zp = zp as i16;
        for (o, &v) in out.iter_mut().zip(x) {
            *o = v.wrapping_sub(zp);
        }
    }
    #[inline(always)]
    fn widen1(self, zp: i32) -> i16 {
        self.wrapping_sub(zp as i16)
    }
    #[inline(always)]
    fn dw_mac(r: &mut [i32; dot::DW_GROUP], x: &[i16], w: &[i8], zp: i32) {
        dot::dw_mac16(r, x, w, zp)
    }
    #[inline(always)]
    fn as_i8(_: &[i16]) -> Option<&[i8]> {
        None
    }
    #[inline(always)]
    fn as_i8_mut(_: &mut [i16]) -> Option<&mut [i8]> {
        None
    }
    #[inline(always)]
    fn as_i16(s: &[i16]) -> Option<&[i16]> {
        Some(s)
    }
    #[inline(always)]
    fn as_i16_mut(s: &mut [i16]) -> Option<&mut [i16]> {
        Some(s)
    }
}

/// Per-output-channel bias, Q31 multiplier and shift, borrowed from the policy file
/// (`4 * C`, `4 * C` and `C` bytes: i32 LE, i32 LE, i8).
#[derive(Clone, Copy, Debug)]
pub struct ChannelQuant<'a> {
    pub bias: &'a [u8],
    pub multiplier: &'a [u8],
    pub shift: &'a [u8],
}

impl<'a> ChannelQuant<'a> {
    /// True when all three blobs hold at least `channels` entries.
    pub fn covers(&self, channels: usize) -> bool {
        self.bias.len() >= 4 * channels
            && self.multiplier.len() >= 4 * channels
            && self.shift.len() >= channels
    }
    /// `(bias, multiplier, shift)` of channel `c` (in range by [`Self::covers`]).
    #[inline(always)]
    pub fn get(&self, c: usize) -> (i32, i32, i32) {
        (
            model_format::le_i32(self.bias, c),
            model_format::le_i32(self.multiplier, c),
            self.shift[c] as i8 as i32,
        )
    }
}

/// Zero points and the fused-activation clamp of an op with an activation output. Each lies
/// within its tensor's type (`min <= max` within the output's), as `model_format` validates;
/// the kernels rely on it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct OutQuant {
    pub in_zp: i32,
    pub out_zp: i32,
    pub min: i32,
    pub max: i32,
}

/// Geometry of a window op over an HWC tensor. A 1-D convolution over `[T, C]` is the
/// same op with `h = T`, `w = 1`, `kw = 1`, `pad_w = 0`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    pub h: usize,
    pub w: usize,
    pub cin: usize,
    pub ho: usize,
    pub wo: usize,
    pub cout: usize,
    pub kh: usize,
    pub kw: usize,
    pub stride: usize,
    pub pad_h: usize,
    pub pad_w: usize,
}

impl ConvShape {
    /// Input elements.
    pub fn in_len(&self) -> usize {
        self.h * self.w * self.cin
    }
    /// Output elements.
    pub fn out_len(&self) -> usize {
        self.ho * self.wo * self.cout
    }
    /// Weight elements of a dense convolution (`[cout][kh][kw][cin]`).
    pub fn dense_weights(&self) -> usize {
        self.cout * self.kh * self.kw * self.cin
    }
    /// Weight elements of a depthwise convolution (`[kh][kw][c]`).
    pub fn depthwise_weights(&self) -> usize {
        self.kh * self.kw * self.cout
    }
    /// The kernel rows `[lo, hi)` that land inside the input for output row `oy`: the
    /// rest lie in the padding and contribute 0. A bound from the geometry, never the data.
    #[inline(always)]
    pub fn taps_y(&self, oy: usize) -> (usize, usize) {
        taps(oy * self.stride, self.pad_h, self.kh, self.h)
    }
    /// The kernel columns `[lo, hi)` inside the input for output column `ox`.
    #[inline(always)]
    pub fn taps_x(&self, ox: usize) -> (usize, usize) {
        taps(ox * self.stride, self.pad_w, self.kw, self.w)
    }
}

/// Taps `k` in `[lo, hi)` with `0 <= start + k - pad < n`.
#[inline(always)]
fn taps(start: usize, pad: usize, k: usize, n: usize) -> (usize, usize) {
    let lo = pad.saturating_sub(start).min(k);
    // start + k - pad < n  <=>  k < n + pad - start
    let hi = (n + pad).saturating_sub(start).min(k);
    (lo, hi.max(lo))
}

/// The parameters of TFLite's ADD, int8 or int16 (see `model_format::Op::Add`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AddParams {
    pub a_zp: i32,
    pub b_zp: i32,
    pub out_zp: i32,
    pub left_shift: u32,
    pub a_multiplier: i32,
    pub a_shift: i32,
    pub b_multiplier: i32,
    pub b_shift: i32,
    pub out_multiplier: i32,
    pub out_shift: i32,
    pub min: i32,
    pub max: i32,
}

/// Rescaling of one activation to another quantization (Concat's inputs, AvgPool's sum).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rescale {
    pub in_zp: i32,
    pub out_zp: i32,
    pub multiplier: i32,
    pub shift: i32,
}

/// The signature shared by [`reference::conv`], [`fast::conv`] and the depthwise kernels
/// (input type `A`, output type `B`).
pub type ConvKernel<A, B> = fn(&ConvShape, &[A], &[i8], &ChannelQuant<'_>, &OutQuant, &mut [B]);
/// The signature of the activation-output fully connected kernels.
pub type FcKernel<A, B> = fn(usize, usize, &[A], &[i8], &ChannelQuant<'_>, &OutQuant, &mut [B]);
/// The signature of the int32-output fully connected kernels.
pub type FcI32Kernel<A> = fn(usize, usize, &[A], &[i8], &ChannelQuant<'_>, i32, &mut [u8]);
