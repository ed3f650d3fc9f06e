//! [`SoftOptions`] and [`DistanceMode`]: what a rasterizer is asked to do, validated by
//! [`SoftRaster::new`](super::SoftRaster::new).

use crate::error::RasterError;
use crate::validate_size;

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
/// with the `with_*` setters; [`SoftRaster::new`](super::SoftRaster::new) validates them.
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
    pub(super) fn validate(&self) -> Result<(), RasterError> {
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
