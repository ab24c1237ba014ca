//! [`Decision`]: what one step chose, and the one-line text form the embedded check diffs.

use crate::actions::{Mask, MAX_ACTIONS};
use core::fmt;

/// The outcome of one `Policy::step`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// The chosen action index (always valid under `mask`).
    pub action: u8,
    /// The absolute steering command, in tenths of full lock.
    pub steer_tenths: i8,
    /// The throttle command, in thousandths.
    pub throttle_milli: u16,
    /// `steer_tenths / 10`.
    pub steer: f32,
    /// `throttle_milli / 1000`.
    pub throttle: f32,
    /// The valid actions this step (from the steering state before the step).
    pub mask: Mask,
    /// The raw int32 logits; entries past `logits_len` are 0.
    pub logits: [i32; MAX_ACTIONS],
    pub logits_len: u8,
    /// The raw int32 value estimate; the real value is `value * value_scale`.
    pub value: i32,
    pub value_scale: f32,
}

impl Decision {
    /// The logits of this configuration's actions.
    pub fn logits(&self) -> &[i32] {
        &self.logits[..(self.logits_len as usize).min(MAX_ACTIONS)]
    }
    /// The value estimate as a real number.
    pub fn value_f32(&self) -> f32 {
        self.value as f32 * self.value_scale
    }
}

/// One line, integers only (so host and device print the same text):
/// `action=A steer=S throttle=T value=V mask=0xM logits=l0,l1,...`.
impl fmt::Display for Decision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "action={} steer={} throttle={} value={} mask={:#x} logits=",
            self.action,
            self.steer_tenths,
            self.throttle_milli,
            self.value,
            self.mask.bits()
        )?;
        for (i, l) in self.logits().iter().enumerate() {
            if i > 0 {
                f.write_str(",")?;
            }
            write!(f, "{l}")?;
        }
        Ok(())
    }
}
