//! GELU with the exact error function: `y = x Φ(x)`, `Φ(x) = ½(1 + erf(x/√2))`,
//! `dy/dx = Φ(x) + x φ(x)`, `φ(x) = e^{−x²/2}/√(2π)`.

use crate::real::Real;
use ndarray::{Array2, ArrayView2};

/// Forward.
pub fn gelu_forward<T: Real>(x: ArrayView2<T>) -> Array2<T> {
    let half = T::of(0.5);
    let r2 = T::of(std::f64::consts::FRAC_1_SQRT_2);
    x.mapv(|v| v * half * (T::one() + (v * r2).erf()))
}

/// Backward: `dx = dy ⊙ (Φ(x) + x φ(x))`.
pub fn gelu_backward<T: Real>(x: ArrayView2<T>, dy: ArrayView2<T>) -> Array2<T> {
    let half = T::of(0.5);
    let r2 = T::of(std::f64::consts::FRAC_1_SQRT_2);
    let inv_sqrt_2pi = T::of(1.0 / (2.0 * std::f64::consts::PI).sqrt());
    let mut dx = dy.to_owned();
    ndarray::Zip::from(&mut dx).and(&x).for_each(|d, &v| {
        let cdf = half * (T::one() + (v * r2).erf());
        let pdf = (-(v * v) * half).fast_exp() * inv_sqrt_2pi;
        *d *= cdf + v * pdf;
    });
    dx
}
