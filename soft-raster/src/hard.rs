//! The exact hard rasterizer used for evaluation (paper §4.3, pixel accuracy).
//!
//! A pixel is covered by a face iff its centre is inside the face. Orientation signs are
//! exact (`robust::orient2d`), and a centre lying exactly on an edge or vertex is decided by
//! a symbolic perturbation of the pixel centre by `(δ, δ²)`, `δ → 0⁺`: an edge `e` whose
//! line passes through the centre counts it as inside iff `e_y < 0`, or `e_y = 0` and
//! `e_x > 0`, for the face oriented positively. This is the usual top-left fill rule in
//! this crate's y-down coordinates. Because the perturbed centre is one generic point,
//! the rule is consistent across shared edges *and* shared vertices: a mesh that tiles a
//! region covers every centre in it exactly once, with no gaps and no double counts.

use crate::error::RasterError;
use crate::{Face, Point, pixel_center, soft::pixel_range, validate_mesh, validate_size};

#[inline]
fn orient(a: Point, b: Point, c: Point) -> f64 {
    robust::orient2d(
        robust::Coord { x: a[0], y: a[1] },
        robust::Coord { x: b[0], y: b[1] },
        robust::Coord { x: c[0], y: c[1] },
    )
}

/// Is `p` inside the positively oriented triangle `v` (with the tie rule above)?
#[inline]
fn covers(v: &[Point; 3], p: Point) -> bool {
    for i in 0..3 {
        let a = v[i];
        let b = v[(i + 1) % 3];
        let o = orient(a, b, p);
        if o < 0.0 {
            return false;
        }
        if o == 0.0 {
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            if !(ey < 0.0 || (ey == 0.0 && ex > 0.0)) {
                return false;
            }
        }
    }
    true
}

/// For each pixel (row-major, `height × width`), how many of the `visible` faces cover its
/// centre. `visible = None` uses every face. Zero-area faces cover nothing.
///
/// ```
/// use soft_raster::hard_coverage;
/// // Two triangles tiling the whole image: every centre covered exactly once.
/// let v = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
/// let c = hard_coverage(&v, &[[0, 1, 2], [0, 2, 3]], None, 6, 6)?;
/// assert!(c.iter().all(|&n| n == 1));
/// // Hiding the second face leaves its half uncovered.
/// let c = hard_coverage(&v, &[[0, 1, 2], [0, 2, 3]], Some(&[true, false]), 6, 6)?;
/// assert_eq!(c.iter().filter(|&&n| n == 0).count(), 15);
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn hard_coverage(
    vertices: &[Point],
    faces: &[Face],
    visible: Option<&[bool]>,
    width: usize,
    height: usize,
) -> Result<Vec<u32>, RasterError> {
    validate_size(width, height)?;
    validate_mesh(vertices, faces)?;
    if let Some(vis) = visible
        && vis.len() != faces.len()
    {
        return Err(RasterError::LengthMismatch {
            what: "visible",
            expected: faces.len(),
            got: vis.len(),
        });
    }
    let mut count = vec![0u32; width * height];
    let shown = |k: usize| visible.is_none_or(|v| v[k]);
    each_covered(vertices, faces, width, height, shown, |_, pixel| {
        count[pixel] += 1
    });
    Ok(count)
}

/// For each face, how many pixel centres of a `width × height` image it covers (the same
/// exact test as [`hard_coverage`], so in a mesh without overlaps the counts add up to the
/// covered pixels). Zero-area faces cover nothing.
///
/// ```
/// use soft_raster::face_coverage;
/// // The two halves of the image split along a diagonal: 15 centres each, 6 on the
/// // diagonal going to the face whose edge the tie rule favours.
/// let v = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
/// let n = face_coverage(&v, &[[0, 1, 2], [0, 2, 3]], 6, 6)?;
/// assert_eq!(n.iter().sum::<u32>(), 36);
/// assert_eq!(n.iter().min(), Some(&15));
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn face_coverage(
    vertices: &[Point],
    faces: &[Face],
    width: usize,
    height: usize,
) -> Result<Vec<u32>, RasterError> {
    let mut count = vec![0u32; faces.len()];
    each_centre_of_every_face(vertices, faces, width, height, |k, _| count[k] += 1)?;
    Ok(count)
}

/// Writes into `owner` (cleared and resized, so a caller reuses it), for each pixel
/// (row-major, `height × width`), the face whose inside its centre is under
/// [`hard_coverage`]'s exact test, or `None` where no face covers it; where faces overlap,
/// the last of them. In a mesh that tiles a region this is the face that decides the
/// centre: shown, the pixel is covered.
///
/// ```
/// use soft_raster::{centre_faces_into, face_coverage};
/// // The two halves of the image split along a diagonal, and a face outside it.
/// let v = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [3.0, 3.0], [4.0, 3.0]];
/// let faces = [[0, 1, 2], [0, 2, 3], [2, 4, 5]];
/// let mut owner = Vec::new();
/// centre_faces_into(&v, &faces, 6, 6, &mut owner)?;
/// assert!(owner.len() == 36 && owner.iter().all(|f| f.is_some()));
/// // Each face owns the centres it covers, as many as `face_coverage` counts.
/// let count = face_coverage(&v, &faces, 6, 6)?;
/// for (k, &n) in count.iter().enumerate() {
///     assert_eq!(owner.iter().filter(|&&f| f == Some(k as u32)).count(), n as usize);
/// }
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn centre_faces_into(
    vertices: &[Point],
    faces: &[Face],
    width: usize,
    height: usize,
    owner: &mut Vec<Option<u32>>,
) -> Result<(), RasterError> {
    owner.clear();
    owner.resize(width * height, None);
    each_centre_of_every_face(vertices, faces, width, height, |k, pixel| {
        owner[pixel] = Some(k as u32)
    })
}

/// [`each_covered`] over every face, after validating the mesh and size.
fn each_centre_of_every_face(
    vertices: &[Point],
    faces: &[Face],
    width: usize,
    height: usize,
    hit: impl FnMut(usize, usize),
) -> Result<(), RasterError> {
    validate_size(width, height)?;
    validate_mesh(vertices, faces)?;
    each_covered(vertices, faces, width, height, |_| true, hit);
    Ok(())
}

/// Calls `hit(face, pixel)` for every pixel centre each face where `include` holds covers;
/// the mesh and size are validated by the caller.
fn each_covered(
    vertices: &[Point],
    faces: &[Face],
    width: usize,
    height: usize,
    include: impl Fn(usize) -> bool,
    mut hit: impl FnMut(usize, usize),
) {
    for (k, f) in faces.iter().enumerate() {
        if !include(k) {
            continue;
        }
        let mut v = [
            vertices[f[0] as usize],
            vertices[f[1] as usize],
            vertices[f[2] as usize],
        ];
        let o = orient(v[0], v[1], v[2]);
        if o == 0.0 {
            continue;
        }
        if o < 0.0 {
            v.swap(1, 2);
        }
        // The candidate range is widened by far less than a pixel: the inverse map from
        // NDC to a pixel index rounds, and a centre exactly on the bounding box (a vertex
        // on a row of centres) must stay a candidate; `covers` decides exactly.
        let widen = 1e-9;
        let (c0, c1) = pixel_range(
            v[0][0].min(v[1][0]).min(v[2][0]) - widen,
            v[0][0].max(v[1][0]).max(v[2][0]) + widen,
            width,
        );
        let (r0, r1) = pixel_range(
            v[0][1].min(v[1][1]).min(v[2][1]) - widen,
            v[0][1].max(v[1][1]).max(v[2][1]) + widen,
            height,
        );
        for r in r0..r1 {
            for c in c0..c1 {
                if covers(&v, pixel_center(r, c, width, height)) {
                    hit(k, r * width + c);
                }
            }
        }
    }
}

/// Binary mask of the pixels whose centre is inside at least one visible face.
///
/// ```
/// use soft_raster::hard_mask;
/// let m = hard_mask(&[[-1.0, -1.0], [1.5, -1.0], [-1.0, 1.5]], &[[0, 1, 2]], None, 2, 2)?;
/// // The top-left, top-right and bottom-left centres are inside; the bottom-right is not.
/// assert_eq!(m, vec![true, true, true, false]);
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn hard_mask(
    vertices: &[Point],
    faces: &[Face],
    visible: Option<&[bool]>,
    width: usize,
    height: usize,
) -> Result<Vec<bool>, RasterError> {
    Ok(hard_coverage(vertices, faces, visible, width, height)?
        .into_iter()
        .map(|c| c > 0)
        .collect())
}
