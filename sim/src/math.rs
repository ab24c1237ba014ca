//! The transcendental functions of the simulator, from the `libm` crate (musl's
//! implementations in Rust). `f64::sin_cos`, `atan2` and friends call the platform's C
//! library, whose last bits differ between glibc, musl, macOS and MSVC; everything that
//! reaches the car's state, the reward or a BEV frame goes through here instead, so a seeded
//! episode gives the same bits on every platform (and so do the golden files whose calibration
//! runs the simulator). `sqrt` stays the standard one: IEEE 754 rounds it exactly everywhere.
//! `sim/clippy.toml` disallows the platform versions in this crate.
//!
//! What this does not cover: the OpenDRIVE import (the `xodr` crate) evaluates arcs and
//! spirals with the platform's functions when it bakes a map's polylines, so a map's baked
//! geometry may differ in the last bits on another C library.

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

#[inline]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}

#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}

#[inline]
pub fn tan(x: f64) -> f64 {
    libm::tan(x)
}

#[inline]
pub fn atan(x: f64) -> f64 {
    libm::atan(x)
}

/// `atan2(y, x)`: the angle of the vector `(x, y)`.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

#[cfg(test)]
#[allow(clippy::disallowed_methods)] // the platform functions are what these are checked against
mod tests {
    use super::*;

    /// The few values whose bits are known exactly, and agreement with the platform's within
    /// an ulp or two elsewhere (a wrong binding, e.g. atan2's arguments swapped, fails this).
    #[test]
    fn matches_the_platform_within_two_ulps() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert_eq!(atan2(0.0, 1.0), 0.0);
        assert_eq!(atan2(1.0, 0.0), std::f64::consts::FRAC_PI_2);
        let close = |a: f64, b: f64| (a - b).abs() <= 2.0 * f64::EPSILON * a.abs().max(1e-300);
        let mut x = -7.0;
        while x < 7.0 {
            let (s, c) = sin_cos(x);
            assert!(close(s, x.sin()) && close(c, x.cos()), "sin_cos({x})");
            assert!(
                close(sin(x), x.sin()) && close(cos(x), x.cos()),
                "sin/cos({x})"
            );
            assert!(close(atan(x), x.atan()), "atan({x})");
            assert!(close(atan2(x, 1.5), x.atan2(1.5)), "atan2({x}, 1.5)");
            assert!(
                close(atan2(-1.5, x), (-1.5f64).atan2(x)),
                "atan2(-1.5, {x})"
            );
            if x.abs() < 1.5 {
                assert!(close(tan(x), x.tan()), "tan({x})");
            }
            x += 0.0137;
        }
    }
}
