//! Transformer layers, each a visible forward/backward pair over plain matrices.
//!
//! Every layer keeps its activations and gradient buffers in a cache struct that the caller
//! owns and passes back each step: forward writes its output and what backward needs into
//! the cache, backward accumulates parameter gradients into a buffer with the same
//! [`crate::model::params::Layout`] as the parameters and writes the input gradient into the cache.
//! Buffers are reallocated only when a shape changes, so a training loop with a fixed batch
//! allocates nothing here in steady state. Inputs are passed to backward again by the caller
//! (they live in the previous layer's cache), never copied.

use crate::model::real::Real;
use ndarray::Array2;

pub mod attention;
pub mod blocks;
pub mod gelu;
pub mod layer_norm;
pub mod linear;
pub mod local_attention;
pub mod mlp;

/// Makes `a` a `rows × cols` buffer, reallocating (zeroed) only when its shape differs; when
/// the shape already matches its contents are left as they are.
pub(crate) fn ensure<T: Real>(a: &mut Array2<T>, rows: usize, cols: usize) {
    if a.dim() != (rows, cols) {
        *a = Array2::zeros((rows, cols));
    }
}

/// `Σ f(xᵢ)` over eight lanes, so the reduction vectorises (a plain fold is one serial chain).
pub(crate) fn lane_sum<T: Real>(xs: &[T], f: impl Fn(T) -> T) -> T {
    let mut acc = [T::zero(); 8];
    let chunks = xs.chunks_exact(8);
    let rest = chunks.remainder();
    for ch in chunks {
        for k in 0..8 {
            acc[k] += f(ch[k]);
        }
    }
    let mut s = acc.iter().fold(T::zero(), |a, &b| a + b);
    for &v in rest {
        s += f(v);
    }
    s
}

/// `Σ aᵢ bᵢ` over eight lanes.
pub(crate) fn lane_dot<T: Real>(a: &[T], b: &[T]) -> T {
    let mut acc = [T::zero(); 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut s = acc.iter().fold(T::zero(), |a, &b| a + b);
    for (&x, &y) in ra.iter().zip(rb) {
        s += x * y;
    }
    s
}
