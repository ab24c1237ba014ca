//! The channels of a reins log: topic names, message structs (JSON) and their JSON schemas.
//!
//! Every per-step message carries `episode` and `index` (the step within the episode), so a
//! reader can regroup a step's frame, scalars and decision and knows where episodes begin.
//! Floats that replay feeds back or compares are stored twice: as a number (for Foxglove's
//! plots) and as their IEEE-754 bit pattern (`*_bits`), because replay must be bit-exact and
//! JSON has no NaN or infinity.

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// Topic of the BEV frame (`foxglove.RawImage`).
pub const TOPIC_FRAME: &str = "/bev";
/// Topic of the five observation scalars.
pub const TOPIC_SCALARS: &str = "/scalars";
/// Topic of the runtime's decision.
pub const TOPIC_DECISION: &str = "/decision";
/// Topic of the reward terms and the termination.
pub const TOPIC_REWARD: &str = "/reward";
/// Topic of the vehicle pose and speed after the step.
pub const TOPIC_POSE: &str = "/pose";
/// Topic of episode starts and ends.
pub const TOPIC_EPISODE: &str = "/episode";

/// MCAP metadata record name of the run description (written first).
pub const META_RUN: &str = "reins.run";
/// MCAP metadata record name of the latency summary (written last, by `finish`).
pub const META_SUMMARY: &str = "reins.summary";
/// Attachment name of the policy file the run used, so a log replays on its own.
pub const ATTACHMENT_POLICY: &str = "policy.rpol";
/// Value of `format` in [`META_RUN`]; bumped when a channel changes incompatibly.
pub const LOG_FORMAT: &str = "reins-log/1";

/// Reads a plot-only float that JSON may hold as `null` (serde_json writes NaN and the
/// infinities as `null`); the exact value, where replay needs it, is in a `*_bits` field.
fn nullable_f32<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

/// Side of the BEV frame in pixels.
pub const FRAME_SIDE: u32 = 64;

/// A `foxglove.RawImage` timestamp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    /// From nanoseconds of simulated time.
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// The BEV frame in `foxglove.RawImage`'s fields, plus reins' `episode`/`index`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameMsg {
    pub timestamp: Time,
    pub frame_id: String,
    pub width: u32,
    pub height: u32,
    pub encoding: String,
    /// Bytes per row (`foxglove.RawImage`'s name; not a step index).
    pub step: u32,
    /// The RGB8 pixels, row-major, base64 (Foxglove's JSON encoding of `bytes`).
    pub data: String,
    pub episode: u32,
    pub index: u32,
}

/// The five scalars fed to the runtime (SPEC §2 order).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScalarsMsg {
    pub episode: u32,
    pub index: u32,
    #[serde(deserialize_with = "nullable_f32")]
    pub throttle: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub speed: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub steer: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub lane_offset: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub heading: f32,
    /// `f32::to_bits` of the five, in the same order: what replay feeds.
    pub bits: [u32; 5],
}

impl ScalarsMsg {
    pub fn new(episode: u32, index: u32, s: &[f32; 5]) -> ScalarsMsg {
        ScalarsMsg {
            episode,
            index,
            throttle: s[0],
            speed: s[1],
            steer: s[2],
            lane_offset: s[3],
            heading: s[4],
            bits: s.map(f32::to_bits),
        }
    }
    /// The exact scalars (from the bits, not the rounded-through-JSON numbers).
    pub fn values(&self) -> [f32; 5] {
        self.bits.map(f32::from_bits)
    }
}

/// One `runtime::Decision`, every field replay compares, plus the compute time.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DecisionMsg {
    pub episode: u32,
    pub index: u32,
    pub action: u8,
    pub steer_tenths: i8,
    pub throttle_milli: u16,
    #[serde(deserialize_with = "nullable_f32")]
    pub steer: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub throttle: f32,
    pub steer_bits: u32,
    pub throttle_bits: u32,
    /// Bit i set = action i valid.
    pub mask: u64,
    pub logits: Vec<i32>,
    pub value: i32,
    pub value_scale_bits: u32,
    /// `value * value_scale`, for plots only.
    #[serde(deserialize_with = "nullable_f32")]
    pub value_real: f32,
    /// Wall-clock time of `Policy::step` (ns). Not compared.
    pub compute_ns: u64,
}

impl DecisionMsg {
    pub fn new(episode: u32, index: u32, d: &runtime::Decision, compute_ns: u64) -> DecisionMsg {
        DecisionMsg {
            episode,
            index,
            action: d.action,
            steer_tenths: d.steer_tenths,
            throttle_milli: d.throttle_milli,
            steer: d.steer,
            throttle: d.throttle,
            steer_bits: d.steer.to_bits(),
            throttle_bits: d.throttle.to_bits(),
            mask: d.mask.bits(),
            logits: d.logits().to_vec(),
            value: d.value,
            value_scale_bits: d.value_scale.to_bits(),
            value_real: d.value_f32(),
            compute_ns,
        }
    }

    /// The first field (in a fixed order) whose value differs from `other`, as
    /// `(field, this value, other value)`. `compute_ns` and the plot-only numbers
    /// (`steer`, `throttle`, `value_real`, whose bits are compared) are not compared.
    pub fn first_difference(&self, other: &DecisionMsg) -> Option<(&'static str, String, String)> {
        macro_rules! cmp {
            ($($f:ident),*) => {$(
                if self.$f != other.$f {
                    return Some((
                        stringify!($f),
                        format!("{:?}", self.$f),
                        format!("{:?}", other.$f),
                    ));
                }
            )*};
        }
        cmp!(
            action,
            steer_tenths,
            throttle_milli,
            steer_bits,
            throttle_bits,
            mask,
            logits,
            value,
            value_scale_bits
        );
        None
    }
}

/// The reward terms of the step and, on the episode's last step, why it ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardMsg {
    pub episode: u32,
    pub index: u32,
    #[serde(deserialize_with = "nullable_f32")]
    pub lane: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub heading: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub speed: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub lane_invasion: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub goal_progress: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub goal_bonus: f32,
    /// A terminal reward that replaced the sum, if any.
    pub overridden: Option<f32>,
    #[serde(deserialize_with = "nullable_f32")]
    pub total: f32,
    /// `sim::Termination::name`, or `max_steps` / `interrupted` when the loop cut it.
    pub termination: Option<String>,
}

/// Where the vehicle is after the step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseMsg {
    pub episode: u32,
    pub index: u32,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    #[serde(deserialize_with = "nullable_f32")]
    pub speed_kmh: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub lane_offset_m: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub heading_err_rad: f32,
    #[serde(deserialize_with = "nullable_f32")]
    pub distance_to_goal_m: f32,
}

/// An episode starts (`steps`, `termination`, `return` absent) or ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMsg {
    pub episode: u32,
    /// `start` or `end`.
    pub event: String,
    pub route: String,
    pub seed: u64,
    pub steps: Option<u32>,
    pub termination: Option<String>,
    #[serde(rename = "return")]
    pub episode_return: Option<f32>,
}

/// Schema name, schema encoding and JSON schema for each topic, in the order channels are made.
pub fn channels() -> Vec<(&'static str, &'static str, Value)> {
    let int = || json!({"type": "integer"});
    let num = || json!({"type": "number"});
    let ep = |props: Value| -> Value {
        let mut p = props;
        p["episode"] = json!({"type": "integer", "description": "episode number, from 0"});
        p["index"] = json!({"type": "integer", "description": "step within the episode, from 0"});
        p
    };
    let obj =
        |title: &str, props: Value| json!({"title": title, "type": "object", "properties": props});
    vec![
        (TOPIC_FRAME, "foxglove.RawImage", raw_image_schema()),
        (
            TOPIC_SCALARS,
            "reins.Scalars",
            obj(
                "reins.Scalars",
                ep(json!({
                    "throttle": num(), "speed": num(), "steer": num(),
                    "lane_offset": num(), "heading": num(),
                    "bits": {"type": "array", "items": int(), "description": "f32 bit patterns"}
                })),
            ),
        ),
        (
            TOPIC_DECISION,
            "reins.Decision",
            obj(
                "reins.Decision",
                ep(json!({
                    "action": int(), "steer_tenths": int(), "throttle_milli": int(),
                    "steer": num(), "throttle": num(), "steer_bits": int(), "throttle_bits": int(),
                    "mask": {"type": "integer", "description": "bit i set = action i valid"},
                    "logits": {"type": "array", "items": int()},
                    "value": int(), "value_scale_bits": int(), "value_real": num(),
                    "compute_ns": {"type": "integer", "description": "Policy::step wall time"}
                })),
            ),
        ),
        (
            TOPIC_REWARD,
            "reins.Reward",
            obj(
                "reins.Reward",
                ep(json!({
                    "lane": num(), "heading": num(), "speed": num(), "lane_invasion": num(),
                    "goal_progress": num(), "goal_bonus": num(),
                    "overridden": {"type": ["number", "null"]}, "total": num(),
                    "termination": {"type": ["string", "null"]}
                })),
            ),
        ),
        (
            TOPIC_POSE,
            "reins.Pose",
            obj(
                "reins.Pose",
                ep(json!({
                    "x": num(), "y": num(), "yaw": num(), "speed_kmh": num(),
                    "lane_offset_m": num(), "heading_err_rad": num(), "distance_to_goal_m": num()
                })),
            ),
        ),
        (
            TOPIC_EPISODE,
            "reins.Episode",
            obj(
                "reins.Episode",
                json!({
                    "episode": int(), "event": {"type": "string", "enum": ["start", "end"]},
                    "route": {"type": "string"}, "seed": int(),
                    "steps": {"type": ["integer", "null"]},
                    "termination": {"type": ["string", "null"]},
                    "return": {"type": ["number", "null"]}
                }),
            ),
        ),
    ]
}

/// Foxglove's published JSON schema of `foxglove.RawImage`, plus reins' two extra fields.
fn raw_image_schema() -> Value {
    json!({
        "title": "foxglove.RawImage",
        "description": "A raw image",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object", "title": "time",
                "properties": {
                    "sec": {"type": "integer", "minimum": 0},
                    "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}
                },
                "description": "Timestamp of image"
            },
            "frame_id": {"type": "string", "description": "Frame of reference for the image."},
            "width": {"type": "integer", "minimum": 0, "description": "Image width"},
            "height": {"type": "integer", "minimum": 0, "description": "Image height"},
            "encoding": {"type": "string", "description": "Encoding of the raw image data"},
            "step": {"type": "integer", "minimum": 0, "description": "Byte length of a single row"},
            "data": {"type": "string", "contentEncoding": "base64", "description": "Raw image data"},
            "episode": {"type": "integer", "description": "reins episode number, from 0"},
            "index": {"type": "integer", "description": "reins step within the episode"}
        }
    })
}
