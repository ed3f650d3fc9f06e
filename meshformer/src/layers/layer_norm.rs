//! Layer normalisation over the last axis: `y = γ ⊙ (x − μ)/√(σ² + ε) + β`.

use crate::params::Layout;
use crate::real::Real;
use ndarray::{Array1, Array2, ArrayView2, Axis};

const LN_EPS: f64 = 1e-5;

/// A layer norm: offsets of γ and β.
#[derive(Debug, Clone)]
pub struct LayerNorm {
    gamma: usize,
    beta: usize,
    d: usize,
}

/// What the backward pass needs: normalised inputs and reciprocal standard deviations.
#[derive(Debug, Clone)]
pub struct LayerNormCache<T> {
    xhat: Array2<T>,
    rstd: Array1<T>,
}

impl LayerNorm {
    /// Registers `name.weight` (γ) and `name.bias` (β) of width `d`.
    pub fn new(layout: &mut Layout, name: &str, d: usize) -> Self {
        let gamma = layout.add(format!("{name}.weight"), &[d]);
        let beta = layout.add(format!("{name}.bias"), &[d]);
        LayerNorm { gamma, beta, d }
    }

    /// Offset of γ (initialised to 1).
    pub fn gamma_offset(&self) -> usize {
        self.gamma
    }

    /// Forward.
    pub fn forward<T: Real>(&self, p: &[T], x: ArrayView2<T>) -> (Array2<T>, LayerNormCache<T>) {
        let d = T::of(self.d as f64);
        let mut xhat = x.to_owned();
        let mut rstd = Array1::zeros(x.nrows());
        for (mut row, r) in xhat.axis_iter_mut(Axis(0)).zip(rstd.iter_mut()) {
            let mean = row.sum() / d;
            row -= mean;
            let var = row.iter().map(|&v| v * v).sum::<T>() / d;
            *r = T::one() / (var + T::of(LN_EPS)).sqrt();
            row *= *r;
        }
        let gamma = ndarray::ArrayView1::from(&p[self.gamma..self.gamma + self.d]);
        let beta = ndarray::ArrayView1::from(&p[self.beta..self.beta + self.d]);
        let y = &xhat * &gamma + beta;
        (y, LayerNormCache { xhat, rstd })
    }

    /// Backward: `dγ += Σ dy⊙x̂`, `dβ += Σ dy`, and
    /// `dx = rstd·(dx̂ − mean(dx̂) − x̂·mean(dx̂⊙x̂))` with `dx̂ = dy⊙γ`.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        g: &mut [T],
        c: &LayerNormCache<T>,
        dy: ArrayView2<T>,
    ) -> Array2<T> {
        let d = T::of(self.d as f64);
        let gamma = ndarray::ArrayView1::from(&p[self.gamma..self.gamma + self.d]);
        for (gg, s) in g[self.gamma..self.gamma + self.d]
            .iter_mut()
            .zip((&dy * &c.xhat).sum_axis(Axis(0)))
        {
            *gg += s;
        }
        for (gb, s) in g[self.beta..self.beta + self.d]
            .iter_mut()
            .zip(dy.sum_axis(Axis(0)))
        {
            *gb += s;
        }
        let mut dx = &dy * &gamma;
        for ((mut row, xh), &r) in dx
            .axis_iter_mut(Axis(0))
            .zip(c.xhat.axis_iter(Axis(0)))
            .zip(c.rstd.iter())
        {
            let m1 = row.sum() / d;
            let m2 = row.iter().zip(xh.iter()).map(|(&a, &b)| a * b).sum::<T>() / d;
            for (v, &xv) in row.iter_mut().zip(xh.iter()) {
                *v = r * (*v - m1 - xv * m2);
            }
        }
        dx
    }
}
