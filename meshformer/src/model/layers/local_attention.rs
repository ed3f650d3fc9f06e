//! Neighbourhood attention over the template grid: each vertex attends to the `w × w`
//! window of vertices around it on the n × n template (shifted inward at the borders, so
//! every row has exactly `min(w, n)²` keys), which makes the cost `n²·w²` instead of `n⁴`.
//!
//! Per sample, head `h` and query row `i` with keys `N(i)`:
//!
//! ```text
//! z_ij = q_i · k_N(i,j) / √d_k,   p_i = softmax_j(z_i),   y_i = Σ_j p_ij v_N(i,j)
//! ```
//!
//! Backward, with `dy_i` from the output projection:
//!
//! ```text
//! dp_ij = dy_i · v_N(i,j)
//! dz_i  = p_i ⊙ (dp_i − p_i · dp_i)                       softmax backward
//! dq_i  = Σ_j dz_ij k_N(i,j) / √d_k
//! dk_N(i,j) += dz_ij q_i / √d_k,   dv_N(i,j) += p_ij dy_i
//! ```
//!
//! With `w ≥ n` every row sees every vertex: the same function as global attention, with the
//! keys in the same order.

use super::attention::{softmax_rows, softmax_rows_backward};
use super::{ensure, lane_dot};
use crate::model::real::Real;
use ndarray::Array2;

/// The keys of every query row: `per` vertex indices per row, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Neighbourhood {
    per: usize,
    keys: Vec<u32>,
}

impl Neighbourhood {
    /// The `window × window` neighbourhoods of an `side × side` grid (index = side·row + col),
    /// each window shifted inward at the borders so that it holds `min(window, side)²`
    /// vertices, in row-major order.
    ///
    /// ```
    /// use meshformer::layers::local_attention::Neighbourhood;
    /// let nb = Neighbourhood::grid(5, 3);
    /// assert_eq!(nb.per_row(), 9);
    /// // A corner's window is shifted inward, the centre's is centred.
    /// assert_eq!(nb.keys(0), &[0, 1, 2, 5, 6, 7, 10, 11, 12]);
    /// assert_eq!(nb.keys(12), &[6, 7, 8, 11, 12, 13, 16, 17, 18]);
    /// ```
    pub fn grid(side: usize, window: usize) -> Self {
        let w = window.clamp(1, side.max(1));
        let start = |i: usize| i.saturating_sub(w / 2).min(side - w);
        let mut keys = Vec::with_capacity(side * side * w * w);
        for r in 0..side {
            for c in 0..side {
                let (r0, c0) = (start(r), start(c));
                for rr in r0..r0 + w {
                    keys.extend((c0..c0 + w).map(|cc| (rr * side + cc) as u32));
                }
            }
        }
        Neighbourhood { per: w * w, keys }
    }

    /// Keys per query row.
    pub fn per_row(&self) -> usize {
        self.per
    }

    /// Query rows.
    pub fn rows(&self) -> usize {
        self.keys.len() / self.per.max(1)
    }

    /// The keys of row `i`.
    pub fn keys(&self, i: usize) -> &[u32] {
        &self.keys[i * self.per..(i + 1) * self.per]
    }

    /// Row `i` of a `rows × per` block spread over all `rows` columns (zero off the window):
    /// a dense attention row, for pictures.
    pub fn scatter_row<T: Real>(&self, probs: &Array2<T>, i: usize) -> Vec<f64> {
        let mut out = vec![0.0; self.rows()];
        for (&k, &p) in self.keys(i).iter().zip(probs.row(i)) {
            out[k as usize] += p.f64();
        }
        out
    }
}

/// The local attention core: `probs[s·heads + h]` (n × per) and `y` from `q`, `k`, `v`
/// (each `samples·n × d`, n the neighbourhood's rows).
#[allow(clippy::too_many_arguments)]
pub(crate) fn attend_local<T: Real>(
    q: &Array2<T>,
    k: &Array2<T>,
    v: &Array2<T>,
    nb: &Neighbourhood,
    heads: usize,
    samples: usize,
    probs: &mut Vec<Array2<T>>,
    y: &mut Array2<T>,
) {
    let (rows, d) = q.dim();
    let (n, per) = (nb.rows(), nb.per_row());
    debug_assert_eq!(rows, samples * n);
    let dk = d / heads;
    let scale = T::of(1.0 / (dk as f64).sqrt());
    ensure(y, rows, d);
    probs.resize_with(samples * heads, || Array2::zeros((0, 0)));
    let (qs, ks, vs) = (slice(q), slice(k), slice(v));
    let ys = y.as_slice_mut().expect("buffers are standard layout");
    ys.fill(T::zero());
    for smp in 0..samples {
        let at = |r: usize, h: usize| {
            let a = (smp * n + r) * d + h * dk;
            a..a + dk
        };
        for h in 0..heads {
            let z = &mut probs[smp * heads + h];
            ensure(z, n, per);
            for i in 0..n {
                let qi = &qs[at(i, h)];
                for (zv, &key) in z.row_mut(i).iter_mut().zip(nb.keys(i)) {
                    *zv = scale * lane_dot(qi, &ks[at(key as usize, h)]);
                }
            }
            softmax_rows(z);
            for i in 0..n {
                let out = at(i, h);
                for (&pv, &key) in z.row(i).iter().zip(nb.keys(i)) {
                    for (o, &x) in ys[out.clone()].iter_mut().zip(&vs[at(key as usize, h)]) {
                        *o += pv * x;
                    }
                }
            }
        }
    }
}

/// Backward of [`attend_local`]: `dq`, `dk`, `dv` (overwritten) from `dy`. `dp` is scratch.
#[allow(clippy::too_many_arguments)]
pub(crate) fn attend_local_backward<T: Real>(
    q: &Array2<T>,
    k: &Array2<T>,
    v: &Array2<T>,
    nb: &Neighbourhood,
    heads: usize,
    samples: usize,
    probs: &[Array2<T>],
    dy: &Array2<T>,
    dp: &mut Array2<T>,
    dq: &mut Array2<T>,
    dk: &mut Array2<T>,
    dv: &mut Array2<T>,
) {
    let (rows, d) = q.dim();
    let (n, per) = (nb.rows(), nb.per_row());
    let dh = d / heads;
    let scale = T::of(1.0 / (dh as f64).sqrt());
    for buf in [&mut *dq, &mut *dk, &mut *dv] {
        ensure(buf, rows, d);
        buf.fill(T::zero());
    }
    ensure(dp, n, per);
    let (qs, ks, vs, dys) = (slice(q), slice(k), slice(v), slice(dy));
    let dqs = dq.as_slice_mut().expect("buffers are standard layout");
    let dks = dk.as_slice_mut().expect("buffers are standard layout");
    let dvs = dv.as_slice_mut().expect("buffers are standard layout");
    for smp in 0..samples {
        let at = |r: usize, h: usize| {
            let a = (smp * n + r) * d + h * dh;
            a..a + dh
        };
        for h in 0..heads {
            let p = &probs[smp * heads + h];
            for i in 0..n {
                let dyi = &dys[at(i, h)];
                for (g, &key) in dp.row_mut(i).iter_mut().zip(nb.keys(i)) {
                    *g = lane_dot(dyi, &vs[at(key as usize, h)]);
                }
            }
            softmax_rows_backward(p, dp);
            for i in 0..n {
                let (qi, dyi) = (&qs[at(i, h)], &dys[at(i, h)]);
                let rq = at(i, h);
                for ((&dz, &pv), &key) in dp.row(i).iter().zip(p.row(i)).zip(nb.keys(i)) {
                    let rk = at(key as usize, h);
                    let g = scale * dz;
                    for (o, &x) in dqs[rq.clone()].iter_mut().zip(&ks[rk.clone()]) {
                        *o += g * x;
                    }
                    for (o, &x) in dks[rk.clone()].iter_mut().zip(qi) {
                        *o += g * x;
                    }
                    for (o, &x) in dvs[rk].iter_mut().zip(dyi) {
                        *o += pv * x;
                    }
                }
            }
        }
    }
}

fn slice<T: Real>(a: &Array2<T>) -> &[T] {
    a.as_slice().expect("buffers are standard layout")
}
