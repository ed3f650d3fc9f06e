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

/// Distance from `c` to segment `ab`, the segment parameter of the nearest point, and the
/// nearest point.
fn segment_distance(a: Point, b: Point, c: Point) -> (f64, f64, Point) {
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let l2 = ex * ex + ey * ey;
    let t = if l2 > 0.0 {
        (((c[0] - a[0]) * ex + (c[1] - a[1]) * ey) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let p = [a[0] + t * ex, a[1] + t * ey];
    ((c[0] - p[0]).hypot(c[1] - p[1]), t, p)
}

/// The clearance penalty `P` of the module docs, adding `weight · ∂P/∂vertices` into `grad`
/// when it is given. Returns `weight · P`.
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
    if !(margin > 0.0 && margin.is_finite()) {
        return Err(ContourError::InvalidOption {
            name: "margin",
            value: margin,
            expected: "a finite number > 0",
        });
    }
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
    let mut total = 0.0;
    for e in edges {
        let (a, b) = (vertices[e[0] as usize], vertices[e[1] as usize]);
        let (xmin, xmax) = (a[0].min(b[0]) - margin, a[0].max(b[0]) + margin);
        let (ymin, ymax) = (a[1].min(b[1]) - margin, a[1].max(b[1]) + margin);
        for &c in centres {
            if c[0] < xmin || c[0] > xmax || c[1] < ymin || c[1] > ymax {
                continue;
            }
            let (d, t, p) = segment_distance(a, b, c);
            if d >= margin {
                continue;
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
        }
    }
    Ok(weight * total)
}
