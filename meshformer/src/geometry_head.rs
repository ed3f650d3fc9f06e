//! The geometry head (paper eq. 10–12): symmetric multi-head attention over the decoder
//! tokens gives the surface matrix S and the vertices.
//!
//! ```text
//! x̂   = LN(x);  Q = x̂ W_qkᵀ + b  (one projection shared by query and key)
//! A_h = Q_h Q_hᵀ / √d_k                                  symmetric, one per head
//! S_ij = MLP_surf(A_0[i,j], …, A_{H−1}[i,j])              symmetric because A_h is
//! V   = x̂ W_vᵀ + b;  Y = concat_h softmax_row(A_h) V_h
//! v   = tanh(Y W_outᵀ + b + atanh(κ·t))                   vertices in (−1, 1)²
//! ```
//!
//! **Vertex parametrisation (deviation).** The literal head `tanh(Linear(softmax(A)V))`
//! collapses all vertices onto one point at initialisation (softmax(A) is nearly uniform, so
//! every token receives the same average; ../shared/peer RESULTS.md). As in the reference,
//! the template `t` enters as a residual inside the tanh, scaled by κ = 0.95 so it stays
//! off the tanh's asymptotes: the mesh starts as the template and the head learns offsets.
//!
//! **S.** The MLP runs once per unordered pair i ≤ j (half the work) and is mirrored, so S is
//! exactly symmetric. Its output layer is initialised (weight ×0.1, bias −1) so every face
//! starts invisible (s_surf ≈ −3); without it training never learns to switch faces off.
//!
//! Backward: with `D_h` the total gradient reaching `A_h` (softmax path, plus the S path on
//! the upper triangle), `dQ_h = (D_h + D_hᵀ) Q_h / √d_k`.

use crate::layers::attention::{softmax_rows, softmax_rows_backward};
use crate::layers::layer_norm::{LayerNorm, LayerNormCache};
use crate::layers::linear::Linear;
use crate::layers::mlp::{Mlp, MlpCache};
use crate::params::Layout;
use crate::real::Real;
use ndarray::linalg::general_mat_mul;
use ndarray::{Array2, ArrayView2, s};

/// The geometry head.
#[derive(Debug, Clone)]
pub struct GeometryHead {
    ln: LayerNorm,
    qk: Linear,
    v: Linear,
    out: Linear,
    /// The S-MLP over the head axis (heads → hidden → 1).
    pub surf: Mlp,
    heads: usize,
}

/// Cached activations of the head.
#[derive(Debug, Clone)]
pub struct GeometryHeadCache<T> {
    ln: LayerNormCache<T>,
    xn: Array2<T>,
    q: Array2<T>,
    vv: Array2<T>,
    /// Softmax of each sample's and head's A (n × n), `probs[s·heads + h]`, drawn by
    /// `meshformer attention`.
    pub probs: Vec<Array2<T>>,
    y: Array2<T>,
    surf: MlpCache<T>,
    verts: Array2<T>,
    samples: usize,
}

impl GeometryHead {
    /// Registers `name.{ln,qk,v,out,surf}`.
    pub fn new(
        layout: &mut Layout,
        name: &str,
        d: usize,
        heads: usize,
        surf_hidden: usize,
    ) -> Self {
        GeometryHead {
            ln: LayerNorm::new(layout, &format!("{name}.ln"), d),
            qk: Linear::new(layout, &format!("{name}.qk"), d, d),
            v: Linear::new(layout, &format!("{name}.v"), d, d),
            out: Linear::new(layout, &format!("{name}.out"), d, 2),
            surf: Mlp::new(layout, &format!("{name}.surf"), heads, surf_hidden, 1),
            heads,
        }
    }

    /// The layer norm (for initialisation).
    pub fn norm(&self) -> &LayerNorm {
        &self.ln
    }

    /// Forward over `samples` stacked blocks of `n` tokens: returns vertices (samples·n × 2),
    /// S (samples·n × n, one n × n block per sample) and the cache. `vert_bias` is
    /// `atanh(κ·t)` (n × 2), the same for every sample.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        x: ArrayView2<T>,
        vert_bias: ArrayView2<T>,
        samples: usize,
    ) -> (Array2<T>, Array2<T>, GeometryHeadCache<T>) {
        let n = x.nrows() / samples;
        let (xn, ln) = self.ln.forward(p, x);
        let q = self.qk.forward(p, xn.view());
        let vv = self.v.forward(p, xn.view());
        let d = q.ncols();
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        let pairs = n * (n + 1) / 2;
        let mut z = Array2::zeros((samples * pairs, self.heads));
        let mut y = Array2::zeros((samples * n, d));
        let mut probs = Vec::with_capacity(samples * self.heads);
        for smp in 0..samples {
            let rows = smp * n..(smp + 1) * n;
            for h in 0..self.heads {
                let sl = s![rows.clone(), h * dk..(h + 1) * dk];
                let qh = q.slice(sl);
                let mut a = Array2::zeros((n, n));
                general_mat_mul(scale, &qh, &qh.t(), T::zero(), &mut a);
                let mut u = smp * pairs;
                for i in 0..n {
                    for j in i..n {
                        z[[u, h]] = a[[i, j]];
                        u += 1;
                    }
                }
                softmax_rows(&mut a);
                general_mat_mul(T::one(), &a, &vv.slice(sl), T::zero(), &mut y.slice_mut(sl));
                probs.push(a);
            }
        }
        let (sp, surf) = self.surf.forward(p, z.view());
        let mut smat = Array2::zeros((samples * n, n));
        for smp in 0..samples {
            let mut u = smp * pairs;
            for i in 0..n {
                for j in i..n {
                    smat[[smp * n + i, j]] = sp[[u, 0]];
                    smat[[smp * n + j, i]] = sp[[u, 0]];
                    u += 1;
                }
            }
        }
        let mut o = self.out.forward(p, y.view());
        for mut block in o.exact_chunks_mut((n, 2)) {
            block += &vert_bias;
        }
        let verts = o.mapv(|v| v.tanh());
        (
            verts.clone(),
            smat,
            GeometryHeadCache {
                ln,
                xn,
                q,
                vv,
                probs,
                y,
                surf,
                verts,
                samples,
            },
        )
    }

    /// Backward from `∂L/∂vertices` (samples·n × 2) and `∂L/∂S` (samples·n × n); returns
    /// `∂L/∂x`.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        g: &mut [T],
        c: &GeometryHeadCache<T>,
        dverts: ArrayView2<T>,
        ds: ArrayView2<T>,
    ) -> Array2<T> {
        let samples = c.samples;
        let n = c.q.nrows() / samples;
        let d = c.q.ncols();
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        // tanh' = 1 − v²
        let mut dout = dverts.to_owned();
        ndarray::Zip::from(&mut dout)
            .and(&c.verts)
            .for_each(|g, &v| *g *= T::one() - v * v);
        let dy = self.out.backward(p, g, c.y.view(), dout.view());
        // S path: S_ij = S_ji = S'_u for the pair u = (i ≤ j).
        let pairs = n * (n + 1) / 2;
        let mut dsp = Array2::zeros((samples * pairs, 1));
        for smp in 0..samples {
            let dsb = ds.slice(s![smp * n..(smp + 1) * n, ..]);
            let mut u = smp * pairs;
            for i in 0..n {
                for j in i..n {
                    dsp[[u, 0]] = if i == j {
                        dsb[[i, i]]
                    } else {
                        dsb[[i, j]] + dsb[[j, i]]
                    };
                    u += 1;
                }
            }
        }
        let dz = self.surf.backward(p, g, &c.surf, dsp.view());
        let mut dq = Array2::zeros((samples * n, d));
        let mut dvv = Array2::zeros((samples * n, d));
        for smp in 0..samples {
            let rows = smp * n..(smp + 1) * n;
            for h in 0..self.heads {
                let sl = s![rows.clone(), h * dk..(h + 1) * dk];
                let ph = &c.probs[smp * self.heads + h];
                let dyh = dy.slice(sl);
                general_mat_mul(T::one(), &ph.t(), &dyh, T::zero(), &mut dvv.slice_mut(sl));
                let dp = dyh.dot(&c.vv.slice(sl).t());
                let mut da = softmax_rows_backward(ph.view(), dp.view());
                let mut u = smp * pairs;
                for i in 0..n {
                    for j in i..n {
                        da[[i, j]] += dz[[u, h]];
                        u += 1;
                    }
                }
                let sym = &da + &da.t();
                general_mat_mul(
                    scale,
                    &sym,
                    &c.q.slice(sl),
                    T::zero(),
                    &mut dq.slice_mut(sl),
                );
            }
        }
        let mut dxn = self.qk.backward(p, g, c.xn.view(), dq.view());
        dxn += &self.v.backward(p, g, c.xn.view(), dvv.view());
        self.ln.backward(p, g, &c.ln, dxn.view())
    }
}
