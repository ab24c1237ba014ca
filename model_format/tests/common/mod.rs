//! Helpers shared by the format's integration tests: a tensor record and the header of a
//! minimal Rel-0.5 graph (frame, latent, history, scalars, logits, value = tensors 0..6).
#![allow(dead_code)]

use model_format::*;

/// A tensor record of `dims` (offset 0: `build` plans it).
pub fn t(dims: &[u16], dtype: DType, zp: i32, scale: f32) -> Tensor {
    let mut shape = [0; 3];
    shape[..dims.len()].copy_from_slice(dims);
    Tensor {
        shape,
        rank: dims.len() as u8,
        dtype,
        scale,
        zero_point: zp,
        offset: 0,
    }
}

/// The header of the minimal graphs: Rel-0.5, io tensors 0..6, one encoder op.
pub fn header() -> Header<'static> {
    Header {
        provenance: Provenance {
            label: "rel-0.5",
            steps: 0,
            seed: 1,
            source_revision: "test",
            note: "",
        },
        observation: ObservationSpec {
            frame_height: 64,
            frame_width: 64,
            frame_channels: 3,
            stack: 4,
            scalar_count: 5,
            scalar_order: [0, 1, 2, 3, 4],
            features: obs_features::OBSERVATION,
        },
        action_space: ActionSpaceSpec {
            config: 7,
            actions: 10,
            steer_count: 5,
            throttle_milli: [0, 200],
        },
        io: IoSpec {
            frame: 0,
            latent: 1,
            history: 2,
            scalars: 3,
            logits: 4,
            value: 5,
            encoder_ops: 1,
        },
        arena_bytes: 0,
        macs_per_step: 0,
        tensor_count: 0,
        op_count: 0,
    }
}
