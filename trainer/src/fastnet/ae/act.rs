//! The autoencoder's activations and their derivatives, as burn defines them
//! (`burn::tensor::activation`): ReLU, hard-swish `x * clamp(x / 6 + 1 / 2, 0, 1)`
//! (MobileNetV3's, SPEC §3), and the decoder's final sigmoid. Each is a type, so the
//! element loops of `pass.rs` are compiled once per activation, branch-free and vectorised.

/// One activation: `fwd(y)`, and the gradient at the pre-activation `y` given the output's
/// gradient `g`; `out` is the activation's output (the sigmoid's derivative is taken from
/// it, as burn's is).
pub trait Activation {
    fn fwd(y: f32) -> f32;
    fn bwd(y: f32, out: f32, g: f32) -> f32;
}

pub struct Linear;
pub struct Relu;
pub struct HSwish;
pub struct Sigmoid;

/// burn's `hard_sigmoid(x, 1 / 6, 1 / 2)`, the gate of hard-swish.
#[inline(always)]
fn hard_sigmoid(x: f32) -> f32 {
    (x * (1.0 / 6.0) + 0.5).clamp(0.0, 1.0)
}

impl Activation for Linear {
    #[inline(always)]
    fn fwd(y: f32) -> f32 {
        y
    }
    #[inline(always)]
    fn bwd(_y: f32, _out: f32, g: f32) -> f32 {
        g
    }
}

impl Activation for Relu {
    #[inline(always)]
    fn fwd(y: f32) -> f32 {
        y.max(0.0)
    }
    #[inline(always)]
    fn bwd(y: f32, _out: f32, g: f32) -> f32 {
        if y > 0.0 {
            g
        } else {
            0.0
        }
    }
}

impl Activation for HSwish {
    #[inline(always)]
    fn fwd(y: f32) -> f32 {
        y * hard_sigmoid(y)
    }
    #[inline(always)]
    fn bwd(y: f32, _out: f32, g: f32) -> f32 {
        // d/dy [y * hs(y)] = hs(y) + y * hs'(y); hs' is 1/6 inside the ramp.
        let ramp = if y > -3.0 && y < 3.0 { 1.0 / 6.0 } else { 0.0 };
        g * (hard_sigmoid(y) + y * ramp)
    }
}

impl Activation for Sigmoid {
    #[inline(always)]
    fn fwd(y: f32) -> f32 {
        1.0 / (1.0 + (-y).exp())
    }
    #[inline(always)]
    fn bwd(_y: f32, out: f32, g: f32) -> f32 {
        g * (out * (1.0 - out))
    }
}

/// Calls `$f::<A>($args)` with `A` the activation type of `$act` (a `layout::Act`).
macro_rules! by_act {
    ($act:expr, $f:ident($($arg:expr),* $(,)?)) => {{
        use $crate::fastnet::ae::{act, layout::Act};
        match $act {
            Act::Linear => $f::<act::Linear>($($arg),*),
            Act::Relu => $f::<act::Relu>($($arg),*),
            Act::HSwish => $f::<act::HSwish>($($arg),*),
            Act::Sigmoid => $f::<act::Sigmoid>($($arg),*),
        }
    }};
}
pub(crate) use by_act;

#[cfg(test)]
mod tests {
    use super::*;

    fn check<A: Activation>(name: &str) {
        for y in [-4.0f32, -2.5, -0.7, 0.3, 1.9, 3.5] {
            let h = 1e-3;
            let fd = (A::fwd(y + h) - A::fwd(y - h)) / (2.0 * h);
            let d = A::bwd(y, A::fwd(y), 1.0);
            assert!((fd - d).abs() < 1e-3, "{name} at {y}: {d} vs {fd}");
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        check::<Linear>("linear");
        check::<Relu>("relu");
        check::<HSwish>("hard-swish");
        check::<Sigmoid>("sigmoid");
        assert_eq!(HSwish::fwd(3.0), 3.0);
        assert_eq!(HSwish::fwd(-3.0), 0.0);
        assert_eq!(Relu::fwd(-1.0), 0.0);
    }
}
