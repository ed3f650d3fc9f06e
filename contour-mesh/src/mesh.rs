//! The pipeline: trace, simplify, constrained Delaunay with angle-limited refinement.

use crate::error::{ContourError, validate_image, validate_size};
use crate::options::MeshOptions;
use crate::simplify::{mismatched_centres, orient, reduce_to_budget, simplify_exact};
use crate::trace::{InkGrid, trace_rings};
use crate::{Face, Pixel, Point};
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

/// A mesh of an image's ink, in the pixel frame (x right, y down, pixel `(r, c)` centred at
/// `(c + 0.5, r + 0.5)`, the image covering `[0, width] × [0, height]`).
///
/// ```
/// use contour_mesh::{MeshOptions, mesh_image};
/// // A 6 × 6 image with a 4 × 4 square of ink.
/// let px: Vec<f64> = (0..36).map(|i| if (1..5).contains(&(i / 6)) && (1..5).contains(&(i % 6)) { 1.0 } else { 0.0 }).collect();
/// let m = mesh_image(&px, 6, 6, &MeshOptions::DEFAULT)?;
/// assert_eq!(m.mismatched_centres, 0);
/// assert!(m.faces.iter().all(|f| f.iter().all(|&i| (i as usize) < m.vertices.len())));
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ImageMesh {
    /// Vertex positions; every vertex is used by a face.
    pub vertices: Vec<Point>,
    /// Faces, each with positive signed area in the pixel frame (`(b − a) × (c − a) > 0`,
    /// decided exactly).
    pub faces: Vec<Face>,
    /// Contour rings after simplification (outer boundaries positive, holes negative area).
    pub rings: Vec<Vec<Point>>,
    /// Pixel centres whose side of the contours differs from the threshold's. 0 unless a
    /// boundary tolerance or the budget pass moved centres, or the budget dropped a ring.
    pub mismatched_centres: usize,
    /// Whether refinement met the angle limit everywhere before the vertex budget ran out.
    pub refinement_complete: bool,
    /// The contours the budget could not hold, smallest first; empty unless
    /// [`MeshOptions::drop_smallest`] allowed dropping them.
    pub dropped: Vec<DroppedRing>,
}

/// A contour left out because the vertex budget could not hold it: a component of ink
/// (its outline) or a hole in one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DroppedRing {
    /// The pixels it enclosed (ink pixels of a component, background pixels of a hole).
    pub pixels: usize,
    /// Whether it was a hole.
    pub hole: bool,
    /// The enclosed pixels' columns and rows, inclusive: `[col_min, row_min, col_max, row_max]`.
    pub bbox: [usize; 4],
}

impl DroppedRing {
    /// `ring` is pixel-exact: the centres it encloses are its component's (or hole's).
    /// Counted row by row from the ring's own crossings, so a ring costs its length and
    /// its rows, not its box's area times its length (the outline of a noise picture spans
    /// the frame).
    fn of(ring: &[Point]) -> Self {
        let hole = crate::trace::ring_area(ring) < 0.0;
        let n = ring.len();
        let (lo, hi) = crate::simplify::bounds(ring.iter().copied());
        let (row0, row1) = (lo[1].max(0.0) as usize, hi[1].max(0.0) as usize + 1);
        // Crossings of each row's centre line (half-open in y, as the winding rule).
        let mut rows: Vec<Vec<f64>> = vec![Vec::new(); row1 - row0 + 1];
        for k in 0..n {
            let (a, b) = (ring[k], ring[(k + 1) % n]);
            let (lo, hi) = (a[1].min(b[1]), a[1].max(b[1]));
            let first = ((lo - 0.5).ceil().max(0.0)) as usize;
            let mut r = first.max(row0);
            while r <= row1 && (r as f64 + 0.5) < hi {
                let y = r as f64 + 0.5;
                if y >= lo {
                    rows[r - row0].push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
                }
                r += 1;
            }
        }
        let mut pixels = 0;
        let mut bbox = [usize::MAX, usize::MAX, 0, 0];
        for (i, xs) in rows.iter_mut().enumerate() {
            xs.sort_by(f64::total_cmp);
            let r = row0 + i;
            for pair in xs.chunks_exact(2) {
                // Centres c + 0.5 strictly between the two crossings.
                let c0 = (pair[0] - 0.5).floor().max(-1.0) as i64 + 1;
                let c1 = (pair[1] - 0.5).ceil() as i64 - 1;
                if c1 < c0 {
                    continue;
                }
                pixels += (c1 - c0 + 1) as usize;
                bbox = [
                    bbox[0].min(c0 as usize),
                    bbox[1].min(r),
                    bbox[2].max(c1 as usize),
                    bbox[3].max(r),
                ];
            }
        }
        DroppedRing { pixels, hole, bbox }
    }
}

impl std::fmt::Display for DroppedRing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [c0, r0, c1, r1] = self.bbox;
        let span = |what: &str, a: usize, b: usize| {
            if a == b {
                format!("{what} {a}")
            } else {
                format!("{what}s {a}–{b}")
            }
        };
        write!(
            f,
            "{} of {} pixel{} at {}, {}",
            if self.hole { "a hole" } else { "ink" },
            self.pixels,
            if self.pixels == 1 { "" } else { "s" },
            span("column", c0, c1),
            span("row", r0, r1)
        )
    }
}

impl ImageMesh {
    /// Checks every invariant [`mesh_image`] promises of a mesh of a `width × height` image,
    /// the one checker the tests and the fuzz target share: every vertex finite, inside the
    /// frame and used by a face; every face over existing vertices with positive area (exact
    /// predicate); no
    /// edge in more than two faces; no vertex whose faces form more than one fan (a bowtie).
    ///
    /// ```
    /// use contour_mesh::{ImageMesh, MeshOptions, mesh_image};
    /// let px = [0.0, 1.0, 1.0, 0.0, 1.0, 1.0];
    /// mesh_image(&px, 3, 2, &MeshOptions::DEFAULT)?.check(3, 2)?;
    /// // Two triangles meeting at one vertex are a bowtie.
    /// let bowtie = ImageMesh {
    ///     vertices: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0], [2.0, 2.0]],
    ///     faces: vec![[0, 1, 2], [2, 3, 4]],
    ///     ..ImageMesh::default()
    /// };
    /// assert!(bowtie.check(3, 3).is_err());
    /// # Ok::<(), contour_mesh::ContourError>(())
    /// ```
    pub fn check(&self, width: usize, height: usize) -> Result<(), ContourError> {
        let broken = |what: String| Err(ContourError::Invariant(what));
        crate::error::validate_faces(self.vertices.len(), &self.faces)?;
        for (i, p) in self.vertices.iter().enumerate() {
            let inside =
                (0.0..=width as f64).contains(&p[0]) && (0.0..=height as f64).contains(&p[1]);
            if !inside {
                return broken(format!(
                    "vertex {i} at {p:?} is outside the {width}x{height} frame"
                ));
            }
        }
        let mut used = vec![false; self.vertices.len()];
        let mut edges: Vec<(u32, u32)> = Vec::with_capacity(3 * self.faces.len());
        for (k, f) in self.faces.iter().enumerate() {
            let [a, b, c] = f.map(|i| self.vertices[i as usize]);
            if orient(a, b, c) <= 0.0 {
                return broken(format!("face {k} {f:?} does not have positive area"));
            }
            for i in 0..3 {
                used[f[i] as usize] = true;
                let (p, q) = (f[i], f[(i + 1) % 3]);
                edges.push((p.min(q), p.max(q)));
            }
        }
        if let Some(i) = used.iter().position(|u| !u) {
            return broken(format!("vertex {i} is used by no face"));
        }
        edges.sort_unstable();
        if let Some(w) = edges.chunk_by(|x, y| x == y).find(|w| w.len() > 2) {
            return broken(format!("edge {:?} is in {} faces", w[0], w.len()));
        }
        // Fans: around each vertex, its faces joined through the edges they share there.
        let mut around: Vec<Vec<usize>> = vec![Vec::new(); self.vertices.len()];
        for (k, f) in self.faces.iter().enumerate() {
            for &v in f {
                around[v as usize].push(k);
            }
        }
        for (v, faces) in around.iter().enumerate() {
            let mut fan = vec![faces[0]];
            let mut grew = true;
            while grew {
                grew = false;
                for &k in faces {
                    if fan.contains(&k) {
                        continue;
                    }
                    let shares = fan.iter().any(|&j| {
                        self.faces[k]
                            .iter()
                            .any(|&x| x as usize != v && self.faces[j].contains(&x))
                    });
                    if shares {
                        fan.push(k);
                        grew = true;
                    }
                }
            }
            if fan.len() != faces.len() {
                return broken(format!(
                    "vertex {v} is a bowtie: its faces form more than one fan"
                ));
            }
        }
        Ok(())
    }
}

/// The simplified contours of an image's ink (module docs of [`crate`]): closed rings in the
/// pixel frame, ink on the left, at most `opts.max_vertices` vertices in all.
///
/// ```
/// use contour_mesh::{MeshOptions, contours};
/// // One ink pixel in a 3 × 3 image: one ring around its centre (1.5, 1.5).
/// let mut px = vec![0.0; 9];
/// px[4] = 1.0;
/// let rings = contours(&px, 3, 3, &MeshOptions::DEFAULT)?;
/// assert_eq!(rings.len(), 1);
/// assert!(rings[0].iter().all(|p| (p[0] - 1.5).abs() < 1.0 && (p[1] - 1.5).abs() < 1.0));
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn contours<T: Pixel>(
    pixels: &[T],
    width: usize,
    height: usize,
    opts: &MeshOptions,
) -> Result<Vec<Vec<Point>>, ContourError> {
    Ok(simplified(pixels, width, height, opts)?.0)
}

/// How many contours a [`ContourError::BudgetTooSmall`] names; the rest it counts.
const NAMED: usize = 12;

/// The error of a budget that cannot hold the picture's `contours`: keeping them all takes
/// `boundary` contour vertices, and dropping would leave out `would_drop`, in that order.
fn budget_too_small(
    contours: usize,
    boundary: usize,
    opts: &MeshOptions,
    would_drop: &[DroppedRing],
) -> ContourError {
    ContourError::BudgetTooSmall {
        contours,
        needed: (boundary as f64 / opts.boundary_share).ceil() as usize,
        max_vertices: opts.max_vertices,
        would_drop: would_drop
            .iter()
            .take(NAMED)
            .map(|d| d.to_string())
            .collect(),
        more: would_drop.len().saturating_sub(NAMED),
    }
}

/// The rings of the picture as the options simplify them, its ink grid, the rings the
/// budget dropped, and whether every centre is on its side by construction (no tolerance
/// and no budget pass).
fn simplified<T: Pixel>(
    pixels: &[T],
    width: usize,
    height: usize,
    opts: &MeshOptions,
) -> Result<(Vec<Vec<Point>>, InkGrid, Vec<DroppedRing>, bool), ContourError> {
    validate_size(pixels.len(), width, height)?;
    let Some(grid) = InkGrid::new(pixels, width, height, opts.threshold) else {
        // The pass that thresholds also checks; the checker names the first bad pixel.
        return Err(validate_image(pixels, width, height).expect_err("a pixel is not finite"));
    };
    opts.validate()?;
    let mut rings = trace_rings(&grid, pixels, opts.threshold);
    let budget = opts.boundary_budget();
    let contours = rings.len();
    if !opts.drop_smallest && 3 * contours > budget {
        // Every contour keeps at least 3 vertices, so some must go whatever the pass does:
        // say so at once, naming the smallest, rather than run the pass to find out.
        let mut by_size: Vec<DroppedRing> = rings.iter().map(|r| DroppedRing::of(r)).collect();
        by_size.sort_by_key(|d| d.pixels);
        by_size.truncate(contours - budget / 3);
        return Err(budget_too_small(contours, 3 * contours, opts, &by_size));
    }
    simplify_exact(&grid, &mut rings, opts.margin, opts.tolerance);
    let mut dropped = Vec::new();
    let mut exact = opts.tolerance == 0.0;
    if rings.iter().map(Vec::len).sum::<usize>() > budget {
        exact = false;
        let (gone, needed) = reduce_to_budget(&mut rings, budget);
        dropped = gone.iter().map(|r| DroppedRing::of(r)).collect();
        if !dropped.is_empty() && !opts.drop_smallest {
            return Err(budget_too_small(contours, needed, opts, &dropped));
        }
    }
    Ok((rings, grid, dropped, exact))
}

/// The constrained Delaunay triangulation of `points` with the segments `edges`, refused
/// when segments intersect or points coincide (`what` names the segments).
pub(crate) fn constrained(
    points: Vec<Point2<f64>>,
    edges: Vec<[usize; 2]>,
    what: &str,
) -> Result<ConstrainedDelaunayTriangulation<Point2<f64>>, ContourError> {
    let n = points.len();
    let mut conflicts = 0usize;
    let cdt =
        ConstrainedDelaunayTriangulation::try_bulk_load_cdt(points, edges, |_| conflicts += 1)
            .map_err(|e| ContourError::Triangulation(e.to_string()))?;
    if conflicts > 0 || cdt.num_vertices() != n {
        return Err(ContourError::Triangulation(format!(
            "{conflicts} {what} segments intersect or {} of {n} vertices coincide",
            n - cdt.num_vertices().min(n)
        )));
    }
    Ok(cdt)
}

/// Meshes the ink of a row-major `height × width` grey image: threshold, contours with holes
/// (marching squares, 8-connected ink), simplification that keeps every pixel centre on its
/// side, constrained Delaunay triangulation of the rings with angle-limited refinement
/// (spade), outer and hole faces removed. An image without ink gives an empty mesh.
/// Pixels are of any [`Pixel`] type, a number that widens to `f64` exactly (`f64`, `f32`,
/// `u8`, `u16`, …; the threshold is in their units), so an `f32` image is read as it is,
/// not through a copy.
///
/// ```
/// use contour_mesh::{MeshOptions, mesh_image};
/// // A ring of ink (a 5 × 5 square with a hole in the middle) in a 7 × 7 image.
/// let px: Vec<f64> = (0..49)
///     .map(|i| {
///         let (r, c) = (i / 7, i % 7);
///         let in_square = (1..6).contains(&r) && (1..6).contains(&c);
///         if in_square && !(r == 3 && c == 3) { 1.0 } else { 0.0 }
///     })
///     .collect();
/// let m = mesh_image(&px, 7, 7, &MeshOptions::DEFAULT)?;
/// assert_eq!(m.rings.len(), 2); // the outer boundary and the hole
/// assert_eq!(m.mismatched_centres, 0);
/// // Euler: a disc with one hole has V − E + F = 0.
/// let mut edges: Vec<(u32, u32)> = m.faces.iter()
///     .flat_map(|f| (0..3).map(move |i| (f[i].min(f[(i + 1) % 3]), f[i].max(f[(i + 1) % 3]))))
///     .collect();
/// edges.sort();
/// edges.dedup();
/// assert_eq!(m.vertices.len() as i64 - edges.len() as i64 + m.faces.len() as i64, 0);
/// // The same picture in f32: the same mesh.
/// let px32: Vec<f32> = px.iter().map(|&v| v as f32).collect();
/// assert_eq!(mesh_image(&px32, 7, 7, &MeshOptions::DEFAULT)?.faces, m.faces);
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn mesh_image<T: Pixel>(
    pixels: &[T],
    width: usize,
    height: usize,
    opts: &MeshOptions,
) -> Result<ImageMesh, ContourError> {
    let (rings, grid, dropped, exact) = simplified(pixels, width, height, opts)?;
    // The exact pass moves no centre across (simplify's module docs; the tests count them
    // independently): only a tolerance or the budget pass leaves centres to count.
    let mismatched = if exact || (rings.is_empty() && grid.ink_count() == 0) {
        0
    } else {
        mismatched_centres(&grid, &rings)
    };
    if rings.is_empty() {
        return Ok(ImageMesh {
            mismatched_centres: mismatched,
            refinement_complete: true,
            dropped,
            ..ImageMesh::default()
        });
    }
    let boundary: usize = rings.iter().map(Vec::len).sum();
    let mut points = Vec::with_capacity(boundary);
    let mut edges = Vec::with_capacity(boundary);
    for ring in &rings {
        let base = points.len();
        let n = ring.len();
        points.extend(ring.iter().map(|p| Point2::new(p[0], p[1])));
        edges.extend((0..n).map(|i| [base + i, base + (i + 1) % n]));
    }
    let mut cdt = constrained(points, edges, "contour")?;
    let params = opts
        .refinement(boundary, width * height)
        .exclude_outer_faces(true);
    let result = cdt.refine(params);
    let mut excluded = vec![false; cdt.num_all_faces()];
    for face in result.excluded_faces {
        excluded[face.index()] = true;
    }
    let mut index = vec![u32::MAX; cdt.num_vertices()];
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for face in cdt.inner_faces() {
        if excluded[face.fix().index()] {
            continue;
        }
        let mut f = [0u32; 3];
        for (k, v) in face.vertices().iter().enumerate() {
            let i = v.fix().index();
            if index[i] == u32::MAX {
                index[i] = vertices.len() as u32;
                let p = v.position();
                vertices.push([p.x, p.y]);
            }
            f[k] = index[i];
        }
        let [a, b, c] = f.map(|i| vertices[i as usize]);
        // Decided exactly: refinement's split points make slivers whose f64 area can round
        // to either sign.
        if orient(a, b, c) < 0.0 {
            f.swap(1, 2);
        }
        faces.push(f);
    }
    if faces.is_empty() {
        // Ink, contours, and yet no face: never hand that back as a mesh.
        return Err(ContourError::EmptyMesh {
            ink_pixels: grid.ink_count(),
            contours: rings.len(),
        });
    }
    Ok(ImageMesh {
        vertices,
        faces,
        rings,
        mismatched_centres: mismatched,
        refinement_complete: result.refinement_complete,
        dropped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// A ring's pixels and box, counted from its crossings, are those of the winding
        /// number at every centre.
        #[test]
        fn a_dropped_ring_counts_the_centres_it_winds_round(
            w in 1usize..20, h in 1usize..20,
            bits in prop::collection::vec(any::<bool>(), 400),
        ) {
            let px: Vec<f64> = (0..w * h).map(|i| bits[i] as u8 as f64).collect();
            let opts = MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET);
            for ring in contours(&px, w, h, &opts).unwrap() {
                let got = DroppedRing::of(&ring);
                let (mut pixels, mut bbox) = (0, [usize::MAX, usize::MAX, 0, 0]);
                for r in 0..h {
                    for c in 0..w {
                        let p = [c as f64 + 0.5, r as f64 + 0.5];
                        if crate::simplify::winding(ring.iter().copied(), p) != 0 {
                            pixels += 1;
                            bbox = [bbox[0].min(c), bbox[1].min(r), bbox[2].max(c), bbox[3].max(r)];
                        }
                    }
                }
                prop_assert_eq!((got.pixels, got.bbox), (pixels, bbox));
            }
        }
    }
}
