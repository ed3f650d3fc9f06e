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
//! others visit, row by row, only the columns within the cutoff distance
//! `d_cut = σ·ln(g/ε − 1)` (its square root in squared-distance mode) of the triangle's part
//! in the band `y ± d_cut` — a superset of the pixels within `d_cut` of the triangle,
//! widened by 1e-12 relative against rounding — since beyond `d_cut`, `α < ε` by
//! monotonicity of the sigmoid. The exact test `α ≥ ε` then decides each visited pair.
//! Hence, per pixel, with `m` dropped pairs:
//! the image changes by at most `m·ε` (each dropped factor `1 − α ≥ 1 − ε`); a dropped pair's
//! own gradient is at most `ε` for its logit and `ε/σ` for its distance; the kept pairs'
//! gradients change by a relative factor of at most `m·ε`. `ε = 0` disables culling (every
//! face meets every pixel).
//!
//! # Faces per pixel
//! With `max_faces_per_pixel = Some(k)`, each pixel keeps the `k` pairs with the largest `α`
//! (ties: lower face index first); the rest contribute neither image nor gradient.
//!
//! # Spans and vector code
//! Forward visits each face's rows and, within a row, groups of [`LANES`] = 8 consecutive
//! pixels (a *span*); distance, coverage and, in backward, the gradient are computed for
//! the whole group with the lane functions of the distance and logistic modules. A pair
//! that is dropped (culled, past the row's visited columns, or over the face limit) stays
//! in its span with coverage exactly 0, so `α = 0` and it contributes exactly nothing to
//! the image or the gradients. Those loops are compiled three times — AVX-512F, AVX2, and
//! the build's baseline — and one is chosen per kernel when the rasterizer is created
//! (backward: the widest the CPU has; forward: AVX2 where available, which measured faster
//! than AVX-512F for it); all three give bit-identical results (tested). The calls of the first two are
//! the crate's only `unsafe` code: a `#[target_feature]` function may only be called after
//! the CPU is known to support the feature, which the call checks right there.
//!
//! # Degenerate faces
//! A face whose three vertices have exactly zero signed area renders nothing and gets zero
//! gradient (its area, and so its inside, is empty; near-degenerate faces are rendered
//! normally).

use crate::distance::{DistanceLanes, LANES, Prepared};
use crate::error::RasterError;
use crate::{Face, Point, pixel_center};

#[macro_use]
mod dispatch;
mod backward;
mod batch;
mod forward;
mod options;

pub use batch::{MeshGrad, SoftMesh, backward_batch, forward_batch};
use dispatch::Isa;
pub use options::{DistanceMode, SoftOptions};

/// Up to [`LANES`] consecutive pixels of one row visited for one face, with what backward
/// needs. Lanes whose pair is dropped (past the cutoff, past the row's visited columns, or
/// over the per-pixel face limit) have coverage exactly 0, so `α = 0` and every term of
/// the forward product and of the gradient that they touch is exactly zero.
#[derive(Debug, Clone, Copy)]
struct Span {
    face: u32,
    /// Row and column of lane 0; lane `l` is the pixel `l` columns on (past the row's end,
    /// the padding of the per-pixel buffers).
    row: u16,
    col: u16,
    /// Soft coverage `sigmoid(−D/σ)`, 0 for dropped lanes.
    cover: [f64; LANES],
    /// Signed distance to the face.
    d: [f64; LANES],
    /// Nearest edge (see [`DistanceLanes`]).
    edge: [u8; LANES],
}

impl Span {
    /// Index (`row·width + col`) of lane 0's pixel in the per-pixel buffers.
    #[inline(always)]
    fn pixel(&self, width: usize) -> usize {
        self.row as usize * width + self.col as usize
    }
}

/// A kept pair, while the per-pixel face limit sorts them.
#[derive(Debug, Clone, Copy)]
struct Ranked {
    pixel: u32,
    face: u32,
    alpha: f64,
    span: u32,
    lane: u8,
}

/// A soft rasterizer with its reusable buffers: call [`SoftRaster::forward`], read the
/// image, then optionally [`SoftRaster::backward`] with the gradient of a loss.
///
/// Memory is `O(pixels + visited face–pixel pairs)`; nothing is allocated per pixel, and
/// the buffers are kept between calls.
///
/// ```
/// use soft_raster::{SoftOptions, SoftRaster};
/// let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(8, 8))?;
/// // Two triangles tiling the square: the image is ~1 inside, ~0 far outside.
/// let v = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]];
/// let img = r.forward(&v, &[[0, 1, 2], [0, 2, 3]], &[8.0, 8.0])?.to_vec();
/// assert!(img[3 * 8 + 4] > 0.99 && img[0] < 1e-6);
/// let (mut dv, mut dl) = (vec![[0.0; 2]; 4], vec![0.0; 2]);
/// r.backward(&vec![1.0; 64], &mut dv, &mut dl)?;
/// // More gate, more image: ∂ΣI/∂logit > 0.
/// assert!(dl.iter().all(|&g| g > 0.0));
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
#[derive(Debug, Clone)]
pub struct SoftRaster {
    opts: SoftOptions,
    vertices: Vec<Point>,
    /// Positively oriented faces; `None` for zero-area (skipped) faces.
    oriented: Vec<Option<Face>>,
    logits: Vec<f64>,
    gates: Vec<f64>,
    /// The visited spans, face by face and row by row within a face.
    spans: Vec<Span>,
    ranked: Vec<Ranked>,
    image: Vec<f64>,
    /// Per-pixel running products (transmittance in forward, prefix then suffix products
    /// in backward), padded by [`LANES`] so that a span's lanes past the last pixel land in
    /// it.
    run: Vec<f64>,
    /// Per-span prefix products in backward.
    prefix: Vec<[f64; LANES]>,
    /// `∂L/∂I`, padded like `run`.
    d_image: Vec<f64>,
    /// Pixel-centre coordinates of each column (padded by [`LANES`]) and row.
    xs: Vec<f64>,
    ys: Vec<f64>,
    visited: usize,
    has_forward: bool,
    forward_isa: Isa,
    backward_isa: Isa,
}

impl SoftRaster {
    /// A rasterizer with the given options.
    ///
    /// ```
    /// use soft_raster::{RasterError, SoftOptions, SoftRaster};
    /// assert!(SoftRaster::new(SoftOptions::DEFAULT).is_ok());
    /// assert_eq!(SoftRaster::new(SoftOptions::DEFAULT.with_epsilon(1.0)).unwrap_err(), RasterError::InvalidEpsilon(1.0));
    /// ```
    pub fn new(opts: SoftOptions) -> Result<Self, RasterError> {
        opts.validate()?;
        Ok(SoftRaster {
            opts,
            vertices: Vec::new(),
            oriented: Vec::new(),
            logits: Vec::new(),
            gates: Vec::new(),
            spans: Vec::new(),
            ranked: Vec::new(),
            image: Vec::new(),
            run: Vec::new(),
            prefix: Vec::new(),
            d_image: Vec::new(),
            xs: (0..opts.width + LANES)
                .map(|c| pixel_center(0, c, opts.width, opts.height)[0])
                .collect(),
            ys: (0..opts.height)
                .map(|r| pixel_center(r, 0, opts.width, opts.height)[1])
                .collect(),
            visited: 0,
            has_forward: false,
            forward_isa: Isa::forward(),
            backward_isa: Isa::detect(),
        })
    }

    /// The options.
    ///
    /// ```
    /// use soft_raster::{SoftOptions, SoftRaster};
    /// let r = SoftRaster::new(SoftOptions::DEFAULT.with_size(5, 7))?;
    /// assert_eq!((r.options().width, r.options().height), (5, 7));
    /// # Ok::<(), soft_raster::RasterError>(())
    /// ```
    pub fn options(&self) -> &SoftOptions {
        &self.opts
    }

    /// The image of the last forward pass, row-major, `height × width`, values in [0, 1].
    ///
    /// ```
    /// use soft_raster::{SoftOptions, SoftRaster};
    /// let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(4, 4))?;
    /// r.forward(&[[-1.0, -1.0], [1.0, -1.0], [0.0, 1.0]], &[[0, 1, 2]], &[0.0])?;
    /// assert_eq!(r.image().len(), 16);
    /// assert!(r.image().iter().all(|&v| (0.0..=1.0).contains(&v)));
    /// # Ok::<(), soft_raster::RasterError>(())
    /// ```
    pub fn image(&self) -> &[f64] {
        &self.image
    }

    /// Number of (face, pixel) pairs the last forward pass evaluated (kept or culled).
    ///
    /// ```
    /// use soft_raster::{SoftOptions, SoftRaster};
    /// // Without culling every face meets every pixel.
    /// let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(4, 4).with_epsilon(0.0))?;
    /// r.forward(&[[-1.0, -1.0], [1.0, -1.0], [0.0, 1.0]], &[[0, 1, 2]], &[0.0])?;
    /// assert_eq!(r.visited_count(), 16);
    /// # Ok::<(), soft_raster::RasterError>(())
    /// ```
    pub fn visited_count(&self) -> usize {
        self.visited
    }

    /// Number of (face, pixel) pairs kept by the last forward pass.
    ///
    /// ```
    /// use soft_raster::{SoftOptions, SoftRaster};
    /// // A small triangle in a corner of a 32 × 32 image: culling keeps only nearby pixels.
    /// let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(32, 32))?;
    /// r.forward(&[[-1.0, -1.0], [-0.9, -1.0], [-1.0, -0.9]], &[[0, 1, 2]], &[5.0])?;
    /// assert!(r.pair_count() > 0 && r.pair_count() <= r.visited_count());
    /// assert!(r.pair_count() < 32 * 32 / 10);
    /// # Ok::<(), soft_raster::RasterError>(())
    /// ```
    pub fn pair_count(&self) -> usize {
        // Kept lanes are exactly those with coverage > 0 (α = g·cover ≥ ε and > 0).
        self.spans
            .iter()
            .map(|s| s.cover.iter().filter(|&&c| c > 0.0).count())
            .sum()
    }

    /// Multiplies every span's `1 − α` into `run` in span order, recording in `prefix` (if
    /// given) the running product before each span: its prefix product `∏_{m before k}(1 − α_m)`.
    #[inline(always)]
    fn transmittance(&mut self, mut prefix: Option<&mut Vec<[f64; LANES]>>) {
        let w = self.opts.width;
        for s in &self.spans {
            let g = self.gates[s.face as usize];
            let run = lanes_mut(&mut self.run, s.pixel(w));
            // Loads before stores (copies), so the lanes go through one vector each.
            let before = *run;
            *run = mul_one_minus(before, g, &s.cover);
            if let Some(p) = prefix.as_deref_mut() {
                p.push(before);
            }
        }
    }
}

/// `run[l] · (1 − g·cover[l])`: a running product of `1 − α` over a span's lanes.
#[inline(always)]
fn mul_one_minus(run: [f64; LANES], g: f64, cover: &[f64; LANES]) -> [f64; LANES] {
    let mut out = [0.0; LANES];
    for l in 0..LANES {
        out[l] = run[l] * (1.0 - g * cover[l]);
    }
    out
}

/// The [`LANES`] values of a padded buffer from `at` on.
#[inline(always)]
fn lanes(buf: &[f64], at: usize) -> &[f64; LANES] {
    buf[at..at + LANES]
        .try_into()
        .expect("a slice of LANES elements")
}

/// [`lanes`], mutable.
#[inline(always)]
fn lanes_mut(buf: &mut [f64], at: usize) -> &mut [f64; LANES] {
    (&mut buf[at..at + LANES])
        .try_into()
        .expect("a slice of LANES elements")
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Image and gradients of a few overlapping faces (some at the culling threshold, one
    /// with a per-pixel limit) with the lane loops compiled for `isa`.
    fn run(isa: Isa, opts: SoftOptions) -> (Vec<f64>, Vec<Point>, Vec<f64>, usize) {
        let v = [
            [-0.71, -0.52],
            [0.63, -0.41],
            [0.04, 0.77],
            [-0.2, -0.9],
            [0.95, 0.3],
            [-0.93, 0.61],
            [0.1, 0.05],
        ];
        let f = [[0, 1, 2], [3, 4, 6], [5, 6, 2], [0, 6, 5], [1, 4, 6]];
        let l = [2.0, -1.0, 0.5, -7.5, 3.0];
        let mut r = SoftRaster::new(opts).unwrap();
        (r.forward_isa, r.backward_isa) = (isa, isa);
        let image = r.forward(&v, &f, &l).unwrap().to_vec();
        let d_image: Vec<f64> = (0..image.len())
            .map(|i| ((i * 7919) % 13) as f64 / 6.0 - 1.0)
            .collect();
        let (mut dv, mut dl) = (vec![[0.0; 2]; v.len()], vec![0.0; f.len()]);
        r.backward(&d_image, &mut dv, &mut dl).unwrap();
        (image, dv, dl, r.pair_count())
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let mut isas = vec![Isa::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                isas.push(Isa::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                isas.push(Isa::Avx512);
            }
        }
        for opts in [
            SoftOptions::DEFAULT.with_size(37, 29).with_epsilon(1e-3),
            SoftOptions::DEFAULT
                .with_size(23, 31)
                .with_sigma(3e-3)
                .with_distance(DistanceMode::SignedSquared)
                .with_epsilon(0.0)
                .with_max_faces_per_pixel(Some(2)),
        ] {
            let base = run(Isa::Baseline, opts);
            assert!(base.3 > 0);
            for &isa in &isas {
                let other = run(isa, opts);
                assert_eq!(
                    format!("{base:?}"),
                    format!("{other:?}"),
                    "{isa:?} differs from the baseline"
                );
            }
        }
    }
}
