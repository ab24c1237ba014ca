//! Random-weight policy files for the runtime's tests, benches and the embedded fixture: a
//! std crate beside the no_std runtime, which takes it as a dev-dependency only, so nothing
//! of it can reach the device.
//!
//! [`tiny`] uses every op kind once on small tensors; [`paper_like`] has the shape and cost of
//! the paper's network (SPEC §3: MobileNetV3-style encoder to 80x4x4, Dense 512, two Conv1d
//! over the 4-latent history, pooling, scalar MLP, fusion, heads), about 3.9 M MACs: a
//! 4-block stand-in for the runtime's own benches and kernel tests, not what ships (the
//! embedded check and `reins bench` run the exporter's real 7-block paper file,
//! `fixtures/embedded/paper-rel-0.5.rpol`). Weights, biases and multipliers come from a
//! fixed-seed generator and are scaled so activations stay spread over the int8 range
//! rather than saturating, so the timing and the bits exercise realistic values.
#![forbid(unsafe_code)]

use model_format::{ActionSpaceSpec, DType, Header, IoSpec, ObservationSpec, Provenance};
use runtime::actions::{ActionConfig, THROTTLE_MILLI};

mod builder;
pub use builder::{relu, relu_of, Graph, Rng};

/// The io tensors every graph starts with: frame, history, scalars, latent, logits, value.
struct Io {
    frame: u16,
    latent: u16,
    history: u16,
    scalars: u16,
    logits: u16,
    value: u16,
}

fn io(g: &mut Graph, actions: u16, latent: u16) -> Io {
    let frame = g.tensor(&[64, 64, 3], DType::I8, 1.0 / 255.0, -128);
    let lz = g.rng.range(-10, 10) as i32;
    // int16 graphs: symmetric int16 latent, history and scalars, 256 times finer.
    let (d, w) = (
        g.act_dtype,
        if g.act_dtype == DType::I16 {
            256.0
        } else {
            1.0
        },
    );
    let (lz, sz) = if d == DType::I16 { (0, 0) } else { (lz, 3) };
    let latent_t = g.tensor(&[latent], d, 0.05 / w, lz);
    let history = g.tensor(&[4, latent], d, 0.05 / w, lz);
    // Scalars in [-1, 1] map to ±100 codes (int8) around zero point 3 (a non-zero zero
    // point, so a test catches a runtime that forgets it).
    let scalars = g.tensor(&[5], d, 0.01 / w, sz);
    let logits = g.tensor(&[actions], DType::I32, 1.0 / 4096.0, 0);
    let value = g.tensor(&[1], DType::I32, 1.0 / 4096.0, 0);
    Io {
        frame,
        latent: latent_t,
        history,
        scalars,
        logits,
        value,
    }
}

fn header<'h>(
    config_id: u8,
    steer_count: u8,
    io: &Io,
    encoder_ops: u16,
    note: &'h str,
) -> Header<'h> {
    let label = ActionConfig::from_id(config_id).map_or("unknown", ActionConfig::label);
    Header {
        provenance: Provenance {
            label,
            steps: 0,
            seed: 0,
            source_revision: "testgraph",
            note,
        },
        observation: ObservationSpec {
            frame_height: 64,
            frame_width: 64,
            frame_channels: 3,
            stack: 4,
            scalar_count: 5,
            // Not the identity, so a test catches a runtime that ignores the order.
            scalar_order: [2, 0, 1, 4, 3],
            features: model_format::obs_features::OBSERVATION,
        },
        action_space: ActionSpaceSpec {
            config: config_id,
            actions: steer_count as u16 * 2,
            steer_count,
            throttle_milli: THROTTLE_MILLI,
        },
        io: IoSpec {
            frame: io.frame,
            latent: io.latent,
            history: io.history,
            scalars: io.scalars,
            logits: io.logits,
            value: io.value,
            encoder_ops,
        },
        arena_bytes: 0,
        macs_per_step: 0,
        tensor_count: 0,
        op_count: 0,
    }
}

/// A small graph using every op kind: Conv2d 3x3 s2, depthwise, pointwise, Add, Lut, FC to
/// the latent, Conv1d (with padding) on the history, AvgPool, FC, Concat, FC to the int32
/// logits and value.
pub fn tiny(config: ActionConfig, seed: u64) -> Vec<u8> {
    tiny_custom(config.id(), config.steer_count() as u8, seed)
}

/// [`tiny`] with any action-space id and steering count (for the runtime's refusals).
pub fn tiny_custom(config_id: u8, steer_count: u8, seed: u64) -> Vec<u8> {
    tiny_with(config_id, steer_count, seed, DType::I8)
}

/// [`tiny`] with int16 activations (int8 weights: the 16x8 scheme).
pub fn tiny_i16(config: ActionConfig, seed: u64) -> Vec<u8> {
    tiny_with(config.id(), config.steer_count() as u8, seed, DType::I16)
}

fn tiny_with(config_id: u8, steer_count: u8, seed: u64, act: DType) -> Vec<u8> {
    let mut g = Graph::with_activations(seed, act);
    let io = io(&mut g, steer_count as u16 * 2, 16);
    let t1 = g.conv(io.frame, 8, 3, 2, false, true); // 32x32x8
    let t2 = g.conv(t1, 8, 3, 2, true, true); // 16x16x8 depthwise
    let t3 = g.conv(t2, 8, 1, 1, false, false); // pointwise
    let t4 = g.add(t2, t3, false);
    let t5 = g.lut(t4);
    g.fc_into(t5, io.latent, true);
    let enc = g.op_count();
    let t6 = g.conv1d(io.history, 12, 3, 1); // [4, 12]
    let t7 = g.avg_pool(t6);
    let t8 = g.fc(io.scalars, 8, true);
    let t9 = g.concat(&[t7, t8]);
    let t10 = g.fc(t9, 16, true);
    g.fc_into(t10, io.logits, false);
    g.fc_into(t10, io.value, false);
    let h = header(config_id, steer_count, &io, enc, "testgraph::tiny");
    g.finish(h)
}

/// A stand-in with the paper network's shape and cost (see the module docs).
pub fn paper_like(config: ActionConfig, seed: u64) -> Vec<u8> {
    paper_like_with(config, seed, DType::I8)
}

/// [`paper_like`] with int16 activations.
pub fn paper_like_i16(config: ActionConfig, seed: u64) -> Vec<u8> {
    paper_like_with(config, seed, DType::I16)
}

fn paper_like_with(config: ActionConfig, seed: u64, act: DType) -> Vec<u8> {
    let mut g = Graph::with_activations(seed, act);
    let io = io(&mut g, config.action_count() as u16, 512);
    let stem = g.conv(io.frame, 16, 3, 2, false, true); // 32x32x16
                                                        // Block 1: depthwise s2 + project (MobileNetV3's first block has no expansion).
    let d = g.conv(stem, 0, 3, 2, true, true); // 16x16x16
    let b1 = g.conv(d, 24, 1, 1, false, false); // 16x16x24
                                                // Block 2: expand 72, depthwise s2, project 40.
    let e = g.conv(b1, 72, 1, 1, false, true);
    let d = g.conv(e, 0, 3, 2, true, true); // 8x8x72
    let b2 = g.conv(d, 40, 1, 1, false, false); // 8x8x40
                                                // Block 3: expand 120, depthwise, project 40, residual, hard-swish.
    let e = g.conv(b2, 120, 1, 1, false, true);
    let d = g.conv(e, 0, 3, 1, true, true);
    let p = g.conv(d, 40, 1, 1, false, false);
    let b3 = g.add(b2, p, false);
    let b3 = g.lut(b3);
    // Block 4: expand 200, depthwise s2, project 80.
    let e = g.conv(b3, 200, 1, 1, false, true);
    let d = g.conv(e, 0, 3, 2, true, true); // 4x4x200
    let b4 = g.conv(d, 80, 1, 1, false, false); // 4x4x80 = 1280
    g.fc_into(b4, io.latent, true); // Dense 512 + ReLU
    let enc = g.op_count();
    // Temporal head: two Conv1d (k = 2) over the 4 latents, adaptive average pool -> 128.
    let c1 = g.conv1d(io.history, 128, 2, 0); // [3, 128]
    let c2 = g.conv1d(c1, 128, 2, 0); // [2, 128]
    let pooled = g.avg_pool(c2);
    // Scalars: per-scalar MLPs (as one block layer) to 5 x 32 = 160, fused to 32.
    let s1 = g.fc(io.scalars, 80, true);
    let s2 = g.fc(s1, 160, true);
    let s3 = g.fc(s2, 32, true);
    let feat = g.concat(&[pooled, s3]); // 160
    let shared = g.fc(feat, 160, true);
    let p1 = g.fc(shared, 64, true);
    let p2 = g.fc(p1, 64, true);
    g.fc_into(p2, io.logits, false);
    let v1 = g.fc(shared, 64, true);
    let v2 = g.fc(v1, 64, true);
    g.fc_into(v2, io.value, false);
    let h = header(
        config.id(),
        config.steer_count() as u8,
        &io,
        enc,
        "testgraph::paper_like",
    );
    g.finish(h)
}
