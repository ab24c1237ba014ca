//! Float network -> calibrated, quantized, validated policy file.
//!
//! [`export_policy`] runs the float reference ([`float_net::FloatNet`]) over calibration
//! episodes to find every tensor's range, rounds the weights to int8 ([`gptq`]), lowers it to
//! integer ops ([`lower::lower`]), and writes
//! the file through `model_format::build` (which plans the arena and validates the result).

pub mod float_net;
pub mod float_policy;
#[cfg(feature = "train")]
pub mod from_run;
pub mod gptq;
pub mod graph;
pub mod lower;
pub mod quant;
pub mod ranges;
pub mod topology;

use std::collections::BTreeMap;

use model_format::{
    ActionSpaceSpec, DType, FormatError, Header, IoSpec, ObservationSpec, Provenance,
};
use runtime::actions::ActionConfig;

use float_net::FloatNet;
use graph::Ranges;
use lower::lower;
use ranges::RangeMethod;
use topology::Site;

/// Bytes of one BEV frame (64 x 64 x 3).
pub const FRAME_BYTES: usize = 64 * 64 * 3;

/// One episode's observations, in order: the calibration and agreement data.
#[derive(Clone, Debug, Default)]
pub struct CalibEpisode {
    pub steps: Vec<(Box<[u8; FRAME_BYTES]>, [f32; 5])>,
}

/// What the file says about where it came from.
#[derive(Clone, Debug, Default)]
pub struct ProvenanceInfo {
    pub steps: u64,
    pub seed: u64,
    pub source_revision: String,
    pub note: String,
    /// The run trained with the standstill rule: the file asks the runtime for it
    /// (`obs_features::STANDSTILL_THROTTLE`).
    pub standstill_throttle: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("calibration needs at least one observation, got none")]
    NoCalibration,
    #[error("the network has {found} policy outputs but {config} has {expected} actions")]
    ActionCount {
        config: &'static str,
        expected: usize,
        found: usize,
    },
    #[error(
        "the int16 accumulator of layer {layer} could overflow 32 bits and its input {input} \
         cannot be given fewer codes; export with --activations int8"
    )]
    AccumulatorOverflow { layer: String, input: String },
    #[error(
        "calibration measured no range for tensor {site}: the network and its calibration \
         are out of step"
    )]
    NoRange { site: Site },
    #[error("activations must be int8 or int16, not {found}")]
    ActivationType { found: &'static str },
    #[error("the quantized graph was refused by the policy file format: {0}")]
    Format(#[from] FormatError),
}

/// Runs `f` over every step of `episodes` with the frame stack of SPEC §2 (the first frame
/// repeated at episode start, oldest first), handing it the stacked latents and scalars.
pub fn for_each_step(
    net: &FloatNet,
    episodes: &[CalibEpisode],
    mut f: impl FnMut(&[Vec<f32>], &[f32; 5], float_net::Probe<'_>),
    probe: float_net::Probe<'_>,
) {
    let stack = net.arch.stack as usize;
    for ep in episodes {
        let mut hist: Vec<Vec<f32>> = Vec::with_capacity(stack);
        for (frame, scalars) in &ep.steps {
            let z = net.encode_probed(&frame[..], probe);
            float_policy::push_latent(&mut hist, z, stack);
            f(&hist, scalars, probe);
        }
    }
}

/// Min/max of every probed tensor over the calibration episodes.
pub fn calibrate(net: &FloatNet, episodes: &[CalibEpisode]) -> Ranges {
    let mut ranges: Ranges = BTreeMap::new();
    let mut probe = |site: Site, v: &mut [f32]| {
        let e = ranges
            .entry(site)
            .or_insert((f32::INFINITY, f32::NEG_INFINITY));
        for x in v.iter() {
            e.0 = e.0.min(*x);
            e.1 = e.1.max(*x);
        }
    };
    run_head(net, episodes, &mut probe);
    ranges
}

fn run_head(net: &FloatNet, episodes: &[CalibEpisode], probe: float_net::Probe<'_>) {
    for_each_step(
        net,
        episodes,
        |hist, scalars, probe| {
            net.head_probed(hist, scalars, probe);
        },
        probe,
    );
}

/// Activation ranges by `method`: min/max, or (a second pass over the same episodes) the
/// sub-range of least expected quantization error per tensor.
pub fn calibrate_with(net: &FloatNet, episodes: &[CalibEpisode], method: RangeMethod) -> Ranges {
    let minmax = calibrate(net, episodes);
    if method == RangeMethod::MinMax {
        return minmax;
    }
    let mut hists = ranges::histograms(&minmax);
    let mut probe = |site: Site, v: &mut [f32]| {
        if let Some(h) = hists.get_mut(&site) {
            h.add(v);
        }
    };
    run_head(net, episodes, &mut probe);
    hists.into_iter().map(|(k, h)| (k, h.mse_range())).collect()
}

/// The activation type an export uses unless told otherwise: int16 (int8 weights), which
/// keeps the trained policy's choices where int8 activations round near-ties away (on a
/// trained small Rel-0.5 run: int8 activations agreed with the float network on 95 % of held-out steps,
/// int16 on 99.5 %, both with GPTQ weights).
pub const DEFAULT_ACTIVATIONS: DType = DType::I16;

/// How the int8 weights are chosen on their per-channel grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Rounding {
    /// Each weight to its nearest code.
    Nearest,
    /// GPTQ with drift corrections ([`gptq`]): calibration statistics decide.
    #[default]
    Gptq,
}

/// The quantization choices of an export.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct QuantOptions {
    /// `DType::I8` or `DType::I16`, for every tensor but the frame.
    pub activations: DType,
    pub rounding: Rounding,
}

impl Default for QuantOptions {
    fn default() -> Self {
        QuantOptions {
            activations: DEFAULT_ACTIVATIONS,
            rounding: Rounding::default(),
        }
    }
}

/// Calibrates, quantizes and writes the policy file for `config` with the default
/// [`QuantOptions`].
pub fn export_policy(
    net: &FloatNet,
    config: ActionConfig,
    episodes: &[CalibEpisode],
    provenance: &ProvenanceInfo,
) -> Result<Vec<u8>, ExportError> {
    export_policy_with(net, config, episodes, provenance, QuantOptions::default())
}

/// [`export_policy`] with the quantization choices `q`.
pub fn export_policy_with(
    net: &FloatNet,
    config: ActionConfig,
    episodes: &[CalibEpisode],
    provenance: &ProvenanceInfo,
    q: QuantOptions,
) -> Result<Vec<u8>, ExportError> {
    let activations = q.activations;
    if !activations.is_activation() {
        return Err(ExportError::ActivationType {
            found: activations.name(),
        });
    }
    if episodes.iter().all(|e| e.steps.is_empty()) {
        return Err(ExportError::NoCalibration);
    }
    if net.pi_out.out != config.action_count() {
        return Err(ExportError::ActionCount {
            config: config.label(),
            expected: config.action_count(),
            found: net.pi_out.out,
        });
    }
    // MSE clipping trades outliers for a finer int8 step; with 65,535 int16 levels the
    // step is already negligible, so int16 keeps every calibrated value unclipped.
    let method = if activations == DType::I16 {
        RangeMethod::MinMax
    } else {
        RangeMethod::default()
    };
    let ranges = calibrate_with(net, episodes, method);
    let rounded = match q.rounding {
        Rounding::Gptq => gptq::round_all(net, episodes, gptq::CORRECTED),
        Rounding::Nearest => gptq::Rounded::new(),
    };
    let (mut g, io) = lower(net, ranges, activations, &rounded)?;
    let ops: Vec<_> = g.ops.iter().map(|o| o.as_op()).collect();
    let note = if provenance.note.is_empty() {
        net.arch.summary()
    } else {
        format!("{}; {}", net.arch.summary(), provenance.note)
    };
    let header = Header {
        provenance: Provenance {
            label: config.label(),
            steps: provenance.steps,
            seed: provenance.seed,
            source_revision: &provenance.source_revision,
            note: &note,
        },
        observation: ObservationSpec {
            frame_height: net.arch.frame[0],
            frame_width: net.arch.frame[1],
            frame_channels: net.arch.frame[2],
            stack: net.arch.stack,
            scalar_count: 5,
            scalar_order: [0, 1, 2, 3, 4],
            features: model_format::obs_features::OBSERVATION
                | if provenance.standstill_throttle {
                    model_format::obs_features::STANDSTILL_THROTTLE
                } else {
                    0
                },
        },
        action_space: ActionSpaceSpec {
            config: config.id(),
            actions: config.action_count() as u16,
            steer_count: config.steer_count() as u8,
            throttle_milli: runtime::actions::THROTTLE_MILLI,
        },
        io: IoSpec {
            frame: io.frame,
            latent: io.latent,
            history: io.history,
            scalars: io.scalars,
            logits: io.logits,
            value: io.value,
            encoder_ops: io.encoder_ops,
        },
        arena_bytes: 0,
        macs_per_step: 0,
        tensor_count: 0,
        op_count: 0,
    };
    Ok(model_format::build(header, &mut g.tensors, &ops)?)
}
