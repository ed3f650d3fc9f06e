//! Signed distance from a point to a triangle's boundary, and its gradient.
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

/// The nearest boundary feature of a triangle for one point, enough to evaluate the
/// gradient of the signed distance.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Nearest {
    /// Signed Euclidean distance, negative inside.
    pub d: f64,
    /// Edge index (0, 1, 2): the edge from `v[e]` to `v[(e+1)%3]`.
    pub edge: usize,
    /// Clamped projection parameter along the edge.
    pub t: f64,
}

/// A positively oriented triangle with its edges precomputed, for many distance queries.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prepared {
    v: [[f64; 2]; 3],
    e: [[f64; 2]; 3],
    inv_len2: [f64; 3],
    /// Unit outward normals of the edges (zero for a zero-length edge).
    n: [[f64; 2]; 3],
}

impl Prepared {
    pub(crate) fn new(v: [[f64; 2]; 3]) -> Self {
        let mut e = [[0.0; 2]; 3];
        let mut inv_len2 = [0.0; 3];
        let mut n = [[0.0; 2]; 3];
        for i in 0..3 {
            let b = v[(i + 1) % 3];
            e[i] = [b[0] - v[i][0], b[1] - v[i][1]];
            let l2 = e[i][0] * e[i][0] + e[i][1] * e[i][1];
            if l2 > 0.0 {
                inv_len2[i] = 1.0 / l2;
                // Inside is where J(e)·w > 0 with J(e) = (−e_y, e_x), so outward is (e_y, −e_x)/|e|.
                let len = l2.sqrt();
                n[i] = [e[i][1] / len, -e[i][0] / len];
            }
        }
        Prepared { v, e, inv_len2, n }
    }

    /// Signed distance from `p` to the boundary (negative inside) and the nearest feature;
    /// ties between edges go to the lowest edge index.
    #[inline]
    pub(crate) fn distance(&self, p: [f64; 2]) -> Nearest {
        let mut best = f64::INFINITY;
        let mut edge = 0;
        let mut tbest = 0.0;
        let mut inside = true;
        for i in 0..3 {
            let [ex, ey] = self.e[i];
            let wx = p[0] - self.v[i][0];
            let wy = p[1] - self.v[i][1];
            let t = ((wx * ex + wy * ey) * self.inv_len2[i]).clamp(0.0, 1.0);
            let dx = wx - t * ex;
            let dy = wy - t * ey;
            let d2 = dx * dx + dy * dy;
            if d2 < best {
                best = d2;
                edge = i;
                tbest = t;
            }
            inside &= ex * wy - ey * wx >= 0.0;
        }
        let dist = best.sqrt();
        Nearest {
            d: if inside { -dist } else { dist },
            edge,
            t: tbest,
        }
    }

    /// The x-range covered by the triangle within the horizontal band `[y0, y1]`, if any.
    #[inline]
    pub(crate) fn band_span(&self, y0: f64, y1: f64) -> Option<(f64, f64)> {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..3 {
            let a = self.v[i];
            if a[1] >= y0 && a[1] <= y1 {
                lo = lo.min(a[0]);
                hi = hi.max(a[0]);
            }
            let b = self.v[(i + 1) % 3];
            for y in [y0, y1] {
                if (a[1] - y) * (b[1] - y) < 0.0 {
                    let x = a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                    lo = lo.min(x);
                    hi = hi.max(x);
                }
            }
        }
        (lo <= hi).then_some((lo, hi))
    }
}

impl Prepared {
    /// Gradient of the signed distance with respect to the triangle's three vertices, given
    /// the nearest feature found by [`Prepared::distance`]. Returns `∂d/∂v[0..3]`.
    #[inline]
    pub(crate) fn distance_grad(&self, p: [f64; 2], near: &Nearest) -> [[f64; 2]; 3] {
        let mut g = [[0.0; 2]; 3];
        let i = near.edge;
        let j = (i + 1) % 3;
        if near.t > 0.0 && near.t < 1.0 && self.inv_len2[i] > 0.0 {
            let [nx, ny] = self.n[i];
            g[i] = [-(1.0 - near.t) * nx, -(1.0 - near.t) * ny];
            g[j] = [-near.t * nx, -near.t * ny];
        } else {
            // The nearest point is the vertex q, at distance |d| from p.
            let k = if near.t >= 1.0 { j } else { i };
            let q = self.v[k];
            let dist = near.d.abs();
            if dist > 0.0 {
                let s = if near.d < 0.0 { -1.0 } else { 1.0 } / dist;
                g[k] = [s * (q[0] - p[0]), s * (q[1] - p[1])];
            }
        }
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signed_distance(v: &[[f64; 2]; 3], p: [f64; 2]) -> Nearest {
        Prepared::new(*v).distance(p)
    }

    fn signed_distance_grad(v: &[[f64; 2]; 3], p: [f64; 2], n: &Nearest) -> [[f64; 2]; 3] {
        Prepared::new(*v).distance_grad(p, n)
    }

    fn tri() -> [[f64; 2]; 3] {
        // Positive orientation in the edge-function sense.
        [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    }

    #[test]
    fn sign_convention_negative_inside() {
        let v = tri();
        assert!(signed_distance(&v, [0.2, 0.2]).d < 0.0);
        assert!(signed_distance(&v, [1.0, 1.0]).d > 0.0);
        assert!((signed_distance(&v, [0.5, -0.5]).d - 0.5).abs() < 1e-15);
        assert!((signed_distance(&v, [0.1, 0.3]).d + 0.1).abs() < 1e-15);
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
            let n = signed_distance(&v, p);
            let g = signed_distance_grad(&v, p, &n);
            for k in 0..3 {
                for c in 0..2 {
                    let h = 1e-6;
                    let mut vp = v;
                    vp[k][c] += h;
                    let mut vm = v;
                    vm[k][c] -= h;
                    let fd = (signed_distance(&vp, p).d - signed_distance(&vm, p).d) / (2.0 * h);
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
