//! The mesh transformer (paper §3.3, Table 1): ViT encoder over 4×4 patches, a
//! non-autoregressive decoder over a template of points, and the geometry head.

use crate::error::Error;
use crate::geometry_head::{GeometryHead, GeometryHeadCache, SurfacePair};
use crate::layers::blocks::{DecoderBlock, DecoderBlockCache, EncoderBlock, EncoderBlockCache};
use crate::layers::ensure;
use crate::layers::layer_norm::{LayerNorm, LayerNormCache};
use crate::layers::linear::Linear;
use crate::params::{Init, Layout, mat};
use crate::real::Real;
use ndarray::{Array2, ArrayView2};
use rand::{RngExt, SeedableRng, rngs::StdRng};
use serde::{Deserialize, Serialize};

/// The architecture presets: every list of presets (the command line's choices, `params`,
/// error messages) reads this one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// A few thousand parameters, for tests and examples.
    Tiny,
    /// The shipped model's architecture.
    Small,
    /// The paper's architecture.
    Paper,
}

impl Preset {
    /// Every preset, smallest first.
    pub const ALL: [Preset; 3] = [Preset::Tiny, Preset::Small, Preset::Paper];

    /// Its name (as in checkpoints and on the command line).
    pub fn name(self) -> &'static str {
        match self {
            Preset::Tiny => "tiny",
            Preset::Small => "small",
            Preset::Paper => "paper",
        }
    }

    /// Its architecture.
    pub fn config(self) -> ModelConfig {
        match self {
            Preset::Tiny => ModelConfig::tiny(),
            Preset::Small => ModelConfig::small(),
            Preset::Paper => ModelConfig::paper(),
        }
    }
}

/// Template of the decoder's query points and of the initial mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Template {
    /// n × n square grid over [-1, 1]².
    Grid,
    /// Odd rows offset by half a column spacing (x spacing 2/(n − ½)): keeps the initial
    /// Delaunay faces away from the square grid's co-circular ties.
    Hex,
}

/// Architecture and fixed (non-learned) settings of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelConfig {
    /// Preset name.
    pub name: String,
    /// Input image side (28).
    pub image: usize,
    /// Patch side (4).
    pub patch: usize,
    /// Model width.
    pub hidden: usize,
    /// Attention heads.
    pub heads: usize,
    /// Encoder blocks.
    pub enc_blocks: usize,
    /// Encoder MLP width.
    pub enc_mlp: usize,
    /// Decoder blocks.
    pub dec_blocks: usize,
    /// Decoder MLP width.
    pub dec_mlp: usize,
    /// Template side (9 → 81 vertices).
    pub grid: usize,
    /// Template kind.
    pub template: Template,
    /// Fourier frequencies (features = 2 × this).
    pub fourier_freqs: usize,
    /// Standard deviation of the Fourier matrix B.
    pub fourier_sigma: f64,
    /// Seed of B.
    pub fourier_seed: u64,
    /// Hidden width of the S-MLP.
    pub surf_hidden: usize,
    /// Scale of the S-MLP output weight at init.
    pub surf_w_scale: f64,
    /// Bias of the S-MLP output at init (s_surf starts near 3× this).
    pub surf_bias: f64,
    /// κ in `atanh(κ·t)`.
    pub vertex_kappa: f64,
}

impl ModelConfig {
    /// The paper's architecture (hidden 256; 4 + 4 blocks, 4 heads; MLP 256 / 512).
    pub fn paper() -> Self {
        ModelConfig {
            name: "paper".into(),
            image: crate::data::VIEW_SIDE,
            patch: 4,
            hidden: 256,
            heads: 4,
            enc_blocks: 4,
            enc_mlp: 256,
            dec_blocks: 4,
            dec_mlp: 512,
            grid: 9,
            template: Template::Hex,
            fourier_freqs: 128,
            fourier_sigma: 10.0,
            fourier_seed: 0,
            surf_hidden: 16,
            surf_w_scale: 0.1,
            surf_bias: -1.0,
            vertex_kappa: 0.95,
        }
    }

    /// The small preset (hidden 64; 2 + 2 blocks, 4 heads; MLP 128).
    pub fn small() -> Self {
        ModelConfig {
            name: "small".into(),
            hidden: 64,
            enc_blocks: 2,
            enc_mlp: 128,
            dec_blocks: 2,
            dec_mlp: 128,
            ..Self::paper()
        }
    }

    /// A tiny model for gradient checks (hidden 8, one block each, 3 × 3 template).
    pub fn tiny() -> Self {
        ModelConfig {
            name: "tiny".into(),
            hidden: 8,
            heads: 2,
            enc_blocks: 1,
            enc_mlp: 8,
            dec_blocks: 1,
            dec_mlp: 8,
            grid: 3,
            fourier_freqs: 4,
            fourier_sigma: 1.0,
            surf_hidden: 4,
            ..Self::paper()
        }
    }

    /// A preset by name (`paper`, `small`, `tiny`).
    pub fn preset(name: &str) -> Option<Self> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .map(Preset::config)
    }

    /// Number of vertices.
    pub fn vertices(&self) -> usize {
        self.grid * self.grid
    }

    /// Template points, row-major (index = grid·row + col), as (x, y).
    pub fn template_points(&self) -> Vec<[f64; 2]> {
        let n = self.grid;
        let step = 2.0 / (n as f64 - 1.0);
        let mut out = Vec::with_capacity(n * n);
        for r in 0..n {
            for k in 0..n {
                let y = -1.0 + r as f64 * step;
                let x = match self.template {
                    Template::Grid => -1.0 + k as f64 * step,
                    Template::Hex => {
                        let sx = 2.0 / (n as f64 - 0.5);
                        -1.0 + sx * (k as f64 + 0.5 * (r % 2) as f64)
                    }
                };
                out.push([x, y]);
            }
        }
        out
    }
}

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
        let tokens = (config.image / config.patch).pow(2);
        let patch_embed = Linear::new(
            &mut layout,
            "encoder.patch_embed",
            config.patch * config.patch,
            d,
        );
        let pos = layout.add("encoder.pos", &[tokens, d], Init::Normal { std: 0.02 });
        let enc = (0..config.enc_blocks)
            .map(|i| {
                EncoderBlock::new(
                    &mut layout,
                    &format!("encoder.blocks.{i}"),
                    d,
                    config.heads,
                    config.enc_mlp,
                )
            })
            .collect();
        let enc_ln = LayerNorm::new(&mut layout, "encoder.ln", d);
        let query_embed = Linear::new(
            &mut layout,
            "decoder.query_embed",
            2 * config.fourier_freqs,
            d,
        );
        let dec = (0..config.dec_blocks)
            .map(|i| {
                DecoderBlock::new(
                    &mut layout,
                    &format!("decoder.blocks.{i}"),
                    d,
                    config.heads,
                    config.dec_mlp,
                )
            })
            .collect();
        let dec_ln = LayerNorm::new(&mut layout, "decoder.ln", d);
        let head = GeometryHead::new(&mut layout, "head", d, config.heads, config.surf_hidden);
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
        }
    }

    /// The parameter layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Number of learned parameters.
    pub fn parameter_count(&self) -> usize {
        self.layout.len()
    }

    /// Initial parameters: each tensor as its layer declared it when registering it
    /// ([`crate::params::Init`]: PyTorch's defaults — linear weights and biases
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

    /// Splits `image² ` values (row-major) into (tokens × patch²) rows, written into `out`.
    fn patches_into<T: Real>(&self, image: &[f32], mut out: ndarray::ArrayViewMut2<T>) {
        let (side, ps) = (self.config.image, self.config.patch);
        let per = side / ps;
        for ((t, k), v) in out.indexed_iter_mut() {
            let (pr, pc) = (t / per, t % per);
            let (i, j) = (k / ps, k % ps);
            *v = T::of(image[(pr * ps + i) * side + pc * ps + j] as f64);
        }
    }

    /// Forward pass of one image (`image²` values in [0, 1]): a batch of one, with its full
    /// surface matrix.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        image: &[f32],
    ) -> Result<(MeshOutput<T>, ForwardCache<T>), Error> {
        let (mut outs, cache) = self.forward_batch(p, &[image])?;
        Ok((outs.remove(0), cache))
    }

    /// Forward pass of several images with their full surface matrices, each output owned.
    pub fn forward_batch<T: Real>(
        &self,
        p: &[T],
        images: &[&[f32]],
    ) -> Result<(Vec<MeshOutput<T>>, ForwardCache<T>), Error> {
        let mut cache = ForwardCache::default();
        self.forward_into(p, images, &mut cache)?;
        self.surface_full(p, &mut cache);
        let outs = (0..images.len()).map(|s| cache.output(s)).collect();
        Ok((outs, cache))
    }

    /// Checks a batch: at least one image, each of `image²` values.
    pub fn check_images(&self, images: &[&[f32]]) -> Result<(), Error> {
        if images.is_empty() {
            return Err(Error::Invalid("empty batch of images".into()));
        }
        let side = self.config.image;
        let expected = side * side;
        match images.iter().position(|im| im.len() != expected) {
            Some(index) => Err(Error::ImageSize {
                index,
                got: images[index].len(),
                expected,
                side,
            }),
            None => Ok(()),
        }
    }

    /// The full surface matrix of every sample of the last [`Model::forward_into`], readable
    /// with [`ForwardCache::surface`].
    pub fn surface_full<T: Real>(&self, p: &[T], c: &mut ForwardCache<T>) {
        self.head.surface_full(p, &mut c.head);
    }

    /// S at the given pairs of the last [`Model::forward_into`] (see
    /// [`GeometryHead::surface`]); follow with [`Model::surface_backward`] before the next call.
    pub fn surface<'c, T: Real>(
        &self,
        p: &[T],
        c: &'c mut ForwardCache<T>,
        pairs: &[SurfacePair],
    ) -> &'c [T] {
        self.head.surface(p, &mut c.head, pairs)
    }

    /// Backward of the last [`Model::surface`] from `∂L/∂S` at its pairs; the gradient
    /// reaches the rest of the model in [`Model::backward`].
    ///
    /// # Errors
    /// [`Error::Invalid`] if `d_pairs` does not hold one value per pair of that call, or
    /// `p` or `grads` is not one value per parameter.
    pub fn surface_backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut ForwardCache<T>,
        d_pairs: &[T],
    ) -> Result<(), Error> {
        self.check_parameters(p, grads)?;
        let pairs = c.head.pair_count();
        if d_pairs.len() != pairs {
            return Err(Error::Invalid(format!(
                "{} S gradients given for the {pairs} pairs of the last Model::surface",
                d_pairs.len()
            )));
        }
        self.head.surface_backward(p, grads, &mut c.head, d_pairs);
        Ok(())
    }

    /// `p` and `grads` hold one value per parameter.
    fn check_parameters<T>(&self, p: &[T], grads: &[T]) -> Result<(), Error> {
        self.check_len("parameters", p.len())?;
        self.check_len("gradients", grads.len())
    }

    /// A buffer of `len` values holds one per parameter.
    fn check_len(&self, what: &str, len: usize) -> Result<(), Error> {
        if len == self.layout.len() {
            Ok(())
        } else {
            Err(Error::Invalid(format!(
                "{len} {what} given, the model has {}",
                self.layout.len()
            )))
        }
    }

    /// [`Model::surface_full`] and its backward from a dense `∂L/∂S` (samples·n × n).
    pub fn surface_full_backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut ForwardCache<T>,
        dsurface: ArrayView2<T>,
    ) -> Result<(), Error> {
        self.check_parameters(p, grads)?;
        let want = (
            c.head.verts.nrows(),
            c.head.verts.nrows() / c.samples.max(1),
        );
        if dsurface.dim() != want {
            return Err(Error::Invalid(format!(
                "∂L/∂S is {:?}, the last forward pass needs {want:?} (samples·n × n)",
                dsurface.dim()
            )));
        }
        self.head
            .surface_full_backward(p, grads, &mut c.head, dsurface);
        Ok(())
    }

    /// Forward pass of several images at once into a reused cache: the vertices (read them
    /// with [`ForwardCache::vertices`]); S follows on demand ([`Model::surface`],
    /// [`Model::surface_full`]). The images' tokens are
    /// stacked row-wise so every linear layer runs as one GEMM over the whole batch (the
    /// attention itself stays per sample); the result equals running [`Model::forward`] on
    /// each image.
    pub fn forward_into<T: Real>(
        &self,
        p: &[T],
        images: &[&[f32]],
        c: &mut ForwardCache<T>,
    ) -> Result<(), Error> {
        self.check_images(images)?;
        self.check_len("parameters", p.len())?;
        let samples = images.len();
        let d = self.config.hidden;
        let tokens = (self.config.image / self.config.patch).pow(2);
        let ps2 = self.config.patch * self.config.patch;
        c.samples = samples;
        ensure(&mut c.patches, samples * tokens, ps2);
        for (img, block) in images.iter().zip(c.patches.exact_chunks_mut((tokens, ps2))) {
            self.patches_into(img, block);
        }
        self.patch_embed.forward(p, c.patches.view(), &mut c.x0);
        let pos = mat(p, self.pos, tokens, d);
        for mut block in c.x0.exact_chunks_mut((tokens, d)) {
            block += &pos;
        }
        c.enc.resize_with(self.enc.len(), Default::default);
        for (i, b) in self.enc.iter().enumerate() {
            let (prev, rest) = c.enc.split_at_mut(i);
            let x = prev.last().map_or(c.x0.view(), |pc| pc.out.view());
            b.forward(p, x, samples, &mut rest[0]);
        }
        let x = c.enc.last().map_or(c.x0.view(), |pc| pc.out.view());
        self.enc_ln.forward(p, x, &mut c.enc_ln);
        // The queries do not depend on the image: embed them once, then tile.
        // In T every pass: a cache may come from another model of the same shape.
        convert_into(&self.features, &mut c.feats);
        convert_into(&self.vert_bias, &mut c.vert_bias);
        self.query_embed.forward(p, c.feats.view(), &mut c.q0);
        let nv = c.q0.nrows();
        ensure(&mut c.q, samples * nv, d);
        for mut block in c.q.exact_chunks_mut((nv, d)) {
            block.assign(&c.q0);
        }
        c.dec.resize_with(self.dec.len(), Default::default);
        for (i, b) in self.dec.iter().enumerate() {
            let (prev, rest) = c.dec.split_at_mut(i);
            let x = prev.last().map_or(c.q.view(), |pc| pc.out.view());
            b.forward(p, x, c.enc_ln.y.view(), samples, &mut rest[0]);
        }
        let x = c.dec.last().map_or(c.q.view(), |pc| pc.out.view());
        self.dec_ln.forward(p, x, &mut c.dec_ln);
        self.head.forward(
            p,
            c.dec_ln.y.view(),
            c.vert_bias.view(),
            samples,
            &mut c.head,
        );
        Ok(())
    }

    /// Backward of the last [`Model::forward_into`] from `∂L/∂vertices` (samples·n × 2, the
    /// per-sample gradients stacked in the order of the forward's images) and the S
    /// gradients given to [`Model::surface_backward`] since; adds into `grads`.
    ///
    /// # Errors
    /// [`Error::Invalid`] if `dverts` is not `samples·n × 2` for the last forward pass, or
    /// `p` or `grads` is not one value per parameter.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut ForwardCache<T>,
        dverts: ArrayView2<T>,
    ) -> Result<(), Error> {
        self.check_parameters(p, grads)?;
        if c.samples == 0 {
            return Err(Error::Invalid(
                "Model::backward before a forward pass".into(),
            ));
        }
        if dverts.dim() != c.head.verts.dim() {
            return Err(Error::Invalid(format!(
                "∂L/∂vertices is {:?}, the last forward pass made {:?} (samples·n × 2)",
                dverts.dim(),
                c.head.verts.dim()
            )));
        }
        let dyq = self.head.backward(p, grads, &mut c.head, dverts);
        self.dec_ln.backward(p, grads, &mut c.dec_ln, dyq);
        ensure(&mut c.dmem, c.enc_ln.y.nrows(), c.enc_ln.y.ncols());
        c.dmem.fill(T::zero());
        for i in (0..self.dec.len()).rev() {
            let (head, tail) = c.dec.split_at_mut(i + 1);
            let dy = tail.first().map_or(c.dec_ln.dx.view(), |nc| nc.dx.view());
            self.dec[i].backward(p, grads, &mut head[i], c.enc_ln.y.view(), dy, &mut c.dmem);
        }
        let dq = c.dec.first().map_or(c.dec_ln.dx.view(), |fc| fc.dx.view());
        // The tiled query embedding: its gradient is the sum over samples.
        let nv = c.q0.nrows();
        ensure(&mut c.dq0, nv, dq.ncols());
        c.dq0.fill(T::zero());
        for block in dq.exact_chunks((nv, dq.ncols())) {
            c.dq0 += &block;
        }
        self.query_embed
            .backward_params(grads, c.feats.view(), c.dq0.view());
        self.enc_ln.backward(p, grads, &mut c.enc_ln, c.dmem.view());
        for i in (0..self.enc.len()).rev() {
            let (head, tail) = c.enc.split_at_mut(i + 1);
            let dy = tail.first().map_or(c.enc_ln.dx.view(), |nc| nc.dx.view());
            self.enc[i].backward(p, grads, &mut head[i], dy);
        }
        let dx = c.enc.first().map_or(c.enc_ln.dx.view(), |fc| fc.dx.view());
        let tokens = dx.nrows() / c.samples;
        let d = dx.ncols();
        for block in dx.exact_chunks((tokens, d)) {
            for (gp, v) in grads[self.pos..self.pos + tokens * d]
                .iter_mut()
                .zip(block.iter())
            {
                *gp += *v;
            }
        }
        self.patch_embed
            .backward_params(grads, c.patches.view(), dx);
        Ok(())
    }
}

/// `dst = src` converted to `T`, reusing `dst`.
fn convert_into<T: Real>(src: &Array2<f64>, dst: &mut Array2<T>) {
    ensure(dst, src.nrows(), src.ncols());
    ndarray::Zip::from(dst)
        .and(src)
        .for_each(|d, &s| *d = T::of(s));
}

/// A standard normal draw (Box–Muller).
pub(crate) fn normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}
