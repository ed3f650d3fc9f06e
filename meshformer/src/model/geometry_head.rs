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
//! every token receives the same average; measured on the PyTorch reference). As in the reference,
//! the template `t` enters as a residual inside the tanh, scaled by κ = 0.95 so it stays
//! off the tanh's asymptotes: the mesh starts as the template and the head learns offsets.
//!
//! **S on demand.** S is a function of pairs: `S_ij` needs only `A_h[i,j] = Q_h[i]·Q_h[j]/√d_k`
//! for every head. So the forward pass computes the vertices, and S is evaluated separately
//! for a list of unordered pairs i ≤ j ([`GeometryHead::surface`]): every pair for a full
//! matrix (inference, [`GeometryHead::surface_full`]), or only the edges of the candidate
//! triangles during training — about 250 of the 3,321 pairs of a 9 × 9 template, and the
//! surface scores read nothing else. One value per unordered pair makes S exactly
//! symmetric. The S-MLP's output layer is initialised (weight ×0.1, bias −1) so every face
//! starts invisible (s_surf ≈ −3); without it training never learns to switch faces off.
//!
//! Backward: with `D_h` the total gradient reaching `A_h` (softmax path, plus the S path at
//! the evaluated pairs), `dQ_h = (D_h + D_hᵀ) Q_h / √d_k`.

use crate::model::layers::attention::{attend_within, softmax_rows_backward};
use crate::model::layers::layer_norm::{LayerNorm, LayerNormCache};
use crate::model::layers::linear::Linear;
use crate::model::layers::local_attention::{Neighbourhood, attend_local_backward};
use crate::model::layers::mlp::{Mlp, MlpCache};
use crate::model::layers::{ensure, lane_dot};
use crate::model::params::Layout;
use crate::model::real::Real;
use ndarray::linalg::general_mat_mul;
use ndarray::{Array2, ArrayView2, Zip, s};
use std::sync::Arc;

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
    /// Each vertex's keys in the vertex softmax, or `None`: every vertex. S needs no
    /// neighbourhood: it is evaluated at whatever pairs are asked.
    local: Option<Arc<Neighbourhood>>,
}

/// One unordered vertex pair `i ≤ j` of one sample of a batch, where S is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct SurfacePair {
    /// Sample of the batch.
    pub sample: u32,
    /// First vertex (`i ≤ j`).
    pub i: u32,
    /// Second vertex.
    pub j: u32,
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
    /// Pairs of the last [`GeometryHead::surface`] call, and their A (one column per head).
    pairs: Vec<SurfacePair>,
    z: Array2<T>,
    surf: MlpCache<T>,
    /// S-path gradients reaching A, recorded by [`GeometryHead::surface_backward`] until
    /// [`GeometryHead::backward`]: pairs and one row of heads each.
    s_pairs: Vec<SurfacePair>,
    s_dz: Vec<T>,
    /// Surface matrices from [`GeometryHead::surface_full`], one n × n block per sample.
    pub surface: Array2<T>,
    /// Vertices (samples·n × 2).
    pub verts: Array2<T>,
    samples: usize,
    dout: Array2<T>,
    dy: Array2<T>,
    dq: Array2<T>,
    dvv: Array2<T>,
    dk: Array2<T>,
    da: Array2<T>,
    dxn: Array2<T>,
}

impl<T> GeometryHeadCache<T> {
    /// Number of pairs of the last [`GeometryHead::surface`] call.
    pub fn pair_count(&self) -> usize {
        self.pairs.len()
    }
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
            local: None,
        }
    }

    /// The same head with its vertex softmax restricted to each vertex's neighbourhood
    /// (see [`crate::model::layers::local_attention`]); the parameters are the same.
    pub fn with_neighbourhood(mut self, nb: Option<Arc<Neighbourhood>>) -> Self {
        self.local = nb;
        self
    }

    /// The vertex softmax of the last forward pass at vertex `i` of sample `smp`, head `h`,
    /// over all n vertices (zero outside a neighbourhood).
    pub fn attention_row<T: Real>(
        &self,
        c: &GeometryHeadCache<T>,
        smp: usize,
        h: usize,
        i: usize,
    ) -> Vec<f64> {
        let p = &c.probs[smp * self.heads + h];
        match &self.local {
            None => p.row(i).iter().map(|v| v.f64()).collect(),
            Some(nb) => nb.scatter_row(p, i),
        }
    }

    /// Forward over `samples` stacked blocks of `n` tokens: vertices (samples·n × 2) land in
    /// `c.verts`. `vert_bias` is `atanh(κ·t)` (n × 2), the same for every sample. S is
    /// evaluated afterwards, on the pairs wanted, by [`GeometryHead::surface`].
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
        c.samples = samples;
        c.s_pairs.clear();
        c.s_dz.clear();
        // Symmetric attention: the keys are the queries.
        attend_within(
            self.local.as_deref(),
            &c.q,
            &c.q,
            &c.vv,
            self.heads,
            samples,
            &mut c.probs,
            &mut c.y,
        );
        self.out.forward(p, c.y.view(), &mut c.verts);
        for mut block in c.verts.exact_chunks_mut((n, 2)) {
            Zip::from(&mut block)
                .and(&vert_bias)
                .for_each(|o, &b| *o = (*o + b).tanh());
        }
    }

    /// `S` at the given pairs of the last forward pass (one value per pair, in order):
    /// `z_h = A_h[i,j] = Q_h[i]·Q_h[j]/√d_k`, then the S-MLP over the heads.
    pub fn surface<'c, T: Real>(
        &self,
        p: &[T],
        c: &'c mut GeometryHeadCache<T>,
        pairs: &[SurfacePair],
    ) -> &'c [T] {
        let (rows, d) = c.q.dim();
        let n = rows / c.samples.max(1);
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        c.pairs.clear();
        c.pairs.extend_from_slice(pairs);
        ensure(&mut c.z, pairs.len(), self.heads);
        let q = c.q.as_slice().expect("buffers are standard layout");
        let z = c.z.as_slice_mut().expect("buffers are standard layout");
        for (zr, pr) in z.chunks_exact_mut(self.heads).zip(pairs) {
            let row = |k: u32| {
                let r = pr.sample as usize * n + k as usize;
                &q[r * d..(r + 1) * d]
            };
            let (qi, qj) = (row(pr.i), row(pr.j));
            for ((zv, a), b) in zr
                .iter_mut()
                .zip(qi.chunks_exact(dk))
                .zip(qj.chunks_exact(dk))
            {
                *zv = scale * lane_dot(a, b);
            }
        }
        self.run_surface_mlp(p, c)
    }

    fn run_surface_mlp<'c, T: Real>(&self, p: &[T], c: &'c mut GeometryHeadCache<T>) -> &'c [T] {
        self.surf.forward(p, c.z.view(), &mut c.surf);
        c.surf.y.as_slice().expect("buffers are standard layout")
    }

    /// Every pair i ≤ j of every sample: fills `c.surface` (samples·n × n, symmetric blocks).
    /// A comes from one GEMM per sample and head here, rather than a dot product per pair.
    pub fn surface_full<T: Real>(&self, p: &[T], c: &mut GeometryHeadCache<T>) {
        let (samples, d) = (c.samples, c.q.ncols());
        let n = c.q.nrows() / samples.max(1);
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        all_pairs(samples, n, &mut c.pairs);
        let per = n * (n + 1) / 2;
        ensure(&mut c.z, samples * per, self.heads);
        ensure(&mut c.da, n, n);
        for smp in 0..samples {
            for h in 0..self.heads {
                let qh = c.q.slice(s![smp * n..(smp + 1) * n, h * dk..(h + 1) * dk]);
                general_mat_mul(scale, &qh, &qh.t(), T::zero(), &mut c.da);
                let mut u = smp * per;
                for i in 0..n {
                    for j in i..n {
                        c.z[[u, h]] = c.da[[i, j]];
                        u += 1;
                    }
                }
            }
        }
        let mut surface = std::mem::take(&mut c.surface);
        ensure(&mut surface, samples * n, n);
        let pairs = std::mem::take(&mut c.pairs);
        for (pr, &v) in pairs.iter().zip(self.run_surface_mlp(p, c)) {
            let base = pr.sample as usize * n;
            surface[[base + pr.i as usize, pr.j as usize]] = v;
            surface[[base + pr.j as usize, pr.i as usize]] = v;
        }
        c.pairs = pairs;
        c.surface = surface;
    }

    /// Backward of the last [`GeometryHead::surface`] call from `∂L/∂S` at its pairs
    /// (`∂L/∂S_ij + ∂L/∂S_ji` for i < j): accumulates the S-MLP's parameter gradients and
    /// records the gradient reaching A for [`GeometryHead::backward`].
    pub fn surface_backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut GeometryHeadCache<T>,
        d_pairs: &[T],
    ) {
        let ds =
            ArrayView2::from_shape((d_pairs.len(), 1), d_pairs).expect("one gradient per pair");
        self.surf.backward(p, grads, &mut c.surf, c.z.view(), ds);
        c.s_pairs.extend_from_slice(&c.pairs);
        c.s_dz
            .extend_from_slice(c.surf.dx.as_slice().expect("buffers are standard layout"));
    }

    /// [`GeometryHead::surface_full`] and [`GeometryHead::surface_backward`] from a dense
    /// `∂L/∂S` (samples·n × n).
    pub fn surface_full_backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut GeometryHeadCache<T>,
        ds: ArrayView2<T>,
    ) {
        self.surface_full(p, c);
        let n = ds.ncols();
        let d: Vec<T> = c
            .pairs
            .iter()
            .map(|pr| {
                let (b, i, j) = (pr.sample as usize * n, pr.i as usize, pr.j as usize);
                if i == j {
                    ds[[b + i, i]]
                } else {
                    ds[[b + i, j]] + ds[[b + j, i]]
                }
            })
            .collect();
        self.surface_backward(p, grads, c, &d);
    }

    /// Backward from `∂L/∂vertices` (samples·n × 2) plus the S-path gradients recorded by
    /// [`GeometryHead::surface_backward`] since the forward pass; returns `∂L/∂x`.
    pub fn backward<'c, T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &'c mut GeometryHeadCache<T>,
        d_vertices: ArrayView2<T>,
    ) -> ArrayView2<'c, T> {
        let samples = c.samples;
        let n = c.q.nrows() / samples;
        let d = c.q.ncols();
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
        // tanh' = 1 − v²
        ensure(&mut c.dout, samples * n, 2);
        Zip::from(&mut c.dout)
            .and(&d_vertices)
            .and(&c.verts)
            .for_each(|o, &g, &v| *o = g * (T::one() - v * v));
        self.out
            .backward(p, grads, c.y.view(), c.dout.view(), &mut c.dy);
        match &self.local {
            None => self.attend_backward(c, n),
            Some(nb) => {
                attend_local_backward(
                    &c.q, &c.q, &c.vv, nb, self.heads, samples, &c.probs, &c.dy, &mut c.da,
                    &mut c.dq, &mut c.dk, &mut c.dvv,
                );
                // The keys are the queries; then the S path at its pairs, where
                // ∂A_h[i,j]/∂q_i = q_j/√d_k and ∂A_h[i,j]/∂q_j = q_i/√d_k.
                c.dq += &c.dk;
                let q = c.q.as_slice().expect("buffers are standard layout");
                let dq = c.dq.as_slice_mut().expect("buffers are standard layout");
                for (pr, dz) in c.s_pairs.iter().zip(c.s_dz.chunks_exact(self.heads)) {
                    let base = pr.sample as usize * n;
                    let (ri, rj) = ((base + pr.i as usize) * d, (base + pr.j as usize) * d);
                    for (h, &g) in dz.iter().enumerate() {
                        let g = scale * g;
                        for c in h * dk..(h + 1) * dk {
                            let (qi, qj) = (q[ri + c], q[rj + c]);
                            dq[ri + c] += g * qj;
                            dq[rj + c] += g * qi;
                        }
                    }
                }
            }
        }
        c.s_pairs.clear();
        c.s_dz.clear();
        self.qk
            .backward(p, grads, c.ln.y.view(), c.dq.view(), &mut c.dxn);
        self.v.backward_params(grads, c.ln.y.view(), c.dvv.view());
        self.v.backward_input(p, c.dvv.view(), &mut c.dxn, true);
        self.ln.backward(p, grads, &mut c.ln, c.dxn.view());
        c.ln.dx.view()
    }

    /// dQ and dV of the global head from `c.dy` and the recorded S-path gradients.
    fn attend_backward<T: Real>(&self, c: &mut GeometryHeadCache<T>, n: usize) {
        let (samples, d) = (c.samples, c.q.ncols());
        let dk = d / self.heads;
        let scale = T::of(1.0 / (dk as f64).sqrt());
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
                softmax_rows_backward(ph, &mut c.da);
                for (pr, dz) in c.s_pairs.iter().zip(c.s_dz.chunks_exact(self.heads)) {
                    if pr.sample as usize == smp {
                        c.da[[pr.i as usize, pr.j as usize]] += dz[h];
                    }
                }
                // dQ_h = (D_h + D_hᵀ) Q_h / √d_k as two products, so no symmetric copy.
                let qh = c.q.slice(sl);
                let mut dqh = c.dq.slice_mut(sl);
                general_mat_mul(scale, &c.da, &qh, T::zero(), &mut dqh);
                general_mat_mul(scale, &c.da.t(), &qh, T::one(), &mut dqh);
            }
        }
    }
}

/// Every unordered pair i ≤ j of `samples` blocks of `n` vertices, into a reused buffer.
fn all_pairs(samples: usize, n: usize, out: &mut Vec<SurfacePair>) {
    out.clear();
    for sample in 0..samples as u32 {
        for i in 0..n as u32 {
            for j in i..n as u32 {
                out.push(SurfacePair { sample, i, j });
            }
        }
    }
}
