//! [`Policy`]: load a validated file onto a caller-owned arena, then step it.

use crate::actions::{ActionConfig, MaskRules, SteerState, MAX_ACTIONS};
use crate::carry::{self, Carried, MAX_CARRIED};
use crate::decision::Decision;
use crate::error::Error;
use crate::exec::{self, range, Kernels};
use crate::kernels::fast::Fast;
use crate::kernels::KernelPath;
use crate::prepared;
use crate::quant::quantize_f32_to;
use model_format::{DType, PolicyFile, Tensor, TensorId};

/// Frame height, width and channels `step` takes (SPEC §2: one 64x64 RGB BEV frame).
pub const FRAME_SHAPE: [u16; 3] = [64, 64, 3];
/// Bytes of one frame.
pub const FRAME_BYTES: usize = 64 * 64 * 3;
/// Scalars per step (SPEC §2), in `model_format::ScalarKind` order.
pub const SCALARS: usize = 5;

/// A loaded policy: the validated file, the arena its tensors live in, and the steering
/// state its masks depend on (a file with the standstill rule also masks by each step's speed
/// scalar, `ActionConfig::mask_in`).
///
/// Memory is the arena the caller passes (at least [`Policy::arena_bytes`]); nothing is
/// allocated. Each `step` costs the same for every input: every loop bound comes from the
/// file, never from the data (the first step of an episode copies the latent into every
/// history row instead of one, and computes every row of the head's Conv1d layers where the
/// later steps carry all but the last over from the step before: `crate::carry`).
pub struct Policy<'a> {
    file: PolicyFile<'a>,
    arena: &'a mut [u8],
    /// The weights repacked for this target's kernels, after the activations
    /// (`crate::prepared`; empty off x86_64).
    prepared: &'a [i16],
    /// Op slot `i`'s prepared weights are `prepared[at[i]..at[i + 1]]` (x86_64 only: nothing
    /// is prepared elsewhere).
    #[cfg(target_arch = "x86_64")]
    prepared_at: [u32; model_format::MAX_OPS + 1],
    config: ActionConfig,
    state: SteerState,
    /// The file asks for the standstill rule (`obs_features::STANDSTILL_THROTTLE`).
    standstill_rule: bool,
    /// The next step is the first of an episode: fill the whole history.
    fresh: bool,
    /// This step follows another of the same episode: the carried Conv1d ops compute their
    /// last row only (`crate::carry`).
    carry: bool,
    /// The head's Conv1d ops whose rows carry over from step to step, and how many.
    carried: [Carried; MAX_CARRIED],
    n_carried: usize,
    kernels: Kernels,
    /// The fast kernels' path: [`Fast::detect`] at construction.
    fast: Fast,
    /// Byte ranges of the io tensors, checked against the arena in `new`.
    frame: (usize, usize),
    latent: (usize, usize),
    history: (usize, usize),
    scalars: (usize, usize),
    logits: (usize, usize),
    value: (usize, usize),
}

impl<'a> Policy<'a> {
    /// Bytes of arena the file needs (validates the file): the file's activation arena, plus
    /// a copy of the last output of each Conv1d whose rows carry over between steps
    /// (`crate::carry`; 1,280 bytes for the paper network with int16 activations), plus
    /// on x86_64 its dense convolutions' weights repacked for the SIMD kernels
    /// (`crate::prepared`, written once by `new`; 215,041 bytes for the paper network), plus a
    /// byte of alignment slack for each where the file has int16 tensors.
    pub fn arena_bytes(file: &[u8]) -> Result<usize, Error> {
        let pf = PolicyFile::parse(file)?;
        let carried = carry::plan(&pf).2;
        Ok(pf.header.arena_bytes as usize + carried + align_slack(&pf) + prepared::bytes(&pf))
    }

    /// Bytes of [`Policy::arena_bytes`] that hold the weights repacked for this target's
    /// kernels (validates the file): 0 off x86_64.
    pub fn prepared_bytes(file: &[u8]) -> Result<usize, Error> {
        Ok(prepared::bytes(&PolicyFile::parse(file)?))
    }

    /// Validates `file` and prepares it to run in `arena`. Every check happens here: a file
    /// or arena that passes can be stepped forever without an error or a panic.
    pub fn new(file: &'a [u8], arena: &'a mut [u8]) -> Result<Policy<'a>, Error> {
        let pf = PolicyFile::parse(file)?;
        let h = pf.header;
        let id = h.action_space.config;
        let config = ActionConfig::from_id(id).ok_or(Error::UnknownActionConfig { id })?;
        if h.action_space.actions as usize != config.action_count() {
            return Err(Error::ActionCountMismatch {
                config: config.label(),
                file: h.action_space.actions,
                expected: config.action_count() as u16,
            });
        }
        if h.action_space.steer_count as usize != config.steer_count() {
            return Err(Error::SteerCountMismatch {
                config: config.label(),
                file: h.action_space.steer_count,
                expected: config.steer_count() as u8,
            });
        }
        let o = h.observation;
        let found = [o.frame_height, o.frame_width, o.frame_channels];
        if found != FRAME_SHAPE {
            return Err(Error::FrameShape {
                expected: FRAME_SHAPE,
                found,
            });
        }
        // int16 tensors lie at even offsets; the arena's start is made even by skipping
        // its first byte where the caller's buffer is odd (the slack `arena_bytes` counts).
        let slack = align_slack(&pf);
        let skip = if slack > 0 {
            arena.as_ptr().align_offset(2).min(1)
        } else {
            0
        };
        let (carried, n_carried, carried_bytes) = carry::plan(&pf);
        let needed = h.arena_bytes;
        let extra = prepared::bytes(&pf);
        let ours = needed as usize + carried_bytes;
        if arena.len() < ours + skip + extra {
            let all = ours + slack + extra;
            return Err(Error::ArenaTooSmall {
                needed: u32::try_from(all).unwrap_or(u32::MAX),
                available: arena.len(),
            });
        }
        let (arena, rest) = arena[skip..].split_at_mut(ours);
        let prepared = prepare_region(&pf, rest);
        let io = h.io;
        let r = |id: TensorId| io_range(pf.tensors(), id, needed);
        let (frame, latent, history) = (r(io.frame)?, r(io.latent)?, r(io.history)?);
        let (scalars, logits, value) = (r(io.scalars)?, r(io.logits)?, r(io.value)?);
        // The history persists across steps; start it (and everything else) from zeros so
        // that a policy's bytes never depend on what the caller's buffer held.
        arena.fill(0);
        Ok(Policy {
            #[cfg(target_arch = "x86_64")]
            prepared_at: prepared::offsets(&pf),
            file: pf,
            arena,
            prepared,
            config,
            state: config.initial_state(),
            standstill_rule: o.features & model_format::obs_features::STANDSTILL_THROTTLE != 0,
            fresh: true,
            carry: false,
            carried,
            n_carried,
            kernels: Kernels::Fast,
            fast: Fast::detect(),
            frame,
            latent,
            history,
            scalars,
            logits,
            value,
        })
    }

    /// Starts a new episode: steering back to 0.0, and the next frame fills the history.
    pub fn reset(&mut self) {
        self.state = self.config.initial_state();
        self.fresh = true;
    }

    /// The action-space configuration of the file.
    pub fn config(&self) -> ActionConfig {
        self.config
    }

    /// Whether the file asks for the standstill rule (coasting masked below 1 km/h).
    pub fn standstill_rule(&self) -> bool {
        self.standstill_rule
    }

    /// The validated file.
    pub fn file(&self) -> &PolicyFile<'a> {
        &self.file
    }

    /// The steering state the next mask is computed from.
    pub fn steer_state(&self) -> SteerState {
        self.state
    }

    /// Overrides the steering state (a caller resuming mid-episode, or a test). Values
    /// outside the configuration's range are clamped into it.
    pub fn set_steer_state(&mut self, s: SteerState) {
        let (lo, hi) = self.config.steer_range();
        self.state = SteerState {
            steer_tenths: s.steer_tenths.clamp(lo, hi),
        };
    }

    /// The bytes of tensor `id` in the arena as the last step left them (the history, the
    /// latent, ... : for logs, debugging and tests). `None` for an unknown id.
    pub fn tensor_bytes(&self, id: TensorId) -> Option<&[u8]> {
        let t = self.file.tensors().get(id as usize)?;
        let (s, e) = range(t);
        self.arena.get(s..e)
    }

    /// Chooses the kernel implementation (the optimised ones by default; both give the same
    /// bits, the reference ones are there to show it).
    pub fn set_kernels(&mut self, k: Kernels) {
        self.kernels = k;
    }

    /// The path the fast kernels run: the fastest this CPU has, chosen in `new` (AVX2
    /// detected at run time with the `std` feature; at compile time without it), unless
    /// [`Policy::set_kernel_path`] chose another. [`Kernels::Reference`] runs no path.
    pub fn kernel_path(&self) -> KernelPath {
        self.fast.path()
    }

    /// Runs the fast kernels on `path` from the next step on (tests and benches compare the
    /// paths; every path gives the same bits). A path this build or CPU lacks is refused and
    /// the current one kept.
    pub fn set_kernel_path(&mut self, path: KernelPath) -> Result<(), Error> {
        self.fast = Fast::new(path).ok_or(Error::KernelPathUnavailable {
            requested: path,
            running: self.fast.path(),
        })?;
        Ok(())
    }

    /// One control step: encode `frame`, push its latent into the history, quantize
    /// `scalars` (in `ScalarKind` order: throttle, speed, steer, lane offset, heading; see
    /// [`crate::quant::quantize_f32_to`] for NaN and infinities: they saturate at the scalars'
    /// type, ±127 or ±32767), run the head, and choose the best valid
    /// action (ties to the lowest index). Updates the steering state.
    ///
    /// History: rows are oldest first. On the first step after `new` or `reset` every row
    /// gets the new latent (SPEC's frame stack repeats the first frame at episode start, as
    /// gymnasium's `FrameStack` does); afterwards rows shift up by one and the newest latent
    /// goes in the last row (a fixed-cost copy of `(stack - 1) * D` bytes).
    pub fn step(&mut self, frame: &[u8; FRAME_BYTES], scalars: &[f32; SCALARS]) -> Decision {
        self.step_observed(frame, scalars, |_| {})
    }

    /// [`Policy::step`], calling `after_op(i)` after op `i` runs (per-op timing on a device
    /// or in a bench; the hook sees nothing of the arena).
    pub fn step_observed(
        &mut self,
        frame: &[u8; FRAME_BYTES],
        scalars: &[f32; SCALARS],
        mut after_op: impl FnMut(usize),
    ) -> Decision {
        let enc = self.file.header.io.encoder_ops as usize;
        // (1) The frame: q = u8 - 128 (scale 1/255, zero point -128).
        if let Some(dst) = self.arena.get_mut(self.frame.0..self.frame.1) {
            for (d, &s) in dst.iter_mut().zip(frame.iter()) {
                *d = s ^ 0x80;
            }
        }
        // (2) The encoder.
        self.run_ops(0, enc, &mut after_op);
        // (3) The history (and whether the head's Conv1d rows carry over from the last step).
        self.carry = !self.fresh;
        self.push_latent();
        // (4) The scalars, placed in the file's order.
        let sc = self.tensor(self.file.header.io.scalars);
        let order = self.file.header.observation.scalar_order;
        // Little-endian codes of the tensor's type (1 or 2 bytes each).
        let (lo, hi) = sc.dtype.range();
        let size = sc.dtype.size() as usize;
        if let Some(dst) = self.arena.get_mut(self.scalars.0..self.scalars.1) {
            for (d, &kind) in dst.chunks_exact_mut(size).zip(order.iter()) {
                let x = scalars.get(kind as usize).copied().unwrap_or(f32::NAN);
                let q = quantize_f32_to(x, sc.scale, sc.zero_point, lo as i32, hi as i32);
                d.copy_from_slice(&q.to_le_bytes()[..size]);
            }
        }
        // (5) The head.
        self.run_ops(enc, self.file.header.op_count as usize, &mut after_op);
        // (6) Masked argmax and the steering update (the standstill rule reads the speed).
        self.decide(scalars)
    }

    fn tensor(&self, id: TensorId) -> Tensor {
        // In range: `new` resolved every io id through `io_range`.
        self.file
            .tensors()
            .get(id as usize)
            .copied()
            .unwrap_or(EMPTY)
    }

    fn run_ops(&mut self, from: usize, to: usize, after_op: &mut impl FnMut(usize)) {
        let slots = self.file.op_slots();
        let prepared: &[i16] = self.prepared;
        for (i, op) in slots.iter().enumerate().take(to).skip(from) {
            if let Some(op) = op {
                #[cfg(target_arch = "x86_64")]
                let wt = {
                    let (s, e) = (
                        self.prepared_at[i] as usize,
                        self.prepared_at[i + 1] as usize,
                    );
                    prepared.get(s..e).unwrap_or(&[])
                };
                #[cfg(not(target_arch = "x86_64"))]
                let wt = prepared; // empty: nothing is prepared off x86_64
                let (t, k, f) = (self.file.tensors(), self.kernels, self.fast);
                match self.carried[..self.n_carried].iter().find(|c| c.op == i) {
                    None => {
                        exec::run(op, t, self.arena, k, f, wt);
                    }
                    Some(&c) => Self::run_carried(c, op, t, self.arena, k, f, wt, self.carry),
                }
            }
            after_op(i);
        }
    }

    /// A carried Conv1d (`crate::carry`): after the first step of an episode (`carry`) its
    /// output rows but the last from its copy of the last step's, shifted up a row, and the
    /// last computed; on the first, every row. Then the output into the copy. The reference
    /// kernels compute every row always (their bits are the ones the carried rows must equal).
    #[allow(clippy::too_many_arguments)]
    fn run_carried(
        c: Carried,
        op: &model_format::Op<'_>,
        t: &[Tensor],
        arena: &mut [u8],
        k: Kernels,
        f: Fast,
        wt: &[i16],
        carry: bool,
    ) {
        let (o0, o1) = c.out;
        let len = o1 - o0;
        if carry && k == Kernels::Fast && len > c.row {
            arena.copy_within(c.copy + c.row..c.copy + len, o0);
            carry::run_last_rows(op, t, arena, k, f, wt, 1);
        } else {
            exec::run(op, t, arena, k, f, wt);
        }
        arena.copy_within(o0..o1, c.copy);
    }

    fn push_latent(&mut self) {
        let (l0, l1) = self.latent;
        let (h0, h1) = self.history;
        let d = l1 - l0;
        if d == 0 || h1 - h0 < d {
            return;
        }
        if self.fresh {
            let mut row = h0;
            while row + d <= h1 {
                self.arena.copy_within(l0..l1, row);
                row += d;
            }
            self.fresh = false;
        } else {
            self.arena.copy_within(h0 + d..h1, h0);
            self.arena.copy_within(l0..l1, h1 - d);
        }
    }

    fn read_i32(&self, at: usize) -> i32 {
        match self.arena.get(at..at + 4) {
            Some(b) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            None => 0,
        }
    }

    fn decide(&mut self, scalars: &[f32; SCALARS]) -> Decision {
        let rules = MaskRules {
            config: self.config,
            standstill: self.standstill_rule,
        };
        let mask = rules.mask(self.state, scalars);
        let n = (mask.len as usize).min(MAX_ACTIONS);
        let mut logits = [0i32; MAX_ACTIONS];
        for (a, l) in logits.iter_mut().enumerate().take(n) {
            *l = self.read_i32(self.logits.0 + 4 * a);
        }
        // The mask is never all-false, so the action is always a valid one.
        let action = crate::actions::argmax_valid(&logits[..n], &mask.valid[..n]);
        let (d, next) = self.config.apply(self.state, action);
        self.state = next;
        let value = self.read_i32(self.value.0);
        Decision {
            action: action as u8,
            steer_tenths: d.steer_tenths,
            throttle_milli: d.throttle_milli,
            steer: d.steer(),
            throttle: d.throttle(),
            mask,
            logits,
            logits_len: n as u8,
            value,
            value_scale: self.tensor(self.file.header.io.value).scale,
        }
    }
}

/// Carves the prepared weights out of `rest` (the arena after the activations, at least
/// `prepared::bytes` long), from its first even address, and writes them.
fn prepare_region<'a>(pf: &PolicyFile<'_>, rest: &'a mut [u8]) -> &'a [i16] {
    let n = prepared::total_len(pf);
    if n == 0 {
        return &[];
    }
    let skip = rest.as_ptr().align_offset(2).min(1);
    match rest.get_mut(skip..skip + 2 * n).and_then(exec::as_i16_mut) {
        Some(wt) => {
            prepared::fill(pf, wt);
            wt
        }
        // Unreachable: `new` checked the length, and the skip makes the start even.
        None => &[],
    }
}

/// Spare bytes a buffer of any alignment needs: 1 when the file has int16 tensors.
fn align_slack(pf: &PolicyFile<'_>) -> usize {
    pf.tensors().iter().any(|t| t.dtype == DType::I16) as usize
}

const EMPTY: Tensor = Tensor {
    shape: [0; 3],
    rank: 0,
    dtype: model_format::DType::I8,
    scale: 1.0,
    zero_point: 0,
    offset: 0,
};

fn io_range(tensors: &[Tensor], id: TensorId, arena: u32) -> Result<(usize, usize), Error> {
    let t = tensors
        .get(id as usize)
        .ok_or(Error::Format(model_format::FormatError::BadIo {
            reason: "an io tensor id is past the tensor table",
        }))?;
    let (s, e) = range(t);
    if e > arena as usize {
        return Err(Error::IoOutsideArena {
            tensor: id,
            start: s as u64,
            end: e as u64,
            arena,
        });
    }
    Ok((s, e))
}
