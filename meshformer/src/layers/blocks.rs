//! Pre-norm transformer blocks.
//!
//! Encoder: `x₁ = x + Attn(LN₁ x)`, `x₂ = x₁ + MLP(LN₂ x₁)`.
//! Decoder: `x₁ = x + SelfAttn(LN₁ x)`, `x₂ = x₁ + CrossAttn(LN₂ x₁, mem)`,
//! `x₃ = x₂ + MLP(LN₃ x₂)`. Backward follows the residual sums in reverse.

use super::attention::{Attention, AttentionCache};
use super::layer_norm::{LayerNorm, LayerNormCache};
use super::mlp::{Mlp, MlpCache};
use crate::params::Layout;
use crate::real::Real;
use ndarray::{Array2, ArrayView2};

/// Encoder block.
#[derive(Debug, Clone)]
pub struct EncoderBlock {
    ln1: LayerNorm,
    attn: Attention,
    ln2: LayerNorm,
    mlp: Mlp,
}

/// Encoder block cache.
#[derive(Debug, Clone)]
pub struct EncoderBlockCache<T> {
    ln1: LayerNormCache<T>,
    attn: AttentionCache<T>,
    ln2: LayerNormCache<T>,
    mlp: MlpCache<T>,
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

    /// The layer norms (for initialisation).
    pub fn norms(&self) -> [&LayerNorm; 2] {
        [&self.ln1, &self.ln2]
    }

    /// Forward over `samples` stacked blocks of tokens.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        x: ArrayView2<T>,
        samples: usize,
    ) -> (Array2<T>, EncoderBlockCache<T>) {
        let (h, ln1) = self.ln1.forward(p, x);
        let (a, attn) = self.attn.forward(p, h.view(), h.view(), samples);
        let x1 = &x + &a;
        let (h2, ln2) = self.ln2.forward(p, x1.view());
        let (m, mlp) = self.mlp.forward(p, h2.view());
        (
            &x1 + &m,
            EncoderBlockCache {
                ln1,
                attn,
                ln2,
                mlp,
            },
        )
    }

    /// Backward; returns `dx`.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        g: &mut [T],
        c: &EncoderBlockCache<T>,
        dy: ArrayView2<T>,
    ) -> Array2<T> {
        let dh2 = self.mlp.backward(p, g, &c.mlp, dy);
        let dx1 = &dy + &self.ln2.backward(p, g, &c.ln2, dh2.view());
        let (dq, dkv) = self.attn.backward(p, g, &c.attn, dx1.view());
        let dh = dq + dkv;
        &dx1 + &self.ln1.backward(p, g, &c.ln1, dh.view())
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

/// Decoder block cache.
#[derive(Debug, Clone)]
pub struct DecoderBlockCache<T> {
    ln1: LayerNormCache<T>,
    /// Self-attention cache (its probabilities are drawn by `meshformer attention`).
    pub self_attn: AttentionCache<T>,
    ln2: LayerNormCache<T>,
    /// Cross-attention cache.
    pub cross_attn: AttentionCache<T>,
    ln3: LayerNormCache<T>,
    mlp: MlpCache<T>,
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

    /// The layer norms (for initialisation).
    pub fn norms(&self) -> [&LayerNorm; 3] {
        [&self.ln1, &self.ln2, &self.ln3]
    }

    /// Forward over queries `x` with encoder output `mem`, both `samples` stacked blocks.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        x: ArrayView2<T>,
        mem: ArrayView2<T>,
        samples: usize,
    ) -> (Array2<T>, DecoderBlockCache<T>) {
        let (h1, ln1) = self.ln1.forward(p, x);
        let (a1, self_attn) = self.self_attn.forward(p, h1.view(), h1.view(), samples);
        let x1 = &x + &a1;
        let (h2, ln2) = self.ln2.forward(p, x1.view());
        let (a2, cross_attn) = self.cross_attn.forward(p, h2.view(), mem, samples);
        let x2 = &x1 + &a2;
        let (h3, ln3) = self.ln3.forward(p, x2.view());
        let (m, mlp) = self.mlp.forward(p, h3.view());
        (
            &x2 + &m,
            DecoderBlockCache {
                ln1,
                self_attn,
                ln2,
                cross_attn,
                ln3,
                mlp,
            },
        )
    }

    /// Backward; returns `dx` and adds the gradient of `mem` into `dmem`.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        g: &mut [T],
        c: &DecoderBlockCache<T>,
        dy: ArrayView2<T>,
        dmem: &mut Array2<T>,
    ) -> Array2<T> {
        let dh3 = self.mlp.backward(p, g, &c.mlp, dy);
        let dx2 = &dy + &self.ln3.backward(p, g, &c.ln3, dh3.view());
        let (dh2, dm) = self.cross_attn.backward(p, g, &c.cross_attn, dx2.view());
        *dmem += &dm;
        let dx1 = &dx2 + &self.ln2.backward(p, g, &c.ln2, dh2.view());
        let (dq, dkv) = self.self_attn.backward(p, g, &c.self_attn, dx1.view());
        let dh1 = dq + dkv;
        &dx1 + &self.ln1.backward(p, g, &c.ln1, dh1.view())
    }
}
