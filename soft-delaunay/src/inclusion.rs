//! The Delaunay inclusion score `s_triag` (Rakotosaona et al. 2021, *Differentiable Surface
//! Triangulation*, §3; eq. 1–4 of *Learning 2D Triangular Meshes from Images with
//! Transformers*) and its closed-form backward, derived below.
//!
//! For a triangle `t = (a, b, c)` with circumcentre `o`, and each corner `v ∈ t`, the
//! reduced Voronoi cell of `v` is bounded by the bisectors between `v` and its `K` nearest
//! neighbours *other than the triangle's two other corners*. The signed distance of `o` to
//! the bisector with neighbour `l` (positive on `v`'s side) is
//!
//! ```text
//! f(v, l) = (|o − p_l|² − |o − p_v|²) / (2 L),    L = |p_l − p_v|
//!         = L/2 − (o − p_v)·n,                    n = (p_l − p_v) / L
//! ```
//!
//! (the second form is what is evaluated: `n` and `L/2` are computed once per neighbour
//! pair, not per triangle, and it keeps its precision when `o` is far away)
//!
//! and `s_triag(t) = min_{v ∈ t} min_l f(v, l)`: a signed length, `> 0` iff no considered
//! neighbour lies inside the circumcircle (with `K = n − 1`: iff `t` is Delaunay).
//!
//! **Neighbours.** For each corner, the first `K` of its nearest neighbours (by squared
//! distance, ties to the lower index) that are not the triangle's other corners; with
//! `K ≥ n − 3` this is every other point. Neighbours at distance exactly 0 (duplicates of
//! the corner) are skipped. A triangle with no neighbour at all (3 points) scores `+∞`
//! (its cell is unconstrained) with zero gradient.
//!
//! With `K < n − 3` the score only sees the corners' neighbourhoods: a non-Delaunay
//! triangle whose offending point is outside all three corners' K nearest neighbours can
//! score > 0 (e.g. a long flipped diagonal with small K). Use `K = n − 1` where exactness
//! matters.
//!
//! **Degenerate triangles.** If `|X| ≤ DEGENERATE_RELATIVE_AREA · l_max²`, with
//! `X = (b − a) × (c − a)`, the circumcentre is unreliable: the score is
//! [`DEGENERATE_SCORE`] (invisible for any temperature) and the gradient is zero, as in DST.
//!
//! # Backward
//! The min is a subgradient: only the arg-min pair `(v, l)` receives gradient.
//!
//! ```text
//! ∂f/∂o   = (p_v − p_l) / L
//! ∂f/∂p_l = (p_l − o − f n) / L,    n = (p_l − p_v) / L      (o held fixed)
//! ∂f/∂p_v = (o − p_v + f n) / L
//! ∂o/∂a   = w_a (o − a)ᵀ,  w_a = J(b − c)/X   (and cyclically for b, c), J(x, y) = (−y, x)
//! ```

use crate::error::DelaunayError;
use crate::knn::KnnScratch;
use crate::validate::{check_len, validate_points, validate_triangles};
use crate::{Face, Point};

/// Score given to (near-)collinear triangles: far below zero, so invisible.
///
/// ```
/// use soft_delaunay::{DEGENERATE_SCORE, face_scores, inclusion_scores};
/// // A flat triangle has no circumcentre: it gets the documented score.
/// let s = inclusion_scores(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], &[[0, 1, 2]], 2)?;
/// assert_eq!(s, vec![DEGENERATE_SCORE]);
/// // Its face stays invisible (score < 0) even under the largest surface score and τ.
/// assert!(face_scores(&s, &[1e6], 1e2)?[0] < 0.0);
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub const DEGENERATE_SCORE: f64 = -1e3;
/// Relative area below which a triangle is treated as collinear.
///
/// ```
/// use soft_delaunay::{DEGENERATE_RELATIVE_AREA, circumcenter};
/// // Twice the area below this share of the longest squared edge counts as flat.
/// let h = 0.1 * DEGENERATE_RELATIVE_AREA;
/// assert!(circumcenter([0.0, 0.0], [1.0, 0.0], [0.5, h]).is_none());
/// assert!(circumcenter([0.0, 0.0], [1.0, 0.0], [0.5, 1e-3]).is_some());
/// ```
pub const DEGENERATE_RELATIVE_AREA: f64 = 1e-10;

/// Circumcentre of `(a, b, c)` and twice its signed area `X`, or `None` when degenerate.
///
/// ```
/// use soft_delaunay::circumcenter;
/// let (o, x) = circumcenter([0.0, 0.0], [2.0, 0.0], [0.0, 2.0]).unwrap();
/// assert_eq!((o, x), ([1.0, 1.0], 4.0)); // x is twice the signed area
/// ```
#[inline]
pub fn circumcenter(a: Point, b: Point, c: Point) -> Option<(Point, f64)> {
    let u = [b[0] - a[0], b[1] - a[1]];
    let v = [c[0] - a[0], c[1] - a[1]];
    let x = u[0] * v[1] - u[1] * v[0];
    let uu = u[0] * u[0] + u[1] * u[1];
    let vv = v[0] * v[0] + v[1] * v[1];
    let ww = (u[0] - v[0]).powi(2) + (u[1] - v[1]).powi(2);
    let lmax = uu.max(vv).max(ww);
    // Written so that a NaN area also counts as degenerate.
    if x.abs().partial_cmp(&(DEGENERATE_RELATIVE_AREA * lmax)) != Some(std::cmp::Ordering::Greater)
    {
        return None;
    }
    let o = [
        a[0] + (v[1] * uu - u[1] * vv) / (2.0 * x),
        a[1] + (u[0] * vv - v[0] * uu) / (2.0 * x),
    ];
    Some((o, x))
}

/// Backward of [`circumcenter`]: given `∂L/∂o`, returns `∂L/∂a, ∂L/∂b, ∂L/∂c`.
///
/// ```
/// use soft_delaunay::{circumcenter, circumcenter_backward};
/// let (a, b, c) = ([0.0, 0.0], [2.0, 0.3], [0.4, 1.7]);
/// let (o, x) = circumcenter(a, b, c).unwrap();
/// let g = [0.7, -1.2]; // ∂L/∂o for L = g·o
/// let d = circumcenter_backward(a, b, c, o, x, g);
/// // ∂L/∂c_x against a central difference.
/// let e = 1e-6;
/// let l = |cx: f64| { let (o, _) = circumcenter(a, b, [cx, c[1]]).unwrap(); g[0] * o[0] + g[1] * o[1] };
/// assert!(((l(c[0] + e) - l(c[0] - e)) / (2.0 * e) - d[2][0]).abs() < 1e-7);
/// ```
#[inline]
pub fn circumcenter_backward(
    a: Point,
    b: Point,
    c: Point,
    o: Point,
    x: f64,
    g: Point,
) -> [Point; 3] {
    let corner = |p: Point, q: Point, r: Point| -> Point {
        // w_p = J(q − r)/X with (p, q, r) cyclic; ∂L/∂p = (o − p) (w_p · g).
        let w = [-(q[1] - r[1]) / x, (q[0] - r[0]) / x];
        let s = w[0] * g[0] + w[1] * g[1];
        [(o[0] - p[0]) * s, (o[1] - p[1]) * s]
    };
    [corner(a, b, c), corner(b, c, a), corner(c, a, b)]
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum ArgMin {
    /// Degenerate or unconstrained: no gradient.
    None,
    /// Corner index within the triangle and the neighbour's point index.
    At { corner: u8, neighbour: u32 },
}

/// Inclusion scores of a list of triangles, with what the backward pass needs. Reuse one
/// value across calls to keep its buffers.
///
/// ```
/// use soft_delaunay::InclusionScores;
/// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]];
/// let mut inc = InclusionScores::default();
/// // The Delaunay pair, then the flipped pair.
/// inc.compute(&p, &[[0, 1, 2], [1, 3, 2], [0, 1, 3], [0, 3, 2]], 3)?;
/// let s = inc.scores();
/// assert!(s[0] > 0.0 && s[1] > 0.0 && s[2] < 0.0 && s[3] < 0.0);
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct InclusionScores {
    scores: Vec<f64>,
    arg: Vec<ArgMin>,
    knn: Vec<u32>,
    knn_scratch: KnnScratch,
    kk: usize,
    /// Per neighbour slot `(v, l)`: the bisector's unit normal `n` and `L/2` (0 for a
    /// duplicate of `v`), so that `f(v, l) = L/2 − (o − p_v)·n` needs no square root.
    bisectors: Vec<([f64; 2], f64)>,
}

impl InclusionScores {
    /// Computes `s_triag` for every triangle with neighbourhoods of size `k`.
    ///
    /// ```
    /// use soft_delaunay::{DelaunayError, InclusionScores};
    /// let mut inc = InclusionScores::default();
    /// assert_eq!(inc.compute(&[[0.0, 0.0]], &[], 0), Err(DelaunayError::InvalidK));
    /// assert!(inc.compute(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], &[[0, 1, 5]], 2).is_err());
    /// ```
    pub fn compute(
        &mut self,
        points: &[Point],
        triangles: &[Face],
        k: usize,
    ) -> Result<(), DelaunayError> {
        if k == 0 {
            return Err(DelaunayError::InvalidK);
        }
        validate_points(points)?;
        validate_triangles(points.len(), triangles)?;
        let n = points.len();
        // Two spare neighbours, because the triangle's other corners are skipped.
        let want = k.saturating_add(2);
        self.knn_scratch.fill(points, want, &mut self.knn);
        self.kk = want.min(n.saturating_sub(1));
        self.bisectors.clear();
        for (slot, &l) in self.knn.iter().enumerate() {
            let v = slot / self.kk;
            self.bisectors.push(bisector(points[v], points[l as usize]));
        }
        self.scores.clear();
        self.arg.clear();
        for t in triangles {
            let (s, a) = self.score_one(points, *t, k);
            self.scores.push(s);
            self.arg.push(a);
        }
        Ok(())
    }

    fn score_one(&self, points: &[Point], t: Face, k: usize) -> (f64, ArgMin) {
        let [a, b, c] = t.map(|i| points[i as usize]);
        let Some((o, _)) = circumcenter(a, b, c) else {
            return (DEGENERATE_SCORE, ArgMin::None);
        };
        let mut best = f64::INFINITY;
        let mut arg = ArgMin::None;
        for corner in 0..3 {
            let v = t[corner] as usize;
            let pv = points[v];
            let (x, y) = (t[(corner + 1) % 3], t[(corner + 2) % 3]);
            let u = [o[0] - pv[0], o[1] - pv[1]];
            let slots = v * self.kk..(v + 1) * self.kk;
            let mut used = 0;
            for (&l, &(nrm, half)) in self.knn[slots.clone()].iter().zip(&self.bisectors[slots]) {
                if used == k {
                    break;
                }
                if l == x || l == y || half == 0.0 {
                    continue;
                }
                used += 1;
                let f = half - (u[0] * nrm[0] + u[1] * nrm[1]);
                if f < best {
                    best = f;
                    arg = ArgMin::At {
                        corner: corner as u8,
                        neighbour: l,
                    };
                }
            }
        }
        (best, arg)
    }

    /// The scores, one per triangle, in the order given to [`InclusionScores::compute`].
    ///
    /// ```
    /// use soft_delaunay::InclusionScores;
    /// let mut inc = InclusionScores::default();
    /// inc.compute(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], &[[0, 1, 2]], 2)?;
    /// // The only triangle of three points is Delaunay.
    /// assert_eq!(inc.scores().len(), 1);
    /// assert!(inc.scores()[0] > 0.0);
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn scores(&self) -> &[f64] {
        &self.scores
    }

    /// Backward of the last [`InclusionScores::compute`] (same `points` and `triangles`):
    /// given `∂L/∂s_triag`, writes `∂L/∂points` (overwriting).
    ///
    /// ```
    /// use soft_delaunay::InclusionScores;
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]];
    /// let t = [[0, 1, 2]];
    /// let mut inc = InclusionScores::default();
    /// inc.compute(&p, &t, 3)?;
    /// let mut d = vec![[0.0; 2]; 4];
    /// inc.backward(&p, &t, &[1.0], &mut d)?;
    /// // ∂s/∂x of point 3 against a central difference.
    /// let e = 1e-6;
    /// let mut s = |x: f64| { let mut q = p; q[3][0] = x; inc.compute(&q, &t, 3).map(|_| inc.scores()[0]) };
    /// let fd = (s(1.0 + e)? - s(1.0 - e)?) / (2.0 * e);
    /// assert!((fd - d[3][0]).abs() < 1e-6);
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn backward(
        &self,
        points: &[Point],
        triangles: &[Face],
        d_scores: &[f64],
        d_points: &mut [Point],
    ) -> Result<(), DelaunayError> {
        check_len("triangles", self.scores.len(), triangles.len())?;
        check_len("d_scores", self.scores.len(), d_scores.len())?;
        check_len("d_points", points.len(), d_points.len())?;
        validate_triangles(points.len(), triangles)?;
        d_points.fill([0.0; 2]);
        for (i, t) in triangles.iter().enumerate() {
            let ArgMin::At { corner, neighbour } = self.arg[i] else {
                continue;
            };
            let g = d_scores[i];
            if g == 0.0 {
                continue;
            }
            let [a, b, c] = t.map(|i| points[i as usize]);
            let Some((o, x)) = circumcenter(a, b, c) else {
                continue;
            };
            let v = t[corner as usize] as usize;
            let l = neighbour as usize;
            let (pv, pl) = (points[v], points[l]);
            let (n, half) = bisector(pv, pl);
            let len = 2.0 * half;
            let f = half - ((o[0] - pv[0]) * n[0] + (o[1] - pv[1]) * n[1]);
            let d_o = [-g * n[0], -g * n[1]];
            let d_l = [
                g * (pl[0] - o[0] - f * n[0]) / len,
                g * (pl[1] - o[1] - f * n[1]) / len,
            ];
            let d_v = [
                g * (o[0] - pv[0] + f * n[0]) / len,
                g * (o[1] - pv[1] + f * n[1]) / len,
            ];
            add(&mut d_points[l], d_l);
            add(&mut d_points[v], d_v);
            let dabc = circumcenter_backward(a, b, c, o, x, d_o);
            for (j, d) in t.iter().zip(dabc) {
                add(&mut d_points[*j as usize], d);
            }
        }
        Ok(())
    }
}

/// The bisector between `p_v` and its neighbour `p_l`: unit normal `n = (p_l − p_v)/L`
/// towards `p_l` and `L/2`; `([0, 0], 0)` when the points coincide. With it the signed
/// distance of the circumcentre is `f(v, l) = (|o − p_l|² − |o − p_v|²)/(2L) = L/2 − (o − p_v)·n`
/// (expand `|o − p_l|² = |o − p_v|² − 2 (o − p_v)·(p_l − p_v) + L²`), which also keeps its
/// precision when `o` is far away (near-degenerate triangles).
#[inline]
fn bisector(pv: Point, pl: Point) -> ([f64; 2], f64) {
    let w = [pl[0] - pv[0], pl[1] - pv[1]];
    let len = (w[0] * w[0] + w[1] * w[1]).sqrt();
    if len == 0.0 {
        ([0.0; 2], 0.0)
    } else {
        ([w[0] / len, w[1] / len], 0.5 * len)
    }
}

#[inline]
fn add(p: &mut Point, d: Point) {
    p[0] += d[0];
    p[1] += d[1];
}

/// `s_triag` of every triangle, with neighbourhoods of size `k` (allocating; see
/// [`InclusionScores`] to reuse buffers and for the backward pass).
///
/// ```
/// use soft_delaunay::inclusion_scores;
/// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]];
/// let s = inclusion_scores(&p, &[[0, 1, 2], [0, 1, 3]], 3)?;
/// assert!(s[0] > 0.0 && s[1] < 0.0);
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub fn inclusion_scores(
    points: &[Point],
    triangles: &[Face],
    k: usize,
) -> Result<Vec<f64>, DelaunayError> {
    let mut s = InclusionScores::default();
    s.compute(points, triangles, k)?;
    Ok(s.scores)
}
