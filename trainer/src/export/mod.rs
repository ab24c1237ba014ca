//! Float network -> calibrated, quantized, validated policy file.
//!
//! [`export_policy`] runs the float reference ([`float_net::FloatNet`]) over calibration
//! episodes to find every tensor's range, lowers it to int8 ops ([`graph::lower`]), and writes
//! the file through `model_format::build` (which plans the arena and validates the result).

pub mod float_net;
pub mod from_run;
pub mod graph;
pub mod quant;
pub mod ranges;

use std::collections::BTreeMap;

use model_format::{ActionSpaceSpec, FormatError, Header, IoSpec, ObservationSpec, Provenance};
use runtime::actions::ActionConfig;

use float_net::FloatNet;
use graph::{lower, Ranges};
use ranges::RangeMethod;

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
    #[error("the quantized graph was refused by the policy file format: {0}")]
    Format(#[from] FormatError),
}

/// Runs `f` over every step of `episodes` with the frame stack of SPEC §2 (the first frame
/// repeated at episode start, oldest first), handing it the stacked latents and scalars.
pub fn for_each_step(
    net: &FloatNet,
    episodes: &[CalibEpisode],
    mut f: impl FnMut(&[Vec<f32>], &[f32; 5], &mut dyn FnMut(&str, &mut [f32])),
    probe: &mut dyn FnMut(&str, &mut [f32]),
) {
    let stack = net.arch.stack as usize;
    for ep in episodes {
        let mut hist: Vec<Vec<f32>> = Vec::with_capacity(stack);
        for (frame, scalars) in &ep.steps {
            let z = net.encode_probed(&frame[..], probe);
            crate::calib::push_latent(&mut hist, z, stack);
            f(&hist, scalars, probe);
        }
    }
}

/// Min/max of every probed tensor over the calibration episodes.
pub fn calibrate(net: &FloatNet, episodes: &[CalibEpisode]) -> Ranges {
    let mut ranges: Ranges = BTreeMap::new();
    let mut probe = |name: &str, v: &mut [f32]| {
        let e = ranges
            .entry(name.to_string())
            .or_insert((f32::INFINITY, f32::NEG_INFINITY));
        for x in v.iter() {
            e.0 = e.0.min(*x);
            e.1 = e.1.max(*x);
        }
    };
    run_head(net, episodes, &mut probe);
    ranges
}

fn run_head(net: &FloatNet, episodes: &[CalibEpisode], probe: &mut dyn FnMut(&str, &mut [f32])) {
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
    let mut probe = |name: &str, v: &mut [f32]| {
        if let Some(h) = hists.get_mut(name) {
            h.add(v);
        }
    };
    run_head(net, episodes, &mut probe);
    hists.into_iter().map(|(k, h)| (k, h.mse_range())).collect()
}

/// Calibrates, quantizes and writes the policy file for `config`.
pub fn export_policy(
    net: &FloatNet,
    config: ActionConfig,
    episodes: &[CalibEpisode],
    provenance: &ProvenanceInfo,
) -> Result<Vec<u8>, ExportError> {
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
    let ranges = calibrate_with(net, episodes, RangeMethod::default());
    let (mut g, io) = lower(net, ranges);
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
