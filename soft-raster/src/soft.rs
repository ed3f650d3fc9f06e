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
use crate::logistic::{sigmoid, sigmoid_lanes};
use crate::{Face, Point, pixel_center, validate_mesh, validate_size};

/// How the distance from a pixel centre to a face enters `sigmoid(−d/σ)`.
///
/// ```
/// use soft_raster::{DistanceMode, SoftOptions, SoftRaster};
/// // The same triangle under both distances: both cover its inside.
/// let v = [[-0.6, -0.6], [0.6, -0.6], [0.0, 0.6]];
/// for (mode, sigma) in [(DistanceMode::Euclidean, 1e-2), (DistanceMode::SignedSquared, 1e-4)] {
///     let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(8, 8).with_distance(mode).with_sigma(sigma))?;
///     assert!(r.forward(&v, &[[0, 1, 2]], &[10.0])?[4 * 8 + 4] > 0.99);
/// }
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DistanceMode {
    /// Signed Euclidean distance in NDC units (the default; σ ≈ 1e-2 at 56×56).
    #[default]
    Euclidean,
    /// PyTorch3D's signed *squared* distance (`σ = 1e-4` is the paper's setting).
    SignedSquared,
}

/// Options of the soft rasterizer. Start from [`SoftOptions::DEFAULT`] and change fields
/// with the `with_*` setters; [`SoftRaster::new`] validates them.
///
/// ```
/// use soft_raster::{DistanceMode, SoftOptions, SoftRaster};
/// let o = SoftOptions::DEFAULT.with_size(32, 24).with_sigma(5e-3).with_epsilon(0.0);
/// assert_eq!((o.width, o.height, o.sigma, o.epsilon), (32, 24, 5e-3, 0.0));
/// assert_eq!(o.distance, DistanceMode::Euclidean);
/// assert!(SoftRaster::new(o).is_ok());
/// assert!(SoftRaster::new(o.with_sigma(0.0)).is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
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

impl SoftOptions {
    /// 56×56, Euclidean distance with σ = 1e-2, ε = 1e-4, no per-pixel limit.
    ///
    /// ```
    /// use soft_raster::SoftOptions;
    /// assert_eq!((SoftOptions::DEFAULT.width, SoftOptions::DEFAULT.sigma), (56, 1e-2));
    /// ```
    pub const DEFAULT: SoftOptions = SoftOptions {
        width: 56,
        height: 56,
        sigma: 1e-2,
        distance: DistanceMode::Euclidean,
        epsilon: 1e-4,
        max_faces_per_pixel: None,
    };

    /// With another image size.
    ///
    /// ```
    /// use soft_raster::SoftOptions;
    /// let o = SoftOptions::DEFAULT.with_size(40, 30);
    /// assert_eq!((o.width, o.height), (40, 30));
    /// ```
    pub fn with_size(mut self, width: usize, height: usize) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// With another distance temperature σ.
    ///
    /// ```
    /// use soft_raster::SoftOptions;
    /// assert_eq!(SoftOptions::DEFAULT.with_sigma(0.02).sigma, 0.02);
    /// ```
    pub fn with_sigma(mut self, sigma: f64) -> Self {
        self.sigma = sigma;
        self
    }

    /// With another distance mode.
    ///
    /// ```
    /// use soft_raster::{DistanceMode, SoftOptions};
    /// let o = SoftOptions::DEFAULT.with_distance(DistanceMode::SignedSquared);
    /// assert_eq!(o.distance, DistanceMode::SignedSquared);
    /// ```
    pub fn with_distance(mut self, distance: DistanceMode) -> Self {
        self.distance = distance;
        self
    }

    /// With another culling threshold ε (0 disables culling).
    ///
    /// ```
    /// use soft_raster::SoftOptions;
    /// assert_eq!(SoftOptions::DEFAULT.with_epsilon(0.0).epsilon, 0.0);
    /// ```
    pub fn with_epsilon(mut self, epsilon: f64) -> Self {
        self.epsilon = epsilon;
        self
    }

    /// With a per-pixel face limit (`None`: all faces).
    ///
    /// ```
    /// use soft_raster::SoftOptions;
    /// let o = SoftOptions::DEFAULT.with_max_faces_per_pixel(Some(4));
    /// assert_eq!(o.max_faces_per_pixel, Some(4));
    /// ```
    pub fn with_max_faces_per_pixel(mut self, limit: Option<usize>) -> Self {
        self.max_faces_per_pixel = limit;
        self
    }
}

impl Default for SoftOptions {
    fn default() -> Self {
        SoftOptions::DEFAULT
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

/// The vector extension the lane loops are compiled for, chosen per kernel when the
/// rasterizer is created ([`Isa::forward`], [`Isa::detect`]). Every choice computes bit-for-bit the same results (nothing is contracted
/// into fused multiply–adds or reordered); only the speed differs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    /// AVX-512F: one 8-lane register per quantity.
    #[cfg(target_arch = "x86_64")]
    Avx512,
    /// AVX2: two 4-lane registers per quantity.
    #[cfg(target_arch = "x86_64")]
    Avx2,
    /// Whatever the build targets (SSE2 on a default x86-64 build).
    Baseline,
}

impl Isa {
    /// For the forward: AVX2 where the CPU has it, even with AVX-512F (on this project's
    /// Xeon the forward ran 1.06–1.09× faster with AVX2; the backward 1.3–1.7× faster with
    /// AVX-512F, so it takes [`Isa::detect`]).
    fn forward() -> Isa {
        match Isa::detect() {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => Isa::Avx2,
            isa => isa,
        }
    }

    /// The widest extension the CPU has.
    fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }
}

/// Defines `$name`, which runs `$body` compiled for the extension in field `$isa` (the lane loops of
/// [`crate::distance`] and [`crate::logistic`] are `#[inline(always)]`, so they are
/// compiled into each version).
macro_rules! dispatched {
    ($(#[$doc:meta])* fn $name:ident(&mut self $(, $arg:ident: $ty:ty)*) => $body:ident on $isa:ident) => {
        $(#[$doc])*
        #[allow(unsafe_code)]
        fn $name(&mut self $(, $arg: $ty)*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn avx512(r: &mut SoftRaster $(, $arg: $ty)*) {
                    r.$body($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                fn avx2(r: &mut SoftRaster $(, $arg: $ty)*) {
                    r.$body($($arg),*)
                }
                match self.$isa {
                    Isa::Avx512 if std::arch::is_x86_feature_detected!("avx512f") => {
                        // SAFETY: the CPU supports AVX-512F (checked in the guard), the
                        // only requirement of the `target_feature` function.
                        return unsafe { avx512(self $(, $arg)*) };
                    }
                    Isa::Avx2 if std::arch::is_x86_feature_detected!("avx2") => {
                        // SAFETY: the CPU supports AVX2 (checked in the guard).
                        return unsafe { avx2(self $(, $arg)*) };
                    }
                    _ => {}
                }
            }
            self.$body($($arg),*)
        }
    };
}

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

    /// Renders `faces` of `vertices` with one gate logit per face. Returns the image.
    ///
    /// ```
    /// use soft_raster::{RasterError, SoftOptions, SoftRaster};
    /// let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(8, 8))?;
    /// let v = [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]];
    /// // A closed gate (very negative logit) shows nothing.
    /// assert!(r.forward(&v, &[[0, 1, 2]], &[-30.0])?.iter().all(|&p| p < 1e-9));
    /// assert!(matches!(r.forward(&v, &[[0, 1, 3]], &[0.0]), Err(RasterError::FaceIndexOutOfRange { .. })));
    /// # Ok::<(), RasterError>(())
    /// ```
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
        let npix = self.opts.width * self.opts.height;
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
        self.spans.clear();
        self.visited = 0;
        self.run.clear();
        self.run.resize(npix + LANES, 1.0);
        // Transmittance ∏(1 − α) per pixel (in `run`), then I = 1 − transmittance. The spans
        // stay in face order: a product only needs each pixel's factors in a fixed order.
        // Without a face limit the rasterizer multiplies each span in as it goes; with one,
        // the limit first drops lanes, and the products follow.
        self.rasterize();
        if let Some(k) = self.opts.max_faces_per_pixel {
            self.keep_largest(k);
            self.transmittance(None);
        }
        self.image.clear();
        self.image.extend(self.run[..npix].iter().map(|t| 1.0 - t));
        self.has_forward = true;
        Ok(&self.image)
    }

    dispatched! {
        /// [`SoftRaster::rasterize_lanes`] with the CPU's vector extension.
        fn rasterize(&mut self) => rasterize_lanes on forward_isa
    }

    dispatched! {
        /// [`SoftRaster::backward_lanes`] with the CPU's vector extension.
        fn backward_spans(&mut self, d_vertices: &mut [Point], d_logits: &mut [f64]) => backward_lanes on backward_isa
    }

    /// The visited spans of every face, with their coverage (the forward's inner loops).
    #[inline(always)]
    fn rasterize_lanes(&mut self) {
        let (w, h) = (self.opts.width, self.opts.height);
        let (eps, sigma, mode) = (self.opts.epsilon, self.opts.sigma, self.opts.distance);
        let inv_sigma = 1.0 / sigma;
        // Without a face limit every kept pair counts, so the transmittance is multiplied in
        // right here, while the span is in registers.
        let fused = self.opts.max_faces_per_pixel.is_none();
        for (k, face) in self.oriented.iter().enumerate() {
            let Some(f) = face else { continue };
            let g = self.gates[k];
            if eps > 0.0 && g < eps {
                continue;
            }
            let v = f.map(|i| self.vertices[i as usize]);
            let tri = Prepared::new(v);
            // α ≥ ε ⇔ sigmoid(−D/σ) ≥ ε/g ⇔ D ≤ σ·ln(g/ε − 1) = D_cut, with D the distance
            // in the mode's units; the growth of the bounding box is D_cut as a length.
            let dcut = if eps > 0.0 {
                sigma * (g / eps - 1.0).ln()
            } else {
                f64::INFINITY
            };
            let grow = match mode {
                DistanceMode::Euclidean => dcut.max(0.0),
                DistanceMode::SignedSquared => dcut.max(0.0).sqrt(),
            };
            // Widened a little, so that rounding in the spans below never drops a pixel that
            // the exact test on α would keep (the extra pixels are culled by that test).
            let grow = grow * (1.0 + 1e-12) + 1e-12;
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
                for col in (c0..c1).step_by(LANES) {
                    // `xs` is padded, so the lanes past `c1` read valid centres; they are
                    // dropped below like culled pairs.
                    let x: &[f64; LANES] = lanes(&self.xs, col);
                    let near = tri.distance_lanes(x, y);
                    let mut z = [0.0; LANES];
                    for (z, &d) in z.iter_mut().zip(&near.d) {
                        *z = -coverage_distance(mode, d) * inv_sigma;
                    }
                    let mut cover = sigmoid_lanes(&z);
                    let live = c1 - col;
                    for (l, c) in cover.iter_mut().enumerate() {
                        let alpha = g * *c;
                        let keep = l < live && alpha >= eps && alpha > 0.0;
                        *c = if keep { *c } else { 0.0 };
                    }
                    if cover.iter().any(|&c| c > 0.0) {
                        if fused {
                            let p = r * w + col;
                            *lanes_mut(&mut self.run, p) =
                                mul_one_minus(*lanes(&self.run, p), g, &cover);
                        }
                        self.spans.push(Span {
                            face: k as u32,
                            row: r as u16,
                            col: col as u16,
                            cover,
                            d: near.d,
                            edge: near.edge.map(|e| e as u8),
                        });
                    }
                }
            }
        }
    }

    /// Keeps, per pixel, the `k` pairs with the largest α (ties to the lower face index) by
    /// dropping the others' lanes.
    fn keep_largest(&mut self, k: usize) {
        let w = self.opts.width;
        self.ranked.clear();
        for (si, s) in self.spans.iter().enumerate() {
            let g = self.gates[s.face as usize];
            for (l, &c) in s.cover.iter().enumerate() {
                if c > 0.0 {
                    self.ranked.push(Ranked {
                        pixel: (s.pixel(w) + l) as u32,
                        face: s.face,
                        alpha: g * c,
                        span: si as u32,
                        lane: l as u8,
                    });
                }
            }
        }
        self.ranked.sort_unstable_by(|a, b| {
            a.pixel
                .cmp(&b.pixel)
                .then(b.alpha.total_cmp(&a.alpha))
                .then(a.face.cmp(&b.face))
        });
        let mut rank = 0;
        let mut pixel = u32::MAX;
        for e in &self.ranked {
            rank = if e.pixel == pixel { rank + 1 } else { 1 };
            pixel = e.pixel;
            if rank > k {
                self.spans[e.span as usize].cover[e.lane as usize] = 0.0;
            }
        }
    }

    /// Backward pass of the last forward: given `∂L/∂I` (one value per pixel), writes
    /// `∂L/∂vertices` and `∂L/∂logits` (overwriting both).
    ///
    /// ```
    /// use soft_raster::{RasterError, SoftOptions, SoftRaster};
    /// let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(8, 8).with_sigma(0.05))?;
    /// let (mut dv, mut dl) = (vec![[0.0; 2]; 3], vec![0.0]);
    /// assert_eq!(r.backward(&[0.0; 64], &mut dv, &mut dl), Err(RasterError::NoForward));
    /// // ∂(ΣI)/∂x of the right corner against a central difference.
    /// let v = [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]];
    /// r.forward(&v, &[[0, 1, 2]], &[2.0])?;
    /// r.backward(&[1.0; 64], &mut dv, &mut dl)?;
    /// let mut total = |x: f64| -> Result<f64, RasterError> {
    ///     let w = [v[0], [x, -0.5], v[2]];
    ///     Ok(r.forward(&w, &[[0, 1, 2]], &[2.0])?.iter().sum())
    /// };
    /// let e = 1e-6;
    /// let fd = (total(0.5 + e)? - total(0.5 - e)?) / (2.0 * e);
    /// assert!((fd - dv[1][0]).abs() < 1e-5 * (1.0 + fd.abs()));
    /// # Ok::<(), RasterError>(())
    /// ```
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
        if let Some((index, &value)) = d_image.iter().enumerate().find(|(_, g)| !g.is_finite()) {
            return Err(RasterError::NonFiniteImageGradient { index, value });
        }
        d_vertices.fill([0.0; 2]);
        d_logits.fill(0.0);
        self.d_image.clear();
        self.d_image.extend_from_slice(d_image);
        self.d_image.resize(npix + LANES, 0.0);
        self.backward_spans(d_vertices, d_logits);
        Ok(())
    }

    /// The backward's sweeps over the spans.
    #[inline(always)]
    fn backward_lanes(&mut self, d_vertices: &mut [Point], d_logits: &mut [f64]) {
        let (w, npix) = (self.opts.width, self.opts.width * self.opts.height);
        let inv_sigma = 1.0 / self.opts.sigma;
        let squared = self.opts.distance == DistanceMode::SignedSquared;
        // Π_k = ∏_{m≠k}(1 − α_m) = prefix_k · suffix_k over each pixel's pairs in span order:
        // prefixes in a forward sweep, suffixes in the reverse sweep, one running product per
        // pixel each (no division by 1 − α_k).
        self.run.clear();
        self.run.resize(npix + LANES, 1.0);
        let mut prefix = std::mem::take(&mut self.prefix);
        prefix.clear();
        self.transmittance(Some(&mut prefix));
        self.prefix = prefix;
        self.run.fill(1.0);
        // Per face (spans come face by face): ∂L/∂logit and ∂L/∂(its three vertices), one
        // partial sum per lane, added to the outputs when the face changes.
        let mut face = usize::MAX;
        let mut tri = Prepared::new([[0.0; 2]; 3]);
        let mut d_logit = [0.0; LANES];
        let mut d_tri = [[0.0; LANES]; 6];
        for (s, prefix) in self.spans.iter().zip(&self.prefix).rev() {
            let k = s.face as usize;
            if k != face {
                self.flush(face, &mut d_logit, &mut d_tri, d_vertices, d_logits);
                face = k;
                if let Some(f) = self.oriented[k] {
                    tri = Prepared::new(f.map(|i| self.vertices[i as usize]));
                }
            }
            let g = self.gates[k];
            let p = s.pixel(w);
            let suffix = *lanes(&self.run, p);
            *lanes_mut(&mut self.run, p) = mul_one_minus(suffix, g, &s.cover);
            let gi = *lanes(&self.d_image, p);
            let (cover, prefix, dist) = (s.cover, *prefix, s.d);
            let mut d_d = [0.0; LANES];
            for l in 0..LANES {
                let pk = cover[l];
                // ∂I/∂α_k = Π_k; ∂α/∂logit = g(1 − g)·p_k; ∂α/∂d = −g·p_k(1 − p_k)/σ.
                let d_alpha = gi[l] * prefix[l] * suffix[l];
                d_logit[l] += d_alpha * g * (1.0 - g) * pk;
                let dd = -d_alpha * g * pk * (1.0 - pk) * inv_sigma;
                // D = d·|d| ⇒ ∂D/∂d = 2|d|.
                d_d[l] = if squared {
                    dd * 2.0 * dist[l].abs()
                } else {
                    dd
                };
            }
            let x = lanes(&self.xs, s.col as usize);
            let near = DistanceLanes {
                d: s.d,
                edge: s.edge.map(f64::from),
            };
            let gv = tri.distance_grad_lanes(x, self.ys[s.row as usize], &near);
            for (acc, g) in d_tri.iter_mut().zip(&gv) {
                for l in 0..LANES {
                    acc[l] += d_d[l] * g[l];
                }
            }
        }
        self.flush(face, &mut d_logit, &mut d_tri, d_vertices, d_logits);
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

    /// Adds one face's per-lane partial sums to the gradients and clears them.
    fn flush(
        &self,
        face: usize,
        d_logit: &mut [f64; LANES],
        d_tri: &mut [[f64; LANES]; 6],
        d_vertices: &mut [Point],
        d_logits: &mut [f64],
    ) {
        let Some(Some(f)) = self.oriented.get(face) else {
            return;
        };
        d_logits[face] += d_logit.iter().sum::<f64>();
        for (m, &vi) in f.iter().enumerate() {
            let dv = &mut d_vertices[vi as usize];
            dv[0] += d_tri[2 * m].iter().sum::<f64>();
            dv[1] += d_tri[2 * m + 1].iter().sum::<f64>();
        }
        *d_logit = [0.0; LANES];
        *d_tri = [[0.0; LANES]; 6];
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
