//! Multi-head scaled dot-product attention (self and cross).
//!
//! Rows are stacked samples: `x` holds `samples` blocks of `n` query rows and `mem` as many
//! blocks of `m` memory rows; the projections run once over all rows (one GEMM each) and the
//! attention itself runs per sample and head, so samples never see each other.
//!
//! Per sample and head `h`: `P_h = softmax(Q_h K_hᵀ / √d_k)`, `Y_h = P_h V_h`; `y = concat_h(Y_h) W_oᵀ + b_o`.
//! Backward per head, with `dY_h` from the output projection:
//!
//! ```text
//! dV_h = P_hᵀ dY_h
//! dP_h = dY_h V_hᵀ
//! dZ_h = P_h ⊙ (dP_h − rowsum(dP_h ⊙ P_h))        softmax backward
//! dQ_h = dZ_h K_h / √d_k,   dK_h = dZ_hᵀ Q_h / √d_k
//! ```

use super::linear::Linear;
use crate::params::Layout;
use crate::real::Real;
use ndarray::linalg::general_mat_mul;
use ndarray::{Array2, ArrayView2, Axis, s};

/// Multi-head attention with separate q, k, v, o projections.
#[derive(Debug, Clone)]
pub struct Attention {
    q: Linear,
    k: Linear,
    v: Linear,
    o: Linear,
    heads: usize,
}

/// Cached activations.
#[derive(Debug, Clone)]
pub struct AttentionCache<T> {
    x: Array2<T>,
    mem: Array2<T>,
    q: Array2<T>,
    k: Array2<T>,
    v: Array2<T>,
    /// Attention probabilities, one (n × m) block per sample and head, sample-major
    /// (`probs[s·heads + h]`).
    pub probs: Vec<Array2<T>>,
    samples: usize,
    y: Array2<T>,
}

/// Row-wise softmax in place.
pub(crate) fn softmax_rows<T: Real>(z: &mut Array2<T>) {
    for mut row in z.axis_iter_mut(Axis(0)) {
        let m = row.iter().fold(T::neg_infinity(), |a, &b| a.max(b));
        row.mapv_inplace(|v| (v - m).fast_exp());
        let s = row.sum();
        row /= s;
    }
}

/// Softmax backward: `dZ = P ⊙ (dP − rowsum(dP ⊙ P))`.
pub(crate) fn softmax_rows_backward<T: Real>(p: ArrayView2<T>, dp: ArrayView2<T>) -> Array2<T> {
    let mut dz = dp.to_owned();
    for (mut row, prow) in dz.axis_iter_mut(Axis(0)).zip(p.axis_iter(Axis(0))) {
        let dot = row.iter().zip(prow.iter()).map(|(&a, &b)| a * b).sum::<T>();
        for (v, &pv) in row.iter_mut().zip(prow.iter()) {
            *v = pv * (*v - dot);
        }
    }
    dz
}

impl Attention {
    /// Registers `name.{q,k,v,o}` of width `d` with `heads` heads.
    pub fn new(layout: &mut Layout, name: &str, d: usize, heads: usize) -> Self {
        assert!(d.is_multiple_of(heads), "width must divide into heads");
        Attention {
            q: Linear::new(layout, &format!("{name}.q"), d, d),
            k: Linear::new(layout, &format!("{name}.k"), d, d),
            v: Linear::new(layout, &format!("{name}.v"), d, d),
            o: Linear::new(layout, &format!("{name}.o"), d, d),
            heads,
        }
    }

    /// Attention of queries `x` (samples·n × d) over `mem` (samples·m × d), sample by
    /// sample; `mem = x` for self-attention.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        x: ArrayView2<T>,
        mem: ArrayView2<T>,
        samples: usize,
    ) -> (Array2<T>, AttentionCache<T>) {
        let (n, m) = (x.nrows() / samples, mem.nrows() / samples);
        debug_assert_eq!((n * samples, m * samples), (x.nrows(), mem.nrows()));
        let q = self.q.forward(p, x);
        let k = self.k.forward(p, mem);
        let v = self.v.forward(p, mem);
        let d = q.ncols();
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        let mut y = Array2::zeros((x.nrows(), d));
        let mut probs = Vec::with_capacity(samples * self.heads);
        for smp in 0..samples {
            let (rq, rm) = (smp * n..(smp + 1) * n, smp * m..(smp + 1) * m);
            for h in 0..self.heads {
                let cols = h * dk..(h + 1) * dk;
                let mut z = q
                    .slice(s![rq.clone(), cols.clone()])
                    .dot(&k.slice(s![rm.clone(), cols.clone()]).t());
                z *= scale;
                softmax_rows(&mut z);
                general_mat_mul(
                    T::one(),
                    &z,
                    &v.slice(s![rm.clone(), cols.clone()]),
                    T::zero(),
                    &mut y.slice_mut(s![rq.clone(), cols]),
                );
                probs.push(z);
            }
        }
        let out = self.o.forward(p, y.view());
        (
            out,
            AttentionCache {
                x: x.to_owned(),
                mem: mem.to_owned(),
                q,
                k,
                v,
                probs,
                samples,
                y,
            },
        )
    }

    /// Backward; returns `(dx, dmem)` (add them for self-attention).
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        g: &mut [T],
        c: &AttentionCache<T>,
        dout: ArrayView2<T>,
    ) -> (Array2<T>, Array2<T>) {
        let dy = self.o.backward(p, g, c.y.view(), dout);
        let d = c.q.ncols();
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        let mut dq = Array2::zeros(c.q.raw_dim());
        let mut dkm = Array2::zeros(c.k.raw_dim());
        let mut dv = Array2::zeros(c.v.raw_dim());
        let (n, m) = (c.q.nrows() / c.samples, c.k.nrows() / c.samples);
        for smp in 0..c.samples {
            let (rq, rm) = (smp * n..(smp + 1) * n, smp * m..(smp + 1) * m);
            for h in 0..self.heads {
                let cols = h * dk..(h + 1) * dk;
                let (sq, sm) = (s![rq.clone(), cols.clone()], s![rm.clone(), cols.clone()]);
                let ph = &c.probs[smp * self.heads + h];
                let dyh = dy.slice(sq);
                general_mat_mul(T::one(), &ph.t(), &dyh, T::zero(), &mut dv.slice_mut(sm));
                let dp = dyh.dot(&c.v.slice(sm).t());
                let dz = softmax_rows_backward(ph.view(), dp.view());
                general_mat_mul(scale, &dz, &c.k.slice(sm), T::zero(), &mut dq.slice_mut(sq));
                general_mat_mul(
                    scale,
                    &dz.t(),
                    &c.q.slice(sq),
                    T::zero(),
                    &mut dkm.slice_mut(sm),
                );
            }
        }
        let dx = self.q.backward(p, g, c.x.view(), dq.view());
        let mut dmem = self.k.backward(p, g, c.mem.view(), dkm.view());
        dmem += &self.v.backward(p, g, c.mem.view(), dv.view());
        (dx, dmem)
    }
}
