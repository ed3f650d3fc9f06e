//! Inference: the final mesh of a prediction is the Delaunay faces of the predicted vertices
//! with `s_surf > 0` (paper eq. 3–4). The bottom of the crate's inference side: evaluation,
//! refinement, the meshers and training import it; it imports none of them.

use crate::error::Error;
use crate::io::data::Images;
use crate::loss::candidate_edges;
use crate::model::{ForwardCache, Model};
use serde::{Deserialize, Serialize};
use soft_delaunay::{surface_scores, triangulate};

/// Samples per worker task in batched inference, evaluation and training: each worker
/// stacks this many images row-wise so every linear layer is one matrix product.
pub(crate) const CHUNK: usize = 16;

/// A predicted mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictedMesh {
    /// Vertices in NDC (x right, y down, image = [-1, 1]²).
    pub vertices: Vec<[f64; 2]>,
    /// Visible faces: Delaunay faces with s_surf > 0, CCW.
    pub faces: Vec<[u32; 3]>,
    /// Every Delaunay face.
    pub all_faces: Vec<[u32; 3]>,
    /// s_surf of every Delaunay face.
    pub s_surf: Vec<f64>,
    /// The surface matrix, row-major n × n, where the whole matrix was evaluated
    /// ([`predict`], [`mesh_from`], [`predict_batch`] with `full_surface`); empty where S was
    /// evaluated on the Delaunay edges only, which is all `s_surf` reads.
    pub surface: Vec<f64>,
    /// The region of each visible face, from 1; empty when every face is region 1 (the
    /// meshers of one silhouette).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub regions: Vec<u32>,
    /// The image value of each region (`region_values[k − 1]` for region `k`), with
    /// `regions`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub region_values: Vec<f32>,
    /// The colour (RGBA) of each region of a colour label image, with `regions`; empty
    /// where the regions are grey levels.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub region_colours: Vec<[u8; 4]>,
}

impl PredictedMesh {
    /// A mesh whose every face is visible and that has no surface matrix (the classical and
    /// refined meshers, an empty mesh).
    pub fn from_faces(vertices: Vec<[f64; 2]>, faces: Vec<[u32; 3]>) -> Self {
        PredictedMesh {
            s_surf: vec![1.0; faces.len()],
            all_faces: faces.clone(),
            faces,
            vertices,
            surface: Vec::new(),
            regions: Vec::new(),
            region_values: Vec::new(),
            region_colours: Vec::new(),
        }
    }

    /// This mesh with its visible components and holes that cover fewer than `min_centres`
    /// pixel centres of a `width × height` grid over its NDC square removed and filled
    /// ([`mesh_metrics::remove_small_features`] over `all_faces`, sized by
    /// [`soft_raster::face_coverage`]). With `min_centres` 1 these are the features the hard
    /// raster at that grid cannot show, so the raster, and the pixel accuracy and IoU
    /// there, stay exactly as they were. The scores stay the prediction's.
    ///
    /// ```
    /// use meshformer::PredictedMesh;
    /// // A square over most of a 4 × 4 grid, and a sliver between two rows of centres.
    /// let v = vec![[-1.0, -1.0], [0.5, -1.0], [0.5, 0.5], [-1.0, 0.5], [0.6, 0.1], [0.9, 0.1], [0.9, 0.2]];
    /// let m = PredictedMesh::from_faces(v, vec![[0, 1, 2], [0, 2, 3], [4, 5, 6]]);
    /// assert_eq!(m.without_small_features(1, 4, 4)?.faces, vec![[0, 1, 2], [0, 2, 3]]);
    /// assert_eq!(m.without_small_features(0, 4, 4)?.faces.len(), 3);
    /// # Ok::<(), meshformer::Error>(())
    /// ```
    pub fn without_small_features(
        &self,
        min_centres: usize,
        width: usize,
        height: usize,
    ) -> Result<PredictedMesh, Error> {
        if min_centres == 0 || self.all_faces.is_empty() {
            return Ok(self.clone());
        }
        let mut shown: Vec<[u32; 3]> = self.faces.iter().map(sorted).collect();
        shown.sort_unstable();
        let mut visible: Vec<bool> = (self.all_faces.iter())
            .map(|f| shown.binary_search(&sorted(f)).is_ok())
            .collect();
        let sizes: Vec<f64> =
            soft_raster::face_coverage(&self.vertices, &self.all_faces, width, height)?
                .into_iter()
                .map(f64::from)
                .collect();
        let n = self.vertices.len();
        mesh_metrics::remove_small_features(
            n,
            &self.all_faces,
            &sizes,
            &mut visible,
            min_centres as f64,
        )?;
        let faces = (self.all_faces.iter().zip(&visible))
            .filter(|(_, v)| **v)
            .map(|(f, _)| *f)
            .collect();
        Ok(PredictedMesh {
            faces,
            ..self.clone()
        })
    }

    /// This mesh with its boundary smoothed in `steps` steps: each vertex on exactly two
    /// boundary edges of the visible faces moves half-way to the midpoint of its two
    /// boundary neighbours, `p ← p/2 + (a + b)/4`, unless that would turn over or flatten a
    /// face of `all_faces` (with the other moves of that face). Faces, scores and topology stay
    /// the prediction's; 0 steps give the mesh as it is. A face index out of range is an
    /// error.
    ///
    /// ```
    /// use meshformer::PredictedMesh;
    /// // A 2 × 2 square of four triangles round its centre: each corner moves half-way to
    /// // the midpoint of its two boundary neighbours, here the centre, which stays.
    /// let v = vec![[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [0.0, 0.0]];
    /// let m = PredictedMesh::from_faces(v, vec![[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]);
    /// let s = m.with_smoothed_boundary(1)?;
    /// assert_eq!(s.vertices, vec![[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5], [0.0, 0.0]]);
    /// assert_eq!((s.faces.clone(), m.with_smoothed_boundary(0)?), (m.faces.clone(), m));
    /// # Ok::<(), meshformer::Error>(())
    /// ```
    pub fn with_smoothed_boundary(&self, steps: usize) -> Result<PredictedMesh, Error> {
        Ok(PredictedMesh {
            vertices: crate::mesh::smooth::smooth_boundary(
                &self.vertices,
                &self.faces,
                &self.all_faces,
                steps,
            )?,
            ..self.clone()
        })
    }

    /// The region of visible face `k` (1 unless the mesh has regions).
    pub fn region(&self, k: usize) -> u32 {
        self.regions.get(k).copied().unwrap_or(1)
    }
}

fn sorted(f: &[u32; 3]) -> [u32; 3] {
    let mut s = *f;
    s.sort_unstable();
    s
}

/// Predicts the mesh of one image.
pub fn predict(model: &Model, params: &[f32], image: &[f32]) -> Result<PredictedMesh, Error> {
    let (out, _) = model.forward(params, image)?;
    mesh_from(out.points(), out.surface_f64())
}

/// Predicts the meshes of every image of `images` (28×28), in parallel over chunks of
/// images, each chunk one batched forward pass.
pub fn predict_images(
    model: &Model,
    params: &[f32],
    images: &Images,
) -> Result<Vec<PredictedMesh>, Error> {
    use rayon::prelude::*;
    let chunks: Vec<Vec<PredictedMesh>> = (0..images.count.div_ceil(CHUNK))
        .into_par_iter()
        .map_init(ForwardCache::default, |cache, c| {
            predict_batch(model, params, &images.chunk(c, CHUNK), cache, false)
        })
        .collect::<Result<_, Error>>()?;
    Ok(chunks.into_iter().flatten().collect())
}

/// Predicts the meshes of several images with one batched forward pass into a reused cache.
///
/// With `full_surface` the returned `surface` is the whole matrix S; without, S is evaluated
/// only on the edges of the Delaunay faces (all the final mesh reads) and is zero elsewhere,
/// which spares the S-MLP about 90% of its pairs.
pub fn predict_batch(
    model: &Model,
    params: &[f32],
    images: &[&[f32]],
    cache: &mut ForwardCache<f32>,
    full_surface: bool,
) -> Result<Vec<PredictedMesh>, Error> {
    model.forward_into(params, images, cache)?;
    if full_surface {
        model.surface_full(params, cache);
    }
    let (mut pairs, mut slots, mut scratch) = (Vec::new(), Vec::new(), Vec::new());
    (0..images.len())
        .map(|s| {
            let points: Vec<[f64; 2]> = cache
                .vertices(s)
                .rows()
                .into_iter()
                .map(|r| [r[0] as f64, r[1] as f64])
                .collect();
            if full_surface {
                return mesh_from(points, cache.surface(s).iter().map(|&v| v as f64).collect());
            }
            let tri = triangulate(&points)?;
            candidate_edges(tri.faces(), s as u32, &mut pairs, &mut slots, &mut scratch);
            let values = model.surface(params, cache, &pairs);
            // s_surf from the three edges' S: for the symmetric matrix, the sum
            // `surface_scores` forms, bit for bit, without an n × n matrix per image.
            let s_surf = slots
                .chunks_exact(3)
                .map(|e| {
                    let v = |k: usize| values[e[k] as usize] as f64;
                    v(0) + v(1) + v(2)
                })
                .collect();
            mesh_with_scores(points, Vec::new(), tri.faces().to_vec(), s_surf)
        })
        .collect()
}

/// The final mesh of given vertices and surface matrix.
pub fn mesh_from(vertices: Vec<[f64; 2]>, surface: Vec<f64>) -> Result<PredictedMesh, Error> {
    let tri = triangulate(&vertices)?;
    mesh_with_faces(vertices, surface, tri.faces().to_vec())
}

/// The final mesh given the Delaunay faces of the vertices.
fn mesh_with_faces(
    vertices: Vec<[f64; 2]>,
    surface: Vec<f64>,
    all_faces: Vec<[u32; 3]>,
) -> Result<PredictedMesh, Error> {
    let s_surf = surface_scores(&surface, vertices.len(), &all_faces)?;
    mesh_with_scores(vertices, surface, all_faces, s_surf)
}

/// The final mesh given the Delaunay faces and their surface scores: the faces with
/// `s_surf > 0`.
fn mesh_with_scores(
    vertices: Vec<[f64; 2]>,
    surface: Vec<f64>,
    all_faces: Vec<[u32; 3]>,
    s_surf: Vec<f64>,
) -> Result<PredictedMesh, Error> {
    let faces = all_faces
        .iter()
        .zip(&s_surf)
        .filter(|(_, s)| **s > 0.0)
        .map(|(f, _)| *f)
        .collect();
    Ok(PredictedMesh {
        vertices,
        faces,
        all_faces,
        s_surf,
        surface,
        regions: Vec::new(),
        region_values: Vec::new(),
        region_colours: Vec::new(),
    })
}
