//! The records of a policy file. Every integer is fixed-width; blobs borrow from the file.

use serde::{Deserialize, Serialize};

/// Index of a tensor in the file's tensor table.
pub type TensorId = u16;

/// Most ops a file may hold (the runtime keeps them in a fixed array).
pub const MAX_OPS: usize = 64;
/// Most tensors a file may hold.
pub const MAX_TENSORS: usize = 96;
/// Most inputs one `Concat` takes.
pub const MAX_CONCAT: usize = 8;
/// Highest tensor rank.
pub const MAX_RANK: usize = 3;

/// Who made the policy and from what.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance<'a> {
    /// Action-space label, e.g. `rel-0.5`.
    pub label: &'a str,
    /// Environment steps trained.
    pub steps: u64,
    /// Training seed.
    pub seed: u64,
    /// Source revision of the program that wrote the file (e.g. a git hash).
    pub source_revision: &'a str,
    /// Network sizes and anything else worth keeping, free text.
    pub note: &'a str,
}

/// What the policy observes (SPEC §2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObservationSpec {
    pub frame_height: u16,
    pub frame_width: u16,
    pub frame_channels: u16,
    /// Frames in the stack (4): the runtime's latent history length.
    pub stack: u8,
    /// Number of scalars (5).
    pub scalar_count: u8,
    /// The scalars' order, as [`ScalarKind`] ids.
    pub scalar_order: [u8; 5],
    /// How the policy departs from the paper, as [`obs_features`] bits: how its observation
    /// is built (callers check those against what their simulator or sensors produce; the
    /// runtime does not read them) and the standstill rule (which the runtime applies).
    pub features: u8,
}

/// Bits of [`ObservationSpec::features`]. A policy only works on observations built the way
/// it was trained on.
pub mod obs_features {
    /// The route is drawn as a band about as wide as its lane (the paper: not specified; the
    /// pre-v3 observation drew its centreline one pixel wide).
    pub const ROUTE_BAND: u8 = 1;
    /// The lane offset and heading scalars keep their sign (+ left, in [-1, 1]); the paper
    /// gives their magnitudes in [0, 1].
    pub const SIGNED_SCALARS: u8 = 2;
    /// The bits that say how the observation is built (a simulator must build the same).
    pub const OBSERVATION: u8 = ROUTE_BAND | SIGNED_SCALARS;
    /// Not an observation bit but the one action rule that reads the observation: while the
    /// speed scalar is below 1 km/h the coasting (throttle 0) actions are masked, so a car at
    /// rest always drives off (the paper: no such rule; a policy whose most probable action
    /// at rest coasts never starts under deterministic evaluation). It lives in this byte so
    /// that files without it stay valid and runtimes that predate it refuse files with it.
    pub const STANDSTILL_THROTTLE: u8 = 4;
    /// Every bit this version defines.
    pub const ALL: u8 = OBSERVATION | STANDSTILL_THROTTLE;
}

/// The five scalars of SPEC §2, by id.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum ScalarKind {
    Throttle = 0,
    Speed = 1,
    Steer = 2,
    LaneOffset = 3,
    Heading = 4,
}

/// The action space (SPEC §1). The rules themselves live in the runtime.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActionSpaceSpec {
    /// Configuration id (0..9, see `runtime::actions::ActionConfig`).
    pub config: u8,
    /// Number of actions (the logits' length).
    pub actions: u16,
    /// Steering choices (grid values or deltas), in tenths.
    pub steer_count: u8,
    /// Throttle values, in thousandths.
    pub throttle_milli: [u16; 2],
}

/// Element type of a tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DType {
    I8,
    /// Wide outputs (logits, value) kept at a fine scale so argmax needs no tie-breaking by luck.
    I32,
    /// Symmetric int16 activations (zero point 0) with int8 weights: the "16x8" scheme, for
    /// policies whose choices int8 activations round away (format version 2).
    I16,
}

impl DType {
    pub fn size(self) -> u32 {
        match self {
            DType::I8 => 1,
            DType::I16 => 2,
            DType::I32 => 4,
        }
    }
    /// The smallest and largest code.
    pub fn range(self) -> (i64, i64) {
        match self {
            DType::I8 => (-128, 127),
            DType::I16 => (-32768, 32767),
            DType::I32 => (i32::MIN as i64, i32::MAX as i64),
        }
    }
    /// An activation type (what the window, elementwise and concatenation ops read and write).
    pub fn is_activation(self) -> bool {
        matches!(self, DType::I8 | DType::I16)
    }
    pub fn name(self) -> &'static str {
        match self {
            DType::I8 => "int8",
            DType::I16 => "int16",
            DType::I32 => "int32",
        }
    }
}

/// A tensor: shape, element type, quantization and its place in the arena.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tensor {
    /// Dimensions, outermost first (`[H, W, C]`, `[T, C]` or `[C]`); unused trailing dims are 0.
    pub shape: [u16; MAX_RANK],
    pub rank: u8,
    pub dtype: DType,
    /// Real value = scale * (q - zero_point).
    pub scale: f32,
    pub zero_point: i32,
    /// Byte offset in the arena.
    pub offset: u32,
}

impl Tensor {
    pub fn dims(&self) -> &[u16] {
        &self.shape[..(self.rank as usize).min(MAX_RANK)]
    }
    /// Number of elements (product of dims), in u64 so no file can overflow it.
    pub fn elements(&self) -> u64 {
        self.dims().iter().map(|d| *d as u64).product()
    }
    pub fn bytes(&self) -> u64 {
        self.elements() * self.dtype.size() as u64
    }
    /// The channel (last) dimension.
    pub fn channels(&self) -> u16 {
        self.dims().last().copied().unwrap_or(0)
    }
}

/// Fused activation as a clamp in the quantized domain (TFLite style): ReLU is
/// `[max(zero_point, lowest code), highest code]`, ReLU6 also caps at the code of 6.0, none is
/// the output type's whole range (`[-128, 127]` for int8, `[-32768, 32767]` for int16).
/// The exporter computes the bounds, so the runtime needs no float math for them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Clamp {
    pub min: i16,
    pub max: i16,
}

impl Clamp {
    /// No activation on an int8 output (also what an int32 output carries).
    pub const NONE: Clamp = Clamp {
        min: -128,
        max: 127,
    };
    /// No activation on an int16 output.
    pub const NONE16: Clamp = Clamp {
        min: i16::MIN,
        max: i16::MAX,
    };
    /// No activation on an output of type `d`.
    pub fn none(d: DType) -> Clamp {
        match d {
            DType::I16 => Clamp::NONE16,
            _ => Clamp::NONE,
        }
    }
}

/// Per-output-channel requantization: int32 bias, Q31 multiplier and shift.
/// `bias` holds `4 * C` bytes (i32 LE), `multiplier` `4 * C` bytes (i32 LE), `shift` `C` bytes (i8).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Requant<'a> {
    #[serde(borrow)]
    pub bias: &'a [u8],
    #[serde(borrow)]
    pub multiplier: &'a [u8],
    #[serde(borrow)]
    pub shift: &'a [u8],
}

/// A weighted layer's parameters. `weights` holds i8, laid out per op kind (see FORMAT.md).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Weights<'a> {
    #[serde(borrow)]
    pub weights: &'a [u8],
    #[serde(borrow)]
    pub requant: Requant<'a>,
}

/// One operation. Tensors are referred to by id; all shapes are checked at load.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Op<'a> {
    /// Dense 2-D convolution over `[H, W, Cin]` -> `[Ho, Wo, Cout]`; weights `[Cout][k][k][Cin]`.
    /// A 1x1 kernel is the pointwise convolution.
    Conv2d {
        input: TensorId,
        output: TensorId,
        kernel: u8,
        stride: u8,
        pad: u8,
        act: Clamp,
        #[serde(borrow)]
        params: Weights<'a>,
    },
    /// Depthwise 2-D convolution, multiplier 1; weights `[k][k][C]`.
    DepthwiseConv2d {
        input: TensorId,
        output: TensorId,
        kernel: u8,
        stride: u8,
        pad: u8,
        act: Clamp,
        #[serde(borrow)]
        params: Weights<'a>,
    },
    /// Fully connected over all input elements -> `[Cout]`; weights `[Cout][N]`.
    /// The output may be `I32` (no clamp): the logits and the value.
    FullyConnected {
        input: TensorId,
        output: TensorId,
        act: Clamp,
        #[serde(borrow)]
        params: Weights<'a>,
    },
    /// 1-D convolution over time, `[T, Cin]` -> `[To, Cout]`, stride 1; weights `[Cout][k][Cin]`.
    Conv1d {
        input: TensorId,
        output: TensorId,
        kernel: u8,
        pad: u8,
        act: Clamp,
        #[serde(borrow)]
        params: Weights<'a>,
    },
    /// Elementwise `a + b` with rescaling (TFLite's ADD, int8 or int16: both inputs shifted left by
    /// `left_shift`, each rescaled to a common scale, summed, rescaled to the output).
    Add {
        a: TensorId,
        b: TensorId,
        output: TensorId,
        left_shift: u8,
        a_multiplier: i32,
        a_shift: i8,
        b_multiplier: i32,
        b_shift: i8,
        out_multiplier: i32,
        out_shift: i8,
        act: Clamp,
    },
    /// Concatenation along the last axis; each input rescaled to the output's quantization.
    Concat {
        inputs: [TensorId; MAX_CONCAT],
        count: u8,
        output: TensorId,
        multipliers: [i32; MAX_CONCAT],
        shifts: [i8; MAX_CONCAT],
    },
    /// Mean over every axis but the last: `[H, W, C]` or `[T, C]` -> `[C]`.
    /// `multiplier`/`shift` encode `in_scale / (out_scale * count)`.
    AvgPool {
        input: TensorId,
        output: TensorId,
        multiplier: i32,
        shift: i8,
    },
    /// Elementwise lookup table: hard-swish, or any other activation, in integers. For int8
    /// (input and output) 256 bytes indexed by `q + 128`, exact. For int16 513 i16 (LE)
    /// samples `t[k]` at `q = -32768 + 128 k`, linearly interpolated (TFLite's int16 LUT):
    /// `u = q + 32768`, `k = u >> 7`, `f = u & 127`,
    /// `out = t[k] + (((t[k + 1] - t[k]) * f + 64) >> 7)` (arithmetic shift), clamped to int16.
    Lut {
        input: TensorId,
        output: TensorId,
        #[serde(borrow)]
        table: &'a [u8],
    },
}

/// Which tensors the runtime feeds and reads, and where the two stages split.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct IoSpec {
    /// `[64, 64, 3]` i8: the newest frame, quantized from u8 as `q = u8 - 128`.
    pub frame: TensorId,
    /// `[512]` i8 or i16: the encoder's output for the newest frame.
    pub latent: TensorId,
    /// `[stack, 512]`, the latent's type: the last `stack` latents, oldest first (persistent
    /// across steps).
    pub history: TensorId,
    /// `[5]` i8 or i16: the quantized scalars.
    pub scalars: TensorId,
    /// `[actions]` i32: the policy logits.
    pub logits: TensorId,
    /// `[1]` i32: the value estimate.
    pub value: TensorId,
    /// Ops `[0, encoder_ops)` encode the frame; the rest run the head on history + scalars.
    pub encoder_ops: u16,
}

/// The fixed-size part of the body, before the tensor and op records.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header<'a> {
    #[serde(borrow)]
    pub provenance: Provenance<'a>,
    pub observation: ObservationSpec,
    pub action_space: ActionSpaceSpec,
    pub io: IoSpec,
    /// Bytes of arena the runtime needs (tensors + history).
    pub arena_bytes: u32,
    /// Multiply-accumulates of one step (encoder on one frame + head).
    pub macs_per_step: u64,
    pub tensor_count: u16,
    pub op_count: u16,
}
