//! Pre-norm transformer blocks.
//!
//! Encoder: `x₁ = x + Attn(LN₁ x)`, `x₂ = x₁ + MLP(LN₂ x₁)`.
//! Decoder: `x₁ = x + SelfAttn(LN₁ x)`, `x₂ = x₁ + CrossAttn(LN₂ x₁, mem)`,
//! `x₃ = x₂ + MLP(LN₃ x₂)`. Backward follows the residual sums in reverse: the gradient of
//! each residual input is the output gradient plus the branch's input gradient.

use super::attention::{Attention, AttentionCache};
use super::ensure;
use super::layer_norm::{LayerNorm, LayerNormCache};
use super::local_attention::Neighbourhood;
use super::mlp::{Mlp, MlpCache};
use crate::model::params::Layout;
use crate::model::real::Real;
use ndarray::{Array2, ArrayView2, Zip};
use std::sync::Arc;

/// `out = a + b`, reusing `out`.
fn add_into<T: Real>(out: &mut Array2<T>, a: ArrayView2<T>, b: ArrayView2<T>) {
    ensure(out, a.nrows(), a.ncols());
    Zip::from(out)
        .and(&a)
        .and(&b)
        .for_each(|o, &x, &y| *o = x + y);
}

/// Encoder block.
#[derive(Debug, Clone)]
pub struct EncoderBlock {
    ln1: LayerNorm,
    attn: Attention,
    ln2: LayerNorm,
    mlp: Mlp,
}

/// Activations and gradients of an encoder block.
#[derive(Debug, Clone, Default)]
pub struct EncoderBlockCache<T> {
    ln1: LayerNormCache<T>,
    attn: AttentionCache<T>,
    x1: Array2<T>,
    ln2: LayerNormCache<T>,
    mlp: MlpCache<T>,
    /// Output.
    pub out: Array2<T>,
    dx1: Array2<T>,
    /// Input gradient (after backward).
    pub dx: Array2<T>,
}

impl EncoderBlock {
    /// Registers `name.{ln1,attn,ln2,mlp}`.
    pub fn new(layout: &mut Layout, name: &str, d: usize, heads: usize, hidden: usize) -> Self {
        EncoderBlock {
            ln1: LayerNorm::new(layout, &format!("{name}.ln1"), d),
            attn: Attention::new(layout, &format!("{name}.attn"), d, heads),
            ln2: LayerNorm::new(layout, &format!("{name}.ln2"), d),
            mlp: Mlp::new(layout, &format!("{name}.mlp"), d, hidden, d),
        }
    }

    /// Forward over `samples` stacked blocks of tokens; the output lands in `c.out`.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        x: ArrayView2<T>,
        samples: usize,
        c: &mut EncoderBlockCache<T>,
    ) {
        self.ln1.forward(p, x, &mut c.ln1);
        self.attn
            .forward(p, c.ln1.y.view(), None, samples, &mut c.attn);
        add_into(&mut c.x1, x, c.attn.out.view());
        self.ln2.forward(p, c.x1.view(), &mut c.ln2);
        self.mlp.forward(p, c.ln2.y.view(), &mut c.mlp);
        add_into(&mut c.out, c.x1.view(), c.mlp.y.view());
    }

    /// Backward; the input gradient lands in `c.dx`.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut EncoderBlockCache<T>,
        dy: ArrayView2<T>,
    ) {
        self.mlp.backward(p, grads, &mut c.mlp, c.ln2.y.view(), dy);
        self.ln2.backward(p, grads, &mut c.ln2, c.mlp.dx.view());
        add_into(&mut c.dx1, dy, c.ln2.dx.view());
        self.attn
            .backward(p, grads, &mut c.attn, c.ln1.y.view(), None, c.dx1.view());
        self.ln1.backward(p, grads, &mut c.ln1, c.attn.dx.view());
        add_into(&mut c.dx, c.dx1.view(), c.ln1.dx.view());
    }
}

/// Decoder block.
#[derive(Debug, Clone)]
pub struct DecoderBlock {
    ln1: LayerNorm,
    self_attn: Attention,
    ln2: LayerNorm,
    cross_attn: Attention,
    ln3: LayerNorm,
    mlp: Mlp,
}

/// Activations and gradients of a decoder block.
#[derive(Debug, Clone, Default)]
pub struct DecoderBlockCache<T> {
    ln1: LayerNormCache<T>,
    /// Self-attention cache (its probabilities are drawn by `meshformer attention`).
    pub self_attn: AttentionCache<T>,
    x1: Array2<T>,
    ln2: LayerNormCache<T>,
    /// Cross-attention cache.
    pub cross_attn: AttentionCache<T>,
    x2: Array2<T>,
    ln3: LayerNormCache<T>,
    mlp: MlpCache<T>,
    /// Output.
    pub out: Array2<T>,
    dx2: Array2<T>,
    dx1: Array2<T>,
    /// Input gradient (after backward).
    pub dx: Array2<T>,
}

impl DecoderBlock {
    /// Registers `name.{ln1,self_attn,ln2,cross_attn,ln3,mlp}`.
    pub fn new(layout: &mut Layout, name: &str, d: usize, heads: usize, hidden: usize) -> Self {
        DecoderBlock {
            ln1: LayerNorm::new(layout, &format!("{name}.ln1"), d),
            self_attn: Attention::new(layout, &format!("{name}.self_attn"), d, heads),
            ln2: LayerNorm::new(layout, &format!("{name}.ln2"), d),
            cross_attn: Attention::new(layout, &format!("{name}.cross_attn"), d, heads),
            ln3: LayerNorm::new(layout, &format!("{name}.ln3"), d),
            mlp: Mlp::new(layout, &format!("{name}.mlp"), d, hidden, d),
        }
    }

    /// The same block with its self-attention restricted to each query's neighbourhood
    /// (cross-attention to the image stays global).
    pub fn with_neighbourhood(mut self, nb: Option<Arc<Neighbourhood>>) -> Self {
        self.self_attn = self.self_attn.with_neighbourhood(nb);
        self
    }

    /// Forward over queries `x` with encoder output `mem`, both `samples` stacked blocks;
    /// the output lands in `c.out`.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        x: ArrayView2<T>,
        mem: ArrayView2<T>,
        samples: usize,
        c: &mut DecoderBlockCache<T>,
    ) {
        self.ln1.forward(p, x, &mut c.ln1);
        self.self_attn
            .forward(p, c.ln1.y.view(), None, samples, &mut c.self_attn);
        add_into(&mut c.x1, x, c.self_attn.out.view());
        self.ln2.forward(p, c.x1.view(), &mut c.ln2);
        self.cross_attn
            .forward(p, c.ln2.y.view(), Some(mem), samples, &mut c.cross_attn);
        add_into(&mut c.x2, c.x1.view(), c.cross_attn.out.view());
        self.ln3.forward(p, c.x2.view(), &mut c.ln3);
        self.mlp.forward(p, c.ln3.y.view(), &mut c.mlp);
        add_into(&mut c.out, c.x2.view(), c.mlp.y.view());
    }

    /// Backward given the forward's `mem`; the input gradient lands in `c.dx` and the
    /// gradient of `mem` is added into `dmem`.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut DecoderBlockCache<T>,
        mem: ArrayView2<T>,
        dy: ArrayView2<T>,
        dmem: &mut Array2<T>,
    ) {
        self.mlp.backward(p, grads, &mut c.mlp, c.ln3.y.view(), dy);
        self.ln3.backward(p, grads, &mut c.ln3, c.mlp.dx.view());
        add_into(&mut c.dx2, dy, c.ln3.dx.view());
        self.cross_attn.backward(
            p,
            grads,
            &mut c.cross_attn,
            c.ln2.y.view(),
            Some(mem),
            c.dx2.view(),
        );
        *dmem += &c.cross_attn.dmem;
        self.ln2
            .backward(p, grads, &mut c.ln2, c.cross_attn.dx.view());
        add_into(&mut c.dx1, c.dx2.view(), c.ln2.dx.view());
        self.self_attn.backward(
            p,
            grads,
            &mut c.self_attn,
            c.ln1.y.view(),
            None,
            c.dx1.view(),
        );
        self.ln1
            .backward(p, grads, &mut c.ln1, c.self_attn.dx.view());
        add_into(&mut c.dx, c.dx1.view(), c.ln1.dx.view());
    }
}
