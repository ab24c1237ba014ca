//! The fast kernels against the reference kernels on the device itself: the Cortex-M4's
//! DSP path (its inline assembly, its pairing and fusing) runs only here, never in the
//! host's property tests, and the policies' decisions cover only their own shapes. So
//! before the policy runs, seeded random cases over the shapes that path distinguishes
//! (channel counts not a multiple of the 4-wide groups, odd pixel counts, odd output
//! channels, strides, padding, every input/output type pair, blocks whose parameters the
//! fast requantization cannot take) must give the reference's bits, or the run fails.
//!
//! Runs before the stack is painted, so its buffers (on the stack) do not count in the
//! measured high-water mark.

use runtime::kernels::{fast, reference, Act, ChannelQuant, ConvShape, OutQuant};

/// Largest tensors a case uses.
const X: usize = 2048;
const W: usize = 16384;
const C: usize = 64;

/// xorshift64: the cases are the same on every run.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    /// Uniform in `lo..=hi`.
    fn range(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next() % (hi - lo + 1) as u64) as i64
    }
}

/// Per-channel blobs: realistic multipliers and right shifts for a sum over `fan` terms
/// (outputs of a few dozen codes, so an off-by-one in a sum shows); with `extreme`, one
/// channel in six gets a large bias, a tiny or negative multiplier or a shift the fast
/// requantization does not take.
struct Quant {
    bias: [u8; 4 * C],
    mult: [u8; 4 * C],
    shift: [u8; C],
}

impl Quant {
    fn new(rng: &mut Rng, c: usize, fan: usize, widen: i32, extreme: bool) -> Quant {
        let mut q = Quant {
            bias: [0; 4 * C],
            mult: [0; 4 * C],
            shift: [0; C],
        };
        // acc ~ sqrt(fan) * 5000 * widen; multiplier ~ 2^-1 * 2^s: aim at ~2^5 codes.
        let spread = 12 + (usize::BITS - fan.leading_zeros()) as i32 / 2;
        let s0 = (5 - spread - widen).clamp(-31, -2);
        for k in 0..c {
            let mut m = rng.range(1 << 30, i32::MAX as i64) as i32;
            let mut s = s0 + rng.range(-1, 1) as i32;
            let mut b = rng.range(
                -(1 << (spread + widen).clamp(0, 30)),
                1 << (spread + widen).clamp(0, 30),
            ) as i32;
            if extreme {
                match rng.range(0, 11) {
                    0 => b = i32::MAX - rng.range(0, 1000) as i32,
                    1 => m = rng.range(0, 3) as i32,
                    2 => s = rng.range(-1, 3) as i32,
                    3 => m = -(rng.range(1, i32::MAX as i64) as i32),
                    _ => {}
                }
            }
            q.bias[4 * k..4 * k + 4].copy_from_slice(&b.to_le_bytes());
            q.mult[4 * k..4 * k + 4].copy_from_slice(&m.to_le_bytes());
            q.shift[k] = s.clamp(-31, 30) as i8 as u8;
        }
        q
    }
    fn q(&self) -> ChannelQuant<'_> {
        ChannelQuant {
            bias: &self.bias,
            multiplier: &self.mult,
            shift: &self.shift,
        }
    }
}

/// log2 of codes per int8 code: 0 for int8, 8 for int16.
fn widen<A: Act>() -> i32 {
    if A::MAX > 127 {
        8
    } else {
        0
    }
}

fn out_quant<A: Act, B: Act>(rng: &mut Rng) -> OutQuant {
    let zp = |rng: &mut Rng, big: bool| if big { 0 } else { rng.range(-128, 127) as i32 };
    let out_zp = zp(rng, B::MAX > 127);
    let (a, b) = (
        rng.range(B::MIN as i64, B::MAX as i64) as i32,
        rng.range(B::MIN as i64, B::MAX as i64) as i32,
    );
    let (min, max) = match rng.range(0, 2) {
        0 => (a.min(b), a.max(b)),
        1 => (out_zp, B::MAX),
        _ => (B::MIN, B::MAX),
    };
    OutQuant {
        in_zp: zp(rng, A::MAX > 127),
        out_zp,
        min,
        max,
    }
}

/// What a case exercises.
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    Pointwise,
    Window,
    /// A window as wide as its one-column input, padded above and below: the runtime's
    /// layout of a Conv1d (`[T, 1, C]`, a `k x 1` kernel), whose pairs the fast kernel widens
    /// straight from the input where no padding row is in the window.
    Column,
    Depthwise,
    Fc,
}

/// One case of `kind` for input type `A`, output `B`: `Err` names it when the fast kernel's
/// output differs from the reference's.
fn case<A: Act, B: Act>(rng: &mut Rng, kind: Kind) -> Result<(), (Kind, ConvShape)> {
    let (h, w) = (rng.range(1, 7) as usize, rng.range(1, 7) as usize);
    let k = match kind {
        Kind::Pointwise | Kind::Fc => 1,
        _ => [1, 3, 3, 5][rng.range(0, 3) as usize],
    };
    let pad = if matches!(kind, Kind::Pointwise | Kind::Fc) {
        0
    } else {
        rng.range(0, k as i64 / 2) as usize
    };
    let stride = rng.range(1, 2) as usize;
    let mut cin = rng.range(1, 40) as usize;
    let cout = match kind {
        Kind::Depthwise => cin,
        _ => rng.range(1, 40) as usize,
    };
    if let Kind::Window = kind {
        cin = cin.min(W / (cout * k * k));
    }
    let (h, w) = (h.max(k), w.max(k));
    let (ho, wo) = (
        (h + 2 * pad - k) / stride + 1,
        (w + 2 * pad - k) / stride + 1,
    );
    let mut s = ConvShape {
        h,
        w,
        cin,
        ho,
        wo,
        cout,
        kh: k,
        kw: k,
        stride,
        pad_h: pad,
        pad_w: pad,
    };
    if let Kind::Column = kind {
        // 1 to 4 taps over 2 to 8 steps, 4 to 64 channels (whole groups of four half the
        // time), padded by up to one step at either end.
        let (h, kh) = (rng.range(2, 8) as usize, rng.range(1, 4) as usize);
        let cin = rng.range(1, 16) as usize * if rng.range(0, 1) == 0 { 4 } else { 1 };
        let cout = rng.range(1, 12) as usize;
        let pad = rng.range(0, 1) as usize;
        let h = h.max(kh);
        s = ConvShape {
            h,
            w: 1,
            cin: cin.min(W / (cout * kh)),
            ho: h + 2 * pad - kh + 1,
            wo: 1,
            cout,
            kh,
            kw: 1,
            stride: 1,
            pad_h: pad,
            pad_w: 0,
        };
    }
    if let Kind::Fc = kind {
        // n inputs: past one 4-wide group and odd; out: `cout` channels.
        s = ConvShape {
            h: 1,
            w: 1,
            cin: rng.range(1, 300) as usize,
            ho: 1,
            wo: 1,
            cout,
            kh: 1,
            kw: 1,
            stride: 1,
            pad_h: 0,
            pad_w: 0,
        };
    }
    let mut x = [A::default(); X];
    for v in x.iter_mut().take(s.in_len()) {
        *v = A::put(rng.range(A::MIN as i64, A::MAX as i64) as i32);
    }
    let mut wt = [0i8; W];
    let nw = match kind {
        Kind::Depthwise => s.depthwise_weights(),
        _ => s.dense_weights(),
    };
    for v in wt.iter_mut().take(nw) {
        *v = rng.range(-128, 127) as i8;
    }
    let fan = match kind {
        Kind::Depthwise => k * k,
        _ => s.kh * s.kw * s.cin,
    };
    let extreme = rng.range(0, 3) == 0;
    let qb = Quant::new(rng, s.cout, fan, widen::<A>() - widen::<B>(), extreme);
    let (q, oq) = (qb.q(), out_quant::<A, B>(rng));
    let (mut fo, mut ro) = ([B::default(); X], [B::default(); X]);
    let (xs, ws) = (&x[..s.in_len()], &wt[..nw]);
    let n = s.out_len();
    match kind {
        Kind::Pointwise | Kind::Window | Kind::Column => {
            fast::conv(&s, xs, ws, &q, &oq, &mut fo[..n]);
            reference::conv(&s, xs, ws, &q, &oq, &mut ro[..n]);
        }
        Kind::Depthwise => {
            fast::depthwise(&s, xs, ws, &q, &oq, &mut fo[..n]);
            reference::depthwise(&s, xs, ws, &q, &oq, &mut ro[..n]);
        }
        Kind::Fc => {
            fast::fc(s.cin, s.cout, xs, ws, &q, &oq, &mut fo[..s.cout]);
            reference::fc(s.cin, s.cout, xs, ws, &q, &oq, &mut ro[..s.cout]);
        }
    }
    if let Some(i) = (0..n).find(|&i| fo[i].get() != ro[i].get()) {
        let co = i % s.cout;
        let (b, m, sh) = q.get(co);
        cortex_m_semihosting::hprintln!(
            "# self-test: output {} (channel {}): fast {} reference {}; bias {} multiplier {} shift {}; {:?}",
            i, co, fo[i].get(), ro[i].get(), b, m, sh, oq
        );
        return Err((kind, s));
    }
    Ok(())
}

/// A case runner for one type pair.
type Case = fn(&mut Rng, Kind) -> Result<(), (Kind, ConvShape)>;

/// Runs `per` cases of every kind for every type pair; the number run, or the first
/// failure.
pub fn run(rng: &mut Rng, per: usize) -> Result<usize, (Kind, ConvShape, &'static str)> {
    let kinds = [
        Kind::Pointwise,
        Kind::Window,
        Kind::Column,
        Kind::Depthwise,
        Kind::Fc,
    ];
    let mut n = 0;
    for _ in 0..per {
        for kind in kinds {
            let pairs: [(Case, &str); 4] = [
                (case::<i8, i8>, "int8 -> int8"),
                (case::<i16, i16>, "int16 -> int16"),
                (case::<i8, i16>, "int8 -> int16"),
                (case::<i16, i8>, "int16 -> int8"),
            ];
            for (f, name) in pairs {
                f(rng, kind).map_err(|(k, s)| (k, s, name))?;
                n += 1;
            }
        }
    }
    Ok(n)
}
