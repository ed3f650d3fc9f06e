//! `meshformer._core`: the Rust crates as functions over contiguous numpy arrays.
//!
//! Every function takes float64 and int64 arrays already checked for shape, dtype and
//! finiteness by the Python layer (`meshformer/_check.py`), so a wrong argument is a
//! `TypeError` or `ValueError` naming it before Rust is reached; what only Rust can judge
//! (a degenerate triangulation, an image too large) comes back as `ValueError` with the
//! crate's message. The GIL is released while Rust computes, and batches run over rayon's
//! threads, one mesh per task.

use meshformer::{MeshSettings, Method, NativeImage};
use ndarray::{Array1, Array2, Array3, ArrayView2, ArrayView3};
use numpy::PyReadonlyArray3;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use soft_raster::{DistanceMode, SoftOptions, SoftRaster};
use std::sync::Mutex;

/// A Rust error as a Python `ValueError` with the crate's message.
fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn points(v: ArrayView2<f64>) -> Vec<[f64; 2]> {
    v.rows().into_iter().map(|r| [r[0], r[1]]).collect()
}

/// A row of a C-order array, in place.
fn row<'a>(r: &'a ndarray::ArrayView1<'_, f64>) -> &'a [f64] {
    r.as_slice()
        .expect("rows of a C-order array are contiguous")
}

fn faces_of(f: ArrayView2<i64>) -> Vec<[u32; 3]> {
    f.rows()
        .into_iter()
        .map(|r| [r[0] as u32, r[1] as u32, r[2] as u32])
        .collect()
}

fn raster_options(
    height: usize,
    width: usize,
    sigma: f64,
    epsilon: f64,
    max_faces: Option<usize>,
) -> SoftOptions {
    SoftOptions::DEFAULT
        .with_size(width, height)
        .with_sigma(sigma)
        .with_distance(DistanceMode::Euclidean)
        .with_epsilon(epsilon)
        .with_max_faces_per_pixel(max_faces)
}

/// One batch item's inputs: vertices (V, 2), faces (F, 3) and logits (F,).
struct Item {
    vertices: Vec<[f64; 2]>,
    faces: Vec<[u32; 3]>,
    logits: Vec<f64>,
}

fn items(v: ArrayView3<f64>, f: ArrayView3<i64>, l: ArrayView2<f64>) -> Vec<Item> {
    (0..v.shape()[0])
        .map(|b| Item {
            vertices: points(v.index_axis(ndarray::Axis(0), b)),
            // Shared faces arrive as a batch of one.
            faces: faces_of(f.index_axis(ndarray::Axis(0), if f.shape()[0] == 1 { 0 } else { b })),
            logits: l.row(b).to_vec(),
        })
        .collect()
}

/// The inputs of one batch, bit for bit, with the options they were rasterized with.
#[derive(PartialEq)]
struct BatchKey {
    opts: SoftOptions,
    vertices: Vec<u64>,
    faces: Vec<u32>,
    logits: Vec<u64>,
}

impl BatchKey {
    fn of(batch: &[Item], opts: SoftOptions) -> Self {
        BatchKey {
            opts,
            vertices: batch
                .iter()
                .flat_map(|it| it.vertices.iter().flatten().map(|v| v.to_bits()))
                .collect(),
            faces: batch
                .iter()
                .flat_map(|it| it.faces.iter().flatten().copied())
                .collect(),
            logits: batch
                .iter()
                .flat_map(|it| it.logits.iter().map(|v| v.to_bits()))
                .collect(),
        }
    }
}

/// The rasterizers of the last forward, kept for the backward of exactly those inputs
/// (autograd's order: a forward, then the backward of its inputs), so the backward does
/// not rasterize again. Anything else, a second backward included, rasterizes afresh: the
/// gradient is the same either way, only the time differs.
static LAST_FORWARD: Mutex<Option<(BatchKey, Vec<SoftRaster>)>> = Mutex::new(None);

/// Rasterizers a backward has finished with, reused by the next forward of the same options
/// (their buffers are already the image's size).
static SPARE: Mutex<Vec<SoftRaster>> = Mutex::new(Vec::new());

/// `n` rasterizers of `opts`: spare ones first, then new ones.
fn rasterizers(n: usize, opts: SoftOptions) -> Result<Vec<SoftRaster>, soft_raster::RasterError> {
    let mut spare = SPARE.lock().unwrap_or_else(|e| e.into_inner());
    spare.retain(|r| *r.options() == opts);
    let take = spare.len().min(n);
    let mut out: Vec<SoftRaster> = spare.drain(..take).collect();
    drop(spare);
    while out.len() < n {
        out.push(SoftRaster::new(opts)?);
    }
    Ok(out)
}

/// Returns rasterizers to [`SPARE`], which holds at most one batch's worth.
fn keep_spare(mut rasters: Vec<SoftRaster>) {
    let mut spare = SPARE.lock().unwrap_or_else(|e| e.into_inner());
    rasters.truncate(KEEP_MAX_PIXELS / rasters.first().map_or(1, |r| r.image().len().max(1)));
    *spare = rasters;
}

/// Batches of more pixels than this are not kept (their state would hold too much memory).
const KEEP_MAX_PIXELS: usize = 1 << 22;

/// Rasterizes every item and keeps the rasterizers in [`LAST_FORWARD`] for the backward
/// of the same inputs; `write` puts what the caller needs from item `b`'s finished
/// rasterizer into its `per_item` values of the result, in the same parallel pass (one
/// wake-up of the pool per call).
fn rasterize_and_keep(
    batch: &[Item],
    opts: SoftOptions,
    per_item: usize,
    write: impl Fn(usize, &SoftRaster, &mut [f64]) -> Result<(), soft_raster::RasterError> + Sync,
) -> Result<Vec<f64>, soft_raster::RasterError> {
    let mut rasters = rasterizers(batch.len(), opts)?;
    // Every rasterizer has a valid size (`rasterizers` fails otherwise), so `per_item` ≥ 1
    // whenever there is an item.
    let mut out = vec![0.0; batch.len() * per_item];
    batch
        .par_iter()
        .zip(rasters.par_iter_mut())
        .zip(out.par_chunks_mut(per_item.max(1)))
        .enumerate()
        .try_for_each(|(b, ((it, r), o))| {
            r.forward(&it.vertices, &it.faces, &it.logits)?;
            write(b, r, o)
        })?;
    if batch.len() * opts.width * opts.height <= KEEP_MAX_PIXELS {
        let key = BatchKey::of(batch, opts);
        let old = LAST_FORWARD
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .replace((key, rasters));
        // A forward whose backward never came: its rasterizers serve the next one.
        if let Some((_, r)) = old {
            keep_spare(r);
        }
    }
    Ok(out)
}

/// Where each item's `∂L/∂I` comes from in a backward.
enum ImageGrad<'a> {
    /// Given, one image per item.
    Given(Vec<&'a [f64]>),
    /// The soft IoU's: `∂(Σ_b w_b·IoU_b)/∂I_b` against each item's target row (one row
    /// shared by the batch when there is one).
    OfIou {
        targets: Vec<&'a [f64]>,
        weights: &'a [f64],
    },
}

/// `(∂L/∂vertices (B, V, 2), ∂L/∂logits (B, F))` of a batch: the last forward's rasterizers
/// when they are of these inputs (taken, so that a second backward rasterizes afresh),
/// otherwise each item is rasterized again.
fn backward_items(
    batch: &[Item],
    opts: SoftOptions,
    grad: &ImageGrad<'_>,
    nv: usize,
    nf: usize,
) -> Result<(Array3<f64>, Array2<f64>), soft_raster::RasterError> {
    let key = BatchKey::of(batch, opts);
    let kept = {
        let mut last = LAST_FORWARD.lock().unwrap_or_else(|e| e.into_inner());
        match last.take() {
            Some((k, r)) if k == key => Some(r),
            other => {
                *last = other;
                None
            }
        }
    };
    let mut rasters: Vec<Option<SoftRaster>> = match kept {
        Some(r) => r.into_iter().map(Some).collect(),
        None => (0..batch.len()).map(|_| None).collect(),
    };
    let b = batch.len();
    let (mut dv, mut dl) = (vec![[0.0; 2]; b * nv], vec![0.0; b * nf]);
    // With no vertices or no faces there is no gradient: the empty chunks end the zip
    // before any item, leaving the zeros.
    batch
        .par_iter()
        .zip(rasters.par_iter_mut())
        .zip(
            dv.par_chunks_mut(nv.max(1))
                .zip(dl.par_chunks_mut(nf.max(1))),
        )
        .enumerate()
        // One ∂IoU/∂I buffer per rayon job, not per item.
        .try_for_each_init(Vec::new, |d, (i, ((it, kept), (dv, dl)))| {
            if kept.is_none() {
                let mut r = SoftRaster::new(opts)?;
                r.forward(&it.vertices, &it.faces, &it.logits)?;
                *kept = Some(r);
            }
            let r = kept.as_mut().expect("a rasterizer per item");
            match grad {
                ImageGrad::Given(g) => r.backward(g[i], dv, dl),
                ImageGrad::OfIou { targets, weights } => {
                    let t = item_row(targets, i);
                    d.resize(t.len(), 0.0);
                    soft_raster::soft_iou_backward(r.image(), t, weights[i], d)?;
                    r.backward(d, dv, dl)
                }
            }
        })?;
    keep_spare(rasters.into_iter().flatten().collect());
    let dv = Array3::from_shape_vec((b, nv, 2), dv.into_iter().flatten().collect())
        .expect("B·V·2 values");
    let dl = Array2::from_shape_vec((b, nf), dl).expect("B·F values");
    Ok((dv, dl))
}

/// Item `i`'s row of `rows`: its own, or the one row a batch shares.
fn item_row<'a>(rows: &[&'a [f64]], i: usize) -> &'a [f64] {
    rows[if rows.len() == 1 { 0 } else { i }]
}

/// Rows of a C-order (N, H, W) array, one slice per item.
fn images<'a>(a: &'a ArrayView3<'_, f64>) -> Vec<&'a [f64]> {
    let n = a.shape()[1] * a.shape()[2];
    a.as_slice()
        .expect("C-contiguous")
        .chunks(n.max(1))
        .take(a.shape()[0])
        .collect()
}

/// Soft silhouettes of a batch: vertices (B, V, 2), faces (B or 1, F, 3), logits (B, F) →
/// images (B, H, W).
#[pyfunction]
#[pyo3(signature = (vertices, faces, logits, height, width, sigma, epsilon, max_faces=None))]
#[allow(clippy::too_many_arguments)]
fn soft_silhouette<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray3<'py, f64>,
    faces: PyReadonlyArray3<'py, i64>,
    logits: PyReadonlyArray2<'py, f64>,
    height: usize,
    width: usize,
    sigma: f64,
    epsilon: f64,
    max_faces: Option<usize>,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let batch = items(vertices.as_array(), faces.as_array(), logits.as_array());
    let opts = raster_options(height, width, sigma, epsilon, max_faces);
    let out = py.detach(|| -> Result<Array3<f64>, soft_raster::RasterError> {
        let flat = rasterize_and_keep(&batch, opts, height * width, |_, r, out| {
            out.copy_from_slice(r.image());
            Ok(())
        })?;
        Ok(Array3::from_shape_vec((batch.len(), height, width), flat).expect("B·H·W values"))
    });
    Ok(out.map_err(value_error)?.into_pyarray(py))
}

/// Backward of [`soft_silhouette`]: ∂L/∂images (B, H, W) → (∂L/∂vertices (B, V, 2),
/// ∂L/∂logits (B, F)). The last forward's per-pixel state is used when it is of the same
/// inputs ([`LAST_FORWARD`]); otherwise the forward is run again inside.
#[pyfunction]
#[pyo3(signature = (vertices, faces, logits, grad, sigma, epsilon, max_faces=None))]
#[allow(clippy::too_many_arguments)]
fn soft_silhouette_backward<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray3<'py, f64>,
    faces: PyReadonlyArray3<'py, i64>,
    logits: PyReadonlyArray2<'py, f64>,
    grad: PyReadonlyArray3<'py, f64>,
    sigma: f64,
    epsilon: f64,
    max_faces: Option<usize>,
) -> PyResult<(Bound<'py, PyArray3<f64>>, Bound<'py, PyArray2<f64>>)> {
    let g = grad.as_array();
    let opts = raster_options(g.shape()[1], g.shape()[2], sigma, epsilon, max_faces);
    // One image's ∂L/∂I per item, read in place (the Python layer passes C order).
    backward_arrays(
        py,
        &vertices,
        &faces,
        &logits,
        opts,
        ImageGrad::Given(images(&g)),
    )
}

/// The backward of a batch as numpy arrays `(∂L/∂vertices, ∂L/∂logits)`.
fn backward_arrays<'py>(
    py: Python<'py>,
    vertices: &PyReadonlyArray3<'py, f64>,
    faces: &PyReadonlyArray3<'py, i64>,
    logits: &PyReadonlyArray2<'py, f64>,
    opts: SoftOptions,
    grads: ImageGrad<'_>,
) -> PyResult<(Bound<'py, PyArray3<f64>>, Bound<'py, PyArray2<f64>>)> {
    let batch = items(vertices.as_array(), faces.as_array(), logits.as_array());
    let (nv, nf) = (vertices.as_array().shape()[1], logits.as_array().shape()[1]);
    let (dv, dl) = py
        .detach(|| backward_items(&batch, opts, &grads, nv, nf))
        .map_err(value_error)?;
    Ok((dv.into_pyarray(py), dl.into_pyarray(py)))
}

/// Soft IoU of each item's silhouette against its target: vertices (B, V, 2), faces (B or
/// 1, F, 3), logits (B, F), targets (B or 1, H, W) → (B,). The silhouettes stay in Rust.
#[pyfunction]
#[pyo3(signature = (vertices, faces, logits, target, sigma, epsilon, max_faces=None))]
#[allow(clippy::too_many_arguments)]
fn silhouette_iou<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray3<'py, f64>,
    faces: PyReadonlyArray3<'py, i64>,
    logits: PyReadonlyArray2<'py, f64>,
    target: PyReadonlyArray3<'py, f64>,
    sigma: f64,
    epsilon: f64,
    max_faces: Option<usize>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let batch = items(vertices.as_array(), faces.as_array(), logits.as_array());
    let t = target.as_array();
    let opts = raster_options(t.shape()[1], t.shape()[2], sigma, epsilon, max_faces);
    let targets = images(&t);
    let out = py.detach(|| -> Result<Vec<f64>, soft_raster::RasterError> {
        rasterize_and_keep(&batch, opts, 1, |b, r, out| {
            out[0] = soft_raster::soft_iou(r.image(), item_row(&targets, b))?;
            Ok(())
        })
    });
    Ok(Array1::from(out.map_err(value_error)?).into_pyarray(py))
}

/// Backward of [`silhouette_iou`]: ∂L/∂IoU (B,) → (∂L/∂vertices (B, V, 2), ∂L/∂logits
/// (B, F)), through the last forward's rasterizers as [`soft_silhouette_backward`].
#[pyfunction]
#[pyo3(signature = (vertices, faces, logits, target, grad, sigma, epsilon, max_faces=None))]
#[allow(clippy::too_many_arguments)]
fn silhouette_iou_backward<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray3<'py, f64>,
    faces: PyReadonlyArray3<'py, i64>,
    logits: PyReadonlyArray2<'py, f64>,
    target: PyReadonlyArray3<'py, f64>,
    grad: PyReadonlyArray1<'py, f64>,
    sigma: f64,
    epsilon: f64,
    max_faces: Option<usize>,
) -> PyResult<(Bound<'py, PyArray3<f64>>, Bound<'py, PyArray2<f64>>)> {
    let t = target.as_array();
    let opts = raster_options(t.shape()[1], t.shape()[2], sigma, epsilon, max_faces);
    let w = grad.as_array();
    let grads = ImageGrad::OfIou {
        targets: images(&t),
        weights: w.as_slice().expect("C-contiguous"),
    };
    backward_arrays(py, &vertices, &faces, &logits, opts, grads)
}

/// Soft IoU of each row of `pred` against the same row of `target` (both (B, N)).
#[pyfunction]
fn soft_iou<'py>(
    py: Python<'py>,
    pred: PyReadonlyArray2<'py, f64>,
    target: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (p, t) = (pred.as_array(), target.as_array());
    let out: Vec<f64> = py
        .detach(|| {
            (0..p.shape()[0])
                .into_par_iter()
                .map(|b| soft_raster::soft_iou(row(&p.row(b)), row(&t.row(b))))
                .collect::<Result<_, _>>()
        })
        .map_err(value_error)?;
    Ok(Array1::from(out).into_pyarray(py))
}

/// ∂(Σ_b w_b·IoU_b)/∂pred for weights `w` (B,): (B, N).
#[pyfunction]
fn soft_iou_backward<'py>(
    py: Python<'py>,
    pred: PyReadonlyArray2<'py, f64>,
    target: PyReadonlyArray2<'py, f64>,
    weight: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (p, t, w) = (pred.as_array(), target.as_array(), weight.as_array());
    let (b, n) = (p.shape()[0], p.shape()[1]);
    let mut out = vec![0.0; b * n];
    py.detach(|| {
        out.par_chunks_mut(n.max(1))
            .enumerate()
            .try_for_each(|(i, d)| {
                soft_raster::soft_iou_backward(row(&p.row(i)), row(&t.row(i)), w[i], d).map(|_| ())
            })
    })
    .map_err(value_error)?;
    Ok(Array2::from_shape_vec((b, n), out)
        .expect("B·N values")
        .into_pyarray(py))
}

/// The exact coverage mask of a mesh at the pixel centres of an (H, W) image.
#[pyfunction]
fn hard_mask<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
    height: usize,
    width: usize,
) -> PyResult<Bound<'py, PyArray2<bool>>> {
    let (v, f) = (points(vertices.as_array()), faces_of(faces.as_array()));
    let m = py
        .detach(|| soft_raster::hard_mask(&v, &f, None, width, height))
        .map_err(value_error)?;
    Ok(Array2::from_shape_vec((height, width), m)
        .expect("H·W values")
        .into_pyarray(py))
}

/// The Delaunay triangulation of (V, 2) points: CCW faces (F, 3).
#[pyfunction]
fn triangulate<'py>(
    py: Python<'py>,
    points_: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<i64>>> {
    let p = points(points_.as_array());
    let t = py
        .detach(|| soft_delaunay::triangulate(&p))
        .map_err(value_error)?;
    Ok(faces_array(t.faces()).into_pyarray(py))
}

fn faces_array(f: &[[u32; 3]]) -> Array2<i64> {
    Array2::from_shape_fn((f.len(), 3), |(i, k)| f[i][k] as i64)
}

fn score_options(flips: bool, k: usize, tau: f64) -> soft_delaunay::ScoreOptions {
    soft_delaunay::ScoreOptions::DEFAULT
        .with_candidates(if flips {
            soft_delaunay::CandidateSet::DelaunayAndFlips
        } else {
            soft_delaunay::CandidateSet::Delaunay
        })
        .with_k(k)
        .with_tau(tau)
}

/// Face scores of points (V, 2) with a surface matrix (V, V): a dict of `triangles`
/// (T, 3), `s_triag`, `s_surf` and `s` (T,).
#[pyfunction]
fn face_scores<'py>(
    py: Python<'py>,
    points_: PyReadonlyArray2<'py, f64>,
    surface: PyReadonlyArray2<'py, f64>,
    flips: bool,
    k: usize,
    tau: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let p = points(points_.as_array());
    let s: Vec<f64> = surface.as_array().iter().copied().collect();
    let mut fs = soft_delaunay::FaceScores::default();
    py.detach(|| fs.compute(&p, &s, score_options(flips, k, tau)))
        .map_err(value_error)?;
    let d = PyDict::new(py);
    d.set_item("triangles", faces_array(&fs.triangles).into_pyarray(py))?;
    d.set_item("s_triag", Array1::from(fs.s_triag).into_pyarray(py))?;
    d.set_item("s_surf", Array1::from(fs.s_surf).into_pyarray(py))?;
    d.set_item("s", Array1::from(fs.s).into_pyarray(py))?;
    Ok(d)
}

/// Backward of [`face_scores`]: ∂L/∂s (T,) → (∂L/∂points (V, 2), ∂L/∂surface (V, V)).
#[pyfunction]
fn face_scores_backward<'py>(
    py: Python<'py>,
    points_: PyReadonlyArray2<'py, f64>,
    surface: PyReadonlyArray2<'py, f64>,
    grad: PyReadonlyArray1<'py, f64>,
    flips: bool,
    k: usize,
    tau: f64,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
    let p = points(points_.as_array());
    let n = p.len();
    let s: Vec<f64> = surface.as_array().iter().copied().collect();
    let g = grad.as_slice()?.to_vec();
    let out = py.detach(|| {
        let mut fs = soft_delaunay::FaceScores::default();
        fs.compute(&p, &s, score_options(flips, k, tau))
            .map_err(|e| e.to_string())?;
        if g.len() != fs.triangles.len() {
            return Err(format!(
                "grad has {} values for the {} scored triangles",
                g.len(),
                fs.triangles.len()
            ));
        }
        let (mut dp, mut ds) = (vec![[0.0; 2]; n], vec![0.0; n * n]);
        fs.backward(&p, &g, &mut dp, &mut ds)
            .map_err(|e| e.to_string())?;
        Ok((dp, ds))
    });
    let (dp, ds) = out.map_err(value_error)?;
    let dp = Array2::from_shape_fn((n, 2), |(i, c)| dp[i][c]);
    let ds = Array2::from_shape_vec((n, n), ds).expect("V·V values");
    Ok((dp.into_pyarray(py), ds.into_pyarray(py)))
}

/// Knupp's shape quality of each face (F,).
#[pyfunction]
fn knupp_shape<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (v, f) = (points(vertices.as_array()), faces_of(faces.as_array()));
    let q: Vec<f64> = f
        .iter()
        .map(|t| mesh_metrics::knupp_shape(t.map(|i| v[i as usize])))
        .collect();
    Ok(Array1::from(q).into_pyarray(py))
}

/// ∂(Σ_f w_f·shape_f)/∂vertices (V, 2) for weights `w` (F,).
#[pyfunction]
fn knupp_shape_backward<'py>(
    py: Python<'py>,
    vertices: PyReadonlyArray2<'py, f64>,
    faces: PyReadonlyArray2<'py, i64>,
    weight: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let (v, f) = (points(vertices.as_array()), faces_of(faces.as_array()));
    let w = weight.as_array();
    let mut out = Array2::<f64>::zeros((v.len(), 2));
    for (t, &wt) in f.iter().zip(w.iter()) {
        let (_, g) = mesh_metrics::knupp_shape_grad(t.map(|i| v[i as usize]));
        for (corner, gc) in t.iter().zip(g) {
            out[[*corner as usize, 0]] += wt * gc[0];
            out[[*corner as usize, 1]] += wt * gc[1];
        }
    }
    Ok(out.into_pyarray(py))
}

/// A mesh of an (H, W) image in [0, 1] with `method` ("model", "classical", "refined"): a
/// dict of `vertices` (NDC), `vertices_px`, `faces` and the metrics the command line reports;
/// with `regions`, every distinct value a region, and `regions`, `region_values` instead of
/// the metrics. `colours` (H, W, 4) RGBA in place of the image: a colour label image, every
/// distinct colour a region, with `region_colours`.
#[pyfunction]
#[pyo3(signature = (image, method, max_vertices=None, min_angle=None, max_area=None, refined_sweeps=None, model=None, tolerance=None, regions=false, min_feature=None, colours=None, smooth_boundary=None))]
#[allow(clippy::too_many_arguments)]
fn mesh_image<'py>(
    py: Python<'py>,
    image: Option<PyReadonlyArray2<'py, f64>>,
    method: &str,
    max_vertices: Option<usize>,
    min_angle: Option<f64>,
    max_area: Option<f64>,
    refined_sweeps: Option<usize>,
    model: Option<&str>,
    tolerance: Option<f64>,
    regions: bool,
    min_feature: Option<usize>,
    colours: Option<PyReadonlyArray3<'py, u8>>,
    smooth_boundary: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let (native, rgba) = match (image, colours) {
        (Some(image), None) => {
            let im = image.as_array();
            let (height, width) = (im.shape()[0], im.shape()[1]);
            let native = NativeImage {
                width,
                height,
                pixels: im.iter().map(|&v| v as f32).collect(),
            };
            (native, None)
        }
        (None, Some(c)) => {
            let c = c.as_array();
            let (height, width) = (c.shape()[0], c.shape()[1]);
            if c.shape()[2] != 4 {
                return Err(value_error(format!(
                    "colours must be (H, W, 4), not {:?}",
                    c.shape()
                )));
            }
            let rgba: Vec<[u8; 4]> = c
                .rows()
                .into_iter()
                .map(|p| [p[0], p[1], p[2], p[3]])
                .collect();
            let native =
                meshformer::data::colour_picture(width, height, &rgba).map_err(value_error)?;
            (native, Some(rgba))
        }
        _ => return Err(value_error("give the image or its colours, not both")),
    };
    let (width, height) = (native.width, native.height);
    let method: Method = method.parse().map_err(value_error)?;
    let mut s = MeshSettings::new(method);
    if let Some(n) = max_vertices {
        s.classical = s.classical.with_max_vertices(n);
    }
    if let Some(deg) = min_angle {
        s = s.with_min_angle(deg);
    }
    if let Some(a) = max_area {
        s.classical = s.classical.with_max_area(a);
    }
    if let Some(n) = refined_sweeps {
        s.refined = s.refined.with_sweeps(n);
    }
    if let Some(t) = tolerance {
        s.classical = s.classical.with_tolerance(t);
    }
    s.regions = regions;
    s.min_feature = min_feature;
    s.smooth_boundary = smooth_boundary;
    let ck = match (method, model) {
        (Method::Model, name) => Some(load_model(name)?),
        _ => None,
    };
    let out = py.detach(|| {
        let mesh = match &rgba {
            Some(c) => meshformer::mesh_colour_regions(&native, c, &s)?,
            None => meshformer::mesh_native(
                &native,
                ck.as_ref().map(|c| (&c.model, c.params.as_slice())),
                &s,
            )?,
        };
        // The metrics are a silhouette's: a mesh of regions has none.
        let ev = if regions {
            None
        } else {
            let mut shapes = Vec::new();
            Some(meshformer::evaluate_mesh(
                &mesh,
                &native.pixels,
                width,
                height,
                &mut shapes,
            )?)
        };
        Ok::<_, meshformer::Error>((mesh, ev))
    });
    let (mesh, ev) = out.map_err(value_error)?;
    let d = PyDict::new(py);
    let n = mesh.vertices.len();
    let ndc = Array2::from_shape_fn((n, 2), |(i, c)| mesh.vertices[i][c]);
    let px = Array2::from_shape_fn((n, 2), |(i, c)| {
        meshformer::data::ndc_to_pixel(mesh.vertices[i], width, height)[c]
    });
    d.set_item("vertices", ndc.into_pyarray(py))?;
    d.set_item("vertices_px", px.into_pyarray(py))?;
    d.set_item("faces", faces_array(&mesh.faces).into_pyarray(py))?;
    match ev {
        Some(ev) => {
            d.set_item("pixel_accuracy", ev.accuracy)?;
            d.set_item("iou", ev.iou)?;
            d.set_item("genus_match", ev.genus_match)?;
            d.set_item("triangles", ev.triangles)?;
        }
        None => {
            let r: Vec<u32> = (0..mesh.faces.len()).map(|k| mesh.region(k)).collect();
            d.set_item("regions", r.into_pyarray(py))?;
            d.set_item("region_values", mesh.region_values.clone().into_pyarray(py))?;
            if rgba.is_some() {
                let n = mesh.region_colours.len();
                let c = Array2::from_shape_fn((n, 4), |(k, i)| mesh.region_colours[k][i]);
                d.set_item("region_colours", c.into_pyarray(py))?;
            }
        }
    }
    Ok(d)
}

/// The model's meshes of a batch of 28 × 28 images (B, 28, 28) in one forward pass: a list
/// of dicts of `vertices` (NDC), `faces` (visible), `all_faces` and `s_surf`.
#[pyfunction]
#[pyo3(signature = (images, model=None))]
fn predict<'py>(
    py: Python<'py>,
    images: PyReadonlyArray3<'py, f64>,
    model: Option<&str>,
) -> PyResult<Bound<'py, pyo3::types::PyList>> {
    let ck = load_model(model)?;
    let im = images.as_array();
    let flat: Vec<Vec<f32>> = im
        .outer_iter()
        .map(|m| m.iter().map(|&v| v as f32).collect())
        .collect();
    let meshes = py
        .detach(|| {
            let refs: Vec<&[f32]> = flat.iter().map(Vec::as_slice).collect();
            let mut cache = meshformer::ForwardCache::default();
            meshformer::predict_batch(&ck.model, &ck.params, &refs, &mut cache, false)
        })
        .map_err(value_error)?;
    let out = pyo3::types::PyList::empty(py);
    for m in meshes {
        let d = PyDict::new(py);
        let n = m.vertices.len();
        let v = Array2::from_shape_fn((n, 2), |(i, c)| m.vertices[i][c]);
        d.set_item("vertices", v.into_pyarray(py))?;
        d.set_item("faces", faces_array(&m.faces).into_pyarray(py))?;
        d.set_item("all_faces", faces_array(&m.all_faces).into_pyarray(py))?;
        d.set_item("s_surf", Array1::from(m.s_surf).into_pyarray(py))?;
        out.append(d)?;
    }
    Ok(out)
}

/// Ctrl-C reaches a run through its stop flag: Python's signal check after every step.
struct PyHooks<'a> {
    stop: &'a std::sync::atomic::AtomicBool,
}

impl meshformer::RunHooks for PyHooks<'_> {
    fn progress(&mut self, _p: &meshformer::Progress) {
        if Python::attach(|py| py.check_signals()).is_err() {
            self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        }
    }
}

/// A training run in directory `out`, with `meshformer train`'s semantics: a new run
/// refuses a directory that holds one unless `mode` is "restart"; "resume" continues it
/// exactly and refuses a changed definition by name. Returns how it ended.
#[pyfunction]
#[pyo3(signature = (out, mode, preset=None, steps=None, batch=None, train_n=None, lr=None, seed=None, side=None, window=None, init_from=None, eval_every=None, eval_n=None, checkpoint_every=None, minutes=None, stop_after=None, threads=None, data=None, view=None, warmup=None, quality=None, sigma=None, target=None, render=None, hole_weight=None, centre_weight=None))]
#[allow(clippy::too_many_arguments)]
fn train<'py>(
    py: Python<'py>,
    out: std::path::PathBuf,
    mode: &str,
    preset: Option<&str>,
    steps: Option<u64>,
    batch: Option<usize>,
    train_n: Option<usize>,
    lr: Option<f64>,
    seed: Option<u64>,
    side: Option<usize>,
    window: Option<usize>,
    init_from: Option<std::path::PathBuf>,
    eval_every: Option<u64>,
    eval_n: Option<usize>,
    checkpoint_every: Option<u64>,
    minutes: Option<f64>,
    stop_after: Option<u64>,
    threads: Option<usize>,
    data: Option<std::path::PathBuf>,
    view: Option<usize>,
    warmup: Option<u64>,
    quality: Option<f64>,
    sigma: Option<f64>,
    target: Option<&str>,
    render: Option<usize>,
    hole_weight: Option<f64>,
    centre_weight: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    use meshformer::{Cadence, RunDefinition, RunEnd, RunLength, RunRequest, StartMode};
    let mode = match mode {
        "new" => StartMode::New,
        "resume" => StartMode::Resume,
        "restart" => StartMode::Restart,
        m => {
            return Err(value_error(format!(
                "mode must be new, resume or restart, not {m:?}"
            )));
        }
    };
    let mut d = RunDefinition::default();
    d.preset = preset.map(str::parse).transpose().map_err(value_error)?;
    d.batch = batch;
    d.train_n = train_n;
    d.lr = lr;
    d.seed = seed;
    d.side = side;
    d.window = window.map(Some);
    d.view = view;
    d.render = render;
    d.init_from = init_from;
    d.warmup = warmup;
    d.quality = quality;
    d.hole_weight = hole_weight;
    d.centre_weight = centre_weight;
    d.sigma = sigma;
    d.target = target.map(str::parse).transpose().map_err(value_error)?;
    let mut length = RunLength::default();
    length.steps = steps;
    length.minutes = minutes;
    length.stop_after = stop_after;
    let mut cadence = Cadence::DEFAULT;
    cadence.eval_every = eval_every.unwrap_or(cadence.eval_every);
    cadence.eval_n = eval_n.unwrap_or(cadence.eval_n);
    cadence.checkpoint_every = checkpoint_every.unwrap_or(cadence.checkpoint_every);
    let mut req = RunRequest::new(out)
        .with_mode(mode)
        .with_definition(d)
        .with_length(length)
        .with_cadence(cadence);
    req.threads = threads;
    req.mnist = data;
    let stop = std::sync::atomic::AtomicBool::new(false);
    let end = py
        .detach(|| meshformer::train(&req, &mut PyHooks { stop: &stop }, &stop))
        .map_err(value_error)?;
    let r = PyDict::new(py);
    let (how, step, checkpoint) = match end {
        RunEnd::Finished { step, checkpoint } => ("finished", step, Some(checkpoint)),
        RunEnd::Stopped { step, checkpoint } => ("stopped", step, Some(checkpoint)),
        RunEnd::Interrupted { step, checkpoint } => ("interrupted", step, Some(checkpoint)),
        RunEnd::AlreadyComplete { step } => ("already_complete", step, None),
        _ => ("ended", 0, None),
    };
    r.set_item("end", how)?;
    r.set_item("step", step)?;
    r.set_item("checkpoint", checkpoint.map(|c| c.display().to_string()))?;
    Ok(r)
}

fn load_model(name: Option<&str>) -> PyResult<meshformer::checkpoint::Checkpoint> {
    match name {
        None => meshformer::checkpoint::shipped(),
        Some(spec) => meshformer::checkpoint::named_or_file(std::path::Path::new(spec)),
    }
    .map_err(value_error)
}

/// The Rust core of the `meshformer` package.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(soft_silhouette, m)?)?;
    m.add_function(wrap_pyfunction!(soft_silhouette_backward, m)?)?;
    m.add_function(wrap_pyfunction!(silhouette_iou, m)?)?;
    m.add_function(wrap_pyfunction!(silhouette_iou_backward, m)?)?;
    m.add_function(wrap_pyfunction!(soft_iou, m)?)?;
    m.add_function(wrap_pyfunction!(soft_iou_backward, m)?)?;
    m.add_function(wrap_pyfunction!(hard_mask, m)?)?;
    m.add_function(wrap_pyfunction!(triangulate, m)?)?;
    m.add_function(wrap_pyfunction!(face_scores, m)?)?;
    m.add_function(wrap_pyfunction!(face_scores_backward, m)?)?;
    m.add_function(wrap_pyfunction!(knupp_shape, m)?)?;
    m.add_function(wrap_pyfunction!(knupp_shape_backward, m)?)?;
    m.add_function(wrap_pyfunction!(mesh_image, m)?)?;
    m.add_function(wrap_pyfunction!(predict, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    Ok(())
}
