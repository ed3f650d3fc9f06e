//! The loss path of one sample (paper §3.2): vertices → triangulation and face scores
//! (soft-delaunay) → soft render (soft-raster) → 1 − soft IoU against the input upsampled to
//! the render size; and its backward into the vertices and S.
//!
//! Imports: the model and the error.

use crate::error::Error;
use crate::model::geometry_head::SurfacePair;
use crate::model::layers::ensure;
use crate::model::real::Real;
use crate::model::{ForwardCache, Model};
use ndarray::{Array2, ArrayView2, ArrayViewMut2, s};
use serde::{Deserialize, Serialize};
use soft_delaunay::{CandidateSet, FaceScores, ScoreOptions};
use soft_raster::{
    DistanceMode, SoftOptions, SoftRaster, resample_bilinear_into, soft_iou_backward,
    soft_iou_weighted_backward,
};

/// Geometry settings of the loss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LossConfig {
    /// Render side (56).
    pub render: usize,
    /// Distance temperature γ_d of the rasterizer (Euclidean NDC units).
    pub sigma: f64,
    /// Culling threshold ε of the rasterizer.
    pub epsilon: f64,
    /// τ turning s_triag into a logit.
    pub tau: f64,
    /// Neighbourhood size K of the inclusion score.
    pub k: usize,
    /// Render the flipped-diagonal candidates too.
    pub flips: bool,
    /// Weight λ of the mesh-quality term `λ·mean_{Delaunay faces}(1 − f_shape)` (0: off).
    #[serde(default)]
    pub quality: f64,
    /// What the render is compared with: the input's grey values or its ink.
    #[serde(default)]
    pub target: LossTarget,
    /// Extra weight `h` of the paper inside the digit's holes: each render pixel whose
    /// input pixel is paper not 4-connected to the frame counts `1 + h` times in the soft
    /// IoU (see [`weight_of`]); 0, the default, is the plain soft IoU.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub hole_weight: f64,
    /// Weight μ of the centre term `μ·mean_c softplus(−y_c·s_f(c))` over the input's
    /// pixel centres `c`: `y_c` is 1 where the pixel is ink, −1 where paper, and `f(c)`
    /// the Delaunay face whose inside `c` is (`soft_raster::centre_faces_into`; a centre
    /// outside the triangulation adds nothing), so each term is the binary cross-entropy
    /// of that face's opacity against the pixel: the hard decision that evaluation makes
    /// at the centre. The soft render blurs over faces smaller than its σ, so a stroke can
    /// hold a face switched off, a hole at one centre, that no render pixel sees; this term
    /// sees it. 0, the default, leaves it out (see [`centres_of`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub centre_weight: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// What the soft render is compared with, at the render size.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LossTarget {
    /// The input upsampled bilinearly (the paper's).
    #[default]
    Grey,
    /// That upsampled input thresholded at [`INK_LEVEL`]: 1 where it is at least the
    /// level, else 0. Against grey values, soft IoU rewards covering a pixel of value `t`
    /// when `t / (1 − t)` exceeds the IoU reached, so a sharp render spreads over pixels
    /// well below the level; against the level set itself its optimum is that set.
    Binary,
    /// Each input pixel's ink (value at least [`INK_LEVEL`]) over its own square of the
    /// render: what evaluation counts at the input's pixel centres, with the boundary
    /// half-way between an ink centre and a paper one.
    Pixels,
    /// [`LossTarget::Binary`]'s level set, with every render pixel whose centre lies within
    /// a quarter of an input pixel of an input pixel's centre (in both axes) set to that
    /// pixel's ink: the smooth boundary that evaluation at a finer size counts, with each
    /// input centre still on its own side. At a render of four times the input (112 for
    /// 28) that is the middle 2 × 2 of each pixel's 4 × 4; at twice it, no render centre is
    /// that close and the target is `binary`'s.
    Centred,
}

impl LossTarget {
    /// Every target.
    pub const ALL: [LossTarget; 4] = [
        LossTarget::Grey,
        LossTarget::Binary,
        LossTarget::Pixels,
        LossTarget::Centred,
    ];

    /// Its name (as in checkpoints and on the command line).
    pub fn name(self) -> &'static str {
        match self {
            LossTarget::Grey => "grey",
            LossTarget::Binary => "binary",
            LossTarget::Pixels => "pixels",
            LossTarget::Centred => "centred",
        }
    }
}

crate::error::named!(LossTarget, "loss target");

/// The ink level of evaluation (an input value at least this is ink) and of
/// [`LossTarget::Binary`].
pub const INK_LEVEL: f64 = 0.5;

impl Default for LossConfig {
    /// The reference recipe: 56×56, γ_d = 1e-2, τ = 1e-2, K = 8, Delaunay faces only.
    fn default() -> Self {
        LossConfig {
            render: 56,
            sigma: 1e-2,
            epsilon: 1e-4,
            tau: 1e-2,
            k: 8,
            flips: false,
            quality: 0.0,
            target: LossTarget::Grey,
            hole_weight: 0.0,
            centre_weight: 0.0,
        }
    }
}

impl LossConfig {
    /// Refuses, naming it, a weight that is negative or not finite (the quality term's
    /// λ, the hole weight, the centre term's μ).
    ///
    /// ```
    /// use meshformer::loss::LossConfig;
    /// let mut cfg = LossConfig::default();
    /// assert!(cfg.validate().is_ok());
    /// cfg.hole_weight = f64::NAN;
    /// assert!(cfg.validate().unwrap_err().to_string().starts_with("hole_weight is NaN"));
    /// ```
    pub fn validate(&self) -> Result<(), Error> {
        for (what, got) in [
            ("quality", self.quality),
            ("hole_weight", self.hole_weight),
            ("centre_weight", self.centre_weight),
        ] {
            if !(got.is_finite() && got >= 0.0) {
                return Err(Error::InvalidValue {
                    what,
                    got,
                    expected: "a finite number at least 0",
                });
            }
        }
        Ok(())
    }

    /// The rasterizer options.
    pub fn raster(&self) -> SoftOptions {
        SoftOptions::DEFAULT
            .with_size(self.render, self.render)
            .with_sigma(self.sigma)
            .with_distance(DistanceMode::Euclidean)
            .with_epsilon(self.epsilon)
            .with_max_faces_per_pixel(None)
    }
    /// The score options.
    pub fn scores(&self) -> ScoreOptions {
        ScoreOptions::DEFAULT
            .with_candidates(if self.flips {
                CandidateSet::DelaunayAndFlips
            } else {
                CandidateSet::Delaunay
            })
            .with_k(self.k)
            .with_tau(self.tau)
    }
}

/// Reusable buffers of one worker.
#[derive(Debug, Clone)]
pub struct Workspace {
    raster: SoftRaster,
    scores: FaceScores,
    points: Vec<[f64; 2]>,
    surface: Vec<f64>,
    d_image: Vec<f64>,
    d_vr: Vec<[f64; 2]>,
    d_vs: Vec<[f64; 2]>,
    d_logits: Vec<f64>,
    d_surface: Vec<f64>,
    /// The Delaunay face of each input pixel centre (the centre term's).
    centre_face: Vec<Option<u32>>,
}

impl Workspace {
    /// Buffers for the given loss configuration.
    pub fn new(cfg: &LossConfig) -> Result<Self, Error> {
        Ok(Workspace {
            raster: SoftRaster::new(cfg.raster())?,
            scores: FaceScores::default(),
            points: Vec::new(),
            surface: Vec::new(),
            d_image: Vec::new(),
            d_vr: Vec::new(),
            d_vs: Vec::new(),
            d_logits: Vec::new(),
            d_surface: Vec::new(),
            centre_face: Vec::new(),
        })
    }

    /// The soft render of the last sample.
    pub fn render(&self) -> &[f64] {
        self.raster.image()
    }
    /// Face scores of the last sample.
    pub fn scores(&self) -> &FaceScores {
        &self.scores
    }
}

/// Per-sample statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SampleStats {
    /// Soft IoU.
    pub iou: f64,
    /// Delaunay faces with face score s > 0.
    pub visible: usize,
    /// Delaunay faces.
    pub faces: usize,
    /// (face, pixel) pairs the rasterizer kept.
    pub pairs: usize,
    /// Mean Knupp shape of the Delaunay faces.
    pub shape: f64,
    /// The centre term's mean cross-entropy (without μ; 0 when the term is off).
    pub centre: f64,
}

/// The target of an image under `cfg` at the render size: the input upsampled (bilinear,
/// half-pixel centres), thresholded for [`LossTarget::Binary`]; for
/// [`LossTarget::Pixels`], each input pixel's ink over its own square; for
/// [`LossTarget::Centred`], the thresholded one with each input centre's neighbourhood set
/// to its pixel's ink.
///
/// ```
/// use meshformer::loss::{LossConfig, LossTarget, target_of};
/// let image: Vec<f32> = (0..28 * 28).map(|i| (i % 28) as f32 / 27.0).collect();
/// let mut cfg = LossConfig::default();
/// let grey = target_of(&image, 28, &cfg)?;
/// cfg.target = LossTarget::Binary;
/// let ink = target_of(&image, 28, &cfg)?;
/// assert_eq!(grey.len(), 56 * 56);
/// assert!(grey.iter().zip(&ink).all(|(&g, &b)| b == if g >= 0.5 { 1.0 } else { 0.0 }));
/// // Each input pixel's ink over its 2 × 2 render pixels: columns 14 and up are ink.
/// cfg.target = LossTarget::Pixels;
/// let pixels = target_of(&image, 28, &cfg)?;
/// assert!(pixels.iter().enumerate().all(|(k, &v)| v == if k % 56 >= 28 { 1.0 } else { 0.0 }));
/// // One faint stroke pixel (0.6) among paper: the level set at 112 misses it, the
/// // centred target keeps the middle 2 × 2 of its 4 × 4.
/// let mut dot = vec![0.0f32; 28 * 28];
/// dot[10 * 28 + 10] = 0.6;
/// cfg.render = 112;
/// cfg.target = LossTarget::Binary;
/// assert!(target_of(&dot, 28, &cfg)?.iter().all(|&v| v == 0.0));
/// cfg.target = LossTarget::Centred;
/// let centred = target_of(&dot, 28, &cfg)?;
/// let inked: Vec<usize> = (0..112 * 112).filter(|&k| centred[k] == 1.0).collect();
/// assert_eq!(inked, [41 * 112 + 41, 41 * 112 + 42, 42 * 112 + 41, 42 * 112 + 42]);
/// # Ok::<(), meshformer::Error>(())
/// ```
pub fn target_of(image: &[f32], side: usize, cfg: &LossConfig) -> Result<Vec<f64>, Error> {
    let (mut src, mut out) = (Vec::new(), Vec::new());
    target_into(image, side, cfg, &mut src, &mut out)?;
    Ok(out)
}

/// [`target_of`] into reused buffers (`src` holds the image in f64).
fn target_into(
    image: &[f32],
    side: usize,
    cfg: &LossConfig,
    src: &mut Vec<f64>,
    out: &mut Vec<f64>,
) -> Result<(), Error> {
    src.clear();
    src.extend(image.iter().map(|&v| v as f64));
    let render = cfg.render;
    // The resampling also checks the sizes for every target.
    resample_bilinear_into(src, side, side, render, render, out)?;
    let ink = |v: f64| if v >= INK_LEVEL { 1.0 } else { 0.0 };
    match cfg.target {
        LossTarget::Grey => {}
        LossTarget::Binary => out.iter_mut().for_each(|v| *v = ink(*v)),
        LossTarget::Pixels => {
            for (k, v) in out.iter_mut().enumerate() {
                *v = ink(src[input_pixel(k, side, render)]);
            }
        }
        LossTarget::Centred => {
            // Render index `i`'s centre in input pixels, and the input pixel it lies in if
            // within a quarter pixel of that pixel's centre.
            let near = |i: usize| {
                let x = (i as f64 + 0.5) * side as f64 / render as f64;
                let p = x.floor();
                ((x - p - 0.5).abs() < 0.25).then_some(p as usize)
            };
            let near: Vec<Option<usize>> = (0..render).map(near).collect();
            for (k, v) in out.iter_mut().enumerate() {
                match (near[k / render], near[k % render]) {
                    (Some(r), Some(c)) => *v = ink(src[r * side + c]),
                    _ => *v = ink(*v),
                }
            }
        }
    }
    Ok(())
}

/// The soft IoU's pixel weights of an image under `cfg` at the render size: `1 +
/// cfg.hole_weight` where the render pixel lies in a hole pixel of the input (a pixel below
/// [`INK_LEVEL`] not 4-connected to the frame through such pixels: paper enclosed by
/// 8-connected ink, as evaluation counts holes), else 1; empty when `cfg.hole_weight` is 0
/// (the plain IoU). Covering a hole costs more than covering other paper, so a model that
/// closes holes pays for it in proportion.
///
/// ```
/// use meshformer::loss::{LossConfig, weight_of};
/// // A ring: ink on the border of a 5 × 5 square, its middle pixel paper (a hole).
/// let mut image = vec![0.0f32; 28 * 28];
/// for r in 10..15 {
///     for c in 10..15 {
///         image[r * 28 + c] = if (r, c) == (12, 12) { 0.0 } else { 1.0 };
///     }
/// }
/// let mut cfg = LossConfig::default();
/// assert!(weight_of(&image, 28, &cfg)?.is_empty());
/// cfg.hole_weight = 3.0;
/// let w = weight_of(&image, 28, &cfg)?;
/// // The hole's pixel covers render pixels 24..26 in both axes at 56.
/// let heavy: Vec<usize> = (0..56 * 56).filter(|&k| w[k] == 4.0).collect();
/// assert_eq!(heavy, [24 * 56 + 24, 24 * 56 + 25, 25 * 56 + 24, 25 * 56 + 25]);
/// assert!(w.iter().all(|&v| v == 1.0 || v == 4.0));
/// # Ok::<(), meshformer::Error>(())
/// ```
pub fn weight_of(image: &[f32], side: usize, cfg: &LossConfig) -> Result<Vec<f64>, Error> {
    let (mut flood, mut out) = (Flood::default(), Vec::new());
    weight_into(image, side, cfg, &mut flood, &mut out)?;
    Ok(out)
}

/// The centre term's labels of an image under `cfg`: per input pixel (row-major, `side ×
/// side`) 1 where it is ink (at least [`INK_LEVEL`]), −1 where paper; empty when
/// `cfg.centre_weight` is 0 (the term off).
///
/// ```
/// use meshformer::loss::{LossConfig, centres_of};
/// let mut image = vec![0.0f32; 28 * 28];
/// image[5] = 0.5;
/// let mut cfg = LossConfig::default();
/// assert!(centres_of(&image, 28, &cfg)?.is_empty());
/// cfg.centre_weight = 0.1;
/// let y = centres_of(&image, 28, &cfg)?;
/// assert_eq!((y.len(), y[5], y[4]), (28 * 28, 1.0, -1.0));
/// assert!(centres_of(&image[1..], 28, &cfg).is_err());
/// # Ok::<(), meshformer::Error>(())
/// ```
pub fn centres_of(image: &[f32], side: usize, cfg: &LossConfig) -> Result<Vec<f64>, Error> {
    let mut out = Vec::new();
    centres_into(image, side, cfg, &mut out)?;
    Ok(out)
}

/// [`centres_of`] into a reused buffer.
fn centres_into(
    image: &[f32],
    side: usize,
    cfg: &LossConfig,
    out: &mut Vec<f64>,
) -> Result<(), Error> {
    if !term_on(cfg.centre_weight, image, side, cfg, out)? {
        return Ok(());
    }
    let label = |v: f32| if v as f64 >= INK_LEVEL { 1.0 } else { -1.0 };
    out.extend(image.iter().map(|&v| label(v)));
    Ok(())
}

/// Clears `out`, the buffer of a term of weight `weight`, and says whether the term is on
/// (a weight other than 0), after checking the config and that the image is `side × side`.
fn term_on(
    weight: f64,
    image: &[f32],
    side: usize,
    cfg: &LossConfig,
    out: &mut Vec<f64>,
) -> Result<bool, Error> {
    out.clear();
    if weight == 0.0 {
        return Ok(false);
    }
    cfg.validate()?;
    if image.len() != side * side {
        return Err(Error::Length {
            what: "image pixels",
            got: image.len(),
            expected: side * side,
            of: "the model's view",
        });
    }
    Ok(true)
}

/// The buffers of [`weight_into`]'s flood from the frame, reused across samples.
#[derive(Debug, Clone, Default)]
struct Flood {
    /// Pixels to visit.
    stack: Vec<u32>,
    /// Paper reached from the frame.
    reached: Vec<bool>,
}

/// The input pixel (row-major, `side × side`) that render pixel `k` (`render × render`)
/// lies in.
fn input_pixel(k: usize, side: usize, render: usize) -> usize {
    (k / render * side / render) * side + k % render * side / render
}

/// [`weight_of`] into reused buffers.
fn weight_into(
    image: &[f32],
    side: usize,
    cfg: &LossConfig,
    flood: &mut Flood,
    out: &mut Vec<f64>,
) -> Result<(), Error> {
    if !term_on(cfg.hole_weight, image, side, cfg, out)? {
        return Ok(());
    }
    // Flood the paper from the frame, 4-connected (each pixel pushed once).
    let paper = |k: usize| (image[k] as f64) < INK_LEVEL;
    let Flood {
        stack: seen,
        reached,
    } = flood;
    reached.clear();
    reached.resize(side * side, false);
    seen.clear();
    for k in 0..side * side {
        let (r, c) = (k / side, k % side);
        let edge = r == 0 || c == 0 || r + 1 == side || c + 1 == side;
        if edge && paper(k) {
            reached[k] = true;
            seen.push(k as u32);
        }
    }
    while let Some(k) = seen.pop() {
        let (k, r, c) = (k as usize, k as usize / side, k as usize % side);
        let next = [
            (r > 0).then(|| k - side),
            (r + 1 < side).then(|| k + side),
            (c > 0).then(|| k - 1),
            (c + 1 < side).then(|| k + 1),
        ];
        for m in next.into_iter().flatten() {
            if !reached[m] && paper(m) {
                reached[m] = true;
                seen.push(m as u32);
            }
        }
    }
    let render = cfg.render;
    let heavy = 1.0 + cfg.hole_weight;
    out.extend((0..render * render).map(|k| {
        let m = input_pixel(k, side, render);
        if paper(m) && !reached[m] { heavy } else { 1.0 }
    }));
    Ok(())
}

/// What one sample's loss compares the mesh with: the render's `target` ([`target_of`]),
/// its pixel weights `weight` ([`weight_of`]; empty: the plain soft IoU) and the centre
/// term's labels `centres` ([`centres_of`]; empty: the term off).
#[derive(Debug, Clone, Copy)]
pub struct Against<'a> {
    /// The render's target.
    pub target: &'a [f64],
    /// The soft IoU's pixel weights.
    pub weight: &'a [f64],
    /// The input centres' labels.
    pub centres: &'a [f64],
}

/// Loss forward of one sample given the model output (vertices n × 2, S n × n) against
/// `with`: returns its stats; the render and scores stay in `ws` for [`loss_backward`].
pub fn loss_forward<T: Real>(
    vertices: ArrayView2<T>,
    surface: ArrayView2<T>,
    with: Against,
    cfg: &LossConfig,
    ws: &mut Workspace,
) -> Result<SampleStats, Error> {
    loss_geometry(vertices, cfg, ws)?;
    ws.surface.clear();
    ws.surface.extend(surface.iter().map(|v| v.f64()));
    ws.scores.compute_surface(&ws.surface, ws.points.len())?;
    loss_render(with, ws)
}

/// The part of [`loss_forward`] that needs only the vertices: triangulation, candidates
/// and `s_triag`. The candidates (`ws.scores().triangles`) say where S is needed.
fn loss_geometry<T: Real>(
    vertices: ArrayView2<T>,
    cfg: &LossConfig,
    ws: &mut Workspace,
) -> Result<(), Error> {
    ws.points.clear();
    ws.points.extend(
        vertices
            .rows()
            .into_iter()
            .map(|r| [r[0].f64(), r[1].f64()]),
    );
    ws.scores.compute_geometry(&ws.points, cfg.scores())?;
    Ok(())
}

/// The rest of [`loss_forward`], after the surface and face scores: render, soft IoU
/// (weighted unless `weight` is empty), the centre term (unless `centres` is empty).
fn loss_render(with: Against, ws: &mut Workspace) -> Result<SampleStats, Error> {
    let Against {
        target,
        weight,
        centres,
    } = with;
    let faces = ws.scores.triangulation.faces().len();
    ws.raster
        .forward(&ws.points, &ws.scores.triangles, &ws.scores.s)?;
    let iou = if weight.is_empty() {
        soft_raster::soft_iou(ws.raster.image(), target)?
    } else {
        soft_raster::soft_iou_weighted(ws.raster.image(), target, weight)?
    };
    let visible = ws.scores.s[..faces].iter().filter(|&&s| s > 0.0).count();
    let shape = ws
        .scores
        .triangulation
        .faces()
        .iter()
        .map(|f| mesh_metrics::knupp_shape(f.map(|i| ws.points[i as usize])))
        .sum::<f64>()
        / faces.max(1) as f64;
    let centre = centre_term(centres, ws)?;
    Ok(SampleStats {
        iou,
        visible,
        faces,
        pairs: ws.raster.pair_count(),
        shape,
        centre,
    })
}

/// The centre term's mean `softplus(−y_c·s_f(c))` over the input's centres `c` (labels
/// `centres`, `side × side`), filing each centre's Delaunay face in `ws.centre_face` for
/// the backward; 0 without labels.
fn centre_term(centres: &[f64], ws: &mut Workspace) -> Result<f64, Error> {
    ws.centre_face.clear();
    if centres.is_empty() {
        return Ok(0.0);
    }
    let side = centres.len().isqrt();
    if side * side != centres.len() {
        return Err(Error::Length {
            what: "centre labels",
            got: centres.len(),
            expected: side * side,
            of: "a square view (a square number of labels: the nearest below)",
        });
    }
    let faces = ws.scores.triangulation.faces();
    soft_raster::centre_faces_into(&ws.points, faces, side, side, &mut ws.centre_face)?;
    let s = &ws.scores.s;
    let sum: f64 = (ws.centre_face.iter().zip(centres))
        .filter_map(|(f, &y)| f.map(|f| softplus(-y * s[f as usize])))
        .sum();
    Ok(sum / centres.len() as f64)
}

/// `ln(1 + eˣ)`, without overflow.
fn softplus(x: f64) -> f64 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// Backward of the loss `scale · (IoU − λ·mean(1 − f_shape) − μ·centre term)` (use
/// `scale = −1/B` for the batch loss `1 − mean IoU + λ·mean quality penalty + μ·mean
/// centre term`) against the `with` of the forward: returns `∂L/∂vertices` (n × 2) and
/// `∂L/∂S` (n × n).
pub fn loss_backward<T: Real>(
    with: Against,
    scale: f64,
    cfg: &LossConfig,
    ws: &mut Workspace,
) -> Result<(Array2<T>, Array2<T>), Error> {
    let n = ws.points.len();
    let (mut dv, mut ds) = (Array2::zeros((n, 2)), Array2::zeros((n, n)));
    loss_backward_ws(with, scale, cfg, ws, true)?;
    write_dv(ws, dv.view_mut());
    for (v, &d) in ds.iter_mut().zip(&ws.d_surface) {
        *v = T::of(d);
    }
    Ok((dv, ds))
}

/// `∂L/∂vertices` from the workspace's raster and score gradients.
fn write_dv<T: Real>(ws: &Workspace, mut dv: ArrayViewMut2<T>) {
    for ((i, c), v) in dv.indexed_iter_mut() {
        *v = T::of(ws.d_vr[i][c] + ws.d_vs[i][c]);
    }
}

/// The loss backward into the workspace: raster and score gradients (`d_vr`, `d_vs`) and
/// in `d_surface` `∂L/∂S`, the `n × n` matrix if `dense`, else `∂L/∂s_surf` per candidate
/// (the gradient of each of its edges' S, after [`FaceScores::compute_surface_edges`]).
fn loss_backward_ws(
    with: Against,
    scale: f64,
    cfg: &LossConfig,
    ws: &mut Workspace,
    dense: bool,
) -> Result<(), Error> {
    let Against {
        target,
        weight,
        centres,
    } = with;
    let n = ws.points.len();
    let npix = target.len();
    ws.d_image.resize(npix, 0.0);
    if weight.is_empty() {
        soft_iou_backward(ws.raster.image(), target, scale, &mut ws.d_image)?;
    } else {
        soft_iou_weighted_backward(ws.raster.image(), target, weight, scale, &mut ws.d_image)?;
    }
    ws.d_vr.resize(n, [0.0; 2]);
    ws.d_logits.resize(ws.scores.triangles.len(), 0.0);
    ws.raster
        .backward(&ws.d_image, &mut ws.d_vr, &mut ws.d_logits)?;
    if !centres.is_empty() {
        // L_c = μ/P·Σ softplus(−y·s) ⇒ ∂L_c/∂s = −μ/P·y·σ(−y·s), times −scale (the face a
        // centre lies in is constant between the triangulation's changes).
        let w = scale * cfg.centre_weight / centres.len() as f64;
        for (f, &y) in ws.centre_face.iter().zip(centres) {
            if let Some(f) = *f {
                let f = f as usize;
                ws.d_logits[f] += w * y * soft_raster::sigmoid(-y * ws.scores.s[f]);
            }
        }
    }
    ws.d_vs.resize(n, [0.0; 2]);
    if dense {
        ws.d_surface.resize(n * n, 0.0);
        ws.scores
            .backward(&ws.points, &ws.d_logits, &mut ws.d_vs, &mut ws.d_surface)?;
    } else {
        let d_surf = ws
            .scores
            .backward_edges(&ws.points, &ws.d_logits, &mut ws.d_vs)?;
        ws.d_surface.clear();
        ws.d_surface.extend_from_slice(d_surf);
    }
    if cfg.quality > 0.0 {
        // L_q = λ·mean(1 − f) ⇒ ∂L_q/∂p = −λ/m · ∂f/∂p, times the batch factor −scale.
        let faces = ws.scores.triangulation.faces();
        let w = scale * cfg.quality / faces.len().max(1) as f64;
        for f in faces {
            let (_, g) = mesh_metrics::knupp_shape_grad(f.map(|i| ws.points[i as usize]));
            for (c, &i) in f.iter().enumerate() {
                ws.d_vs[i as usize][0] += w * g[c][0];
                ws.d_vs[i as usize][1] += w * g[c][1];
            }
        }
    }
    Ok(())
}

/// Forward, loss and backward of one sample (the model's `image × image`); adds
/// `scale·∂IoU/∂params` into `grads`. A batch of one of [`batch_step`].
pub fn sample_step<T: Real>(
    model: &Model,
    params: &[T],
    grads: &mut [T],
    image: &[f32],
    scale: f64,
    bufs: &mut StepBuffers<T>,
) -> Result<SampleStats, Error> {
    bufs.stats.clear();
    batch_step(model, params, grads, &[image], scale, bufs)?;
    Ok(bufs.stats[0])
}

/// Everything [`batch_step`] writes besides the gradient, reused across steps: the loss's
/// geometry and its buffers, the model's activations, and each sample's statistics.
#[derive(Debug, Clone)]
pub struct StepBuffers<T> {
    /// The loss's geometry.
    pub cfg: LossConfig,
    /// The loss's buffers (render, scores and their gradients) of the last sample.
    pub ws: Workspace,
    /// The statistics of every sample since the caller last cleared them, in order.
    pub stats: Vec<SampleStats>,
    /// Activations and gradients of the model.
    pub model: ForwardCache<T>,
    d_vertices: Array2<T>,
    /// The candidates' distinct edges, where S is evaluated, and for each candidate edge
    /// (three per candidate) its index among them.
    pairs: Vec<SurfacePair>,
    slots: Vec<u32>,
    edge_sort: Vec<(u32, u32, u32)>,
    d_pairs: Vec<T>,
    d_pair_sums: Vec<f64>,
    /// The image in f64, its upsampled target, its pixel weights, its centre labels and
    /// the flood's buffers.
    src: Vec<f64>,
    target: Vec<f64>,
    weight: Vec<f64>,
    centres: Vec<f64>,
    flood: Flood,
}

impl<T: Real> StepBuffers<T> {
    /// Empty buffers for the loss `cfg`.
    pub fn new(cfg: &LossConfig) -> Result<Self, Error> {
        Ok(StepBuffers {
            cfg: *cfg,
            ws: Workspace::new(cfg)?,
            stats: Vec::new(),
            model: ForwardCache::default(),
            d_vertices: Array2::zeros((0, 2)),
            pairs: Vec::new(),
            slots: Vec::new(),
            edge_sort: Vec::new(),
            d_pairs: Vec::new(),
            d_pair_sums: Vec::new(),
            src: Vec::new(),
            target: Vec::new(),
            weight: Vec::new(),
            centres: Vec::new(),
            flood: Flood::default(),
        })
    }
}

/// Forward, loss and backward of several images (each the model's `image × image`) at once: one batched
/// model forward (vertices), then per sample the triangulation and candidates, S at the
/// candidates' edges only, the render and the loss with its backward into the vertices and
/// those S entries; then one batched backward. Adds `scale·Σ ∂IoU/∂params` into `grads` and
/// appends each sample's stats to `bufs.stats`. With the same batch size every step it
/// allocates nothing in steady state: every buffer lives in `bufs`.
pub fn batch_step<T: Real>(
    model: &Model,
    params: &[T],
    grads: &mut [T],
    images: &[&[f32]],
    scale: f64,
    bufs: &mut StepBuffers<T>,
) -> Result<(), Error> {
    batch_step_marked(model, params, grads, images, scale, bufs, &mut |_, _| {})
}

/// [`batch_step`] with the marks of [`Model::backward_marked`]: `done(grads, m)` once
/// every gradient at offset `m` and above is final.
pub(crate) fn batch_step_marked<T: Real>(
    model: &Model,
    params: &[T],
    grads: &mut [T],
    images: &[&[f32]],
    scale: f64,
    bufs: &mut StepBuffers<T>,
    done: &mut dyn FnMut(&[T], usize),
) -> Result<(), Error> {
    let StepBuffers {
        cfg,
        ws,
        stats,
        model: cache,
        d_vertices,
        pairs,
        slots,
        edge_sort,
        d_pairs,
        d_pair_sums,
        src,
        target,
        weight,
        centres,
        flood,
    } = bufs;
    let cfg = &*cfg;
    model.forward_into(params, images, cache)?;
    let (n, side) = (model.config.vertices(), crate::model::VIEW_SIDE);
    ensure(d_vertices, images.len() * n, 2);
    for (smp, img) in images.iter().enumerate() {
        target_into(img, side, cfg, src, target)?;
        weight_into(img, side, cfg, flood, weight)?;
        centres_into(img, side, cfg, centres)?;
        let with = Against {
            target,
            weight,
            centres,
        };
        loss_geometry(cache.vertices(smp), cfg, ws)?;
        candidate_edges(&ws.scores.triangles, smp as u32, pairs, slots, edge_sort);
        // S on the candidates' edges only: nothing of size n² per sample. For a symmetric
        // S this is the dense matrix's arithmetic bit for bit (soft-delaunay's tests), and
        // each pair's gradient below the sum that its two matrix entries would hold.
        let values = model.surface(params, cache, pairs);
        ws.surface.clear();
        ws.surface
            .extend(slots.iter().map(|&p| values[p as usize].f64()));
        ws.scores.compute_surface_edges(&ws.surface)?;
        stats.push(loss_render(with, ws)?);
        loss_backward_ws(with, scale, cfg, ws, false)?;
        write_dv(ws, d_vertices.slice_mut(s![smp * n..(smp + 1) * n, ..]));
        d_pair_sums.clear();
        d_pair_sums.resize(pairs.len(), 0.0);
        for (slot, &p) in slots.iter().enumerate() {
            d_pair_sums[p as usize] += ws.d_surface[slot / 3];
        }
        d_pairs.clear();
        d_pairs.extend(d_pair_sums.iter().map(|&d| T::of(d)));
        model.surface_backward(params, grads, cache, d_pairs)?;
    }
    model.backward_marked(params, grads, cache, d_vertices.view(), done)
}

/// The distinct edges `i < j` of `triangles`, as pairs of sample `sample`, sorted; and
/// `slots[3t + e]`, the index in `out` of edge `e` of triangle `t` (`(t₀, t₁)`, `(t₁, t₂)`,
/// `(t₂, t₀)`). `scratch` is working space.
pub(crate) fn candidate_edges(
    triangles: &[[u32; 3]],
    sample: u32,
    out: &mut Vec<SurfacePair>,
    slots: &mut Vec<u32>,
    scratch: &mut Vec<(u32, u32, u32)>,
) {
    scratch.clear();
    for (t, f) in triangles.iter().enumerate() {
        for (e, (a, b)) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])]
            .into_iter()
            .enumerate()
        {
            scratch.push((a.min(b), a.max(b), (3 * t + e) as u32));
        }
    }
    scratch.sort_unstable();
    out.clear();
    slots.clear();
    slots.resize(scratch.len(), 0);
    for &(i, j, slot) in scratch.iter() {
        if out.last().is_none_or(|p| (p.i, p.j) != (i, j)) {
            out.push(SurfacePair { sample, i, j });
        }
        slots[slot as usize] = (out.len() - 1) as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pixels_target_is_each_pixels_ink_over_its_own_square() {
        let image: Vec<f32> = (0..28 * 28)
            .map(|i| ((i / 28 * 3 + i % 28 * 5) % 11) as f32 / 10.0)
            .collect();
        for scale in [2, 4] {
            let cfg = LossConfig {
                target: LossTarget::Pixels,
                render: 28 * scale,
                ..LossConfig::default()
            };
            let t = target_of(&image, 28, &cfg).unwrap();
            let side = 28 * scale;
            assert_eq!(t.len(), side * side);
            for (k, &v) in t.iter().enumerate() {
                let (r, c) = (k / side / scale, k % side / scale);
                let ink = image[r * 28 + c] >= 0.5;
                assert_eq!(v, if ink { 1.0 } else { 0.0 }, "scale {scale}, pixel {k}");
            }
        }
    }

    #[test]
    fn the_binary_target_is_the_upsampled_input_at_the_ink_level() {
        let image: Vec<f32> = (0..28 * 28).map(|i| ((i * 7) % 13) as f32 / 12.0).collect();
        let mut cfg = LossConfig::default();
        let grey = target_of(&image, 28, &cfg).unwrap();
        cfg.target = LossTarget::Binary;
        let binary = target_of(&image, 28, &cfg).unwrap();
        assert!(grey.iter().any(|&g| g > 0.0 && g < 1.0));
        for (g, b) in grey.iter().zip(&binary) {
            assert_eq!(*b, if *g >= INK_LEVEL { 1.0 } else { 0.0 });
        }
    }

    #[test]
    fn the_centred_target_is_the_level_set_with_each_centres_middle_inked() {
        let image: Vec<f32> = (0..28 * 28)
            .map(|i| ((i / 28 * 3 + i % 28 * 5) % 11) as f32 / 10.0)
            .collect();
        let at = |render: usize, target: LossTarget| {
            let cfg = LossConfig {
                target,
                render,
                ..LossConfig::default()
            };
            target_of(&image, 28, &cfg).unwrap()
        };
        // At 112 the middle 2 × 2 of each pixel's 4 × 4 is that pixel's ink, the rest the
        // level set; the two differ somewhere on this picture.
        let (level, centred) = (at(112, LossTarget::Binary), at(112, LossTarget::Centred));
        let mut changed = 0;
        for (k, (&c, &l)) in centred.iter().zip(&level).enumerate() {
            let (r, q) = (k / 112, k % 112);
            let middle = (1..=2).contains(&(r % 4)) && (1..=2).contains(&(q % 4));
            let ink = if image[r / 4 * 28 + q / 4] >= 0.5 {
                1.0
            } else {
                0.0
            };
            assert_eq!(c, if middle { ink } else { l }, "render pixel ({r}, {q})");
            changed += usize::from(c != l);
        }
        assert!(changed > 0);
        // At 56 every render centre is a quarter pixel from its input centre: `binary`.
        assert_eq!(at(56, LossTarget::Centred), at(56, LossTarget::Binary));
    }

    #[test]
    fn every_target_refuses_an_image_of_the_wrong_size() {
        for target in LossTarget::ALL {
            let cfg = LossConfig {
                target,
                ..LossConfig::default()
            };
            let r = target_of(&[0.5; 27 * 28], 28, &cfg);
            assert!(matches!(r, Err(Error::Raster(_))), "{target}: {r:?}");
        }
    }

    #[test]
    fn options_carry_every_field_of_the_config() {
        let cfg = LossConfig {
            render: 40,
            sigma: 3e-3,
            epsilon: 1e-3,
            tau: 0.05,
            k: 5,
            flips: true,
            quality: 0.0,
            target: LossTarget::Binary,
            hole_weight: 0.0,
            centre_weight: 0.0,
        };
        let r = cfg.raster();
        assert_eq!(
            (r.width, r.height, r.sigma, r.distance, r.epsilon),
            (40, 40, 3e-3, DistanceMode::Euclidean, 1e-3)
        );
        assert_eq!(r.max_faces_per_pixel, None);
        let s = cfg.scores();
        assert_eq!(
            (s.candidates, s.k, s.tau),
            (CandidateSet::DelaunayAndFlips, 5, 0.05)
        );
        let plain = LossConfig {
            flips: false,
            ..cfg
        }
        .scores();
        assert_eq!(plain.candidates, CandidateSet::Delaunay);
    }

    /// A jittered 9 × 9 grid (n × 2) and a disc as target.
    fn grid_and_disc(render: usize) -> (Array2<f64>, Vec<f64>) {
        let v = Array2::from_shape_fn((81, 2), |(i, c)| {
            let (r, col) = (i / 9, i % 9);
            let base = if c == 0 { col } else { r } as f64 * 0.2 - 0.8;
            base + 0.013 * (((i * 7 + c * 3) % 5) as f64 - 2.0)
        });
        let target = (0..render * render)
            .map(|p| {
                let (x, y) = ((p % render) as f64 + 0.5, (p / render) as f64 + 0.5);
                let (dx, dy) = (x / render as f64 - 0.5, y / render as f64 - 0.5);
                f64::from(dx * dx + dy * dy < 0.1)
            })
            .collect();
        (v, target)
    }

    #[test]
    fn the_stats_describe_what_the_workspace_holds() {
        let cfg = LossConfig::default();
        let mut ws = Workspace::new(&cfg).unwrap();
        let (v, target) = grid_and_disc(cfg.render);
        // S = c everywhere: s_surf = 3c, so c = 0 leaves every face at s ≤ 0 (invisible:
        // the count is of s > 0) and c = 1 shows every face whose s_triag is positive.
        for c in [0.0, 1.0, -1.0] {
            let s = Array2::from_elem((81, 81), c);
            let with = Against {
                target: &target,
                weight: &[],
                centres: &[],
            };
            let st = loss_forward(v.view(), s.view(), with, &cfg, &mut ws).unwrap();
            let faces = ws.scores().triangulation.faces().len();
            assert_eq!(st.faces, faces);
            assert!(faces > 100, "{faces} faces");
            let shown = ws.scores().s[..faces].iter().filter(|&&x| x > 0.0).count();
            assert_eq!(st.visible, shown, "S = {c}");
            if c > 0.0 {
                assert!(shown > faces / 2, "{shown} of {faces}");
            } else {
                assert_eq!(shown, 0);
            }
            assert_eq!(ws.render().len(), cfg.render * cfg.render);
            let iou = soft_raster::soft_iou(ws.render(), &target).unwrap();
            assert_eq!(st.iou, iou);
            assert!(st.pairs > 0);
        }
    }

    /// The centre term's check setting at μ = `mu` against a 28 × 28 image: the config,
    /// the render's target (the image's pixels) and the centres' labels.
    fn centre_case(image: &[f32], mu: f64) -> (LossConfig, Vec<f64>, Vec<f64>) {
        let cfg = LossConfig {
            epsilon: 0.0,
            target: LossTarget::Pixels,
            centre_weight: mu,
            ..LossConfig::default()
        };
        let target = target_of(image, 28, &cfg).unwrap();
        let centres = centres_of(image, 28, &cfg).unwrap();
        (cfg, target, centres)
    }

    /// The loss with the centre term at `(v, s)` against a 28 × 28 image `image` (labels
    /// from it, the render's target its pixels), μ = `mu`.
    fn centre_loss(v: &Array2<f64>, s: &Array2<f64>, image: &[f32], mu: f64) -> f64 {
        let (cfg, target, centres) = centre_case(image, mu);
        let with = Against {
            target: &target,
            weight: &[],
            centres: &centres,
        };
        let mut ws = Workspace::new(&cfg).unwrap();
        let st = loss_forward(v.view(), s.view(), with, &cfg, &mut ws).unwrap();
        1.0 - st.iou + mu * st.centre
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
        /// The centre term's gradient, with the soft IoU's, against central differences in
        /// f64 in the vertices and in S: a jittered grid with random S (faces of both
        /// signs), one vertex on a pixel centre (a centre on a face's corner), ink at
        /// random. A coordinate where the loss is not smooth within the step (a centre
        /// changing faces, the face score's min switching) is skipped; 90 % are checked. The term is also the
        /// mean cross-entropy it claims, recomputed from the faces that own the centres.
        #[test]
        fn the_centre_terms_gradient_matches_central_differences(
            jitter in proptest::collection::vec(-0.04f64..0.04, 162),
            surface in proptest::collection::vec(-3.0f64..3.0, 81 * 81),
            bits in proptest::collection::vec(proptest::prelude::any::<bool>(), 28 * 28),
            mu in 0.5f64..4.0,
        ) {
            let (mut v, _) = grid_and_disc(56);
            for (x, d) in v.iter_mut().zip(&jitter) {
                *x += d;
            }
            // Vertex 40 exactly on the centre of pixel (14, 14).
            v[[40, 0]] = 14.5 / 14.0 - 1.0;
            v[[40, 1]] = 14.5 / 14.0 - 1.0;
            let s = Array2::from_shape_fn((81, 81), |(i, j)| {
                0.5 * (surface[i * 81 + j] + surface[j * 81 + i])
            });
            let image: Vec<f32> = bits.iter().map(|&b| if b { 1.0 } else { 0.0 }).collect();
            let (cfg, target, centres) = centre_case(&image, mu);
            let with = Against { target: &target, weight: &[], centres: &centres };
            let mut ws = Workspace::new(&cfg).unwrap();
            let st = loss_forward(v.view(), s.view(), with, &cfg, &mut ws).unwrap();
            let mut owner = Vec::new();
            let faces = ws.scores().triangulation.faces();
            soft_raster::centre_faces_into(&ws.points, faces, 28, 28, &mut owner).unwrap();
            let mut bce = 0.0;
            for (f, &y) in owner.iter().zip(&centres) {
                if let Some(f) = f {
                    let p = soft_raster::sigmoid(ws.scores().s[*f as usize]);
                    bce -= if y > 0.0 { p.ln() } else { (1.0 - p).ln() };
                }
            }
            proptest::prop_assert!((st.centre - bce / 784.0).abs() < 1e-9 * (1.0 + bce));
            proptest::prop_assert!(st.centre > 0.0);
            let (dv, ds) = loss_backward::<f64>(with, -1.0, &cfg, &mut ws).unwrap();
            let h = 1e-6;
            let (mut checked, mut tried) = (0, 0);
            // The vertex on a pixel centre moves that centre between faces either way, so
            // its two coordinates are tried but not counted.
            let mut check = |analytic: f64, tally: bool, at: &mut dyn FnMut(f64) -> f64| {
                tried += usize::from(tally);
                // Smooth within the step where the central differences over h and 2h
                // agree (they differ by about 3h² times the third derivative there, by
                // the jump or kink's size across a change of faces).
                let fd = (at(h) - at(-h)) / (2.0 * h);
                let fd2 = (at(2.0 * h) - at(-2.0 * h)) / (4.0 * h);
                if (fd - fd2).abs() > 1e-6 * (1.0 + fd.abs()) {
                    return Ok(());
                }
                checked += usize::from(tally);
                let tol = 1e-5 * fd.abs().max(analytic.abs()) + 1e-8;
                proptest::prop_assert!((fd - analytic).abs() <= tol, "analytic {} fd {}", analytic, fd);
                Ok(())
            };
            for i in [0usize, 13, 40, 41, 67, 80] {
                for c in 0..2 {
                    let mut at = |d: f64| {
                        let mut w = v.clone();
                        w[[i, c]] += d;
                        centre_loss(&w, &s, &image, mu)
                    };
                    check(dv[[i, c]], i != 40, &mut at)?;
                }
                for j in [i + 1, i + 9] {
                    let j = j % 81;
                    let mut at = |d: f64| {
                        let mut t = s.clone();
                        t[[i, j]] += d;
                        t[[j, i]] += d;
                        centre_loss(&v, &t, &image, mu)
                    };
                    check(ds[[i, j]] + ds[[j, i]], true, &mut at)?;
                }
            }
            proptest::prop_assert!(checked * 10 >= tried * 9, "{} of {} checked", checked, tried);
        }

        /// The heavy pixels of `weight_of` are the image's holes, counted independently:
        /// their 4-connected pieces are as many as `mesh-metrics` counts holes, and inking
        /// them leaves an image with no hole. At twice the side
        /// each input pixel's weight covers its 2 × 2 render pixels.
        #[test]
        fn the_weighted_pixels_are_the_images_holes(
            bits in proptest::collection::vec(proptest::prelude::any::<u8>(), 28 * 28),
            density in 1u8..5,
        ) {
            let image: Vec<f32> = bits.iter().map(|&b| f32::from(b % 8 < density)).collect();
            let cfg = LossConfig { render: 28, hole_weight: 2.5, ..LossConfig::default() };
            let w = weight_of(&image, 28, &cfg).unwrap();
            let ink: Vec<bool> = image.iter().map(|&v| v >= 0.5).collect();
            let heavy: Vec<bool> = w.iter().map(|&v| v == 3.5).collect();
            proptest::prop_assert!(w.iter().all(|&v| v == 1.0 || v == 3.5));
            proptest::prop_assert!(heavy.iter().zip(&ink).all(|(&h, &i)| !(h && i)));
            let topo = mesh_metrics::binary_image_topology(&ink, 28, 28).unwrap();
            let filled: Vec<bool> = ink.iter().zip(&heavy).map(|(&i, &h)| i || h).collect();
            let after = mesh_metrics::binary_image_topology(&filled, 28, 28).unwrap();
            // (A component inside a hole joins the one round it.)
            proptest::prop_assert_eq!(after.holes, 0);
            proptest::prop_assert!(after.components <= topo.components);
            let mut seen = vec![false; 28 * 28];
            let mut pieces = 0i64;
            for k in 0..28 * 28 {
                if !heavy[k] || seen[k] {
                    continue;
                }
                pieces += 1;
                let mut stack = vec![k];
                seen[k] = true;
                while let Some(m) = stack.pop() {
                    let (r, c) = (m / 28, m % 28);
                    for (dr, dc) in [(0i64, 1i64), (0, -1), (1, 0), (-1, 0)] {
                        let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                        if (0..28).contains(&rr) && (0..28).contains(&cc) {
                            let q = (rr * 28 + cc) as usize;
                            if heavy[q] && !seen[q] {
                                seen[q] = true;
                                stack.push(q);
                            }
                        }
                    }
                }
            }
            proptest::prop_assert_eq!(pieces, topo.holes);
            let at56 = weight_of(&image, 28, &LossConfig { render: 56, ..cfg }).unwrap();
            for (k, &v) in at56.iter().enumerate() {
                proptest::prop_assert_eq!(v, w[k / 56 / 2 * 28 + k % 56 / 2]);
            }
        }
    }

    #[test]
    fn a_config_without_hole_or_centre_weight_is_written_as_before_and_one_with_it_round_trips() {
        let plain = serde_json::to_string(&LossConfig::default()).unwrap();
        assert!(!plain.contains("hole_weight"), "{plain}");
        assert_eq!(
            serde_json::from_str::<LossConfig>(&plain).unwrap(),
            LossConfig::default()
        );
        let cfg = LossConfig {
            hole_weight: 2.0,
            ..LossConfig::default()
        };
        let json = serde_json::to_string(&cfg).unwrap();
        assert!(json.contains("\"hole_weight\":2.0"), "{json}");
        assert_eq!(serde_json::from_str::<LossConfig>(&json).unwrap(), cfg);
        assert!(!plain.contains("centre_weight"), "{plain}");
        let cfg = LossConfig {
            centre_weight: 0.5,
            ..LossConfig::default()
        };
        let json = serde_json::to_string(&cfg).unwrap();
        assert!(json.contains("\"centre_weight\":0.5"), "{json}");
        assert_eq!(serde_json::from_str::<LossConfig>(&json).unwrap(), cfg);
    }

    #[test]
    fn a_weight_that_is_negative_or_not_finite_is_refused_by_name() {
        let image = vec![0.0f32; 28 * 28];
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let cfg = LossConfig {
                hole_weight: bad,
                ..LossConfig::default()
            };
            let e = weight_of(&image, 28, &cfg).unwrap_err();
            assert!(
                matches!(
                    e,
                    Error::InvalidValue {
                        what: "hole_weight",
                        ..
                    }
                ),
                "{e}"
            );
            let cfg = LossConfig {
                quality: bad,
                ..LossConfig::default()
            };
            assert!(matches!(
                cfg.validate(),
                Err(Error::InvalidValue {
                    what: "quality",
                    ..
                })
            ));
            let cfg = LossConfig {
                centre_weight: bad,
                ..LossConfig::default()
            };
            assert!(matches!(
                centres_of(&image, 28, &cfg),
                Err(Error::InvalidValue {
                    what: "centre_weight",
                    ..
                })
            ));
        }
        let cfg = LossConfig {
            hole_weight: 1.0,
            ..LossConfig::default()
        };
        assert!(matches!(
            weight_of(&image[1..], 28, &cfg),
            Err(Error::Length {
                got: 783,
                expected: 784,
                ..
            })
        ));
    }

    #[test]
    fn centre_labels_that_are_not_a_square_view_are_refused() {
        let cfg = LossConfig {
            centre_weight: 1.0,
            ..LossConfig::default()
        };
        let mut ws = Workspace::new(&cfg).unwrap();
        let (v, target) = grid_and_disc(cfg.render);
        let s = Array2::from_elem((81, 81), 1.0);
        let centres = vec![1.0; 783];
        let with = Against {
            target: &target,
            weight: &[],
            centres: &centres,
        };
        let e = loss_forward(v.view(), s.view(), with, &cfg, &mut ws).unwrap_err();
        assert!(
            matches!(
                e,
                Error::Length {
                    what: "centre labels",
                    got: 783,
                    expected: 729,
                    ..
                }
            ),
            "{e}"
        );
        let centres = vec![1.0; 784];
        let with = Against {
            centres: &centres,
            ..with
        };
        assert!(
            loss_forward(v.view(), s.view(), with, &cfg, &mut ws)
                .unwrap()
                .centre
                > 0.0
        );
    }

    #[test]
    fn a_pixel_at_the_ink_level_is_ink_to_the_hole_weight() {
        // A one-pixel-thick ring round (12, 12) with one wall pixel of exactly 0.5 (ink, as
        // evaluation counts it): its middle is still a hole; just below the level, the
        // wall opens and the middle is paper joined to the frame.
        let mut image = vec![0.0f32; 28 * 28];
        for r in 11..14 {
            for c in 11..14 {
                image[r * 28 + c] = if (r, c) == (12, 12) { 0.0 } else { 1.0 };
            }
        }
        let cfg = LossConfig {
            render: 28,
            hole_weight: 1.0,
            ..LossConfig::default()
        };
        image[11 * 28 + 12] = 0.5;
        assert_eq!(weight_of(&image, 28, &cfg).unwrap()[12 * 28 + 12], 2.0);
        image[11 * 28 + 12] = 0.4999;
        assert_eq!(weight_of(&image, 28, &cfg).unwrap()[12 * 28 + 12], 1.0);
    }
}
