//! A differentiable penalty that keeps a mesh's boundary away from pixel centres.
//!
//! For boundary edges `e = (a, b)` and centres `c`, with `d(c, e)` the distance from `c` to
//! the segment and `m` the margin,
//!
//! ```text
//! P = Σ_{c, e : d < m} ((m − d(c, e)) / m)²
//! ```
//!
//! Gradient: with `t = clamp((c − a)·(b − a)/|b − a|², 0, 1)` and `p = a + t(b − a)` the
//! nearest point, `∂d/∂a = −(1 − t)(c − p)/d` and `∂d/∂b = −t(c − p)/d` (the derivative
//! through `t` vanishes: `p` is the minimiser, or `t` is clamped), and
//! `∂P/∂d = −2(m − d)/m²`. A centre exactly on an edge (`d = 0`) gets no gradient from it.

use crate::error::{ContourError, validate_faces};
use crate::{Face, Point};

/// The edges of `faces` that belong to exactly one face, each as its face lists it (so the
/// mesh lies to its left when faces are positively oriented), sorted by their unordered
/// vertex pair.
///
/// ```
/// use contour_mesh::boundary_edges;
/// // Two triangles of a square: four boundary edges, the diagonal is interior.
/// let e = boundary_edges(4, &[[0, 1, 2], [0, 2, 3]])?;
/// assert_eq!(e, vec![[0, 1], [3, 0], [1, 2], [2, 3]]);
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn boundary_edges(n_vertices: usize, faces: &[Face]) -> Result<Vec<[u32; 2]>, ContourError> {
    validate_faces(n_vertices, faces)?;
    let mut all: Vec<([u32; 2], [u32; 2])> = faces
        .iter()
        .flat_map(|f| (0..3).map(move |i| [f[i], f[(i + 1) % 3]]))
        .map(|e| ([e[0].min(e[1]), e[0].max(e[1])], e))
        .collect();
    all.sort_unstable();
    let mut out = Vec::new();
    let mut i = 0;
    while i < all.len() {
        let mut j = i + 1;
        while j < all.len() && all[j].0 == all[i].0 {
            j += 1;
        }
        if j - i == 1 {
            out.push(all[i].1);
        }
        i = j;
    }
    Ok(out)
}

/// The edges between faces of two regions (`labels` holds each face's), each once, as the
/// face of the smaller label lists it, sorted by their unordered vertex pair: with
/// [`boundary_edges`], the boundaries of a mesh of regions.
///
/// ```
/// use contour_mesh::interface_edges;
/// // A square of two triangles in two regions: the diagonal is their interface.
/// let e = interface_edges(4, &[[0, 1, 2], [0, 2, 3]], &[5, 2])?;
/// assert_eq!(e, vec![[0, 2]]); // as the face of region 2 lists it
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn interface_edges(
    n_vertices: usize,
    faces: &[Face],
    labels: &[u32],
) -> Result<Vec<[u32; 2]>, ContourError> {
    validate_faces(n_vertices, faces)?;
    if labels.len() != faces.len() {
        return Err(ContourError::InvalidOption {
            name: "labels length",
            value: labels.len() as f64,
            expected: "one label per face",
        });
    }
    let mut all: Vec<([u32; 2], u32, [u32; 2])> = faces
        .iter()
        .zip(labels)
        .flat_map(|(f, &l)| {
            (0..3).map(move |i| {
                let e = [f[i], f[(i + 1) % 3]];
                ([e[0].min(e[1]), e[0].max(e[1])], l, e)
            })
        })
        .collect();
    all.sort_unstable();
    Ok(all
        .chunk_by(|a, b| a.0 == b.0)
        .filter(|w| w.len() == 2 && w[0].1 != w[1].1)
        .map(|w| w[0].2)
        .collect())
}

/// The nearest point of segment `ab` to `c`, and its parameter `t` on the segment.
fn nearest(a: Point, b: Point, c: Point) -> (f64, Point) {
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let l2 = ex * ex + ey * ey;
    let t = if l2 > 0.0 {
        (((c[0] - a[0]) * ex + (c[1] - a[1]) * ey) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (t, [a[0] + t * ex, a[1] + t * ey])
}

/// Distance from `c` to segment `ab`, the segment parameter of the nearest point, and the
/// nearest point.
pub(crate) fn segment_distance(a: Point, b: Point, c: Point) -> (f64, f64, Point) {
    let (t, p) = nearest(a, b, c);
    ((c[0] - p[0]).hypot(c[1] - p[1]), t, p)
}

/// `v.floor() as i64`, inlined: the portable x86-64 target calls libm for `floor`, and the
/// penalty takes two per edge, the exact pass four per shortcut.
#[inline]
pub(crate) fn floor(v: f64) -> i64 {
    let t = v as i64;
    t.saturating_sub(((t as f64) > v) as i64)
}

/// `v.ceil() as i64`, inlined as [`floor`] is.
#[inline]
pub(crate) fn ceil(v: f64) -> i64 {
    let t = v as i64;
    t.saturating_add(((t as f64) < v) as i64)
}

/// The square of [`segment_distance`]'s distance, without its root.
fn segment_distance_squared(a: Point, b: Point, c: Point) -> f64 {
    let (_, p) = nearest(a, b, c);
    let (dx, dy) = (c[0] - p[0], c[1] - p[1]);
    dx * dx + dy * dy
}

/// Pixel centres given in row-major order, indexed by pixel, so that an edge visits only the
/// centres in its box, and in the order of the list (the sums come out bit for bit as a
/// visit of the whole list would make them).
#[derive(Debug, Clone)]
struct CentreGrid {
    col0: i64,
    row0: i64,
    cols: i64,
    rows: i64,
    /// Index into the list of the centre of each pixel of the box, or `u32::MAX`.
    at: Vec<u32>,
}

impl CentreGrid {
    /// `None` unless every centre is a pixel centre (`k + 0.5` on both axes), the list is
    /// in strictly increasing row-major order, and its box is not much larger than the list.
    fn of(centres: &[Point]) -> Option<Self> {
        Self::reusing(centres, Vec::new())
    }

    /// [`CentreGrid::of`] in the memory of `at`, every entry of which is `u32::MAX`.
    fn reusing(centres: &[Point], mut at: Vec<u32>) -> Option<Self> {
        let pixel = |v: f64| {
            let k = v - 0.5;
            (k.abs() < 1e9 && (k as i64) as f64 == k).then_some(k as i64)
        };
        let mut cells = Vec::with_capacity(centres.len());
        for c in centres {
            let cell = (pixel(c[1])?, pixel(c[0])?);
            if cells.last().is_some_and(|&last| last >= cell) {
                return None;
            }
            cells.push(cell);
        }
        let (row0, row1) = (cells.first()?.0, cells.last()?.0);
        let col0 = cells.iter().map(|c| c.1).min()?;
        let col1 = cells.iter().map(|c| c.1).max()?;
        let (rows, cols) = (row1 - row0 + 1, col1 - col0 + 1);
        if rows * cols > 64 * centres.len() as i64 + 4096 {
            return None;
        }
        at.resize((rows * cols) as usize, u32::MAX);
        for (k, &(r, c)) in cells.iter().enumerate() {
            at[((r - row0) * cols + c - col0) as usize] = k as u32;
        }
        Some(CentreGrid {
            col0,
            row0,
            cols,
            rows,
            at,
        })
    }

    /// The index's memory with every entry `u32::MAX` again, clearing only those of
    /// `centres` (the list it was built from), not the whole box.
    fn into_cleared(mut self, centres: &[Point]) -> Vec<u32> {
        for c in centres {
            let (r, col) = (
                (c[1] - 0.5) as i64 - self.row0,
                (c[0] - 0.5) as i64 - self.col0,
            );
            self.at[(r * self.cols + col) as usize] = u32::MAX;
        }
        self.at
    }

    /// Visits the indices of the centres that may lie within `margin` of the segment `ab`,
    /// ascending (a superset; the caller applies the exact test). A centre within `margin`
    /// has its nearest point on the part of the segment within `margin` of its row
    /// vertically, and within `margin` of it horizontally; so each row visits the columns
    /// of that part's extent widened by `margin`: a band along the segment rather than its
    /// box. `reach` (a little over `margin`) absorbs the rounding of these bounds.
    fn along(&self, a: Point, b: Point, margin: f64, mut visit: impl FnMut(usize)) {
        let reach = margin * (1.0 + 1e-9) + 1e-6;
        // The indices k of the centres k + 0.5 in [lo, hi], clipped to `start..start + n`.
        let span = |lo: f64, hi: f64, start: i64, n: i64| {
            let a = (-floor(0.5 - lo) - start).max(0);
            let b = (floor(hi - 0.5) - start).min(n - 1);
            (a, b)
        };
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let (r0, r1) = span(
            a[1].min(b[1]) - reach,
            a[1].max(b[1]) + reach,
            self.row0,
            self.rows,
        );
        for r in r0..=r1 {
            let y = (r + self.row0) as f64 + 0.5;
            let (x0, x1) = if ey != 0.0 {
                let (t0, t1) = ((y - reach - a[1]) / ey, (y + reach - a[1]) / ey);
                let (lo, hi) = (t0.min(t1).max(0.0), t0.max(t1).min(1.0));
                if lo > hi {
                    continue;
                }
                let (p, q) = (a[0] + lo * ex, a[0] + hi * ex);
                (p.min(q), p.max(q))
            } else {
                (a[0].min(b[0]), a[0].max(b[0]))
            };
            let (c0, c1) = span(x0 - reach, x1 + reach, self.col0, self.cols);
            let row = &self.at[(r * self.cols) as usize..][..self.cols as usize];
            for c in c0..=c1 {
                let k = row[c as usize];
                if k != u32::MAX {
                    visit(k as usize);
                }
            }
        }
    }
}

/// Pixel centres indexed once for many evaluations of the clearance penalty `P` (module
/// docs) at one margin, as an optimisation that moves vertices needs: the centres change
/// rarely, the vertices every step.
///
/// ```
/// use contour_mesh::Clearance;
/// let near = Clearance::new(&[[1.5, 0.5], [0.5, 2.5]], 0.4)?;
/// // The edge (0, 0.4)–(3, 0.4) passes 0.1 from (1.5, 0.5): ((0.4 − 0.1)/0.4)².
/// let p = near.penalty(&[[0.0, 0.4], [3.0, 0.4]], &[[0, 1]], 1.0, None)?;
/// assert!((p - 0.5625).abs() < 1e-12);
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Clearance {
    centres: Vec<Point>,
    grid: Option<CentreGrid>,
    margin: f64,
}

impl Clearance {
    /// The centres (any points; pixel centres in row-major order are indexed by pixel) and
    /// the margin `m` (finite, > 0).
    pub fn new(centres: &[Point], margin: f64) -> Result<Self, ContourError> {
        if !(margin > 0.0 && margin.is_finite()) {
            return Err(ContourError::InvalidOption {
                name: "margin",
                value: margin,
                expected: "a finite number > 0",
            });
        }
        Ok(Clearance {
            centres: centres.to_vec(),
            grid: CentreGrid::of(centres),
            margin,
        })
    }

    /// The same margin with other centres, reusing this index's memory: what an
    /// optimisation that gathers its centres afresh every sweep needs (a new index of
    /// centres spread over a large picture costs the picture's area; this one, the centres').
    ///
    /// ```
    /// use contour_mesh::Clearance;
    /// let mut near = Clearance::new(&[[1.5, 0.5]], 0.4)?;
    /// near.reindex(vec![[0.5, 2.5], [1.5, 2.5]]);
    /// // The edge (0, 2.4)–(3, 2.4) passes 0.1 from both new centres, none from the old one.
    /// let p = near.penalty(&[[0.0, 2.4], [3.0, 2.4]], &[[0, 1]], 1.0, None)?;
    /// assert!((p - 2.0 * 0.5625).abs() < 1e-12);
    /// # Ok::<(), contour_mesh::ContourError>(())
    /// ```
    pub fn reindex(&mut self, centres: Vec<Point>) {
        let memory = self
            .grid
            .take()
            .map_or_else(Vec::new, |g| g.into_cleared(&self.centres));
        self.grid = CentreGrid::reusing(&centres, memory);
        self.centres = centres;
    }

    /// `weight · P` over the boundary `edges` of `vertices`, adding `weight · ∂P/∂vertices`
    /// into `grad` when it is given (one entry per vertex).
    pub fn penalty(
        &self,
        vertices: &[Point],
        edges: &[[u32; 2]],
        weight: f64,
        grad: Option<&mut [Point]>,
    ) -> Result<f64, ContourError> {
        for (face, e) in edges.iter().enumerate() {
            if let Some(&vertex) = e.iter().find(|&&v| v as usize >= vertices.len()) {
                return Err(ContourError::FaceIndexOutOfRange {
                    face,
                    vertex,
                    vertices: vertices.len(),
                });
            }
        }
        let mut grad = grad;
        if let Some(g) = grad.as_deref()
            && g.len() != vertices.len()
        {
            return Err(ContourError::InvalidOption {
                name: "grad length",
                value: g.len() as f64,
                expected: "one entry per vertex",
            });
        }
        let (centres, margin) = (&self.centres, self.margin);
        let mut total = 0.0;
        for e in edges {
            let (a, b) = (vertices[e[0] as usize], vertices[e[1] as usize]);
            let (xmin, xmax) = (a[0].min(b[0]) - margin, a[0].max(b[0]) + margin);
            let (ymin, ymax) = (a[1].min(b[1]) - margin, a[1].max(b[1]) + margin);
            let mut term = |k: usize| {
                let c = centres[k];
                if c[0] < xmin || c[0] > xmax || c[1] < ymin || c[1] > ymax {
                    return;
                }
                // Most centres visited are far from the segment: rule them out on the
                // squared distance, with room for its rounding, before the exact `hypot`.
                if segment_distance_squared(a, b, c) > margin * margin * (1.0 + 1e-9) {
                    return;
                }
                let (d, t, p) = segment_distance(a, b, c);
                if d >= margin {
                    return;
                }
                let r = (margin - d) / margin;
                total += r * r;
                if let Some(g) = grad.as_deref_mut()
                    && d > 0.0
                {
                    let dp_dd = -2.0 * r / margin * weight;
                    let u = [(c[0] - p[0]) / d, (c[1] - p[1]) / d];
                    for k in 0..2 {
                        g[e[0] as usize][k] += dp_dd * -(1.0 - t) * u[k];
                        g[e[1] as usize][k] += dp_dd * -t * u[k];
                    }
                }
            };
            match &self.grid {
                Some(g) => g.along(a, b, margin, &mut term),
                None => (0..centres.len()).for_each(&mut term),
            }
        }
        Ok(weight * total)
    }
}

/// The clearance penalty `P` of the module docs, adding `weight · ∂P/∂vertices` into `grad`
/// when it is given. Returns `weight · P`. One evaluation of [`Clearance::penalty`].
///
/// ```
/// use contour_mesh::clearance_penalty;
/// let v = [[0.0, 0.0], [2.0, 0.0]];
/// // A centre 0.1 from the edge with margin 0.4: ((0.4 − 0.1)/0.4)² = 0.5625.
/// let mut g = vec![[0.0; 2]; 2];
/// let p = clearance_penalty(&v, &[[0, 1]], &[[1.0, 0.1]], 0.4, 1.0, Some(&mut g))?;
/// assert!((p - 0.5625).abs() < 1e-12);
/// // Moving the edge away from the centre (down, −y) lowers the penalty.
/// assert!(g[0][1] > 0.0 && g[1][1] > 0.0);
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn clearance_penalty(
    vertices: &[Point],
    edges: &[[u32; 2]],
    centres: &[Point],
    margin: f64,
    weight: f64,
    grad: Option<&mut [Point]>,
) -> Result<f64, ContourError> {
    Clearance::new(centres, margin)?.penalty(vertices, edges, weight, grad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Indexed by pixel, the penalty and its gradient are bit for bit those of the visit
        /// of every centre (forced here by one centre off the pixel grid, far away).
        #[test]
        fn the_pixel_index_changes_no_bit(
            raw in prop::collection::vec((0.0f64..20.0, 0.0f64..20.0), 3..12),
            cells in prop::collection::btree_set((0i64..20, 0i64..20), 1..120),
            margin in 0.05f64..3.0,
        ) {
            let v: Vec<Point> = raw.iter().map(|&(x, y)| [x, y]).collect();
            same_bits_as_the_plain_visit(&v, &cells, margin)?;
        }

        /// The same on vertices at half-pixel steps: on centres, on pixel edges, edges
        /// horizontal, vertical or of length zero, and margins that reach centres exactly.
        #[test]
        fn the_pixel_index_changes_no_bit_on_the_grid(
            raw in prop::collection::vec((0i32..40, 0i32..40), 3..12),
            cells in prop::collection::btree_set((0i64..20, 0i64..20), 1..120),
            margin in prop_oneof![Just(0.5), Just(1.0), Just(1.5), Just(2.5), 0.05f64..3.0],
        ) {
            let v: Vec<Point> = raw.iter().map(|&(x, y)| [x as f64 / 2.0, y as f64 / 2.0]).collect();
            same_bits_as_the_plain_visit(&v, &cells, margin)?;
        }
    }

    proptest! {
        /// Reindexed through a sequence of centre lists (pixel centres in boxes that grow,
        /// shrink and move, and lists off the grid), the penalty and its gradient are bit
        /// for bit those of a fresh index of the same centres: no entry of an earlier list
        /// is left behind in the reused memory.
        #[test]
        fn a_reindexed_clearance_is_a_fresh_one(
            raw in prop::collection::vec((0.0f64..30.0, 0.0f64..30.0), 3..10),
            lists in prop::collection::vec(
                (prop::collection::btree_set((0i64..30, 0i64..30), 0..150), any::<bool>()),
                1..6,
            ),
            margin in 0.05f64..3.0,
        ) {
            let v: Vec<Point> = raw.iter().map(|&(x, y)| [x, y]).collect();
            let edges: Vec<[u32; 2]> = (0..v.len() as u32)
                .map(|i| [i, (i + 1) % v.len() as u32])
                .collect();
            let mut reused = Clearance::new(&[], margin).unwrap();
            for (cells, off_grid) in &lists {
                let mut centres: Vec<Point> = cells
                    .iter()
                    .map(|&(r, c)| [c as f64 + 0.5, r as f64 + 0.5])
                    .collect();
                if *off_grid {
                    centres.push([7.25, 40.0]);
                }
                let fresh = Clearance::new(&centres, margin).unwrap();
                reused.reindex(centres.clone());
                prop_assert_eq!(reused.grid.is_some(), fresh.grid.is_some());
                let (mut g1, mut g2) = (vec![[0.0; 2]; v.len()], vec![[0.0; 2]; v.len()]);
                let p1 = reused.penalty(&v, &edges, 1.3, Some(&mut g1)).unwrap();
                let p2 = fresh.penalty(&v, &edges, 1.3, Some(&mut g2)).unwrap();
                prop_assert_eq!(p1.to_bits(), p2.to_bits());
                for (a, b) in g1.iter().zip(&g2) {
                    prop_assert_eq!(
                        [a[0].to_bits(), a[1].to_bits()],
                        [b[0].to_bits(), b[1].to_bits()]
                    );
                }
                if let Some(g) = &reused.grid {
                    let set = g.at.iter().filter(|&&k| k != u32::MAX).count();
                    prop_assert_eq!(set, centres.len(), "stale entries in the index");
                }
            }
        }
    }

    fn same_bits_as_the_plain_visit(
        v: &[Point],
        cells: &std::collections::BTreeSet<(i64, i64)>,
        margin: f64,
    ) -> Result<(), TestCaseError> {
        {
            let edges: Vec<[u32; 2]> = (0..v.len() as u32)
                .map(|i| [i, (i + 1) % v.len() as u32])
                .collect();
            let centres: Vec<Point> = cells
                .iter()
                .map(|&(r, c)| [c as f64 + 0.5, r as f64 + 0.5])
                .collect();
            prop_assert!(CentreGrid::of(&centres).is_some());
            let mut plain = centres.clone();
            plain.push([1e6 + 0.25, 1e6]);
            prop_assert!(CentreGrid::of(&plain).is_none());
            let (mut g1, mut g2) = (vec![[0.0; 2]; v.len()], vec![[0.0; 2]; v.len()]);
            let p1 = clearance_penalty(v, &edges, &centres, margin, 1.3, Some(&mut g1)).unwrap();
            let p2 = clearance_penalty(v, &edges, &plain, margin, 1.3, Some(&mut g2)).unwrap();
            prop_assert_eq!(p1.to_bits(), p2.to_bits());
            for (a, b) in g1.iter().zip(&g2) {
                prop_assert_eq!(
                    [a[0].to_bits(), a[1].to_bits()],
                    [b[0].to_bits(), b[1].to_bits()]
                );
            }
        }
        Ok(())
    }

    #[test]
    fn the_inlined_floor_and_ceil_are_floor_and_ceil() {
        for v in [
            -2.5,
            -2.0,
            -1e-300,
            -0.0,
            0.0,
            0.3,
            1.0,
            7.9999,
            1e300,
            -1e300,
            f64::NAN,
        ] {
            assert_eq!(floor(v), v.floor() as i64, "{v}");
            assert_eq!(ceil(v), v.ceil() as i64, "{v}");
        }
    }

    #[test]
    fn the_index_takes_only_sorted_pixel_centres() {
        assert!(CentreGrid::of(&[[0.5, 0.5], [1.5, 0.5]]).is_some());
        // Out of row-major order, repeated, or off the pixel grid: the plain visit.
        assert!(CentreGrid::of(&[[1.5, 0.5], [0.5, 0.5]]).is_none());
        assert!(CentreGrid::of(&[[0.5, 0.5], [0.5, 0.5]]).is_none());
        assert!(CentreGrid::of(&[[0.5, 0.5], [1.0, 0.5]]).is_none());
        assert!(CentreGrid::of(&[]).is_none());
        // Two centres far apart would need a huge index: the plain visit.
        assert!(CentreGrid::of(&[[0.5, 0.5], [9000.5, 9000.5]]).is_none());
    }
}
