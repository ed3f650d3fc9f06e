//! The floating-point type the model is generic over (f32 for training, f64 for gradient
//! checks).

use ndarray::{LinalgScalar, ScalarOperand};
use num_traits::{Float, FromPrimitive, ToPrimitive};
use std::fmt::Debug;
use std::iter::Sum;
use std::ops::{AddAssign, MulAssign, SubAssign};

/// A float the model can run in.
pub trait Real:
    Float
    + LinalgScalar
    + ScalarOperand
    + FromPrimitive
    + ToPrimitive
    + AddAssign
    + SubAssign
    + MulAssign
    + std::ops::DivAssign
    + Sum
    + Debug
    + Default
    + Send
    + Sync
    + 'static
{
    /// The error function.
    fn erf(self) -> Self;
    /// Conversion from f64 (rounding).
    fn of(x: f64) -> Self;
    /// Conversion to f64.
    fn f64(self) -> f64;
    /// Name of the type in checkpoints.
    const NAME: &'static str;
}

/// `erf` for training in f32: Abramowitz & Stegun 7.1.26,
/// `erf(x) = 1 − (a₁t + a₂t² + a₃t³ + a₄t⁴ + a₅t⁵)·e^{−x²}`, `t = 1/(1 + p|x|)`, odd in x, with
/// absolute error below 1.5e-7 for the formula, below 1e-6 evaluated in f32 (what GELU needs:
/// Φ = ½(1 + erf) to 5e-7 absolute). One `exp`, no branches on the
/// magnitude: the portable `erff` takes a slow path for |x| > 1.25, where a trained S-MLP
/// spends most of its time. f64 (gradient checks) keeps the exact `libm::erf`.
#[inline]
pub fn erf_f32(x: f32) -> f32 {
    const P: f32 = 0.327_591_1;
    const A: [f32; 5] = [
        0.254_829_6,
        -0.284_496_74,
        1.421_413_7,
        -1.453_152_1,
        1.061_405_4,
    ];
    let ax = x.abs();
    let t = 1.0 / (1.0 + P * ax);
    let poly = t * (A[0] + t * (A[1] + t * (A[2] + t * (A[3] + t * A[4]))));
    let y = 1.0 - poly * (-ax * ax).exp();
    y.copysign(x)
}

impl Real for f32 {
    fn erf(self) -> Self {
        erf_f32(self)
    }
    fn of(x: f64) -> Self {
        x as f32
    }
    fn f64(self) -> f64 {
        self as f64
    }
    const NAME: &'static str = "f32";
}

impl Real for f64 {
    fn erf(self) -> Self {
        libm::erf(self)
    }
    fn of(x: f64) -> Self {
        x
    }
    fn f64(self) -> f64 {
        self
    }
    const NAME: &'static str = "f64";
}

#[cfg(test)]
mod tests {
    #[test]
    fn fast_f32_erf_is_within_its_bound() {
        let mut worst = 0.0f64;
        for i in -80_000..=80_000 {
            let x = i as f64 * 1e-4;
            let e = (super::erf_f32(x as f32) as f64 - libm::erf(x)).abs();
            worst = worst.max(e);
        }
        assert!(worst < 1e-6, "max error {worst}");
        assert!(super::erf_f32(0.0).abs() < 1e-6);
        assert_eq!(super::erf_f32(-20.0), -1.0);
    }
}
