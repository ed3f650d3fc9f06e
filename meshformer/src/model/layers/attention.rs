//! Multi-head scaled dot-product attention (self and cross).
//!
//! Rows are stacked samples: `x` holds `samples` blocks of `n` query rows and `mem` as many
//! blocks of `m` memory rows; the projections run once over all rows (one GEMM each) and the
//! attention itself runs per sample and head, so samples never see each other.
//!
//! Per sample and head `h`: `P_h = softmax(Q_h K_hᵀ / √d_k)`, `Y_h = P_h V_h`;
//! `y = concat_h(Y_h) W_oᵀ + b_o`. Backward per head, with `dY_h` from the output projection:
//!
//! ```text
//! dV_h = P_hᵀ dY_h
//! dP_h = dY_h V_hᵀ
//! dZ_h = P_h ⊙ (dP_h − rowsum(dP_h ⊙ P_h))        softmax backward
//! dQ_h = dZ_h K_h / √d_k,   dK_h = dZ_hᵀ Q_h / √d_k
//! ```

use super::linear::Linear;
use super::local_attention::{Neighbourhood, attend_local, attend_local_backward};
use super::{ensure, lane_dot, lane_sum};
use crate::model::params::Layout;
use crate::model::real::Real;
use ndarray::linalg::general_mat_mul;
use ndarray::{Array2, ArrayView2, s};
use std::sync::Arc;

/// Multi-head attention with separate q, k, v, o projections.
#[derive(Debug, Clone)]
pub struct Attention {
    q: Linear,
    k: Linear,
    v: Linear,
    o: Linear,
    heads: usize,
    /// Each query row's keys (self-attention over the template), or `None`: every row.
    local: Option<Arc<Neighbourhood>>,
}

/// Activations and gradients of an attention layer.
#[derive(Debug, Clone, Default)]
pub struct AttentionCache<T> {
    q: Array2<T>,
    k: Array2<T>,
    v: Array2<T>,
    /// Attention probabilities, one (n × m) block per sample and head, sample-major
    /// (`probs[s·heads + h]`).
    pub probs: Vec<Array2<T>>,
    y: Array2<T>,
    /// Output.
    pub out: Array2<T>,
    samples: usize,
    dy: Array2<T>,
    dq: Array2<T>,
    dk: Array2<T>,
    dv: Array2<T>,
    dp: Array2<T>,
    /// Gradient of the queries' input (for self-attention: of the one input).
    pub dx: Array2<T>,
    /// Gradient of the memory (cross-attention only).
    pub dmem: Array2<T>,
}

/// Row-wise softmax in place (rows of a standard-layout matrix).
pub(crate) fn softmax_rows<T: Real>(z: &mut Array2<T>) {
    let m = z.ncols();
    let flat = z.as_slice_mut().expect("buffers are standard layout");
    for row in flat.chunks_exact_mut(m.max(1)) {
        // Max over eight lanes, so the reduction vectorises.
        let mut lanes = [T::neg_infinity(); 8];
        let chunks = row.chunks_exact(8);
        let rest = chunks.remainder();
        for ch in chunks {
            for k in 0..8 {
                lanes[k] = lanes[k].max(ch[k]);
            }
        }
        let mx = lanes
            .iter()
            .chain(rest)
            .fold(T::neg_infinity(), |a, &b| a.max(b));
        for v in row.iter_mut() {
            *v = (*v - mx).fast_exp();
        }
        let inv = T::one() / lane_sum(row, |v| v);
        for v in row.iter_mut() {
            *v *= inv;
        }
    }
}

/// Softmax backward in place: `dP` becomes `dZ = P ⊙ (dP − rowsum(dP ⊙ P))` (both
/// standard-layout matrices of the same shape).
pub(crate) fn softmax_rows_backward<T: Real>(p: &Array2<T>, dp: &mut Array2<T>) {
    let m = p.ncols().max(1);
    let pf = p.as_slice().expect("buffers are standard layout");
    let df = dp.as_slice_mut().expect("buffers are standard layout");
    for (row, prow) in df.chunks_exact_mut(m).zip(pf.chunks_exact(m)) {
        let dot = lane_dot(row, prow);
        for (v, &pv) in row.iter_mut().zip(prow) {
            *v = pv * (*v - dot);
        }
    }
}

/// The attention core, per sample and head: `P_h = softmax(Q_h K_hᵀ/√d_k)` into
/// `probs[s·heads + h]` and `Y_h = P_h V_h` into `y`. `q` is `samples·n × d`, `k` and `v`
/// are `samples·m × d` (the geometry head passes `k = q`).
pub(crate) fn attend<T: Real>(
    q: &Array2<T>,
    k: &Array2<T>,
    v: &Array2<T>,
    heads: usize,
    samples: usize,
    probs: &mut Vec<Array2<T>>,
    y: &mut Array2<T>,
) {
    let d = q.ncols();
    let (n, m) = (q.nrows() / samples, k.nrows() / samples);
    let dk = d / heads;
    let scale = T::of(1.0 / (dk as f64).sqrt());
    ensure(y, q.nrows(), d);
    probs.resize_with(samples * heads, || Array2::zeros((0, 0)));
    for smp in 0..samples {
        let (rq, rm) = (smp * n..(smp + 1) * n, smp * m..(smp + 1) * m);
        for h in 0..heads {
            let cols = h * dk..(h + 1) * dk;
            let (sq, sm) = (s![rq.clone(), cols.clone()], s![rm.clone(), cols]);
            let z = &mut probs[smp * heads + h];
            ensure(z, n, m);
            general_mat_mul(scale, &q.slice(sq), &k.slice(sm).t(), T::zero(), z);
            softmax_rows(z);
            general_mat_mul(T::one(), z, &v.slice(sm), T::zero(), &mut y.slice_mut(sq));
        }
    }
}

/// [`attend`], or [`attend_local`] over `local`'s neighbourhoods.
#[allow(clippy::too_many_arguments)]
pub(crate) fn attend_within<T: Real>(
    local: Option<&Neighbourhood>,
    q: &Array2<T>,
    k: &Array2<T>,
    v: &Array2<T>,
    heads: usize,
    samples: usize,
    probs: &mut Vec<Array2<T>>,
    y: &mut Array2<T>,
) {
    match local {
        None => attend(q, k, v, heads, samples, probs, y),
        Some(nb) => attend_local(q, k, v, nb, heads, samples, probs, y),
    }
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
            local: None,
        }
    }

    /// The same layer attending only to each row's neighbourhood (see
    /// [`super::local_attention`]); the parameters are the same.
    pub fn with_neighbourhood(mut self, nb: Option<Arc<Neighbourhood>>) -> Self {
        self.local = nb;
        self
    }

    /// Attention of queries `x` (samples·n × d) over `mem` (samples·m × d), sample by
    /// sample; `mem = None` is self-attention (`mem = x`). The output lands in `c.out`.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        x: ArrayView2<T>,
        mem: Option<ArrayView2<T>>,
        samples: usize,
        c: &mut AttentionCache<T>,
    ) {
        let mem = mem.unwrap_or(x);
        debug_assert!(x.nrows().is_multiple_of(samples) && mem.nrows().is_multiple_of(samples));
        self.q.forward(p, x, &mut c.q);
        self.k.forward(p, mem, &mut c.k);
        self.v.forward(p, mem, &mut c.v);
        c.samples = samples;
        attend_within(
            self.local.as_deref(),
            &c.q,
            &c.k,
            &c.v,
            self.heads,
            samples,
            &mut c.probs,
            &mut c.y,
        );
        self.o.forward(p, c.y.view(), &mut c.out);
    }

    /// Backward given the forward's inputs. The gradient of `x` lands in `c.dx`; that of
    /// `mem` in `c.dmem`, or, for self-attention (`mem = None`), is added into `c.dx` too.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut AttentionCache<T>,
        x: ArrayView2<T>,
        mem: Option<ArrayView2<T>>,
        dout: ArrayView2<T>,
    ) {
        self.o.backward(p, grads, c.y.view(), dout, &mut c.dy);
        match &self.local {
            None => self.attend_backward(c),
            Some(nb) => attend_local_backward(
                &c.q, &c.k, &c.v, nb, self.heads, c.samples, &c.probs, &c.dy, &mut c.dp, &mut c.dq,
                &mut c.dk, &mut c.dv,
            ),
        }
        self.q.backward(p, grads, x, c.dq.view(), &mut c.dx);
        match mem {
            None => {
                self.k.backward_params(grads, x, c.dk.view());
                self.k.backward_input(p, c.dk.view(), &mut c.dx, true);
                self.v.backward_params(grads, x, c.dv.view());
                self.v.backward_input(p, c.dv.view(), &mut c.dx, true);
            }
            Some(mem) => {
                self.k.backward(p, grads, mem, c.dk.view(), &mut c.dmem);
                self.v.backward_params(grads, mem, c.dv.view());
                self.v.backward_input(p, c.dv.view(), &mut c.dmem, true);
            }
        }
    }

    /// dQ, dK, dV of global attention from `c.dy`.
    fn attend_backward<T: Real>(&self, c: &mut AttentionCache<T>) {
        let d = c.q.ncols();
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        let (rows_q, rows_m) = (c.q.nrows(), c.k.nrows());
        ensure(&mut c.dq, rows_q, d);
        ensure(&mut c.dk, rows_m, d);
        ensure(&mut c.dv, rows_m, d);
        let (n, m) = (rows_q / c.samples, rows_m / c.samples);
        ensure(&mut c.dp, n, m);
        for smp in 0..c.samples {
            let (rq, rm) = (smp * n..(smp + 1) * n, smp * m..(smp + 1) * m);
            for h in 0..self.heads {
                let cols = h * dk..(h + 1) * dk;
                let (sq, sm) = (s![rq.clone(), cols.clone()], s![rm.clone(), cols]);
                let ph = &c.probs[smp * self.heads + h];
                let dyh = c.dy.slice(sq);
                general_mat_mul(T::one(), &ph.t(), &dyh, T::zero(), &mut c.dv.slice_mut(sm));
                general_mat_mul(T::one(), &dyh, &c.v.slice(sm).t(), T::zero(), &mut c.dp);
                softmax_rows_backward(ph, &mut c.dp);
                let dz = &c.dp;
                general_mat_mul(
                    scale,
                    dz,
                    &c.k.slice(sm),
                    T::zero(),
                    &mut c.dq.slice_mut(sq),
                );
                general_mat_mul(
                    scale,
                    &dz.t(),
                    &c.q.slice(sq),
                    T::zero(),
                    &mut c.dk.slice_mut(sm),
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softmax_of_large_logits_is_the_stable_one() {
        // Shifting by the row maximum keeps every exponent ≤ 0, inside `fast_exp`'s range;
        // logits near 400 would overflow f64 under any other shift.
        let rows = [[400.0, 390.0, -5.0, 399.5], [0.0, 0.0, 0.0, 0.0]];
        let mut z = Array2::from_shape_fn((2, 4), |(r, c)| rows[r][c]);
        softmax_rows(&mut z);
        for (r, row) in rows.iter().enumerate() {
            let m = row.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let sum: f64 = row.iter().map(|v| (v - m).exp()).sum();
            for c in 0..4 {
                let want = (row[c] - m).exp() / sum;
                assert!(
                    (z[[r, c]] - want).abs() < 1e-6,
                    "({r}, {c}): {} vs {want}",
                    z[[r, c]]
                );
            }
        }
    }
}
