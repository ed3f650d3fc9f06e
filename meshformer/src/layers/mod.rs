//! Transformer layers, each a visible forward/backward pair over plain matrices. Forward
//! returns what backward needs; backward accumulates parameter gradients into a buffer with
//! the same [`crate::params::Layout`] as the parameters and returns the input gradient.

pub mod attention;
pub mod blocks;
pub mod gelu;
pub mod layer_norm;
pub mod linear;
pub mod mlp;
