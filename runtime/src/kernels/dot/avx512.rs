//! AVX-512 with VNNI: `vpdpwssd` multiplies 32 int16 pairs and adds them into 16 int32
//! lanes in one instruction, where AVX2 takes a `vpmaddwd` and a `vpaddd` for 16. Used for
//! the long inner products (fully connected layers, Conv1d: [`Isa::dot4`]) and the
//! channels-in-lanes blocks of prepared dense convolutions ([`Transposed`], 16 channels a
//! register); everything else runs AVX2's code (an [`Avx512`] holds an [`Avx2`]). Must
//! equal the wrapping scalar sums of [`crate::kernels::reference`]: each `vpdpwssd` pair sum
//! is exact (`|x| <= 32768`, `|w| <= 128`: at most 2^23) and the accumulation wraps, as
//! `vpaddd` does.
//!
//! As in `avx2.rs`, the functions here are `#[inline(always)]` into the kernels'
//! `#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]` entries (`fast/avx512.rs`),
//! and only an [`Avx512`] value, which exists only where the CPU has those, calls them.

use super::transposed::{Fields, Transposed, CB, PX, ROW};
use super::{Avx2, Isa, Pairs};
use crate::kernels::requant::avx512::{lanes_mask, Group16, Out16, Wide};
use crate::kernels::requant::BLOCK;
use crate::kernels::{Act, OutQuant};
use core::arch::x86_64::*;

/// AVX-512F, AVX-512BW and AVX-512 VNNI (Ice Lake and later, Zen 4 and later), and whether
/// the CPU also has AVX-512 VBMI (the byte permutes of the int8 table lookup; Ice Lake and
/// Zen 4 do, Cascade Lake does not). The private fields keep construction to
/// [`Avx512::new`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Avx512(Avx2, bool);

impl Avx512 {
    /// The marker, if this CPU has AVX-512F, BW and VNNI (and AVX2): detected at run time with
    /// `std` (which also checks that the OS saves the ZMM registers); without `std`, only when
    /// the build enables them.
    #[inline]
    pub(crate) fn new() -> Option<Avx512> {
        #[cfg(feature = "std")]
        let has = std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512vnni");
        #[cfg(not(feature = "std"))]
        let has = cfg!(all(
            target_feature = "avx512f",
            target_feature = "avx512bw",
            target_feature = "avx512vnni"
        ));
        #[cfg(feature = "std")]
        let vbmi = std::is_x86_feature_detected!("avx512vbmi");
        #[cfg(not(feature = "std"))]
        let vbmi = cfg!(target_feature = "avx512vbmi");
        if has {
            Avx2::new().map(|a| Avx512(a, vbmi))
        } else {
            None
        }
    }

    /// Whether this CPU has AVX-512 VBMI.
    #[inline(always)]
    pub(crate) fn vbmi(self) -> bool {
        self.1
    }

    /// The AVX2 marker this CPU also has.
    #[inline(always)]
    pub(crate) fn avx2(self) -> Avx2 {
        self.0
    }
}

impl Isa for Avx512 {
    const LANES: usize = <Avx2 as Isa>::LANES;
    const DW_TAPS_INNER: bool = true;
    const PAIRS: Pairs = Pairs::Rows4x2;

    #[inline(always)]
    fn dot4(self, p: &[i16], w: [&[i8]; 4]) -> [i32; 4] {
        let n = p.len();
        let wide = n - n % 32;
        let rows = [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n]];
        if wide == 0 {
            // Shorter than one vector (the scalars' 5 inputs): plain sums. The 512-bit
            // block's horizontal sums and AVX2's tail cost a 5 -> 160 layer 2.6 us.
            return rows.map(|r| {
                p.iter()
                    .zip(r)
                    .fold(0i32, |a, (&x, &v)| a.wrapping_add(x as i32 * v as i32))
            });
        }
        // SAFETY: `self` is an `Avx512`, which `Avx512::new` returns only after detecting
        // AVX-512F/BW/VNNI: this CPU has them. Every load reads 32 i16 of `p` or 32 i8 of a
        // row at `i`, `i + 32 <= wide <= n` = every row's length.
        let mut out = unsafe { dot4_wide(p, &rows, wide) };
        if wide < n {
            let tail = [
                &rows[0][wide..],
                &rows[1][wide..],
                &rows[2][wide..],
                &rows[3][wide..],
            ];
            let t = self.0.dot4(&p[wide..], tail);
            for (o, t) in out.iter_mut().zip(t) {
                *o = o.wrapping_add(t);
            }
        }
        out
    }

    #[inline(always)]
    fn decode_wide(
        self,
        q: &crate::kernels::ChannelQuant<'_>,
        c0: usize,
        len: usize,
        w: &mut crate::kernels::requant::avx512::Wide,
    ) -> bool {
        // SAFETY: this CPU has AVX-512F/BW (`self` exists).
        unsafe { crate::kernels::requant::avx512::decode(q, c0, len, w) }
    }

    #[inline(always)]
    fn requant_wide<B: Act>(
        self,
        acc: &[i32],
        w: &crate::kernels::requant::avx512::Wide,
        k: usize,
        oq: &OutQuant,
        out: &mut [B],
    ) {
        // SAFETY: this CPU has AVX-512F/BW (`self` exists); `w` was decoded by `decode_wide`
        // for the block that `ChannelParams` hands `k` into.
        unsafe { crate::kernels::requant::avx512::right16(acc, w, k, oq, out) }
    }

    /// Groups of 16 channels (`requant/avx512.rs`), then one of 8 (AVX2's).
    #[inline(always)]
    fn requant_lean_groups<B: Act>(
        self,
        acc: &[i32],
        m: &[i32],
        left: &[i32],
        right: &[i32],
        rmul: &[i32],
        mask: &[i32],
        oq: &OutQuant,
        out: &mut [B],
    ) -> usize {
        // SAFETY: this CPU has AVX-512F/BW (`self` exists).
        let d =
            unsafe { crate::kernels::requant::avx512::lean16(acc, m, left, right, mask, oq, out) };
        fn rest(s: &[i32], d: usize) -> &[i32] {
            s.get(d..).unwrap_or(&[])
        }
        let tail = out.get_mut(d..).unwrap_or(&mut []);
        d + self.0.requant_lean_groups(
            rest(acc, d),
            rest(m, d),
            rest(left, d),
            rest(right, d),
            rest(rmul, d),
            rest(mask, d),
            oq,
            tail,
        )
    }
}

/// `Σ p[i] * rows[r][i]` over `i < wide` (a multiple of 32) for the four rows, two
/// accumulators a row (alternate steps: `vpdpwssd`'s latency).
///
/// # Safety
/// AVX-512F/BW/VNNI; `wide` at most `p.len()` and every row's length.
#[inline(always)]
unsafe fn dot4_wide(p: &[i16], rows: &[&[i8]; 4], wide: usize) -> [i32; 4] {
    // SAFETY: as the contract states.
    unsafe {
        let z = _mm512_setzero_si512();
        let (mut a, mut b) = ([z; 4], [z; 4]);
        let mut i = 0;
        while i + 64 <= wide {
            let (pa, pb) = (
                _mm512_loadu_si512(p.as_ptr().add(i) as *const _),
                _mm512_loadu_si512(p.as_ptr().add(i + 32) as *const _),
            );
            for r in 0..4 {
                let wa = _mm512_cvtepi8_epi16(_mm256_loadu_si256(
                    rows[r].as_ptr().add(i) as *const __m256i
                ));
                let wb = _mm512_cvtepi8_epi16(_mm256_loadu_si256(
                    rows[r].as_ptr().add(i + 32) as *const __m256i
                ));
                a[r] = _mm512_dpwssd_epi32(a[r], pa, wa);
                b[r] = _mm512_dpwssd_epi32(b[r], pb, wb);
            }
            i += 64;
        }
        if i < wide {
            let pa = _mm512_loadu_si512(p.as_ptr().add(i) as *const _);
            for r in 0..4 {
                let wa = _mm512_cvtepi8_epi16(_mm256_loadu_si256(
                    rows[r].as_ptr().add(i) as *const __m256i
                ));
                a[r] = _mm512_dpwssd_epi32(a[r], pa, wa);
            }
        }
        let mut out = [0i32; 4];
        for r in 0..4 {
            out[r] = _mm512_reduce_add_epi32(_mm512_add_epi32(a[r], b[r]));
        }
        out
    }
}

impl Transposed for Avx512 {
    #[inline(always)]
    fn block(self, p: &[i16], wt: &[i16], coutp: usize, cb: usize, acc: &mut [i32; CB]) {
        let kp = super::transposed::pairs_in_range(p, wt, coutp, cb);
        // SAFETY: this CPU has AVX-512F/BW/VNNI (`self` exists). Pair k reads p[2k..2k + 2]
        // and the 32 i16 of wt at (k * coutp + cb) * 2, in range by `pairs_in_range`; acc is
        // 16 i32.
        unsafe {
            let pp = p.as_ptr() as *const i32;
            let wp = wt.as_ptr().add(cb * 2);
            let mut a = _mm512_loadu_si512(acc.as_ptr() as *const _);
            let mut b = _mm512_setzero_si512();
            let mut k = 0;
            while k + 2 <= kp {
                let x = _mm512_set1_epi32(pp.add(k).read_unaligned());
                let y = _mm512_set1_epi32(pp.add(k + 1).read_unaligned());
                let wa = _mm512_loadu_si512(wp.add(k * coutp * 2) as *const _);
                let wb = _mm512_loadu_si512(wp.add((k + 1) * coutp * 2) as *const _);
                a = _mm512_dpwssd_epi32(a, x, wa);
                b = _mm512_dpwssd_epi32(b, y, wb);
                k += 2;
            }
            if k < kp {
                let x = _mm512_set1_epi32(pp.add(k).read_unaligned());
                a = _mm512_dpwssd_epi32(
                    a,
                    x,
                    _mm512_loadu_si512(wp.add(k * coutp * 2) as *const _),
                );
            }
            _mm512_storeu_si512(acc.as_mut_ptr() as *mut _, _mm512_add_epi32(a, b));
        }
    }

    /// Every segment swept with the sums in registers (stored once, not once per segment).
    #[inline(always)]
    fn segs_px(
        self,
        f: &Fields<'_>,
        wt: &[i16],
        coutp: usize,
        cb: usize,
        acc: &mut [[i32; CB]; PX],
    ) {
        let kp = f.len / 2;
        assert!(f.len.is_multiple_of(2) && f.stride.is_multiple_of(2) && f.segs > 0);
        assert!(cb + CB <= coutp);
        assert!(f.buf.len() >= (f.segs - 1) * f.row + (PX - 1) * f.stride + f.len);
        assert!(kp == 0 || wt.len() >= (f.segs - 1) * f.wstep + ((kp - 1) * coutp + cb + CB) * 2);
        // SAFETY: this CPU has AVX-512F/BW/VNNI (`self` exists). Segment g's pixel j's pair k
        // reads f.buf[g * row + j * stride + 2k..][..2] and the 32 i16 of wt at
        // g * wstep + (k * coutp + cb) * 2, in range by the asserts (2k + 2 <= len); acc is
        // PX x 16 i32.
        unsafe {
            let z = _mm512_setzero_si512();
            let mut a = [z; PX];
            let mut c = [z; PX];
            for (j, a) in a.iter_mut().enumerate() {
                *a = _mm512_loadu_si512(acc[j].as_ptr() as *const _);
            }
            let st = f.stride / 2;
            for g in 0..f.segs {
                let pp = f.buf.as_ptr().add(g * f.row) as *const i32;
                let wp = wt.as_ptr().add(g * f.wstep + cb * 2);
                let mut k = 0;
                while k + 2 <= kp {
                    let wa = _mm512_loadu_si512(wp.add(k * coutp * 2) as *const _);
                    let wb = _mm512_loadu_si512(wp.add((k + 1) * coutp * 2) as *const _);
                    for j in 0..PX {
                        let x = _mm512_set1_epi32(pp.add(j * st + k).read_unaligned());
                        let y = _mm512_set1_epi32(pp.add(j * st + k + 1).read_unaligned());
                        a[j] = _mm512_dpwssd_epi32(a[j], x, wa);
                        c[j] = _mm512_dpwssd_epi32(c[j], y, wb);
                    }
                    k += 2;
                }
                if k < kp {
                    let wa = _mm512_loadu_si512(wp.add(k * coutp * 2) as *const _);
                    for (j, a) in a.iter_mut().enumerate() {
                        let x = _mm512_set1_epi32(pp.add(j * st + k).read_unaligned());
                        *a = _mm512_dpwssd_epi32(*a, x, wa);
                    }
                }
                // The odd kp's last pair swaps the sets for the next segment (the stem's 5
                // pairs a row): both chains stay the same length.
                if kp % 2 == 1 {
                    core::mem::swap(&mut a, &mut c);
                }
            }
            for ((o, a), c) in acc.iter_mut().zip(a).zip(c) {
                _mm512_storeu_si512(o.as_mut_ptr() as *mut _, _mm512_add_epi32(a, c));
            }
        }
    }

    /// Blocks two or three at a time (`chunk`): per input pair 2 or 3 weight loads and 4
    /// broadcasts for 8 or 12 `vpdpwssd`, every segment summed in registers, the sums
    /// stored once into `acc`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn chunk_px(
        self,
        f: &Fields<'_>,
        wt: &[i16],
        coutp: usize,
        c0: usize,
        nc: usize,
        bias: &[i32; ROW],
        acc: &mut [[i32; ROW]; PX],
    ) {
        let nb = nc.div_ceil(CB);
        let mut b = 0;
        while b < nb {
            let take = take_of(nb - b);
            let (cb, o) = (c0 + b * CB, b * CB);
            match take {
                1 => chunk::<1>(self, f, wt, coutp, cb, &bias[o..], acc, o),
                2 => chunk::<2>(self, f, wt, coutp, cb, &bias[o..], acc, o),
                _ => chunk::<3>(self, f, wt, coutp, cb, &bias[o..], acc, o),
            }
            b += take;
        }
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn chunk_px_requant<B: Act>(
        self,
        f: &Fields<'_>,
        wt: &[i16],
        coutp: usize,
        c0: usize,
        nc: usize,
        bias: &[i32; ROW],
        (w, k): (&Wide, usize),
        oq: &OutQuant,
        out: &mut [B],
        cout: usize,
    ) -> bool {
        // SAFETY: this CPU has AVX-512F (`self` exists).
        let o16 = unsafe { Out16::new::<B>(oq) };
        let nb = nc.div_ceil(CB);
        let mut b = 0;
        while b < nb {
            let take = take_of(nb - b);
            let (cb, o) = (c0 + b * CB, b * CB);
            let p = (w, k + o, &o16);
            match take {
                1 => chunk_out::<1, B>(self, f, wt, coutp, cb, &bias[o..], p, out, cout),
                2 => chunk_out::<2, B>(self, f, wt, coutp, cb, &bias[o..], p, out, cout),
                _ => chunk_out::<3, B>(self, f, wt, coutp, cb, &bias[o..], p, out, cout),
            }
            b += take;
        }
        true
    }
}

/// Blocks a sweep takes of the `left` still to sum: 1 alone, 2 and 4 as pairs, else threes
/// first (5 = 3 + 2).
#[inline(always)]
fn take_of(left: usize) -> usize {
    match left {
        1 => 1,
        2 | 4 => 2,
        _ => 3,
    }
}

/// `NB` blocks of channels from `cb` for [`PX`] pixels (see [`Transposed::chunk_px`]):
/// `acc[j][o..][..NB * CB]` = `bias[..NB * CB]` plus pixel `j`'s sums over `f`'s segments.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn chunk<const NB: usize>(
    isa: Avx512,
    f: &Fields<'_>,
    wt: &[i16],
    coutp: usize,
    cb: usize,
    bias: &[i32],
    acc: &mut [[i32; ROW]; PX],
    o: usize,
) {
    assert!(o + NB * CB <= ROW);
    let v = sums::<NB>(isa, f, wt, coutp, cb, bias);
    // SAFETY: `_isa` exists: this CPU has AVX-512F; the stores write acc[j][o..o + NB CB],
    // inside ROW (asserted).
    unsafe {
        for (row, vj) in acc.iter_mut().zip(&v) {
            for (h, &vh) in vj.iter().enumerate() {
                _mm512_storeu_si512(row[o + 16 * h..].as_mut_ptr() as *mut _, vh);
            }
        }
    }
}

/// [`chunk`]'s sums requantized in registers into `out` (pixel `j`'s channel `co` at `j cout
/// + co`, the channels below `cout`), by channels `k..k + NB CB` of the block `w` decoded for
/// (its group `h` loaded once for the [`PX`] pixels).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn chunk_out<const NB: usize, B: Act>(
    isa: Avx512,
    f: &Fields<'_>,
    wt: &[i16],
    coutp: usize,
    cb: usize,
    bias: &[i32],
    (w, k, o16): (&Wide, usize, &Out16),
    out: &mut [B],
    cout: usize,
) {
    assert!(cb < cout && k.is_multiple_of(16) && k + NB * CB <= BLOCK);
    assert!(out.len() >= (PX - 1) * cout + cout);
    let v = sums::<NB>(isa, f, wt, coutp, cb, bias);
    // SAFETY: this CPU has AVX-512F/BW (`isa` exists); `w` decoded for channels `k..k + NB
    // CB` (the caller's); the stores write pixel `j`'s lanes below `cout`, at `j cout + cb + 16
    // h + i < j cout + cout <= out.len()` (asserted).
    unsafe {
        for h in 0..NB {
            let c = cb + 16 * h;
            if c >= cout {
                break;
            }
            let (p, km) = (Group16::load(w, k + 16 * h), lanes_mask(cout - c));
            for (j, vj) in v.iter().enumerate() {
                o16.store(p.mbqm(vj[h]), out.as_mut_ptr().add(j * cout + c), km);
            }
        }
    }
}

/// `bias[..NB * CB]` plus each of the [`PX`] pixels' sums over `f`'s segments for the `NB`
/// blocks of channels from `cb`, in registers. One block has 4 accumulator chains, too few
/// for `vpdpwssd`'s latency: its odd pairs go into a second set.
#[inline(always)]
fn sums<const NB: usize>(
    _isa: Avx512,
    f: &Fields<'_>,
    wt: &[i16],
    coutp: usize,
    cb: usize,
    bias: &[i32],
) -> [[__m512i; NB]; PX] {
    let kp = f.len / 2;
    let w = NB * CB;
    assert!(f.len.is_multiple_of(2) && f.stride.is_multiple_of(2) && f.segs > 0);
    assert!(cb + w <= coutp && bias.len() >= w);
    assert!(f.buf.len() >= (f.segs - 1) * f.row + (PX - 1) * f.stride + f.len);
    assert!(kp == 0 || wt.len() >= (f.segs - 1) * f.wstep + ((kp - 1) * coutp + cb + w) * 2);
    // SAFETY: `_isa` exists: this CPU has AVX-512F/BW/VNNI. Segment g's pixel j's pair k
    // reads f.buf[g * row + j * stride + 2k..][..2], and its weights the 2 * NB * CB i16 of
    // wt at g * wstep + (k * coutp + cb) * 2, both in range by the asserts (2k + 2 <= len);
    // the bias loads read bias[..w].
    unsafe {
        let z = _mm512_setzero_si512();
        let mut a = [[z; NB]; PX];
        let mut c = [[z; NB]; PX];
        for aj in a.iter_mut() {
            for (h, ah) in aj.iter_mut().enumerate() {
                *ah = _mm512_loadu_si512(bias.as_ptr().add(16 * h) as *const _);
            }
        }
        let st = f.stride / 2;
        // Macros, not closures: a closure has no target features of its own (`avx2.rs`).
        macro_rules! step {
            ($acc:ident, $pp:ident, $wp:ident, $k:expr) => {{
                let mut wv = [z; NB];
                for (h, v) in wv.iter_mut().enumerate() {
                    *v = _mm512_loadu_si512($wp.add($k * coutp * 2 + 32 * h) as *const _);
                }
                for (j, aj) in $acc.iter_mut().enumerate() {
                    let x = _mm512_set1_epi32($pp.add(j * st + $k).read_unaligned());
                    for (ah, &v) in aj.iter_mut().zip(&wv) {
                        *ah = _mm512_dpwssd_epi32(*ah, x, v);
                    }
                }
            }};
        }
        for g in 0..f.segs {
            let pp = f.buf.as_ptr().add(g * f.row) as *const i32;
            let wp = wt.as_ptr().add(g * f.wstep + cb * 2);
            let mut k = 0;
            if NB == 1 {
                while k + 2 <= kp {
                    step!(a, pp, wp, k);
                    step!(c, pp, wp, k + 1);
                    k += 2;
                }
            }
            while k < kp {
                step!(a, pp, wp, k);
                k += 1;
            }
        }
        if NB == 1 {
            for (aj, cj) in a.iter_mut().zip(&c) {
                aj[0] = _mm512_add_epi32(aj[0], cj[0]);
            }
        }
        a
    }
}
