//! What can be wrong with the input, and the limits the crate enforces.

/// Largest accepted image side, in pixels.
///
/// ```
/// use contour_mesh::{ContourError, MAX_SIDE, MeshOptions, mesh_image};
/// let e = mesh_image::<f64>(&[], MAX_SIDE + 1, 1, &MeshOptions::DEFAULT).unwrap_err();
/// assert!(matches!(e, ContourError::InvalidImageSize { .. }));
/// ```
pub const MAX_SIDE: usize = 4096;
/// Largest accepted pixel count (`width × height`).
///
/// ```
/// use contour_mesh::{MAX_PIXELS, MAX_SIDE, MeshOptions, mesh_image};
/// assert!(MAX_PIXELS < MAX_SIDE * MAX_SIDE);
/// // Within both limits per side, over the pixel limit: refused before allocating.
/// assert!(mesh_image::<f64>(&[], MAX_SIDE, MAX_SIDE, &MeshOptions::DEFAULT).is_err());
/// ```
pub const MAX_PIXELS: usize = 1 << 22;

/// What was wrong with the input.
///
/// ```
/// use contour_mesh::{ContourError, MeshOptions, mesh_image};
/// let e = mesh_image(&[0.0; 3], 2, 2, &MeshOptions::DEFAULT).unwrap_err();
/// assert_eq!(e, ContourError::PixelCount { width: 2, height: 2, expected: 4, got: 3 });
/// assert_eq!(e.to_string(), "pixels: 3 values for a 2x2 image, expected 4");
/// ```
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ContourError {
    /// The image has no pixels, or more than the crate's limits.
    #[error(
        "image size {width}x{height} is out of range (1 to {MAX_SIDE} per side, at most {MAX_PIXELS} pixels)"
    )]
    InvalidImageSize {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
    },
    /// The pixel buffer does not hold `width × height` values.
    #[error("pixels: {got} values for a {width}x{height} image, expected {expected}")]
    PixelCount {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// `width × height`.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A pixel value is NaN or infinite.
    #[error("pixel {index} is not finite ({value})")]
    NonFinitePixel {
        /// Row-major index of the pixel.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// An option is out of its range.
    #[error("option {name} = {value} is out of range: {expected}")]
    InvalidOption {
        /// The option's name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range, in words.
        expected: &'static str,
    },
    /// spade refused the constraint edges (it reported them as intersecting).
    #[error("the constrained triangulation failed: {0}")]
    Triangulation(String),
    /// [`ImageMesh::check`](crate::ImageMesh::check) found a broken invariant.
    #[error("broken mesh invariant: {0}")]
    Invariant(String),
    /// The vertex budget cannot hold every contour, and dropping was not allowed.
    #[error(
        "the picture's {contours} contours need about {needed} vertices, over the budget of {max_vertices}: raise the budget, or allow dropping the smallest contours, which would drop {}{}",
        would_drop.join("; "),
        if *more > 0 { format!(" and {more} more") } else { String::new() }
    )]
    BudgetTooSmall {
        /// Contours (outlines and holes) of the picture.
        contours: usize,
        /// The budget that would keep them all (at the contours' share of it).
        needed: usize,
        /// The budget given.
        max_vertices: usize,
        /// What dropping would leave out, in the order it would drop them (the first few).
        would_drop: Vec<String>,
        /// How many more it would drop.
        more: usize,
    },
    /// A label image's region boundaries need more vertices than the budget (they are
    /// simplified only as far as the boundary tolerance allows: regions share them).
    #[error(
        "the label image's {regions} regions need {needed} boundary vertices at this boundary tolerance, over the budget of {max_vertices}: raise the budget (or give none)"
    )]
    LabelBudgetTooSmall {
        /// Distinct labels.
        regions: usize,
        /// Vertices of the pixel-exact region boundaries.
        needed: usize,
        /// The budget given.
        max_vertices: usize,
    },
    /// The picture has ink and contours, but no face came out of them.
    #[error("{ink_pixels} ink pixels in {contours} contours gave no face")]
    EmptyMesh {
        /// Ink pixels.
        ink_pixels: usize,
        /// Contours after the budget pass.
        contours: usize,
    },
    /// Two faces list the same directed edge: the faces are not one consistently oriented
    /// surface (each edge in at most two faces, once in each direction).
    #[error(
        "faces {first} and {second} both list the edge {} -> {}: faces must be consistently oriented, each edge in at most two faces",
        edge[0],
        edge[1]
    )]
    NonManifoldEdge {
        /// The first face listing it.
        first: usize,
        /// The second.
        second: usize,
        /// The edge, as both list it.
        edge: [u32; 2],
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {vertex}, but there are {vertices} vertices")]
    FaceIndexOutOfRange {
        /// Face index.
        face: usize,
        /// Vertex index held.
        vertex: u32,
        /// Number of vertices.
        vertices: usize,
    },
}

/// Checks an image's size and values.
pub(crate) fn validate_image<T: Copy + Into<f64>>(
    pixels: &[T],
    width: usize,
    height: usize,
) -> Result<(), ContourError> {
    validate_size(pixels.len(), width, height)?;
    // Whole blocks first (a branch-free test the compiler vectorises), the position only
    // in a block that fails.
    const BLOCK: usize = 256;
    let finite = |b: &[T]| b.iter().fold(true, |ok, &v| ok & v.into().is_finite());
    match pixels.chunks(BLOCK).position(|b| !finite(b)) {
        None => Ok(()),
        Some(block) => {
            let (k, value) = (pixels[block * BLOCK..]
                .iter()
                .map(|&v| v.into())
                .enumerate())
            .find(|(_, v): &(usize, f64)| !v.is_finite())
            .expect("the block holds a value that is not finite");
            Err(ContourError::NonFinitePixel {
                index: block * BLOCK + k,
                value,
            })
        }
    }
}

/// Checks an image's size against the limits and its `len` values.
pub(crate) fn validate_size(len: usize, width: usize, height: usize) -> Result<(), ContourError> {
    if width == 0
        || height == 0
        || width > MAX_SIDE
        || height > MAX_SIDE
        || width * height > MAX_PIXELS
    {
        return Err(ContourError::InvalidImageSize { width, height });
    }
    if len != width * height {
        return Err(ContourError::PixelCount {
            width,
            height,
            expected: width * height,
            got: len,
        });
    }
    Ok(())
}

/// Checks that every face index is in range.
pub(crate) fn validate_faces(n: usize, faces: &[[u32; 3]]) -> Result<(), ContourError> {
    for (face, f) in faces.iter().enumerate() {
        if let Some(&vertex) = f.iter().find(|&&v| v as usize >= n) {
            return Err(ContourError::FaceIndexOutOfRange {
                face,
                vertex,
                vertices: n,
            });
        }
    }
    Ok(())
}
