//! Signed distance from pixel centres to a triangle's boundary, and its gradient, for
//! [`LANES`] centres of one pixel row at a time.
//!
//! The triangle is given in *positive* orientation (edge function
//! `(v[i+1] - v[i]) × (p - v[i]) ≥ 0` inside). The distance is the minimum over the three
//! edge segments, negative inside (PyTorch3D's and SoftRas' convention).
//!
//! **Gradient and tie rule.** The gradient goes through the nearest edge only (envelope
//! theorem: the projection parameter `t` is stationary or clamped). Ties between edges go to
//! the lowest edge index (edge `i` runs from `v[i]` to `v[i+1]`). When the nearest point is
//! inside an edge (0 < t < 1) the gradient is that of the signed distance to the edge's
//! *line*, `∂d/∂v[i] = −(1−t)·n`, `∂d/∂v[i+1] = −t·n` with `n` the unit outward normal, which
//! stays smooth as the point crosses the edge. When it is a vertex, `∂d/∂v = sign·(v − p)/|v − p|`
//! (zero when the point sits exactly on the vertex).
//!
//! **Why lanes.** Every function here works on a fixed group of [`LANES`] points with
//! selects instead of branches, so the compiler keeps a group in vector registers (one
//! AVX-512 register per quantity, two AVX2 ones); the rasterizer's inner loops are these
//! functions and nothing else.

/// Pixel centres handled together: eight f64 fill one AVX-512 register.
pub(crate) const LANES: usize = 8;

/// The signed distance of each lane's point and its nearest edge: enough to evaluate the
/// gradient (the projection parameter along the edge is recomputed there, bit for bit, which
/// is cheaper than storing it for every pair).
#[derive(Debug, Clone, Copy)]
pub(crate) struct DistanceLanes {
    /// Signed Euclidean distance, negative inside.
    pub d: [f64; LANES],
    /// Index (0, 1, 2) of the nearest edge, the one from `v[e]` to `v[(e+1)%3]`, as a float
    /// so that it moves through the same selects as the distances.
    pub edge: [f64; LANES],
}

/// A positively oriented triangle with its edges precomputed, for many distance queries.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prepared {
    v: [[f64; 2]; 3],
    e: [[f64; 2]; 3],
    /// `1/|e|²`, zero for a zero-length edge.
    inv_len2: [f64; 3],
    /// Unit outward normals of the edges (zero for a zero-length edge).
    n: [[f64; 2]; 3],
    /// `dx/dy` of each edge (0 for a horizontal one), for [`Prepared::band_span`].
    slope: [f64; 3],
}

impl Prepared {
    pub(crate) fn new(v: [[f64; 2]; 3]) -> Self {
        let mut e = [[0.0; 2]; 3];
        let mut inv_len2 = [0.0; 3];
        let mut n = [[0.0; 2]; 3];
        let mut slope = [0.0; 3];
        for i in 0..3 {
            let b = v[(i + 1) % 3];
            e[i] = [b[0] - v[i][0], b[1] - v[i][1]];
            if e[i][1] != 0.0 {
                slope[i] = e[i][0] / e[i][1];
            }
            let l2 = e[i][0] * e[i][0] + e[i][1] * e[i][1];
            if l2 > 0.0 {
                inv_len2[i] = 1.0 / l2;
                // Inside is where J(e)·w > 0 with J(e) = (−e_y, e_x), so outward is (e_y, −e_x)/|e|.
                let len = l2.sqrt();
                n[i] = [e[i][1] / len, -e[i][0] / len];
            }
        }
        Prepared {
            v,
            e,
            inv_len2,
            n,
            slope,
        }
    }

    /// Signed distance from each `(x[l], y)` to the boundary (negative inside) and the
    /// nearest feature; ties between edges go to the lowest edge index.
    #[inline(always)]
    pub(crate) fn distance_lanes(&self, x: &[f64; LANES], y: f64) -> DistanceLanes {
        let mut best = [f64::INFINITY; LANES];
        let mut edge = [0.0; LANES];
        // Inside iff every edge function is ≥ 0, i.e. iff their minimum is.
        let mut min_cross = [f64::INFINITY; LANES];
        for i in 0..3 {
            let [ex, ey] = self.e[i];
            let il2 = self.inv_len2[i];
            let vx = self.v[i][0];
            let wy = y - self.v[i][1];
            let fi = i as f64;
            for l in 0..LANES {
                let wx = x[l] - vx;
                let t = projection(wx, wy, ex, ey, il2);
                let dx = wx - t * ex;
                let dy = wy - t * ey;
                let d2 = dx * dx + dy * dy;
                // Strict: an equally near later edge does not replace an earlier one.
                let closer = d2 < best[l];
                best[l] = if closer { d2 } else { best[l] };
                edge[l] = if closer { fi } else { edge[l] };
                let cross = ex * wy - ey * wx;
                min_cross[l] = if cross < min_cross[l] {
                    cross
                } else {
                    min_cross[l]
                };
            }
        }
        let mut d = [0.0; LANES];
        for l in 0..LANES {
            let dist = best[l].sqrt();
            d[l] = if min_cross[l] >= 0.0 { -dist } else { dist };
        }
        DistanceLanes { d, edge }
    }

    /// Gradient of the signed distance of each lane's point `(x[l], y)` with respect to the
    /// triangle's vertices, given the nearest feature from [`Prepared::distance_lanes`]:
    /// `∂d/∂(v0x, v0y, v1x, v1y, v2x, v2y)`, one row per coordinate.
    #[inline(always)]
    pub(crate) fn distance_grad_lanes(
        &self,
        x: &[f64; LANES],
        y: f64,
        near: &DistanceLanes,
    ) -> [[f64; LANES]; 6] {
        let mut g = [[0.0; LANES]; 6];
        for l in 0..LANES {
            let (e, d) = (near.edge[l], near.d[l]);
            let pick = |a: [f64; 3]| {
                if e == 0.0 {
                    a[0]
                } else if e == 1.0 {
                    a[1]
                } else {
                    a[2]
                }
            };
            let il2 = pick(self.inv_len2);
            // The same operations on the same values as in `distance_lanes`: the same t.
            let t = projection(
                x[l] - pick([self.v[0][0], self.v[1][0], self.v[2][0]]),
                y - pick([self.v[0][1], self.v[1][1], self.v[2][1]]),
                pick([self.e[0][0], self.e[1][0], self.e[2][0]]),
                pick([self.e[0][1], self.e[1][1], self.e[2][1]]),
                il2,
            );
            let nx = pick([self.n[0][0], self.n[1][0], self.n[2][0]]);
            let ny = pick([self.n[0][1], self.n[1][1], self.n[2][1]]);
            // The edge's end vertex j = (e + 1) mod 3.
            let j = if e == 2.0 { 0.0 } else { e + 1.0 };
            let interior = (t > 0.0) & (t < 1.0) & (il2 > 0.0);
            // Otherwise the nearest point is the vertex k, at distance |d| from p.
            let k = if t >= 1.0 { j } else { e };
            let dist = d.abs();
            let sign = if d < 0.0 { -1.0 } else { 1.0 };
            let s = if dist > 0.0 { sign / dist } else { 0.0 };
            for m in 0..3 {
                let mf = m as f64;
                let w = if mf == e {
                    -(1.0 - t)
                } else if mf == j {
                    -t
                } else {
                    0.0
                };
                let vert = if mf == k { s } else { 0.0 };
                g[2 * m][l] = if interior {
                    w * nx
                } else {
                    vert * (self.v[m][0] - x[l])
                };
                g[2 * m + 1][l] = if interior {
                    w * ny
                } else {
                    vert * (self.v[m][1] - y)
                };
            }
        }
        g
    }

    /// The x-range covered by the triangle within the horizontal band `[y0, y1]`, if any:
    /// from the vertices inside the band and the edges' crossings of its two sides. No
    /// division (the slopes are precomputed) and no branch: it runs once per face and row.
    #[inline(always)]
    pub(crate) fn band_span(&self, y0: f64, y1: f64) -> Option<(f64, f64)> {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..3 {
            let a = self.v[i];
            let inside = (a[1] >= y0) & (a[1] <= y1);
            lo = if inside && a[0] < lo { a[0] } else { lo };
            hi = if inside && a[0] > hi { a[0] } else { hi };
            let by = self.v[(i + 1) % 3][1];
            for y in [y0, y1] {
                let crosses = (a[1] - y) * (by - y) < 0.0;
                let x = a[0] + (y - a[1]) * self.slope[i];
                lo = if crosses && x < lo { x } else { lo };
                hi = if crosses && x > hi { x } else { hi };
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

/// Projection parameter of `w = p − v[i]` on edge `e = v[i+1] − v[i]`, clamped to [0, 1]
/// (two selects; never NaN, as `1/|e|²` is finite).
#[inline(always)]
fn projection(wx: f64, wy: f64, ex: f64, ey: f64, inv_len2: f64) -> f64 {
    let t = (wx * ex + wy * ey) * inv_len2;
    let t = if t > 0.0 { t } else { 0.0 };
    if t < 1.0 { t } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Distance and gradient of one point, through lane 3 of a group whose other lanes hold
    /// unrelated points (so lanes cannot leak into each other unnoticed).
    fn at(v: &[[f64; 2]; 3], p: [f64; 2]) -> (DistanceLanes, [[f64; 2]; 3], usize) {
        let pr = Prepared::new(*v);
        let mut x: [f64; LANES] = std::array::from_fn(|l| 0.37 * l as f64 - 1.1);
        x[3] = p[0];
        let near = pr.distance_lanes(&x, p[1]);
        let g = pr.distance_grad_lanes(&x, p[1], &near);
        let grad = std::array::from_fn(|m| [g[2 * m][3], g[2 * m + 1][3]]);
        (near, grad, 3)
    }

    fn dist(v: &[[f64; 2]; 3], p: [f64; 2]) -> f64 {
        let (near, _, l) = at(v, p);
        near.d[l]
    }

    /// Reference: minimum distance to the three segments, sign from the three edge functions.
    fn reference(v: &[[f64; 2]; 3], p: [f64; 2]) -> f64 {
        let mut best = f64::INFINITY;
        let mut inside = true;
        for i in 0..3 {
            let (a, b) = (v[i], v[(i + 1) % 3]);
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let (wx, wy) = (p[0] - a[0], p[1] - a[1]);
            let t = ((wx * ex + wy * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
            best = best.min((wx - t * ex).hypot(wy - t * ey));
            inside &= ex * wy - ey * wx >= 0.0;
        }
        if inside { -best } else { best }
    }

    fn tri() -> [[f64; 2]; 3] {
        // Positive orientation in the edge-function sense.
        [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    }

    #[test]
    fn sign_convention_negative_inside() {
        let v = tri();
        assert!(dist(&v, [0.2, 0.2]) < 0.0);
        assert!(dist(&v, [1.0, 1.0]) > 0.0);
        assert!((dist(&v, [0.5, -0.5]) - 0.5).abs() < 1e-15);
        assert!((dist(&v, [0.1, 0.3]) + 0.1).abs() < 1e-15);
    }

    #[test]
    fn every_lane_matches_the_reference() {
        let v = [[0.1, -0.2], [0.9, 0.1], [0.2, 0.8]];
        let pr = Prepared::new(v);
        for row in 0..20 {
            let y = -0.6 + 0.09 * row as f64;
            let x: [f64; LANES] = std::array::from_fn(|l| -0.4 + 0.21 * l as f64);
            let near = pr.distance_lanes(&x, y);
            for l in 0..LANES {
                let r = reference(&v, [x[l], y]);
                assert!(
                    (near.d[l] - r).abs() < 1e-14,
                    "({}, {y}): {} vs {r}",
                    x[l],
                    near.d[l]
                );
            }
        }
    }

    #[test]
    fn ties_between_edges_go_to_the_lower_index() {
        // (−1, −1) is nearest to vertex 0, reached through edge 0 (its start, t = 0) and
        // edge 2 (its end, t = 1) at exactly the same distance; edge 0 must win.
        let (near, grad, l) = at(&tri(), [-1.0, -1.0]);
        assert_eq!(near.edge[l], 0.0);
        // Through vertex 0 only (t = 0 on edge 0), pointing from the point to the vertex.
        let h = 1.0 / 2f64.sqrt();
        assert_eq!(grad, [[h, h], [0.0, 0.0], [0.0, 0.0]]);
    }

    #[test]
    fn band_span_of_a_triangle() {
        let pr = Prepared::new([[0.1, -0.2], [0.9, 0.1], [0.2, 0.8]]);
        assert_eq!(pr.band_span(0.5, 0.6).map(|s| s.0 < s.1), Some(true));
        assert!(pr.band_span(0.9, 1.0).is_none());
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let v = [[0.1, -0.2], [0.9, 0.1], [0.2, 0.8]];
        for p in [
            [0.4, 0.3],
            [1.2, 1.0],
            [-0.3, -0.5],
            [0.5, -0.4],
            [0.45, 0.2],
        ] {
            let (_, g, _) = at(&v, p);
            for k in 0..3 {
                for c in 0..2 {
                    let h = 1e-6;
                    let mut vp = v;
                    vp[k][c] += h;
                    let mut vm = v;
                    vm[k][c] -= h;
                    let fd = (dist(&vp, p) - dist(&vm, p)) / (2.0 * h);
                    assert!(
                        (fd - g[k][c]).abs() < 1e-6,
                        "p {p:?} k {k} c {c}: {fd} vs {}",
                        g[k][c]
                    );
                }
            }
        }
    }
}
