//! Delaunay triangulation of a point set via `spade`, and the candidate triangle sets.

use crate::error::DelaunayError;
use crate::validate::validate_points;
use crate::{Face, Point};
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation as _};

#[derive(Debug, Clone, Copy)]
struct Vertex {
    position: Point2<f64>,
    index: u32,
}

impl HasPosition for Vertex {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.position
    }
}

/// The Delaunay triangulation of a point set.
///
/// Invariants: every face is a CCW triple (positive `(b − a) × (c − a)` in the coordinates as
/// given) of *input* indices, and has an empty circumcircle. Exact duplicates are kept once:
/// the lowest input index represents them, and [`Triangulation::representative`] maps every
/// input index to its representative. Fewer than three distinct points, or all of them
/// collinear, give an empty triangulation.
///
/// ```
/// use soft_delaunay::triangulate;
/// let t = triangulate(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]])?;
/// assert_eq!((t.faces().len(), t.interior_edges().len(), t.duplicate_count()), (2, 1, 0));
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Triangulation {
    faces: Vec<Face>,
    representative: Vec<u32>,
    /// For each interior edge: the two faces' opposite vertices and the edge (a, b).
    interior_edges: Vec<[u32; 4]>,
}

impl Triangulation {
    /// Checks every invariant the crate promises of a triangulation of `points`, the one
    /// checker that the tests and the fuzz targets share (as spade's `sanity_check`):
    /// the duplicate map (each point maps to an earlier-or-same point at the same position,
    /// which maps to itself), faces over representatives only, each face strictly CCW and
    /// with no representative point strictly inside its circumcircle (both by exact
    /// predicates), no edge in more than two faces, and the interior-edge list consistent
    /// with the faces. (spade's triangulation is exactly Delaunay for coordinates of moderate
    /// range; fuzzing found sets mixing magnitudes near 1e16 and near 1 where a point lands
    /// just inside a face's circumcircle, so this check fails there while the faces stay
    /// exactly counter-clockwise.)
    ///
    /// ```
    /// use soft_delaunay::triangulate;
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1], [0.0, 0.0]];
    /// triangulate(&p)?.check(&p)?;
    /// // Against other points, the same faces break the empty-circle property.
    /// let q = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.3, 0.3], [0.0, 0.0]];
    /// assert!(triangulate(&p)?.check(&q).is_err());
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn check(&self, points: &[Point]) -> Result<(), DelaunayError> {
        let broken = |what: String| Err(DelaunayError::Invariant(what));
        let n = points.len();
        if self.representative.len() != n {
            return broken(format!(
                "{} representatives for {n} points",
                self.representative.len()
            ));
        }
        for (i, &r) in self.representative.iter().enumerate() {
            let r = r as usize;
            if r > i || self.representative[r] as usize != r || points[r] != points[i] {
                return broken(format!("point {i} has representative {r}"));
            }
        }
        let p = |i: u32| robust::Coord {
            x: points[i as usize][0],
            y: points[i as usize][1],
        };
        let mut edges: Vec<(u32, u32)> = Vec::with_capacity(3 * self.faces.len());
        for f in &self.faces {
            if f.iter()
                .any(|&v| v as usize >= n || self.representative[v as usize] != v)
            {
                return broken(format!("face {f:?} uses a missing or duplicate point"));
            }
            if robust::orient2d(p(f[0]), p(f[1]), p(f[2])) <= 0.0 {
                return broken(format!("face {f:?} is not strictly counter-clockwise"));
            }
            for d in 0..n as u32 {
                if self.representative[d as usize] == d
                    && !f.contains(&d)
                    && robust::incircle(p(f[0]), p(f[1]), p(f[2]), p(d)) > 0.0
                {
                    return broken(format!("point {d} lies inside the circumcircle of {f:?}"));
                }
            }
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                edges.push((a.min(b), a.max(b)));
            }
        }
        edges.sort_unstable();
        let mut shared = Vec::new();
        for w in edges.chunk_by(|x, y| x == y) {
            match w.len() {
                1 => {}
                2 => shared.push(w[0]),
                _ => return broken(format!("edge {:?} is in {} faces", w[0], w.len())),
            }
        }
        let mut listed: Vec<(u32, u32)> = self
            .interior_edges
            .iter()
            .map(|e| (e[0].min(e[1]), e[0].max(e[1])))
            .collect();
        listed.sort_unstable();
        if listed != shared {
            return broken(format!(
                "{} interior edges listed, {} shared by two faces",
                listed.len(),
                shared.len()
            ));
        }
        Ok(())
    }

    /// Delaunay faces, CCW, as input indices.
    ///
    /// ```
    /// use soft_delaunay::triangulate;
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    /// let t = triangulate(&p)?;
    /// let [a, b, c] = t.faces()[0].map(|i| p[i as usize]);
    /// assert!((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) > 0.0); // CCW
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn faces(&self) -> &[Face] {
        &self.faces
    }

    /// `representative()[i]` is the input index that stands for point `i` (itself unless it
    /// duplicates an earlier point exactly).
    ///
    /// ```
    /// use soft_delaunay::triangulate;
    /// // Point 3 repeats point 0: it is represented by 0 and used by no face.
    /// let t = triangulate(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])?;
    /// assert_eq!(t.representative(), &[0, 1, 2, 0]);
    /// assert!(t.faces().iter().all(|f| !f.contains(&3)));
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn representative(&self) -> &[u32] {
        &self.representative
    }

    /// Number of input points that duplicate an earlier one.
    ///
    /// ```
    /// use soft_delaunay::triangulate;
    /// let t = triangulate(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])?;
    /// assert_eq!(t.duplicate_count(), 2);
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn duplicate_count(&self) -> usize {
        self.representative
            .iter()
            .enumerate()
            .filter(|(i, r)| *i as u32 != **r)
            .count()
    }

    /// Interior edges as `[a, b, c, d]`: edge `ab`, with `c` and `d` the opposite vertices of
    /// its two faces.
    ///
    /// ```
    /// use soft_delaunay::triangulate;
    /// let t = triangulate(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]])?;
    /// let [a, b, c, d] = t.interior_edges()[0];
    /// // The shared edge ab and the two opposite corners: all four points.
    /// let mut all = [a, b, c, d];
    /// all.sort();
    /// assert_eq!(all, [0, 1, 2, 3]);
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn interior_edges(&self) -> &[[u32; 4]] {
        &self.interior_edges
    }
}

/// Triangulates `points`. Errors only on non-finite or out-of-range coordinates.
///
/// ```
/// use soft_delaunay::triangulate;
/// // Collinear or fewer than three points: no faces, no error.
/// assert!(triangulate(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]])?.faces().is_empty());
/// assert!(triangulate(&[])?.faces().is_empty());
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub fn triangulate(points: &[Point]) -> Result<Triangulation, DelaunayError> {
    validate_points(points)?;
    if points.len() > u32::MAX as usize {
        return Err(DelaunayError::LengthMismatch {
            what: "points",
            expected: u32::MAX as usize,
            got: points.len(),
        });
    }
    // Fast path: spade merges vertices at equal positions (`==`, so −0 == +0), so a
    // triangulation with all `n` vertices proves there are no exact duplicates and the
    // representative map is the identity. Otherwise duplicates are removed here, so the
    // mapping is explicit, and the rest is triangulated again (rare: exact duplicates).
    let all = (0..points.len()).map(|i| vertex(points, i)).collect();
    let mut dt = bulk_load(all)?;
    let mut representative: Vec<u32> = (0..points.len() as u32).collect();
    if dt.num_vertices() < points.len() {
        let key = |p: &Point| [p[0] + 0.0, p[1] + 0.0].map(f64::to_bits);
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        order.sort_by(|&a, &b| {
            key(&points[a as usize])
                .cmp(&key(&points[b as usize]))
                .then(a.cmp(&b))
        });
        for w in 1..order.len() {
            let (prev, cur) = (order[w - 1], order[w]);
            if key(&points[prev as usize]) == key(&points[cur as usize]) {
                representative[cur as usize] = representative[prev as usize];
            }
        }
        let kept = (0..points.len())
            .filter(|&i| representative[i] == i as u32)
            .map(|i| vertex(points, i))
            .collect();
        dt = bulk_load(kept)?;
    }
    let mut out = Triangulation {
        faces: Vec::new(),
        representative,
        interior_edges: Vec::new(),
    };
    if dt.num_vertices() < 3 {
        return Ok(out);
    }
    for f in dt.inner_faces() {
        let [a, b, c] = f.vertices().map(|v| v.data().index);
        out.faces.push(ccw(points, [a, b, c]));
    }
    for e in dt.undirected_edges() {
        let d = e.as_directed();
        if let (Some(c), Some(dd)) = (d.opposite_vertex(), d.rev().opposite_vertex()) {
            let [a, b] = d.vertices().map(|v| v.data().index);
            out.interior_edges
                .push([a, b, c.data().index, dd.data().index]);
        }
    }
    Ok(out)
}

fn vertex(points: &[Point], i: usize) -> Vertex {
    Vertex {
        position: Point2::new(points[i][0], points[i][1]),
        index: i as u32,
    }
}

// `bulk_load`, not `bulk_load_stable`: every vertex carries its input index, so the insertion
// order spade picks does not matter, and the stable loader (which goes through the
// constrained triangulation's loader) measured 1.4× slower on 81 points. Both are
// deterministic.
fn bulk_load(vertices: Vec<Vertex>) -> Result<DelaunayTriangulation<Vertex>, DelaunayError> {
    // Unreachable after validate_points; spade's own message is kept, typed.
    DelaunayTriangulation::<Vertex>::bulk_load(vertices)
        .map_err(|e| DelaunayError::Triangulation(e.to_string()))
}

/// Twice the signed area of `(a, b, c)`: positive for CCW.
/// The sign of `(b − a) × (c − a)`, exactly (adaptive-precision predicate): a plain f64
/// cross product gets it wrong for near-collinear corners and for coordinates far apart in
/// magnitude (found by the triangulation fuzz target: corners near 1e16 and near 1).
fn orient_sign(a: Point, b: Point, c: Point) -> f64 {
    let p = |q: Point| robust::Coord { x: q[0], y: q[1] };
    let v = robust::orient2d(p(a), p(b), p(c));
    if v == 0.0 { 0.0 } else { v.signum() }
}

/// Reorders a triangle to CCW (positive signed area, decided exactly); collinear triples are
/// left as given.
///
/// ```
/// use soft_delaunay::ccw;
/// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
/// assert_eq!(ccw(&p, [0, 2, 1]), [0, 1, 2]);
/// assert_eq!(ccw(&p, [0, 1, 2]), [0, 1, 2]);
/// ```
pub fn ccw(points: &[Point], t: Face) -> Face {
    let [a, b, c] = t.map(|i| points[i as usize]);
    if orient_sign(a, b, c) < 0.0 {
        [t[0], t[2], t[1]]
    } else {
        t
    }
}

/// Which triangles get scored and rendered.
///
/// ```
/// use soft_delaunay::{CandidateSet, candidates, triangulate};
/// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]];
/// let t = triangulate(&p)?;
/// let count = |s| candidates(&p, &t, s).map(|c| c.len());
/// assert_eq!(count(CandidateSet::Delaunay)?, 2);
/// assert_eq!(count(CandidateSet::DelaunayAndFlips)?, 4);
/// assert_eq!(count(CandidateSet::Dst { k: 3 })?, 4); // every triangle of 4 points
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CandidateSet {
    /// The Delaunay faces only.
    Delaunay,
    /// The Delaunay faces plus, for every interior edge whose quadrilateral is convex, the
    /// two triangles of its flipped diagonal: exactly the triangles that swap in when that edge flips, so a score that
    /// renders candidates stays continuous through flips. The default.
    #[default]
    DelaunayAndFlips,
    /// DST's set: for each vertex, every triangle it forms with a pair of its `k` nearest
    /// neighbours (deduplicated). `k = n − 1` gives every triangle of the point set.
    Dst {
        /// Neighbour count K.
        k: usize,
    },
}

/// The candidate triangles of `set`, each CCW and listed once. **Order:** the first
/// `tri.faces().len()` candidates are the Delaunay faces, in the triangulation's order, for
/// every set (a caller that renders candidates reads that prefix as the mesh); the set's other
/// triangles follow. For `Dst`, `points` must be the same points that were triangulated, and
/// the set is DST's k-nearest-neighbour triangles together with the Delaunay faces.
///
/// ```
/// use soft_delaunay::{CandidateSet, candidates, triangulate};
/// // Five points, k = n − 1: all C(5, 3) = 10 triangles, CCW, deduplicated.
/// let p = [[0.0, 0.0], [2.0, 0.1], [0.1, 2.0], [2.1, 2.0], [1.0, 0.9]];
/// let t = triangulate(&p)?;
/// let c = candidates(&p, &t, CandidateSet::Dst { k: 4 })?;
/// assert_eq!(c.len(), 10);
/// // The Delaunay faces come first, for every set.
/// assert_eq!(&c[..t.faces().len()], t.faces());
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub fn candidates(
    points: &[Point],
    tri: &Triangulation,
    set: CandidateSet,
) -> Result<Vec<Face>, DelaunayError> {
    validate_points(points)?;
    if tri.representative.len() != points.len() {
        return Err(DelaunayError::LengthMismatch {
            what: "points (for this triangulation)",
            expected: tri.representative.len(),
            got: points.len(),
        });
    }
    Ok(match set {
        CandidateSet::Delaunay => tri.faces.clone(),
        CandidateSet::DelaunayAndFlips => {
            let mut out = tri.faces.clone();
            for &[a, b, c, d] in &tri.interior_edges {
                // Only a convex quadrilateral can flip (its diagonals cross); a concave one's
                // "flipped" triangles overlap and may even be existing faces.
                let side = |p: u32| {
                    orient_sign(points[c as usize], points[d as usize], points[p as usize])
                };
                if side(a) * side(b) < 0.0 {
                    out.push(ccw(points, [c, d, a]));
                    out.push(ccw(points, [d, c, b]));
                }
            }
            out
        }
        CandidateSet::Dst { k } => {
            if k == 0 {
                return Err(DelaunayError::InvalidK);
            }
            let knn = crate::knn::nearest_neighbours(points, k);
            let kk = knn.len() / points.len().max(1);
            let mut out = Vec::new();
            for i in 0..points.len() {
                let nb = &knn[i * kk..(i + 1) * kk];
                for x in 0..nb.len() {
                    for y in x + 1..nb.len() {
                        let mut t = [i as u32, nb[x], nb[y]];
                        t.sort_unstable();
                        out.push(t);
                    }
                }
            }
            out.sort_unstable();
            out.dedup();
            // The Delaunay faces first (the contract), then DST's other triangles.
            let mut delaunay: Vec<Face> = tri
                .faces
                .iter()
                .map(|f| {
                    let mut t = *f;
                    t.sort_unstable();
                    t
                })
                .collect();
            delaunay.sort_unstable();
            let mut all = tri.faces.clone();
            all.extend(
                out.into_iter()
                    .filter(|t| delaunay.binary_search(t).is_err())
                    .map(|t| ccw(points, t)),
            );
            all
        }
    })
}
