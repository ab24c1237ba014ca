//! The nine steering action spaces of the paper (SPEC §1), in one place.
//!
//! Steering is kept in integer tenths (-10..=10) so masks are exact and nothing drifts.
//! Actions are flat indices `steer_index * THROTTLES + throttle_index`. The trainer and the
//! runtime both call this module, so training and deployment can never disagree about a mask.

/// Throttle values in thousandths (0.0 and 0.2), the same in every configuration.
pub const THROTTLE_MILLI: [u16; 2] = [0, 200];
/// Number of throttle values (T in SPEC §1).
pub const THROTTLES: usize = 2;
/// The largest action count of any configuration (F-1.0 / Dyn-1.0: 21 x 2).
pub const MAX_ACTIONS: usize = 42;
/// The largest steering grid (21 values).
pub const MAX_STEERS: usize = 21;
/// The relative configurations' steering deltas, in tenths.
pub const REL_DELTAS: [i8; 5] = [-2, -1, 0, 1, 2];
/// The speed scalar (speed / 50 km/h, SPEC §2) below which the car is at a standstill:
/// 1 km/h, the threshold of the stall rule (SPEC §6).
pub const STANDSTILL_SPEED: f32 = 1.0 / 50.0;

/// A policy's masking: its configuration and whether it follows the standstill rule
/// (`model_format::obs_features::STANDSTILL_THROTTLE`). The runtime, the trainer's rollouts
/// and calibration, and the Python environments all mask through this.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MaskRules {
    pub config: ActionConfig,
    pub standstill: bool,
}

impl MaskRules {
    /// The valid actions in steering state `s`, given this step's scalars (in
    /// `model_format::ScalarKind` order; the standstill rule reads the speed).
    pub fn mask(self, s: SteerState, scalars: &[f32; 5]) -> Mask {
        let speed = scalars[model_format::ScalarKind::Speed as usize];
        self.config.mask_in(s, self.standstill, speed)
    }
}

impl From<ActionConfig> for MaskRules {
    /// The paper's rules: the configuration's masks alone.
    fn from(config: ActionConfig) -> MaskRules {
        MaskRules {
            config,
            standstill: false,
        }
    }
}

/// Whether the speed scalar says the car is at a standstill (NaN: no).
pub fn at_standstill(speed_scalar: f32) -> bool {
    speed_scalar < STANDSTILL_SPEED
}

/// The most probable valid action: the first index of the largest logit among the valid
/// ones (ties go to the lowest index; only a strictly greater logit replaces the best); 0
/// when none is valid (a mask never is all-false). The runtime decides on its int32 logits
/// and the trainer's float reference on f32 logits with this one rule.
pub fn argmax_valid<T: PartialOrd + Copy>(logits: &[T], valid: &[bool]) -> usize {
    let mut best: Option<(usize, T)> = None;
    for (i, (&l, &ok)) in logits.iter().zip(valid).enumerate() {
        if ok && best.is_none_or(|(_, b)| l > b) {
            best = Some((i, l));
        }
    }
    best.map_or(0, |b| b.0)
}

/// How the valid set of a configuration is computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskKind {
    /// Every action valid (Full and Fixed configurations).
    None,
    /// Steering within two grid steps of the previous steering index (Dyn-*).
    Dynamic,
    /// Actions are deltas; a delta that would leave `[lo, hi]` is masked (Rel-*).
    Relative,
}

/// One of the nine configurations of SPEC §1. The discriminant is its id in the policy file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ActionConfig {
    F05 = 0,
    F10 = 1,
    Fix101 = 2,
    Fix202 = 3,
    Fix21012 = 4,
    Dyn05 = 5,
    Dyn10 = 6,
    Rel05 = 7,
    Rel10 = 8,
}

/// A bool per action; entries past `len` are false.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mask {
    pub valid: [bool; MAX_ACTIONS],
    pub len: u8,
}

impl Mask {
    /// The valid entries of this configuration's actions.
    pub fn as_slice(&self) -> &[bool] {
        &self.valid[..self.len as usize]
    }
    /// Number of valid actions.
    pub fn count(&self) -> usize {
        self.as_slice().iter().filter(|v| **v).count()
    }
    /// This mask with every coasting action (throttle 0) masked: the standstill rule. A
    /// steering choice keeps its throttle-0.2 action, so the mask stays never all-false.
    pub fn without_coasting(mut self) -> Mask {
        for a in (0..self.len as usize).step_by(THROTTLES) {
            self.valid[a] = false;
        }
        self
    }

    /// Packed little-endian bitmask (bit i = action i valid), for logs.
    pub fn bits(&self) -> u64 {
        let mut b = 0u64;
        for (i, v) in self.as_slice().iter().enumerate() {
            if *v {
                b |= 1 << i;
            }
        }
        b
    }
}

/// Steering state the masks depend on: the last chosen steering grid index (Dyn) or the
/// current absolute steering in tenths (Rel). Unused by Full/Fixed configurations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct SteerState {
    /// Current absolute steering in tenths (all configurations track it).
    pub steer_tenths: i8,
}

/// What an action means once decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Decoded {
    /// Absolute steering command after the action, in tenths of full lock.
    pub steer_tenths: i8,
    /// Throttle in thousandths.
    pub throttle_milli: u16,
}

impl Decoded {
    pub fn steer(&self) -> f32 {
        self.steer_tenths as f32 / 10.0
    }
    pub fn throttle(&self) -> f32 {
        self.throttle_milli as f32 / 1000.0
    }
}

impl ActionConfig {
    pub const ALL: [ActionConfig; 9] = [
        ActionConfig::F05,
        ActionConfig::F10,
        ActionConfig::Fix101,
        ActionConfig::Fix202,
        ActionConfig::Fix21012,
        ActionConfig::Dyn05,
        ActionConfig::Dyn10,
        ActionConfig::Rel05,
        ActionConfig::Rel10,
    ];

    /// The CLI label (`rel-0.5`, ...).
    pub fn label(self) -> &'static str {
        match self {
            ActionConfig::F05 => "f-0.5",
            ActionConfig::F10 => "f-1.0",
            ActionConfig::Fix101 => "fix-101",
            ActionConfig::Fix202 => "fix-202",
            ActionConfig::Fix21012 => "fix-21012",
            ActionConfig::Dyn05 => "dyn-0.5",
            ActionConfig::Dyn10 => "dyn-1.0",
            ActionConfig::Rel05 => "rel-0.5",
            ActionConfig::Rel10 => "rel-1.0",
        }
    }

    /// The paper's label (`Rel-0.5`, ...).
    pub fn paper_label(self) -> &'static str {
        match self {
            ActionConfig::F05 => "F-0.5",
            ActionConfig::F10 => "F-1.0",
            ActionConfig::Fix101 => "Fix-101",
            ActionConfig::Fix202 => "Fix-202",
            ActionConfig::Fix21012 => "Fix-21012",
            ActionConfig::Dyn05 => "Dyn-0.5",
            ActionConfig::Dyn10 => "Dyn-1.0",
            ActionConfig::Rel05 => "Rel-0.5",
            ActionConfig::Rel10 => "Rel-1.0",
        }
    }

    /// Parses a CLI label, case-insensitively (`Rel-0.5` and `rel-0.5` both work).
    pub fn from_label(s: &str) -> Option<ActionConfig> {
        Self::ALL
            .into_iter()
            .find(|c| c.label().eq_ignore_ascii_case(s))
    }

    /// The id stored in the policy file.
    pub fn id(self) -> u8 {
        self as u8
    }

    pub fn from_id(id: u8) -> Option<ActionConfig> {
        Self::ALL.get(id as usize).copied()
    }

    pub fn mask_kind(self) -> MaskKind {
        match self {
            ActionConfig::Dyn05 | ActionConfig::Dyn10 => MaskKind::Dynamic,
            ActionConfig::Rel05 | ActionConfig::Rel10 => MaskKind::Relative,
            _ => MaskKind::None,
        }
    }

    /// The steering range `[lo, hi]` in tenths the vehicle may be commanded to.
    pub fn steer_range(self) -> (i8, i8) {
        match self {
            ActionConfig::F10 | ActionConfig::Dyn10 | ActionConfig::Rel10 => (-10, 10),
            ActionConfig::Fix101 => (-1, 1),
            ActionConfig::Fix202 | ActionConfig::Fix21012 => (-2, 2),
            _ => (-5, 5),
        }
    }

    /// Number of steering choices (grid values, or deltas for Rel-*).
    pub fn steer_count(self) -> usize {
        match self {
            ActionConfig::F05 | ActionConfig::Dyn05 => 11,
            ActionConfig::F10 | ActionConfig::Dyn10 => 21,
            ActionConfig::Fix101 | ActionConfig::Fix202 => 3,
            ActionConfig::Fix21012 | ActionConfig::Rel05 | ActionConfig::Rel10 => 5,
        }
    }

    /// The steering value (tenths) of grid index `i`; for Rel-* it is the delta.
    pub fn steer_value(self, i: usize) -> i8 {
        let i = i.min(self.steer_count() - 1) as i8;
        match self {
            ActionConfig::Fix101 => i - 1,
            ActionConfig::Fix202 => (i - 1) * 2,
            ActionConfig::Fix21012 | ActionConfig::Rel05 | ActionConfig::Rel10 => i - 2,
            ActionConfig::F05 | ActionConfig::Dyn05 => i - 5,
            ActionConfig::F10 | ActionConfig::Dyn10 => i - 10,
        }
    }

    /// Total number of actions (steer choices x throttle values).
    pub fn action_count(self) -> usize {
        self.steer_count() * THROTTLES
    }

    /// The state at episode start: steering 0.0.
    pub fn initial_state(self) -> SteerState {
        SteerState { steer_tenths: 0 }
    }

    /// The grid index of an absolute steering value (Dyn/Full/Fixed); clamps to the grid.
    fn grid_index_of(self, steer_tenths: i8) -> usize {
        let mut best = 0;
        for i in 0..self.steer_count() {
            if self.steer_value(i) <= steer_tenths {
                best = i;
            }
        }
        best
    }

    /// The valid actions in state `s`. Never all-false.
    pub fn mask(self, s: SteerState) -> Mask {
        let n_steer = self.steer_count();
        let mut valid = [false; MAX_ACTIONS];
        for si in 0..n_steer {
            let ok = match self.mask_kind() {
                MaskKind::None => true,
                MaskKind::Dynamic => {
                    // SPEC §1: {0,1,2} at the low edge, {S-3,S-2,S-1} at the high edge,
                    // otherwise |i - s_t| <= 2 clipped to the grid.
                    let st = self.grid_index_of(s.steer_tenths);
                    if st == 0 {
                        si <= 2
                    } else if st == n_steer - 1 {
                        si >= n_steer - 3
                    } else {
                        si.abs_diff(st) <= 2
                    }
                }
                MaskKind::Relative => {
                    let (lo, hi) = self.steer_range();
                    let next = s.steer_tenths as i16 + self.steer_value(si) as i16;
                    lo as i16 <= next && next <= hi as i16
                }
            };
            for t in 0..THROTTLES {
                valid[si * THROTTLES + t] = ok;
            }
        }
        Mask {
            valid,
            len: (n_steer * THROTTLES) as u8,
        }
    }

    /// The valid actions in state `s` when the policy may follow the standstill rule
    /// (`model_format::obs_features::STANDSTILL_THROTTLE`): [`ActionConfig::mask`], and at
    /// a standstill (`speed_scalar` below [`STANDSTILL_SPEED`]) only the driving actions.
    /// The trainer and the runtime both call this, as they do `mask`.
    pub fn mask_in(self, s: SteerState, standstill_rule: bool, speed_scalar: f32) -> Mask {
        let m = self.mask(s);
        if standstill_rule && at_standstill(speed_scalar) {
            m.without_coasting()
        } else {
            m
        }
    }

    /// Decodes `action` in state `s` into the absolute command. Out-of-range indices are
    /// clamped to the last action (callers pass argmax results, which are always in range).
    pub fn decode(self, s: SteerState, action: usize) -> Decoded {
        let action = action.min(self.action_count() - 1);
        let si = action / THROTTLES;
        let ti = action % THROTTLES;
        let v = self.steer_value(si);
        let steer_tenths = match self.mask_kind() {
            MaskKind::Relative => {
                let (lo, hi) = self.steer_range();
                // Clip after applying, as the paper says (only reachable for masked deltas).
                (s.steer_tenths as i16 + v as i16).clamp(lo as i16, hi as i16) as i8
            }
            _ => v,
        };
        Decoded {
            steer_tenths,
            throttle_milli: THROTTLE_MILLI[ti],
        }
    }

    /// Applies `action`: returns the decoded command and the next steering state.
    pub fn apply(self, s: SteerState, action: usize) -> (Decoded, SteerState) {
        let d = self.decode(s, action);
        (
            d,
            SteerState {
                steer_tenths: d.steer_tenths,
            },
        )
    }
}
