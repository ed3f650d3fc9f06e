//! Linear layer `y = x Wᵀ + b`, W of shape (out × in).

use crate::params::{Layout, mat, mat_mut};
use crate::real::Real;
use ndarray::linalg::general_mat_mul;
use ndarray::{Array2, ArrayView2, Axis};

/// A linear layer: offsets of its weight and bias in the parameter buffer.
#[derive(Debug, Clone)]
pub struct Linear {
    w: usize,
    b: usize,
    /// Input width.
    pub din: usize,
    /// Output width.
    pub dout: usize,
}

impl Linear {
    /// Registers `name.weight` (dout × din) and `name.bias` (dout).
    pub fn new(layout: &mut Layout, name: &str, din: usize, dout: usize) -> Self {
        let w = layout.add(format!("{name}.weight"), &[dout, din]);
        let b = layout.add(format!("{name}.bias"), &[dout]);
        Linear { w, b, din, dout }
    }

    /// Offset of the weight.
    pub fn weight_offset(&self) -> usize {
        self.w
    }
    /// Offset of the bias.
    pub fn bias_offset(&self) -> usize {
        self.b
    }

    /// `y = x Wᵀ + b` for `x` of shape (n × din).
    pub fn forward<T: Real>(&self, p: &[T], x: ArrayView2<T>) -> Array2<T> {
        let w = mat(p, self.w, self.dout, self.din);
        let mut y = Array2::zeros((x.nrows(), self.dout));
        general_mat_mul(T::one(), &x, &w.t(), T::zero(), &mut y);
        let b = ndarray::ArrayView1::from(&p[self.b..self.b + self.dout]);
        y += &b;
        y
    }

    /// Backward: `dW += dyᵀ x`, `db += Σ_rows dy`; returns `dx = dy W`.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        g: &mut [T],
        x: ArrayView2<T>,
        dy: ArrayView2<T>,
    ) -> Array2<T> {
        {
            let mut dw = mat_mut(g, self.w, self.dout, self.din);
            general_mat_mul(T::one(), &dy.t(), &x, T::one(), &mut dw);
        }
        for (gb, s) in g[self.b..self.b + self.dout]
            .iter_mut()
            .zip(dy.sum_axis(Axis(0)))
        {
            *gb += s;
        }
        let w = mat(p, self.w, self.dout, self.din);
        dy.dot(&w)
    }
}
