//! Typed errors of the rasterizers.

/// What was wrong with the input of a rasterization call.
///
/// ```
/// use soft_raster::{RasterError, hard_mask};
/// let e = hard_mask(&[[f64::NAN, 0.0]], &[], None, 4, 4).unwrap_err();
/// assert!(matches!(e, RasterError::NonFiniteVertex { index: 0, .. }));
/// assert!(e.to_string().contains("vertex 0"));
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RasterError {
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {index} has a non-finite coordinate ({x}, {y})")]
    NonFiniteVertex {
        /// Index of the vertex.
        index: usize,
        /// Its x coordinate.
        x: f64,
        /// Its y coordinate.
        y: f64,
    },
    /// A gate logit is NaN or infinite.
    #[error("gate logit of face {index} is not finite ({value})")]
    NonFiniteLogit {
        /// Index of the face.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A value of the image gradient passed to backward is NaN or infinite.
    #[error("image gradient at pixel {index} is not finite ({value})")]
    NonFiniteImageGradient {
        /// Index of the pixel (row-major).
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {vertex}, but there are only {vertices} vertices")]
    FaceIndexOutOfRange {
        /// Index of the face.
        face: usize,
        /// The vertex index it holds.
        vertex: u32,
        /// Number of vertices.
        vertices: usize,
    },
    /// Width or height is zero (or too large to address).
    #[error("image size {width}x{height} is not valid (both must be in 1..=65535)")]
    InvalidImageSize {
        /// Requested width.
        width: usize,
        /// Requested height.
        height: usize,
    },
    /// The distance temperature is not a positive finite number.
    #[error("sigma must be positive and finite, got {0}")]
    InvalidSigma(f64),
    /// The culling threshold is not in [0, 1).
    #[error("culling epsilon must be in [0, 1), got {0}")]
    InvalidEpsilon(f64),
    /// The faces-per-pixel limit is zero.
    #[error("max_faces_per_pixel must be at least 1")]
    InvalidFaceLimit,
    /// A buffer has the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    LengthMismatch {
        /// Which argument.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A pixel weight of a weighted soft IoU is negative or not finite.
    #[error("weight {index} is {value}, expected a finite number at least 0")]
    InvalidWeight {
        /// Pixel index.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// `backward` was called before any `forward`.
    #[error("backward called before forward")]
    NoForward,
    /// A picture could not be drawn or encoded.
    #[error("picture: {0}")]
    Picture(String),
}
