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

/// Signed distance from `p` to the boundary of the positively oriented triangle `v`.
#[inline]
pub(crate) fn signed_distance(v: &[[f64; 2]; 3], p: [f64; 2]) -> Nearest {
    let mut best = f64::INFINITY;
    let mut edge = 0;
    let mut tbest = 0.0;
    let mut inside = true;
    for i in 0..3 {
        let a = v[i];
        let b = v[(i + 1) % 3];
        let ex = b[0] - a[0];
        let ey = b[1] - a[1];
        let wx = p[0] - a[0];
        let wy = p[1] - a[1];
        let len2 = ex * ex + ey * ey;
        let t = if len2 > 0.0 {
            ((wx * ex + wy * ey) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dx = wx - t * ex;
        let dy = wy - t * ey;
        let d2 = dx * dx + dy * dy;
        if d2 < best {
            best = d2;
            edge = i;
            tbest = t;
        }
        if ex * wy - ey * wx < 0.0 {
            inside = false;
        }
    }
    let dist = best.sqrt();
    Nearest {
        d: if inside { -dist } else { dist },
        edge,
        t: tbest,
    }
}

/// Gradient of the signed distance with respect to the triangle's three vertices, given the
/// nearest feature found by [`signed_distance`]. Returns `∂d/∂v[0..3]`.
#[inline]
pub(crate) fn signed_distance_grad(v: &[[f64; 2]; 3], p: [f64; 2], n: &Nearest) -> [[f64; 2]; 3] {
    let mut g = [[0.0; 2]; 3];
    let i = n.edge;
    let j = (i + 1) % 3;
    let a = v[i];
    let b = v[j];
    let ex = b[0] - a[0];
    let ey = b[1] - a[1];
    let len = (ex * ex + ey * ey).sqrt();
    if n.t > 0.0 && n.t < 1.0 && len > 0.0 {
        // Outward unit normal of a positively oriented edge: inside is where J(e)·w > 0,
        // J(e) = (−e_y, e_x), so outward is (e_y, −e_x)/|e|.
        let nx = ey / len;
        let ny = -ex / len;
        g[i] = [-(1.0 - n.t) * nx, -(1.0 - n.t) * ny];
        g[j] = [-n.t * nx, -n.t * ny];
    } else {
        let k = if n.t >= 1.0 { j } else { i };
        let q = v[k];
        let dx = q[0] - p[0];
        let dy = q[1] - p[1];
        let dist = (dx * dx + dy * dy).sqrt();
        if dist > 0.0 {
            let s = if n.d < 0.0 { -1.0 } else { 1.0 };
            g[k] = [s * dx / dist, s * dy / dist];
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;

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
