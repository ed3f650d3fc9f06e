//! The soft silhouette rasterizer (paper eq. 7–8): forward and hand-derived backward.
//!
//! Per pixel centre `p` and face `k`:
//!
//! ```text
//! g_k = sigmoid(logit_k)                      gate (face visibility)
//! p_k = sigmoid(−d_k(p) / σ)                  soft coverage, d_k signed distance, < 0 inside
//! α_k = g_k · p_k
//! I   = 1 − ∏_k (1 − α_k)                     silhouette
//! ```
//!
//! Backward, with `Π_k = ∏_{m≠k} (1 − α_m)` from prefix and suffix products (never
//! `∏/(1 − α_k)`, which divides by zero when a face is opaque):
//!
//! ```text
//! ∂I/∂α_k      = Π_k
//! ∂α_k/∂logit_k = g_k (1 − g_k) p_k
//! ∂α_k/∂d_k     = −g_k p_k (1 − p_k) / σ
//! ∂d_k/∂v       through the nearest edge or vertex (see the distance module)
//! ```
//!
//! # Culling and its bound
//! A (face, pixel) pair with `α < ε` is dropped. Faces with `g < ε` are skipped whole; the
//! others visit only the pixels of their bounding box grown by the cutoff distance
//! `d_cut = σ·ln(g/ε − 1)` (its square root in squared-distance mode), beyond which
//! `α < ε` by monotonicity of the sigmoid. Hence, per pixel, with `m` dropped pairs:
//! the image changes by at most `m·ε` (each dropped factor `1 − α ≥ 1 − ε`); a dropped pair's
//! own gradient is at most `ε` for its logit and `ε/σ` for its distance; the kept pairs'
//! gradients change by a relative factor of at most `m·ε`. `ε = 0` disables culling (every
//! face meets every pixel).
//!
//! # Faces per pixel
//! With `max_faces_per_pixel = Some(k)`, each pixel keeps the `k` pairs with the largest `α`
//! (ties: lower face index first); the rest contribute neither image nor gradient.
//!
//! # Degenerate faces
//! A face whose three vertices have exactly zero signed area renders nothing and gets zero
//! gradient (its area, and so its inside, is empty; near-degenerate faces are rendered
//! normally).

use crate::distance::{Nearest, Prepared};
use crate::error::RasterError;
use crate::{Face, Point, pixel_center, validate_mesh, validate_size};

/// Columns of a row whose distances are computed before their sigmoids.
const ROW_RUN: usize = 16;

/// How the distance from a pixel centre to a face enters `sigmoid(−d/σ)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DistanceMode {
    /// Signed Euclidean distance in NDC units (the default; σ ≈ 1e-2 at 56×56).
    #[default]
    Euclidean,
    /// PyTorch3D's signed *squared* distance (`σ = 1e-4` is the paper's setting).
    SignedSquared,
}

/// Options of the soft rasterizer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftOptions {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Distance temperature σ (> 0), in the units of [`DistanceMode`].
    pub sigma: f64,
    /// Distance mode.
    pub distance: DistanceMode,
    /// Culling threshold ε in [0, 1): pairs with `α < ε` are dropped.
    pub epsilon: f64,
    /// Keep at most this many faces per pixel (the largest `α`); `None` keeps all.
    pub max_faces_per_pixel: Option<usize>,
}

impl Default for SoftOptions {
    /// 56×56, Euclidean distance with σ = 1e-2, ε = 1e-4, no per-pixel limit.
    fn default() -> Self {
        SoftOptions {
            width: 56,
            height: 56,
            sigma: 1e-2,
            distance: DistanceMode::Euclidean,
            epsilon: 1e-4,
            max_faces_per_pixel: None,
        }
    }
}

impl SoftOptions {
    fn validate(&self) -> Result<(), RasterError> {
        validate_size(self.width, self.height)?;
        if !(self.sigma > 0.0 && self.sigma.is_finite()) {
            return Err(RasterError::InvalidSigma(self.sigma));
        }
        if !(self.epsilon >= 0.0 && self.epsilon < 1.0) {
            return Err(RasterError::InvalidEpsilon(self.epsilon));
        }
        if self.max_faces_per_pixel == Some(0) {
            return Err(RasterError::InvalidFaceLimit);
        }
        Ok(())
    }
}

/// Numerically stable logistic function: one `exp` of `−|x|` (never overflows), one division.
#[inline]
pub fn sigmoid(x: f64) -> f64 {
    let e = (-x.abs()).exp();
    let s = 1.0 / (1.0 + e);
    if x >= 0.0 { s } else { e * s }
}

/// One kept (face, pixel) pair, with what the backward pass needs.
#[derive(Debug, Clone, Copy)]
struct Frag {
    pixel: u32,
    face: u32,
    /// Row and column of the pixel, so backward finds its centre without a division.
    row: u16,
    col: u16,
    /// Nearest edge (see [`Nearest`]).
    edge: u32,
    alpha: f64,
    /// Soft coverage `sigmoid(−d/σ)`.
    cover: f64,
    /// Signed distance and projection parameter of the nearest feature.
    d: f64,
    t: f64,
}

impl Frag {
    fn near(&self) -> Nearest {
        Nearest {
            d: self.d,
            edge: self.edge as usize,
            t: self.t,
        }
    }
}

/// A soft rasterizer with its reusable buffers: call [`SoftRaster::forward`], read the
/// image, then optionally [`SoftRaster::backward`] with the gradient of a loss.
///
/// Memory is `O(pixels + kept face–pixel pairs)`; nothing is allocated per pixel, and the
/// buffers are kept between calls.
#[derive(Debug, Clone)]
pub struct SoftRaster {
    opts: SoftOptions,
    vertices: Vec<Point>,
    /// Positively oriented faces; `None` for zero-area (skipped) faces.
    oriented: Vec<Option<Face>>,
    logits: Vec<f64>,
    gates: Vec<f64>,
    raw: Vec<Frag>,
    frags: Vec<Frag>,
    start: Vec<u32>,
    cursor: Vec<u32>,
    image: Vec<f64>,
    /// Per-pixel running products (transmittance, then suffix products in backward).
    run: Vec<f64>,
    /// Per-pair prefix products in backward.
    scratch: Vec<f64>,
    /// Pixel-centre coordinates of each column and row.
    xs: Vec<f64>,
    ys: Vec<f64>,
    visited: usize,
    has_forward: bool,
}

impl SoftRaster {
    /// A rasterizer with the given options.
    pub fn new(opts: SoftOptions) -> Result<Self, RasterError> {
        opts.validate()?;
        Ok(SoftRaster {
            opts,
            vertices: Vec::new(),
            oriented: Vec::new(),
            logits: Vec::new(),
            gates: Vec::new(),
            raw: Vec::new(),
            frags: Vec::new(),
            start: Vec::new(),
            cursor: Vec::new(),
            image: Vec::new(),
            run: Vec::new(),
            scratch: Vec::new(),
            xs: (0..opts.width)
                .map(|c| pixel_center(0, c, opts.width, opts.height)[0])
                .collect(),
            ys: (0..opts.height)
                .map(|r| pixel_center(r, 0, opts.width, opts.height)[1])
                .collect(),
            visited: 0,
            has_forward: false,
        })
    }

    /// The options.
    pub fn options(&self) -> &SoftOptions {
        &self.opts
    }

    /// The image of the last forward pass, row-major, `height × width`, values in [0, 1].
    pub fn image(&self) -> &[f64] {
        &self.image
    }

    /// Number of (face, pixel) pairs the last forward pass evaluated (kept or culled).
    pub fn visited_count(&self) -> usize {
        self.visited
    }

    /// Number of (face, pixel) pairs kept by the last forward pass.
    pub fn pair_count(&self) -> usize {
        self.frags.len()
    }

    /// Renders `faces` of `vertices` with one gate logit per face. Returns the image.
    pub fn forward(
        &mut self,
        vertices: &[Point],
        faces: &[Face],
        logits: &[f64],
    ) -> Result<&[f64], RasterError> {
        validate_mesh(vertices, faces)?;
        if logits.len() != faces.len() {
            return Err(RasterError::LengthMismatch {
                what: "logits",
                expected: faces.len(),
                got: logits.len(),
            });
        }
        if let Some((index, &value)) = logits.iter().enumerate().find(|(_, l)| !l.is_finite()) {
            return Err(RasterError::NonFiniteLogit { index, value });
        }
        let (w, h) = (self.opts.width, self.opts.height);
        let npix = w * h;
        self.has_forward = false;
        self.vertices.clear();
        self.vertices.extend_from_slice(vertices);
        self.logits.clear();
        self.logits.extend_from_slice(logits);
        self.gates.clear();
        self.gates.extend(logits.iter().map(|&l| sigmoid(l)));
        self.oriented.clear();
        self.oriented
            .extend(faces.iter().map(|f| orient(vertices, *f)));
        self.raw.clear();
        self.visited = 0;

        let eps = self.opts.epsilon;
        let sigma = self.opts.sigma;
        let inv_sigma = 1.0 / sigma;
        for (k, face) in self.oriented.iter().enumerate() {
            let Some(f) = face else { continue };
            let g = self.gates[k];
            if eps > 0.0 && g < eps {
                continue;
            }
            let v = [
                vertices[f[0] as usize],
                vertices[f[1] as usize],
                vertices[f[2] as usize],
            ];
            let tri = Prepared::new(v);
            // α ≥ ε ⇔ sigmoid(−D/σ) ≥ ε/g ⇔ D ≤ σ·ln(g/ε − 1) = D_cut, with D the distance
            // in the mode's units; the growth of the bounding box is D_cut as a length.
            let dcut = if eps > 0.0 {
                sigma * (g / eps - 1.0).ln()
            } else {
                f64::INFINITY
            };
            let grow = match self.opts.distance {
                DistanceMode::Euclidean => dcut.max(0.0),
                DistanceMode::SignedSquared => dcut.max(0.0).sqrt(),
            };
            // Pairs clearly past the cutoff skip the exponential; the exact test on α below
            // decides the rest, so rounding at the threshold is the same as without the skip.
            let skip = dcut + 1e-9 * (1.0 + dcut.abs());
            let (r0, r1) = pixel_range(
                v[0][1].min(v[1][1]).min(v[2][1]) - grow,
                v[0][1].max(v[1][1]).max(v[2][1]) + grow,
                h,
            );
            for r in r0..r1 {
                let y = self.ys[r];
                // Columns within `grow` of the triangle's part in the band y ± grow.
                let Some((x0, x1)) = tri.band_span(y - grow, y + grow) else {
                    continue;
                };
                let (c0, c1) = pixel_range(x0 - grow, x1 + grow, w);
                self.visited += c1 - c0;
                // Distances of a run of columns first (no calls, no stores but the run's),
                // so consecutive pixels overlap in the pipeline; then their sigmoids.
                let mut near_run = [Nearest {
                    d: 0.0,
                    edge: 0,
                    t: 0.0,
                }; ROW_RUN];
                for start in (c0..c1).step_by(ROW_RUN) {
                    let end = (start + ROW_RUN).min(c1);
                    for (slot, c) in near_run.iter_mut().zip(start..end) {
                        *slot = tri.distance([self.xs[c], y]);
                    }
                    for (c, &near) in (start..end).zip(near_run.iter()) {
                        let d = coverage_distance(self.opts.distance, near.d);
                        if d > skip {
                            continue;
                        }
                        let cover = sigmoid(-d * inv_sigma);
                        let alpha = g * cover;
                        if alpha >= eps && alpha > 0.0 {
                            self.raw.push(Frag {
                                pixel: (r * w + c) as u32,
                                face: k as u32,
                                row: r as u16,
                                col: c as u16,
                                edge: near.edge as u32,
                                alpha,
                                cover,
                                d: near.d,
                                t: near.t,
                            });
                        }
                    }
                }
            }
        }

        // The pairs stay in face order: the products below and in backward only need each
        // pixel's pairs in a fixed order, whatever it is. The per-pixel limit sorts them by
        // pixel first.
        if let Some(k) = self.opts.max_faces_per_pixel {
            self.sort_by_pixel(npix);
            self.keep_largest(k, npix);
        } else {
            std::mem::swap(&mut self.raw, &mut self.frags);
        }

        // Transmittance ∏(1 − α) per pixel, then I = 1 − transmittance.
        self.image.clear();
        self.image.resize(npix, 1.0);
        for f in &self.frags {
            self.image[f.pixel as usize] *= 1.0 - f.alpha;
        }
        for v in &mut self.image {
            *v = 1.0 - *v;
        }
        self.has_forward = true;
        Ok(&self.image)
    }

    /// Counting sort of the pairs by pixel into `frags`; within a pixel, faces stay in index
    /// order. Leaves each pixel's range in `start`.
    fn sort_by_pixel(&mut self, npix: usize) {
        self.start.clear();
        self.start.resize(npix + 1, 0);
        for f in &self.raw {
            self.start[f.pixel as usize + 1] += 1;
        }
        for i in 0..npix {
            self.start[i + 1] += self.start[i];
        }
        self.frags.clear();
        self.frags.extend_from_slice(&self.raw);
        self.cursor.clear();
        self.cursor.extend_from_slice(&self.start[..npix]);
        for f in &self.raw {
            let slot = &mut self.cursor[f.pixel as usize];
            self.frags[*slot as usize] = *f;
            *slot += 1;
        }
    }

    /// Keeps, per pixel, the `k` pairs with the largest α (ties to the lower face index).
    fn keep_largest(&mut self, k: usize, npix: usize) {
        let mut write = 0usize;
        let mut read_start = 0usize;
        for px in 0..npix {
            let e = self.start[px + 1] as usize;
            let slice = &mut self.frags[read_start..e];
            if slice.len() > k {
                slice.sort_by(|a, b| b.alpha.total_cmp(&a.alpha).then(a.face.cmp(&b.face)));
            }
            let n = slice.len().min(k);
            for i in 0..n {
                self.frags[write + i] = self.frags[read_start + i];
            }
            read_start = e;
            self.start[px] = write as u32;
            write += n;
        }
        self.start[npix] = write as u32;
        self.frags.truncate(write);
    }

    /// Backward pass of the last forward: given `∂L/∂I` (one value per pixel), writes
    /// `∂L/∂vertices` and `∂L/∂logits` (overwriting both).
    pub fn backward(
        &mut self,
        d_image: &[f64],
        d_vertices: &mut [Point],
        d_logits: &mut [f64],
    ) -> Result<(), RasterError> {
        if !self.has_forward {
            return Err(RasterError::NoForward);
        }
        let npix = self.opts.width * self.opts.height;
        check_len("d_image", npix, d_image.len())?;
        check_len("d_vertices", self.vertices.len(), d_vertices.len())?;
        check_len("d_logits", self.logits.len(), d_logits.len())?;
        d_vertices.fill([0.0; 2]);
        d_logits.fill(0.0);
        let inv_sigma = 1.0 / self.opts.sigma;
        // Π_k = ∏_{m≠k}(1 − α_m) = prefix_k · suffix_k over each pixel's pairs in list order:
        // prefixes in a forward sweep, suffixes in the reverse sweep, one running product per
        // pixel each (no division by 1 − α_k).
        let n = self.frags.len();
        self.scratch.clear();
        self.scratch.resize(n, 0.0);
        self.run.clear();
        self.run.resize(npix, 1.0);
        for (pre, f) in self.scratch.iter_mut().zip(&self.frags) {
            let r = &mut self.run[f.pixel as usize];
            *pre = *r;
            *r *= 1.0 - f.alpha;
        }
        self.run.fill(1.0);
        let mut prepared_face = usize::MAX;
        let mut prepared = Prepared::new([[0.0; 2]; 3]);
        for (f, &prefix) in self.frags.iter().zip(&self.scratch).rev() {
            let px = f.pixel as usize;
            let suffix = self.run[px];
            self.run[px] *= 1.0 - f.alpha;
            let gi = d_image[px];
            if gi == 0.0 {
                continue;
            }
            let d_alpha = gi * prefix * suffix;
            let k = f.face as usize;
            let Some(tri) = self.oriented[k] else {
                continue;
            };
            let g = self.gates[k];
            let (near, pk) = (f.near(), f.cover);
            d_logits[k] += d_alpha * g * (1.0 - g) * pk;
            let mut d_d = -d_alpha * g * pk * (1.0 - pk) * inv_sigma;
            if self.opts.distance == DistanceMode::SignedSquared {
                // D = d·|d| ⇒ ∂D/∂d = 2|d|.
                d_d *= 2.0 * near.d.abs();
            }
            if d_d != 0.0 {
                // Pairs come face by face: prepare each face once.
                if prepared_face != k {
                    prepared = Prepared::new(tri.map(|i| self.vertices[i as usize]));
                    prepared_face = k;
                }
                let p = [self.xs[f.col as usize], self.ys[f.row as usize]];
                let gv = prepared.distance_grad(p, &near);
                for (c, vi) in tri.iter().enumerate() {
                    let dv = &mut d_vertices[*vi as usize];
                    dv[0] += d_d * gv[c][0];
                    dv[1] += d_d * gv[c][1];
                }
            }
        }
        Ok(())
    }
}

#[inline]
fn coverage_distance(mode: DistanceMode, d: f64) -> f64 {
    match mode {
        DistanceMode::Euclidean => d,
        DistanceMode::SignedSquared => d * d.abs(),
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), RasterError> {
    if expected == got {
        Ok(())
    } else {
        Err(RasterError::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}

/// The face with its vertices reordered so its edge functions are positive inside, or
/// `None` if its signed area is exactly zero.
fn orient(vertices: &[Point], f: Face) -> Option<Face> {
    let [a, b, c] = [
        vertices[f[0] as usize],
        vertices[f[1] as usize],
        vertices[f[2] as usize],
    ];
    let cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if cross > 0.0 {
        Some(f)
    } else if cross < 0.0 {
        Some([f[0], f[2], f[1]])
    } else {
        None
    }
}

/// Pixel indices `lo..hi` whose centres lie in `[x0, x1]` along an axis of `n` pixels.
#[inline]
pub(crate) fn pixel_range(x0: f64, x1: f64, n: usize) -> (usize, usize) {
    // centre_i = −1 + (2i + 1)/n  ⇒  i = ((x + 1)·n − 1)/2
    let nf = n as f64;
    let lo = (((x0 + 1.0) * nf - 1.0) / 2.0).ceil();
    let hi = (((x1 + 1.0) * nf - 1.0) / 2.0).floor();
    let lo = if lo.is_nan() { 0.0 } else { lo.max(0.0) };
    let hi = if hi.is_nan() {
        nf - 1.0
    } else {
        hi.min(nf - 1.0)
    };
    if hi < lo {
        (0, 0)
    } else {
        (lo as usize, hi as usize + 1)
    }
}

/// One mesh of a batch: vertices, faces and one gate logit per face.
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
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MeshGrad {
    /// `∂L/∂vertices`.
    pub vertices: Vec<Point>,
    /// `∂L/∂logits`.
    pub logits: Vec<f64>,
}

/// Forward pass over a batch, one mesh per rayon task; `rasters[i]` renders `meshes[i]`
/// (pass the same rasterizers again next time to reuse their buffers).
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
