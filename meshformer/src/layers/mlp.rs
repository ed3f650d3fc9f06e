//! Two-layer perceptron `fc2(GELU(fc1(x)))`.

use super::gelu::{gelu_backward, gelu_forward};
use super::linear::Linear;
use crate::params::Layout;
use crate::real::Real;
use ndarray::{Array2, ArrayView2};

/// An MLP din → hidden → dout with GELU.
#[derive(Debug, Clone)]
pub struct Mlp {
    /// First layer.
    pub fc1: Linear,
    /// Second layer.
    pub fc2: Linear,
}

/// Cached activations.
#[derive(Debug, Clone)]
pub struct MlpCache<T> {
    x: Array2<T>,
    h: Array2<T>,
    a: Array2<T>,
}

impl Mlp {
    /// Registers `name.fc1` and `name.fc2`.
    pub fn new(layout: &mut Layout, name: &str, din: usize, hidden: usize, dout: usize) -> Self {
        Mlp {
            fc1: Linear::new(layout, &format!("{name}.fc1"), din, hidden),
            fc2: Linear::new(layout, &format!("{name}.fc2"), hidden, dout),
        }
    }

    /// Forward.
    pub fn forward<T: Real>(&self, p: &[T], x: ArrayView2<T>) -> (Array2<T>, MlpCache<T>) {
        let h = self.fc1.forward(p, x);
        let a = gelu_forward(h.view());
        let y = self.fc2.forward(p, a.view());
        (
            y,
            MlpCache {
                x: x.to_owned(),
                h,
                a,
            },
        )
    }

    /// Backward; returns `dx`.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        g: &mut [T],
        c: &MlpCache<T>,
        dy: ArrayView2<T>,
    ) -> Array2<T> {
        let da = self.fc2.backward(p, g, c.a.view(), dy);
        let dh = gelu_backward(c.h.view(), da.view());
        self.fc1.backward(p, g, c.x.view(), dh.view())
    }
}
