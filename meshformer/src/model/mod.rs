//! The mesh transformer (paper §3.3, Table 1): ViT encoder over 4×4 patches, a
//! non-autoregressive decoder over a template of points, and the geometry head.
//!
//! `config.rs` holds the presets and templates, this file the structure (the layout is
//! registered in [`Model::with_fourier`], each tensor with its initialisation), the caches
//! and the buffer checks; `forward.rs` and `backward.rs` the two passes; `layers/` the
//! forward/backward pairs they are built of, `geometry_head.rs` the vertex and S heads,
//! `params.rs` the flat parameter layout and `real.rs` the f32/f64 scalar.
//!
//! Imports: nothing of the crate but the error (the bottom of the crate's layers).

use crate::error::Error;
use crate::model::geometry_head::{GeometryHead, GeometryHeadCache, SurfacePair};
use crate::model::layers::blocks::{
    DecoderBlock, DecoderBlockCache, EncoderBlock, EncoderBlockCache,
};
use crate::model::layers::ensure;
use crate::model::layers::layer_norm::{LayerNorm, LayerNormCache};
use crate::model::layers::linear::Linear;
use crate::model::layers::local_attention::Neighbourhood;
use crate::model::params::{Init, Layout, mat};
use crate::model::real::Real;
use ndarray::{Array2, ArrayView2};
use rand::{RngExt, SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

mod backward;
mod config;
mod forward;
pub mod geometry_head;
pub mod layers;
pub mod params;
pub mod real;

pub use config::{ENCODER_SIDES, ModelConfig, Preset, Template, VIEW_SIDE};

/// The model's structure; parameters live in a separate flat buffer with [`Model::layout`].
#[derive(Debug, Clone)]
pub struct Model {
    /// Configuration.
    pub config: ModelConfig,
    layout: Layout,
    patch_embed: Linear,
    pos: usize,
    enc: Vec<EncoderBlock>,
    enc_ln: LayerNorm,
    query_embed: Linear,
    dec: Vec<DecoderBlock>,
    dec_ln: LayerNorm,
    head: GeometryHead,
    /// Fixed Fourier matrix B (2 × freqs), row-major.
    pub fourier_b: Vec<f64>,
    features: Array2<f64>,
    vert_bias: Array2<f64>,
    /// Where each component's parameters start in the layout (ascending): the backward
    /// pass finishes them in reverse, and says so ([`Model::backward_marked`]).
    marks: Vec<usize>,
}

/// Everything the backward pass needs from a batch's forward pass, and the buffers of the
/// backward pass itself. Keep one per worker and pass it to every step: buffers are
/// reallocated only when the batch size changes.
#[derive(Debug, Clone, Default)]
pub struct ForwardCache<T> {
    patches: Array2<T>,
    x0: Array2<T>,
    enc: Vec<EncoderBlockCache<T>>,
    enc_ln: LayerNormCache<T>,
    feats: Array2<T>,
    vert_bias: Array2<T>,
    q0: Array2<T>,
    q: Array2<T>,
    dec: Vec<DecoderBlockCache<T>>,
    dec_ln: LayerNormCache<T>,
    /// The geometry head's cache (vertices and surface matrices of the batch).
    pub head: GeometryHeadCache<T>,
    samples: usize,
    dmem: Array2<T>,
    dq0: Array2<T>,
}

impl<T> ForwardCache<T> {
    /// Decoder block caches (for attention pictures).
    pub fn decoder(&self) -> &[DecoderBlockCache<T>] {
        &self.dec
    }
    /// Samples of the last forward pass.
    pub fn samples(&self) -> usize {
        self.samples
    }
}

impl<T: Real> ForwardCache<T> {
    /// Vertices of sample `s` of the last forward pass (n × 2).
    pub fn vertices(&self, s: usize) -> ArrayView2<'_, T> {
        let n = self.head.verts.nrows() / self.samples.max(1);
        self.head.verts.slice(ndarray::s![s * n..(s + 1) * n, ..])
    }
    /// Surface matrix of sample `s` (n × n), after [`Model::surface_full`].
    pub fn surface(&self, s: usize) -> ArrayView2<'_, T> {
        let n = self.head.surface.ncols();
        self.head.surface.slice(ndarray::s![s * n..(s + 1) * n, ..])
    }
    /// Sample `s` of the last forward pass as an owned output.
    pub fn output(&self, s: usize) -> MeshOutput<T> {
        MeshOutput {
            vertices: self.vertices(s).to_owned(),
            surface: self.surface(s).to_owned(),
        }
    }
}

/// Output of one sample: vertices (n × 2) in NDC and the surface matrix (n × n).
#[derive(Debug, Clone)]
pub struct MeshOutput<T> {
    /// Vertices.
    pub vertices: Array2<T>,
    /// Surface matrix S (symmetric).
    pub surface: Array2<T>,
}

impl<T: Real> MeshOutput<T> {
    /// The vertices as `f64` points (what the geometry crates take).
    pub fn points(&self) -> Vec<[f64; 2]> {
        self.vertices
            .rows()
            .into_iter()
            .map(|r| [r[0].f64(), r[1].f64()])
            .collect()
    }
    /// The surface matrix as a row-major `f64` buffer.
    pub fn surface_f64(&self) -> Vec<f64> {
        self.surface.iter().map(|v| v.f64()).collect()
    }
}

impl Model {
    /// Builds the structure of `config`, with B drawn from its seed.
    pub fn new(config: ModelConfig) -> Self {
        let mut rng = StdRng::seed_from_u64(config.fourier_seed);
        let b: Vec<f64> = (0..2 * config.fourier_freqs)
            .map(|_| normal(&mut rng) * config.fourier_sigma)
            .collect();
        Self::with_fourier(config, b)
    }

    /// Builds the structure of `config` with a given Fourier matrix (2 × freqs).
    pub fn with_fourier(config: ModelConfig, fourier_b: Vec<f64>) -> Self {
        let d = config.hidden;
        let mut layout = Layout::default();
        let mut marks = vec![0];
        let tokens = (config.image / config.patch).pow(2);
        let patch_embed = Linear::new(
            &mut layout,
            "encoder.patch_embed",
            config.patch * config.patch,
            d,
        );
        marks.push(layout.len());
        let pos = layout.add("encoder.pos", &[tokens, d], Init::Normal { std: 0.02 });
        let enc = (0..config.enc_blocks)
            .map(|i| {
                marks.push(layout.len());
                EncoderBlock::new(
                    &mut layout,
                    &format!("encoder.blocks.{i}"),
                    d,
                    config.heads,
                    config.enc_mlp,
                )
            })
            .collect();
        marks.push(layout.len());
        let enc_ln = LayerNorm::new(&mut layout, "encoder.ln", d);
        marks.push(layout.len());
        let query_embed = Linear::new(
            &mut layout,
            "decoder.query_embed",
            2 * config.fourier_freqs,
            d,
        );
        let local = config
            .window
            .map(|w| Arc::new(Neighbourhood::grid(config.grid, w)));
        let dec = (0..config.dec_blocks)
            .map(|i| {
                marks.push(layout.len());
                DecoderBlock::new(
                    &mut layout,
                    &format!("decoder.blocks.{i}"),
                    d,
                    config.heads,
                    config.dec_mlp,
                )
                .with_neighbourhood(local.clone())
            })
            .collect();
        marks.push(layout.len());
        let dec_ln = LayerNorm::new(&mut layout, "decoder.ln", d);
        marks.push(layout.len());
        let head = GeometryHead::new(&mut layout, "head", d, config.heads, config.surf_hidden)
            .with_neighbourhood(local);
        let t = config.template_points();
        let f = config.fourier_freqs;
        let mut features = Array2::zeros((t.len(), 2 * f));
        for (i, p) in t.iter().enumerate() {
            for k in 0..f {
                let proj =
                    2.0 * std::f64::consts::PI * (p[0] * fourier_b[k] + p[1] * fourier_b[f + k]);
                features[[i, k]] = proj.sin();
                features[[i, f + k]] = proj.cos();
            }
        }
        let kappa = config.vertex_kappa;
        let vert_bias = Array2::from_shape_fn((t.len(), 2), |(i, c)| (kappa * t[i][c]).atanh());
        Model {
            config,
            layout,
            patch_embed,
            pos,
            enc,
            enc_ln,
            query_embed,
            dec,
            dec_ln,
            head,
            fourier_b,
            features,
            vert_bias,
            marks,
        }
    }

    /// The geometry head's vertex softmax at vertex `i` of sample `smp` after a forward
    /// pass, averaged over the heads, over all vertices (zero outside an attention window).
    pub fn head_attention<T: Real>(&self, c: &ForwardCache<T>, smp: usize, i: usize) -> Vec<f64> {
        let heads = self.config.heads;
        let mut out = vec![0.0; self.config.vertices()];
        for h in 0..heads {
            for (o, v) in out
                .iter_mut()
                .zip(self.head.attention_row(&c.head, smp, h, i))
            {
                *o += v / heads as f64;
            }
        }
        out
    }

    /// The parameter layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The offsets [`Model::backward_marked`] reports, in the order it reports them.
    pub(crate) fn marks_descending(&self) -> Vec<usize> {
        self.marks.iter().rev().copied().collect()
    }

    /// Number of learned parameters.
    pub fn parameter_count(&self) -> usize {
        self.layout.len()
    }

    /// Initial parameters: each tensor as its layer declared it when registering it
    /// ([`crate::model::params::Init`]: PyTorch's defaults — linear weights and biases
    /// U(±1/√fan_in), layer norms γ = 1, β = 0, positional embedding N(0, 0.02²)), then the
    /// S-MLP output layer scaled (weight × `surf_w_scale`, bias = `surf_bias`) so every face
    /// starts invisible.
    pub fn init<T: Real>(&self, seed: u64) -> Vec<T> {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut p = vec![T::zero(); self.layout.len()];
        for s in self.layout.specs() {
            let slot = &mut p[s.offset..s.offset + s.len()];
            match s.init {
                Init::Normal { std } => slot
                    .iter_mut()
                    .for_each(|v| *v = T::of(std * normal(&mut rng))),
                Init::Constant(c) => slot.fill(T::of(c)),
                Init::Uniform { fan_in } => {
                    let bound = 1.0 / (fan_in as f64).sqrt();
                    slot.iter_mut()
                        .for_each(|v| *v = T::of(rng.random_range(-bound..bound)));
                }
            }
        }
        let fc2 = &self.head.surf.fc2;
        let (w, b) = (fc2.weight_offset(), fc2.bias_offset());
        let scale = T::of(self.config.surf_w_scale);
        p[w..w + fc2.din].iter_mut().for_each(|v| *v *= scale);
        p[b] = T::of(self.config.surf_bias);
        p
    }

    /// `p` and `grads` hold one value per parameter.
    fn check_parameters<T>(&self, p: &[T], grads: &[T]) -> Result<(), Error> {
        self.check_len("parameters", p.len())?;
        self.check_len("gradients", grads.len())
    }

    /// A buffer of `len` values holds one per parameter.
    fn check_len(&self, what: &'static str, len: usize) -> Result<(), Error> {
        if len == self.layout.len() {
            Ok(())
        } else {
            Err(Error::Length {
                what,
                got: len,
                expected: self.layout.len(),
                of: "parameters of the model",
            })
        }
    }
}

/// A standard normal draw (Box–Muller).
pub(crate) fn normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}
