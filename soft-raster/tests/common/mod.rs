//! The loss the gradient tests differentiate, shared by them.
#![allow(dead_code)]

use soft_raster::{SoftOptions, SoftRaster};

/// Image width of the gradient tests.
pub const W: usize = 12;
/// Image height of the gradient tests.
pub const H: usize = 10;

/// L = Σ_p weight_p · I_p: a loss with a dense, generic upstream gradient.
pub fn weights() -> Vec<f64> {
    (0..W * H)
        .map(|i| ((i * 37 % 17) as f64 / 17.0) - 0.4)
        .collect()
}

/// The loss of one render.
pub fn loss(opts: SoftOptions, v: &[[f64; 2]], f: &[[u32; 3]], l: &[f64]) -> f64 {
    let mut r = SoftRaster::new(opts).unwrap();
    let img = r.forward(v, f, l).unwrap();
    img.iter().zip(weights()).map(|(a, b)| a * b).sum()
}
