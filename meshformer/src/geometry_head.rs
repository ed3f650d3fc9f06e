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
use crate::layers::ensure;
use crate::layers::layer_norm::{LayerNorm, LayerNormCache};
use crate::layers::linear::Linear;
use crate::layers::mlp::{Mlp, MlpCache};
use crate::params::Layout;
use crate::real::Real;
use ndarray::linalg::general_mat_mul;
use ndarray::{Array2, ArrayView2, Zip, s};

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

/// Activations and gradients of the head.
#[derive(Debug, Clone, Default)]
pub struct GeometryHeadCache<T> {
    ln: LayerNormCache<T>,
    q: Array2<T>,
    vv: Array2<T>,
    /// Softmax of each sample's and head's A (n × n), `probs[s·heads + h]`, drawn by
    /// `meshformer attention`.
    pub probs: Vec<Array2<T>>,
    y: Array2<T>,
    /// A on the upper triangle, one row per pair i ≤ j (sample-major), one column per head.
    z: Array2<T>,
    surf: MlpCache<T>,
    /// Surface matrices, one n × n block per sample (samples·n × n).
    pub surface: Array2<T>,
    /// Vertices (samples·n × 2).
    pub verts: Array2<T>,
    samples: usize,
    dout: Array2<T>,
    dy: Array2<T>,
    dsp: Array2<T>,
    dq: Array2<T>,
    dvv: Array2<T>,
    da: Array2<T>,
    dxn: Array2<T>,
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

    /// Forward over `samples` stacked blocks of `n` tokens: vertices (samples·n × 2) land in
    /// `c.verts`, S (one n × n block per sample) in `c.surface`. `vert_bias` is `atanh(κ·t)`
    /// (n × 2), the same for every sample.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        x: ArrayView2<T>,
        vert_bias: ArrayView2<T>,
        samples: usize,
        c: &mut GeometryHeadCache<T>,
    ) {
        let n = x.nrows() / samples;
        self.ln.forward(p, x, &mut c.ln);
        self.qk.forward(p, c.ln.y.view(), &mut c.q);
        self.v.forward(p, c.ln.y.view(), &mut c.vv);
        let d = c.q.ncols();
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        let pairs = n * (n + 1) / 2;
        ensure(&mut c.z, samples * pairs, self.heads);
        ensure(&mut c.y, samples * n, d);
        c.probs
            .resize_with(samples * self.heads, || Array2::zeros((0, 0)));
        c.samples = samples;
        for smp in 0..samples {
            let rows = smp * n..(smp + 1) * n;
            for h in 0..self.heads {
                let sl = s![rows.clone(), h * dk..(h + 1) * dk];
                let qh = c.q.slice(sl);
                let a = &mut c.probs[smp * self.heads + h];
                ensure(a, n, n);
                general_mat_mul(scale, &qh, &qh.t(), T::zero(), a);
                let mut u = smp * pairs;
                for i in 0..n {
                    for j in i..n {
                        c.z[[u, h]] = a[[i, j]];
                        u += 1;
                    }
                }
                softmax_rows(a);
                general_mat_mul(
                    T::one(),
                    a,
                    &c.vv.slice(sl),
                    T::zero(),
                    &mut c.y.slice_mut(sl),
                );
            }
        }
        self.surf.forward(p, c.z.view(), &mut c.surf);
        ensure(&mut c.surface, samples * n, n);
        for smp in 0..samples {
            let mut u = smp * pairs;
            for i in 0..n {
                for j in i..n {
                    let v = c.surf.y[[u, 0]];
                    c.surface[[smp * n + i, j]] = v;
                    c.surface[[smp * n + j, i]] = v;
                    u += 1;
                }
            }
        }
        self.out.forward(p, c.y.view(), &mut c.verts);
        for mut block in c.verts.exact_chunks_mut((n, 2)) {
            Zip::from(&mut block)
                .and(&vert_bias)
                .for_each(|o, &b| *o = (*o + b).tanh());
        }
    }

    /// Backward from `∂L/∂vertices` (samples·n × 2) and `∂L/∂S` (samples·n × n); returns
    /// `∂L/∂x`.
    pub fn backward<'c, T: Real>(
        &self,
        p: &[T],
        g: &mut [T],
        c: &'c mut GeometryHeadCache<T>,
        dverts: ArrayView2<T>,
        ds: ArrayView2<T>,
    ) -> ArrayView2<'c, T> {
        let samples = c.samples;
        let n = c.q.nrows() / samples;
        let d = c.q.ncols();
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        // tanh' = 1 − v²
        ensure(&mut c.dout, samples * n, 2);
        Zip::from(&mut c.dout)
            .and(&dverts)
            .and(&c.verts)
            .for_each(|o, &g, &v| *o = g * (T::one() - v * v));
        self.out
            .backward(p, g, c.y.view(), c.dout.view(), &mut c.dy);
        // S path: S_ij = S_ji = S'_u for the pair u = (i ≤ j).
        let pairs = n * (n + 1) / 2;
        ensure(&mut c.dsp, samples * pairs, 1);
        for smp in 0..samples {
            let dsb = ds.slice(s![smp * n..(smp + 1) * n, ..]);
            let mut u = smp * pairs;
            for i in 0..n {
                for j in i..n {
                    c.dsp[[u, 0]] = if i == j {
                        dsb[[i, i]]
                    } else {
                        dsb[[i, j]] + dsb[[j, i]]
                    };
                    u += 1;
                }
            }
        }
        self.surf
            .backward(p, g, &mut c.surf, c.z.view(), c.dsp.view());
        ensure(&mut c.dq, samples * n, d);
        ensure(&mut c.dvv, samples * n, d);
        ensure(&mut c.da, n, n);
        for smp in 0..samples {
            let rows = smp * n..(smp + 1) * n;
            for h in 0..self.heads {
                let sl = s![rows.clone(), h * dk..(h + 1) * dk];
                let ph = &c.probs[smp * self.heads + h];
                let dyh = c.dy.slice(sl);
                general_mat_mul(T::one(), &ph.t(), &dyh, T::zero(), &mut c.dvv.slice_mut(sl));
                general_mat_mul(T::one(), &dyh, &c.vv.slice(sl).t(), T::zero(), &mut c.da);
                softmax_rows_backward(ph.view(), c.da.view_mut());
                let mut u = smp * pairs;
                for i in 0..n {
                    for j in i..n {
                        c.da[[i, j]] += c.surf.dx[[u, h]];
                        u += 1;
                    }
                }
                // dQ_h = (D_h + D_hᵀ) Q_h / √d_k as two products, so no symmetric copy.
                let qh = c.q.slice(sl);
                let mut dqh = c.dq.slice_mut(sl);
                general_mat_mul(scale, &c.da, &qh, T::zero(), &mut dqh);
                general_mat_mul(scale, &c.da.t(), &qh, T::one(), &mut dqh);
            }
        }
        self.qk
            .backward(p, g, c.ln.y.view(), c.dq.view(), &mut c.dxn);
        self.v.backward_params(g, c.ln.y.view(), c.dvv.view());
        self.v.backward_input(p, c.dvv.view(), &mut c.dxn, true);
        self.ln.backward(p, g, &mut c.ln, c.dxn.view());
        c.ln.dx.view()
    }
}
