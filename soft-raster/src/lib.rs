//! # soft-raster
//!
//! Differentiable soft silhouette rasterization of 2D triangle meshes with per-face gates
//! (SoftRas / PyTorch3D `sigmoid_alpha_blend`, as used in "Learning 2D Triangular Meshes from
//! Images with Transformers", eq. 7–9), with a hand-derived backward pass, a soft IoU loss,
//! an exact hard rasterizer for evaluation, and PNG pictures of meshes.
//!
//! It knows triangles, pixels and gradients; it does not know where the triangles come from
//! (no triangulation, no learning). Plain data in, plain data out: vertices are `[f64; 2]`,
//! faces are `[u32; 3]`, images are row-major `f64` slices.
//!
//! ## Conventions
//! Normalised device coordinates: x right, y down, the image covers `[-1, 1]²`. Pixel
//! (row `r`, column `c`) of an `H × W` image has its centre at
//! `(−1 + (2c + 1)/W, −1 + (2r + 1)/H)`. Faces may have either orientation. Unlike
//! PyTorch3D, neither axis is flipped and no z is involved; the per-pixel face limit keeps
//! the largest α, not the nearest z.
//!
//! ## Speed
//! The soft rasterizer visits, per face, only the pixels within its culling distance, in
//! groups of eight consecutive pixels of a row that are computed as vector lanes (distance,
//! logistic function with a polynomial `exp`, and in backward the gradient), compiled for
//! AVX-512F, AVX2 and the build's baseline and chosen at run time (per kernel: the
//! forward prefers AVX2, which measured faster for it, the backward the widest). All three give
//! bit-identical results. The two `#[target_feature]` calls, each right after the CPU
//! check they rely on, are the crate's only `unsafe` code.
//!
//! ## Example
//! ```
//! use soft_raster::{SoftOptions, SoftRaster, soft_iou_backward};
//!
//! let vertices = [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]];
//! let faces = [[0, 1, 2]];
//! let logits = [4.0]; // gate sigmoid(4) ≈ 0.98
//! let mut raster = SoftRaster::new(SoftOptions::DEFAULT.with_size(16, 16))?;
//! let image = raster.forward(&vertices, &faces, &logits)?.to_vec();
//! assert!(image[8 * 16 + 8] > 0.9 && image[0] < 1e-3);
//!
//! // Gradient of the loss 1 − IoU against a target that is the left half of the image:
//! // the loss falls if the triangle moves left, so ∂L/∂x of every vertex is positive.
//! let target: Vec<f64> = (0..256).map(|i| if i % 16 < 8 { 1.0 } else { 0.0 }).collect();
//! let mut d_image = vec![0.0; 256];
//! let iou = soft_iou_backward(&image, &target, -1.0, &mut d_image)?;
//! let (mut dv, mut dl) = (vec![[0.0; 2]; 3], vec![0.0; 1]);
//! raster.backward(&d_image, &mut dv, &mut dl)?;
//! assert!(iou > 0.1 && iou < 0.9);
//! assert!(dv.iter().all(|g| g[0] > 0.0));
//! # Ok::<(), soft_raster::RasterError>(())
//! ```
#![deny(missing_docs)]

mod distance;
mod error;
mod hard;
mod iou;
mod logistic;
mod picture;
mod soft;

pub use error::RasterError;
pub use hard::{centre_faces_into, face_coverage, hard_coverage, hard_mask};
pub use iou::{
    IOU_EPS, resample_bilinear, resample_bilinear_into, soft_iou, soft_iou_backward,
    soft_iou_weighted, soft_iou_weighted_backward,
};
pub use logistic::sigmoid;
pub use picture::{Rgba, Style, draw_mesh};
pub use soft::{
    DistanceMode, MeshGrad, SoftMesh, SoftOptions, SoftRaster, backward_batch, forward_batch,
};

/// A point in normalised device coordinates, `[x, y]`.
///
/// ```
/// let p: soft_raster::Point = soft_raster::pixel_center(0, 0, 2, 2);
/// assert_eq!(p, [-0.5, -0.5]);
/// ```
pub type Point = [f64; 2];
/// A triangle as three vertex indices.
///
/// ```
/// let f: soft_raster::Face = [0, 1, 2];
/// assert_eq!(f.len(), 3);
/// ```
pub type Face = [u32; 3];

/// Centre of pixel (`row`, `col`) of a `height × width` image in NDC.
///
/// ```
/// use soft_raster::pixel_center;
/// // A 4 × 2 image (width 4, height 2): column 3 of row 1.
/// assert_eq!(pixel_center(1, 3, 4, 2), [0.75, 0.5]);
/// ```
#[inline]
pub fn pixel_center(row: usize, col: usize, width: usize, height: usize) -> Point {
    [
        -1.0 + (2 * col + 1) as f64 / width as f64,
        -1.0 + (2 * row + 1) as f64 / height as f64,
    ]
}

/// Sides up to 65535 so rows, columns (u16) and pixel indices (u32) fit their types.
pub(crate) fn validate_size(width: usize, height: usize) -> Result<(), RasterError> {
    if width == 0 || height == 0 || width > 65535 || height > 65535 {
        return Err(RasterError::InvalidImageSize { width, height });
    }
    Ok(())
}

pub(crate) fn validate_mesh(vertices: &[Point], faces: &[Face]) -> Result<(), RasterError> {
    if let Some((index, v)) = vertices
        .iter()
        .enumerate()
        .find(|(_, v)| !(v[0].is_finite() && v[1].is_finite()))
    {
        return Err(RasterError::NonFiniteVertex {
            index,
            x: v[0],
            y: v[1],
        });
    }
    for (face, f) in faces.iter().enumerate() {
        if let Some(&vertex) = f.iter().find(|&&i| i as usize >= vertices.len()) {
            return Err(RasterError::FaceIndexOutOfRange {
                face,
                vertex,
                vertices: vertices.len(),
            });
        }
    }
    Ok(())
}

/// The README's examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
