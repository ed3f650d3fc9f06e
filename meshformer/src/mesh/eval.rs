//! Evaluation the way the paper does it (§4): a mesh is hard-rasterized at the image's own
//! pixel centres and compared with the input ≥ 0.5, its faces' Knupp shapes summarised and
//! its topology compared with the thresholded image's.

use crate::error::Error;
use crate::io::data::{Images, NativeImage};
use crate::loss::INK_LEVEL;
use crate::mesh::methods::{MeshSettings, Method, fit_prediction, mesh_native, view_to_native};
use crate::mesh::predict::{CHUNK, PredictedMesh, predict_batch};
use crate::model::{ForwardCache, Model};
use mesh_metrics::{
    Summary, binary_image_topology, image_agreement, knupp_shape, mesh_topology, threshold,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use soft_raster::{hard_mask, resample_bilinear};

/// Per-image evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImageEval {
    /// Pixel accuracy at the image's own resolution.
    pub accuracy: f64,
    /// Pixel accuracy at twice the resolution against the bilinearly upsampled input.
    pub accuracy_56: f64,
    /// Intersection and union (at the image's resolution), for pooled IoU.
    pub inter: usize,
    /// Union.
    pub union: usize,
    /// IoU of this image (1 when both masks are empty).
    pub iou: f64,
    /// Visible faces.
    pub triangles: usize,
    /// Vertices used by a visible face.
    pub vertices: usize,
    /// Mesh components and holes equal the thresholded input's.
    pub genus_match: bool,
    /// Seconds the mesher took for this image (its share of its batch for the model).
    pub mesh_seconds: f64,
}

/// Evaluates one mesh (in the image's NDC) against its `width × height` input at the
/// image's own pixel centres; `shapes` receives the f_shape of every visible face.
pub fn evaluate_mesh(
    mesh: &PredictedMesh,
    image: &[f32],
    width: usize,
    height: usize,
    shapes: &mut Vec<f64>,
) -> Result<ImageEval, Error> {
    let gt: Vec<bool> = threshold(image, INK_LEVEL);
    let pred = hard_mask(&mesh.vertices, &mesh.faces, None, width, height)?;
    let a = image_agreement(&pred, &gt)?;
    let up = resample_bilinear(
        &image.iter().map(|&v| v as f64).collect::<Vec<_>>(),
        width,
        height,
        2 * width,
        2 * height,
    )?;
    let gt2: Vec<bool> = threshold(&up, INK_LEVEL);
    let pred2 = hard_mask(&mesh.vertices, &mesh.faces, None, 2 * width, 2 * height)?;
    let a2 = image_agreement(&pred2, &gt2)?;
    for f in &mesh.faces {
        shapes.push(knupp_shape(f.map(|i| mesh.vertices[i as usize])));
    }
    let mt = mesh_topology(mesh.vertices.len(), &mesh.faces)?;
    let it = binary_image_topology(&gt, width, height)?;
    Ok(ImageEval {
        accuracy: a.pixel_accuracy,
        accuracy_56: a2.pixel_accuracy,
        inter: a.true_positive,
        union: a.true_positive + a.false_positive + a.false_negative,
        iou: a.iou,
        triangles: mesh.faces.len(),
        vertices: mt.vertices,
        genus_match: mt.components == it.components && mt.holes == it.holes,
        mesh_seconds: 0.0,
    })
}

/// Aggregate evaluation, the `meshformer eval --json` object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// The mesher evaluated.
    pub method: String,
    /// Images evaluated.
    pub images: usize,
    /// Mean pixel accuracy at the images' own resolution.
    pub pixel_accuracy: f64,
    /// Mean pixel accuracy at twice the resolution against the upsampled input (56×56 for
    /// MNIST).
    pub pixel_accuracy_56: f64,
    /// Pooled IoU (intersection and union summed over all images).
    pub iou: f64,
    /// Mean per-image IoU.
    pub iou_mean: f64,
    /// Median Knupp f_shape over all visible faces of all images.
    pub f_shape_median: f64,
    /// 5th percentile of f_shape over all visible faces.
    pub f_shape_p05: f64,
    /// Mean f_shape.
    pub f_shape_mean: f64,
    /// Mean visible faces per image.
    pub triangles_mean: f64,
    /// Mean vertices per mesh (those used by a visible face).
    pub vertices_mean: f64,
    /// Fraction of images whose mesh has the input's components and holes.
    pub genus_match: f64,
    /// Wall time.
    pub seconds: f64,
    /// Wall time per image in milliseconds, all threads working (throughput, not latency).
    pub ms_per_image: f64,
    /// Milliseconds the mesher took per image, each image timed on its thread (latency;
    /// no evaluation, no reading).
    pub mesh_ms_per_image: f64,
    /// The f_shape values (not serialised; for the histogram).
    #[serde(skip)]
    pub shapes: Vec<f64>,
}

/// Evaluates a model on 28×28 images, in parallel over images.
pub fn evaluate(model: &Model, params: &[f32], images: &Images) -> Result<EvalReport, Error> {
    evaluate_method(
        Some((model, params)),
        images,
        &MeshSettings::new(Method::Model),
    )
}

/// Evaluates any method on images of any size, at their own resolution, in parallel.
/// `model` is needed by [`Method::Model`] only.
pub fn evaluate_method(
    model: Option<(&Model, &[f32])>,
    images: &Images,
    settings: &MeshSettings,
) -> Result<EvalReport, Error> {
    let t0 = std::time::Instant::now();
    let per = evaluate_each(model, images, settings)?;
    Ok(EvalReport::of(
        settings.method,
        per,
        t0.elapsed().as_secs_f64(),
    ))
}

/// Each image's evaluation and the f_shape of its faces, in image order, in parallel.
pub fn evaluate_each(
    model: Option<(&Model, &[f32])>,
    images: &Images,
    settings: &MeshSettings,
) -> Result<Vec<(ImageEval, Vec<f64>)>, Error> {
    let (w, h) = (images.cols, images.rows);
    let native = |img: &[f32]| NativeImage {
        width: w,
        height: h,
        pixels: img.to_vec(),
    };
    let chunks: Vec<Vec<(ImageEval, Vec<f64>)>> = (0..images.count.div_ceil(CHUNK))
        .into_par_iter()
        .map_init(ForwardCache::default, |cache, c| {
            let imgs = images.chunk(c, CHUNK);
            let t0 = std::time::Instant::now();
            let mut times = Vec::with_capacity(imgs.len());
            let meshes: Vec<PredictedMesh> = match (settings.method, model) {
                (Method::Model, Some((model, params))) => {
                    let views: Vec<_> = imgs.iter().map(|i| native(i).view()).collect();
                    let refs: Vec<&[f32]> = views.iter().map(|v| v.0.as_slice()).collect();
                    // Fitting optimises every entry of S, so it needs the whole matrix.
                    let fitting = settings.fit.steps > 0;
                    let predicted = predict_batch(model, params, &refs, cache, fitting)?;
                    let predicted: Vec<PredictedMesh> = predicted
                        .into_iter()
                        .zip(&views)
                        .map(|(mesh, (view, t))| {
                            let mesh = fit_prediction(mesh, view, &model.config, settings)?;
                            Ok(view_to_native(mesh, t, w, h))
                        })
                        .collect::<Result<_, Error>>()?;
                    // One batch for all: each image its share.
                    let each = t0.elapsed().as_secs_f64() / imgs.len().max(1) as f64;
                    times.resize(imgs.len(), each);
                    predicted
                }
                _ => imgs
                    .iter()
                    .map(|i| {
                        let image = native(i);
                        let t = std::time::Instant::now();
                        let mesh = mesh_native(&image, model, settings);
                        times.push(t.elapsed().as_secs_f64());
                        mesh
                    })
                    .collect::<Result<_, Error>>()?,
            };
            imgs.iter()
                .zip(meshes)
                .zip(times)
                .map(|((img, mesh), seconds)| {
                    let mut shapes = Vec::new();
                    let e = evaluate_mesh(&mesh, img, w, h, &mut shapes)?;
                    Ok((
                        ImageEval {
                            mesh_seconds: seconds,
                            ..e
                        },
                        shapes,
                    ))
                })
                .collect()
        })
        .collect::<Result<_, Error>>()?;
    Ok(chunks.into_iter().flatten().collect())
}

impl EvalReport {
    /// The report of `method` over per-image results (in image order) that took `seconds`.
    pub fn of(method: Method, per: Vec<(ImageEval, Vec<f64>)>, seconds: f64) -> EvalReport {
        let n = per.len().max(1) as f64;
        let shapes: Vec<f64> = per.iter().flat_map(|(_, s)| s.iter().copied()).collect();
        let summary = Summary::of(&shapes);
        let (inter, union) = per
            .iter()
            .fold((0, 0), |a, (e, _)| (a.0 + e.inter, a.1 + e.union));
        EvalReport {
            method: method.name().into(),
            images: per.len(),
            pixel_accuracy: per.iter().map(|(e, _)| e.accuracy).sum::<f64>() / n,
            pixel_accuracy_56: per.iter().map(|(e, _)| e.accuracy_56).sum::<f64>() / n,
            iou: if union > 0 {
                inter as f64 / union as f64
            } else {
                1.0
            },
            iou_mean: per.iter().map(|(e, _)| e.iou).sum::<f64>() / n,
            f_shape_median: summary.as_ref().map_or(0.0, |s| s.median),
            f_shape_p05: summary.as_ref().map_or(0.0, |s| s.quantile(0.05)),
            f_shape_mean: summary.as_ref().map_or(0.0, |s| s.mean),
            triangles_mean: per.iter().map(|(e, _)| e.triangles as f64).sum::<f64>() / n,
            vertices_mean: per.iter().map(|(e, _)| e.vertices as f64).sum::<f64>() / n,
            genus_match: per.iter().filter(|(e, _)| e.genus_match).count() as f64 / n,
            seconds,
            ms_per_image: seconds * 1e3 / n,
            mesh_ms_per_image: per.iter().map(|(e, _)| e.mesh_seconds).sum::<f64>() * 1e3 / n,
            shapes,
        }
    }
}

impl ImageEval {
    /// How many numbers [`ImageEval::to_f64s`] writes.
    pub const FIELDS: usize = 9;

    /// Fields as numbers, for sending between processes ([`ImageEval::from_f64s`] inverts).
    pub fn to_f64s(&self) -> [f64; Self::FIELDS] {
        [
            self.accuracy,
            self.accuracy_56,
            self.inter as f64,
            self.union as f64,
            self.iou,
            self.triangles as f64,
            self.vertices as f64,
            f64::from(u8::from(self.genus_match)),
            self.mesh_seconds,
        ]
    }
    /// The evaluation [`ImageEval::to_f64s`] wrote.
    pub fn from_f64s(v: [f64; Self::FIELDS]) -> ImageEval {
        ImageEval {
            accuracy: v[0],
            accuracy_56: v[1],
            inter: v[2] as usize,
            union: v[3] as usize,
            iou: v[4],
            triangles: v[5] as usize,
            vertices: v[6] as usize,
            genus_match: v[7] != 0.0,
            mesh_seconds: v[8],
        }
    }
}
