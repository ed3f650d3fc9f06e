//! Batches: one mesh per rayon task, each with its own rasterizer.

use super::*;

/// One mesh of a batch: vertices, faces and one gate logit per face.
///
/// ```
/// use soft_raster::SoftMesh;
/// let (v, f, l) = ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], [[0, 1, 2]], [0.0]);
/// let m = SoftMesh { vertices: &v, faces: &f, logits: &l };
/// assert_eq!(m.faces.len(), m.logits.len());
/// ```
#[derive(Debug, Clone, Copy)]
pub struct SoftMesh<'a> {
    /// Vertex positions in NDC.
    pub vertices: &'a [Point],
    /// Faces as vertex index triples.
    pub faces: &'a [Face],
    /// One gate logit per face.
    pub logits: &'a [f64],
}

/// Gradients of one mesh of a batch.
///
/// ```
/// use soft_raster::MeshGrad;
/// let g = MeshGrad::default();
/// assert!(g.vertices.is_empty() && g.logits.is_empty());
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshGrad {
    /// `∂L/∂vertices`.
    pub vertices: Vec<Point>,
    /// `∂L/∂logits`.
    pub logits: Vec<f64>,
}

/// Forward pass over a batch, one mesh per rayon task; `rasters[i]` renders `meshes[i]`
/// (pass the same rasterizers again next time to reuse their buffers).
///
/// ```
/// use soft_raster::{SoftMesh, SoftOptions, SoftRaster, forward_batch};
/// let v = [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]];
/// let meshes = [SoftMesh { vertices: &v, faces: &[[0, 1, 2]], logits: &[4.0] }; 3];
/// let mut rasters = vec![SoftRaster::new(SoftOptions::DEFAULT.with_size(8, 8))?; 3];
/// forward_batch(&mut rasters, &meshes)?;
/// assert!(rasters.iter().all(|r| r.image() == rasters[0].image()));
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn forward_batch(
    rasters: &mut [SoftRaster],
    meshes: &[SoftMesh<'_>],
) -> Result<(), RasterError> {
    use rayon::prelude::*;
    check_len("rasters", meshes.len(), rasters.len())?;
    rasters
        .par_iter_mut()
        .zip(meshes.par_iter())
        .try_for_each(|(r, m)| r.forward(m.vertices, m.faces, m.logits).map(|_| ()))
}

/// Backward pass over a batch after [`forward_batch`]; `d_images[i]` is `∂L/∂I` of mesh `i`.
/// `grads` is resized as needed and reused.
///
/// ```
/// use soft_raster::{SoftMesh, SoftOptions, SoftRaster, backward_batch, forward_batch};
/// let v = [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]];
/// let meshes = [SoftMesh { vertices: &v, faces: &[[0, 1, 2]], logits: &[4.0] }; 2];
/// let mut rasters = vec![SoftRaster::new(SoftOptions::DEFAULT.with_size(8, 8))?; 2];
/// forward_batch(&mut rasters, &meshes)?;
/// let ones = vec![1.0; 64];
/// let mut grads = Vec::new();
/// backward_batch(&mut rasters, &[&ones, &ones], &mut grads)?;
/// assert_eq!(grads.len(), 2);
/// assert_eq!(grads[0], grads[1]);
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn backward_batch(
    rasters: &mut [SoftRaster],
    d_images: &[&[f64]],
    grads: &mut Vec<MeshGrad>,
) -> Result<(), RasterError> {
    use rayon::prelude::*;
    check_len("d_images", rasters.len(), d_images.len())?;
    grads.resize_with(rasters.len(), MeshGrad::default);
    rasters
        .par_iter_mut()
        .zip(d_images.par_iter())
        .zip(grads.par_iter_mut())
        .try_for_each(|((r, di), g)| {
            g.vertices.resize(r.vertices.len(), [0.0; 2]);
            g.logits.resize(r.logits.len(), 0.0);
            r.backward(di, &mut g.vertices, &mut g.logits)
        })
}
