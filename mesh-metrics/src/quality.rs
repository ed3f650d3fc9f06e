//! Triangle quality: Knupp's shape metric and the Verdict family (Knupp 2003; the Verdict
//! library's `V_TriMetric.cpp`). Each function documents its formula, its range and its
//! value for an equilateral triangle. Notation: edge lengths `l0, l1, l2`, area `A` (unsigned
//! unless stated), `Σl² = l0² + l1² + l2²`.
//!
//! Degenerate triangles (zero area or a zero-length edge) never give NaN: metrics that grow
//! with badness return `+∞`, metrics that shrink return 0 (angles: min 0°, max 180°).

use crate::Tri;

const SQRT3: f64 = 1.732_050_807_568_877_2;

fn lengths(t: &Tri) -> [f64; 3] {
    let l = |a: [f64; 2], b: [f64; 2]| ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    [l(t[1], t[2]), l(t[2], t[0]), l(t[0], t[1])]
}

/// Signed area, positive for counter-clockwise (in the coordinates as given).
///
/// ```
/// use mesh_metrics::quality::signed_area;
/// assert_eq!(signed_area([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), 0.5);
/// assert_eq!(signed_area([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]), -0.5);
/// ```
pub fn signed_area(t: Tri) -> f64 {
    0.5 * ((t[1][0] - t[0][0]) * (t[2][1] - t[0][1]) - (t[1][1] - t[0][1]) * (t[2][0] - t[0][0]))
}

/// Unsigned area.
///
/// ```
/// use mesh_metrics::quality::area;
/// assert_eq!(area([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]]), 0.5);
/// ```
pub fn area(t: Tri) -> f64 {
    signed_area(t).abs()
}

/// Knupp's shape metric `f = 4√3·A/Σl²` (the inverse of the condition number), for either
/// orientation. Range [0, 1]: 1 for equilateral, 0 for degenerate.
///
/// ```
/// use mesh_metrics::knupp_shape;
/// // The right isosceles triangle: 4√3·½/(1 + 1 + 2) = √3/2.
/// let f = knupp_shape([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
/// assert!((f - 3f64.sqrt() / 2.0).abs() < 1e-12);
/// assert_eq!(knupp_shape([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), 0.0);
/// ```
pub fn knupp_shape(t: Tri) -> f64 {
    shape_of_area(t, area(t))
}

/// `4√3·a/Σl²` clamped to [0, 1]; 0 when every edge vanishes.
fn shape_of_area(t: Tri, a: f64) -> f64 {
    let s: f64 = lengths(&t).iter().map(|x| x * x).sum();
    if s > 0.0 {
        (4.0 * SQRT3 * a / s).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Knupp's shape with the *signed* area of the triangle as listed: `max(0, 4√3·A_s/Σl²)`, so
/// a face listed clockwise (inverted, in a CCW mesh) scores 0. Range [0, 1].
///
/// ```
/// use mesh_metrics::knupp_shape_signed;
/// let ccw = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
/// assert!(knupp_shape_signed(ccw) > 0.86);
/// assert_eq!(knupp_shape_signed([ccw[0], ccw[2], ccw[1]]), 0.0);
/// ```
pub fn knupp_shape_signed(t: Tri) -> f64 {
    shape_of_area(t, signed_area(t))
}

/// Aspect ratio `l_max·(l0 + l1 + l2)/(4√3·A)`. Range [1, ∞): 1 for equilateral.
///
/// ```
/// use mesh_metrics::quality::aspect_ratio;
/// let r = aspect_ratio([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
/// assert!((r - (2f64.sqrt() + 1.0) / 3f64.sqrt()).abs() < 1e-12);
/// assert_eq!(aspect_ratio([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), f64::INFINITY);
/// ```
pub fn aspect_ratio(t: Tri) -> f64 {
    let l = lengths(&t);
    let a = area(t);
    let lmax = l[0].max(l[1]).max(l[2]);
    if a > 0.0 {
        lmax * (l[0] + l[1] + l[2]) / (4.0 * SQRT3 * a)
    } else {
        f64::INFINITY
    }
}

/// Aspect Frobenius (condition number) `Σl²/(4√3·A)`. Range [1, ∞): 1 for equilateral.
///
/// ```
/// use mesh_metrics::quality::aspect_frobenius;
/// let r = aspect_frobenius([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
/// assert!((r - 2.0 / 3f64.sqrt()).abs() < 1e-12);
/// ```
pub fn aspect_frobenius(t: Tri) -> f64 {
    let l = lengths(&t);
    let a = area(t);
    if a > 0.0 {
        l.iter().map(|x| x * x).sum::<f64>() / (4.0 * SQRT3 * a)
    } else {
        f64::INFINITY
    }
}

/// Radius ratio `R/(2r) = l0·l1·l2·(l0 + l1 + l2)/(16A²)`. Range [1, ∞): 1 for equilateral.
///
/// ```
/// use mesh_metrics::quality::radius_ratio;
/// let r = radius_ratio([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
/// assert!((r - (2f64.sqrt() + 1.0) / 2.0).abs() < 1e-12);
/// ```
pub fn radius_ratio(t: Tri) -> f64 {
    let l = lengths(&t);
    let a = area(t);
    if a > 0.0 {
        l[0] * l[1] * l[2] * (l[0] + l[1] + l[2]) / (16.0 * a * a)
    } else {
        f64::INFINITY
    }
}

/// Edge ratio `l_max/l_min`. Range [1, ∞): 1 for equilateral.
///
/// ```
/// use mesh_metrics::quality::edge_ratio;
/// let r = edge_ratio([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
/// assert!((r - 2f64.sqrt()).abs() < 1e-12);
/// ```
pub fn edge_ratio(t: Tri) -> f64 {
    let l = lengths(&t);
    let (lo, hi) = (l[0].min(l[1]).min(l[2]), l[0].max(l[1]).max(l[2]));
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// The three interior angles in degrees (corner 0, 1, 2), or `None` with a zero-length edge.
///
/// ```
/// use mesh_metrics::quality::angles;
/// let a = angles([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]).unwrap();
/// assert!((a[0] - 90.0).abs() < 1e-9 && (a[1] - 45.0).abs() < 1e-9 && (a[2] - 45.0).abs() < 1e-9);
/// assert_eq!(angles([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]), None);
/// ```
pub fn angles(t: Tri) -> Option<[f64; 3]> {
    let l = lengths(&t);
    if l.contains(&0.0) {
        return None;
    }
    let ang = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        let (u, v) = ([q[0] - p[0], q[1] - p[1]], [r[0] - p[0], r[1] - p[1]]);
        (u[0] * v[1] - u[1] * v[0])
            .abs()
            .atan2(u[0] * v[0] + u[1] * v[1])
            .to_degrees()
    };
    Some([
        ang(t[0], t[1], t[2]),
        ang(t[1], t[2], t[0]),
        ang(t[2], t[0], t[1]),
    ])
}

/// Minimum angle in degrees. Range [0, 60]: 60 for equilateral; 0 when degenerate.
///
/// ```
/// use mesh_metrics::quality::min_angle;
/// assert!((min_angle([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]) - 45.0).abs() < 1e-9);
/// ```
pub fn min_angle(t: Tri) -> f64 {
    angles(t).map_or(0.0, |a| a[0].min(a[1]).min(a[2]))
}

/// Maximum angle in degrees. Range [60, 180]: 60 for equilateral; 180 when degenerate.
///
/// ```
/// use mesh_metrics::quality::max_angle;
/// assert!((max_angle([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]) - 90.0).abs() < 1e-9);
/// assert_eq!(max_angle([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), 180.0);
/// ```
pub fn max_angle(t: Tri) -> f64 {
    angles(t).map_or(180.0, |a| a[0].max(a[1]).max(a[2]))
}

/// Scaled Jacobian `(2/√3)·2A/max(l_i l_j)` = `(2/√3)·sin(θ_min)`. Range [0, 1]: 1 for
/// equilateral, 0 when degenerate (orientation-free, as current Verdict).
///
/// ```
/// use mesh_metrics::quality::scaled_jacobian;
/// // (2/√3)·sin 45°.
/// let j = scaled_jacobian([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]);
/// assert!((j - 2.0 / 3f64.sqrt() * 0.5f64.sqrt()).abs() < 1e-12);
/// ```
pub fn scaled_jacobian(t: Tri) -> f64 {
    let l = lengths(&t);
    let m = (l[0] * l[1]).max(l[1] * l[2]).max(l[2] * l[0]);
    if m > 0.0 {
        (2.0 / SQRT3 * 2.0 * area(t) / m).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

/// Equiangle skew `max((θ_max − 60)/120, (60 − θ_min)/60)`. Range [0, 1]: 0 for equilateral,
/// 1 when degenerate.
///
/// ```
/// use mesh_metrics::quality::equiangle_skew;
/// // max((90 − 60)/120, (60 − 45)/60) = 0.25.
/// assert!((equiangle_skew([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]) - 0.25).abs() < 1e-9);
/// ```
pub fn equiangle_skew(t: Tri) -> f64 {
    let (lo, hi) = (min_angle(t), max_angle(t));
    ((hi - 60.0) / 120.0)
        .max((60.0 - lo) / 60.0)
        .clamp(0.0, 1.0)
}

/// Relative size squared `min(τ², 1/τ²)`, `τ = A/Ā` against a reference (mean) area `Ā`.
/// Range [0, 1]: 1 when the triangle has the reference area (any shape); 0 when degenerate.
///
/// ```
/// use mesh_metrics::quality::relative_size_squared;
/// let t = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]; // area ½
/// assert!((relative_size_squared(t, 0.5) - 1.0).abs() < 1e-12);
/// assert!((relative_size_squared(t, 1.0) - 0.25).abs() < 1e-12);
/// ```
pub fn relative_size_squared(t: Tri, mean_area: f64) -> f64 {
    let a = area(t);
    if a > 0.0 && mean_area > 0.0 && mean_area.is_finite() {
        let tau = a / mean_area;
        (tau * tau).min(1.0 / (tau * tau))
    } else {
        0.0
    }
}

/// Shape and size: `knupp_shape × relative_size_squared`. Range [0, 1]: 1 for an equilateral
/// triangle of the reference area.
///
/// ```
/// use mesh_metrics::quality::shape_and_size;
/// let t = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
/// assert!((shape_and_size(t, 0.5) - 3f64.sqrt() / 2.0).abs() < 1e-12);
/// ```
pub fn shape_and_size(t: Tri, mean_area: f64) -> f64 {
    knupp_shape(t) * relative_size_squared(t, mean_area)
}

/// Knupp's shape (orientation-free, as [`knupp_shape`]) and its gradient with respect to the
/// three corners, for use as a differentiable quality term. With `2A = (b − a) × (c − a)` and
/// `S = Σl²`, `f = 4√3·|A|/S` and
///
/// ```text
/// ∂f/∂p = 4√3 · (sign(A)·∂A/∂p · S − |A| · ∂S/∂p) / S²
/// ∂(2A)/∂a = (b_y − c_y, c_x − b_x)   (and cyclically for b, c)
/// ∂S/∂a    = 2(2a − b − c)
/// ```
///
/// A degenerate triangle (S = 0) returns `(0, 0)`; a zero-area one with distinct corners has
/// the one-sided gradient of |A| taken as 0.
///
/// ```
/// use mesh_metrics::knupp_shape_grad;
/// // At the equilateral triangle f is at its maximum 1, so the gradient vanishes.
/// let h = 3f64.sqrt() / 2.0;
/// let (f, g) = knupp_shape_grad([[0.0, 0.0], [1.0, 0.0], [0.5, h]]);
/// assert!((f - 1.0).abs() < 1e-12);
/// assert!(g.iter().flatten().all(|d| d.abs() < 1e-12));
/// // Elsewhere it matches a central difference.
/// let t = [[0.0, 0.0], [1.0, 0.0], [0.2, 0.5]];
/// let (_, g) = knupp_shape_grad(t);
/// let e = 1e-6;
/// let f = |x: f64| mesh_metrics::knupp_shape([[0.0, 0.0], [1.0, 0.0], [x, 0.5]]);
/// assert!(((f(0.2 + e) - f(0.2 - e)) / (2.0 * e) - g[2][0]).abs() < 1e-8);
/// ```
// Inlined so that a caller that needs only the value (an optimiser's trial steps) drops
// the gradient's arithmetic.
#[inline]
pub fn knupp_shape_grad(t: Tri) -> (f64, [[f64; 2]; 3]) {
    let [a, b, c] = t;
    let s = (a[0] - b[0]).powi(2)
        + (a[1] - b[1]).powi(2)
        + (b[0] - c[0]).powi(2)
        + (b[1] - c[1]).powi(2)
        + (c[0] - a[0]).powi(2)
        + (c[1] - a[1]).powi(2);
    if s <= 0.0 {
        return (0.0, [[0.0; 2]; 3]);
    }
    let a2 = signed_area(t) * 2.0;
    let sign = if a2 > 0.0 {
        1.0
    } else if a2 < 0.0 {
        -1.0
    } else {
        0.0
    };
    let k = 4.0 * SQRT3;
    let f = k * 0.5 * a2.abs() / s;
    let d2a = [
        [b[1] - c[1], c[0] - b[0]],
        [c[1] - a[1], a[0] - c[0]],
        [a[1] - b[1], b[0] - a[0]],
    ];
    let ds = [
        [
            2.0 * (2.0 * a[0] - b[0] - c[0]),
            2.0 * (2.0 * a[1] - b[1] - c[1]),
        ],
        [
            2.0 * (2.0 * b[0] - c[0] - a[0]),
            2.0 * (2.0 * b[1] - c[1] - a[1]),
        ],
        [
            2.0 * (2.0 * c[0] - a[0] - b[0]),
            2.0 * (2.0 * c[1] - a[1] - b[1]),
        ],
    ];
    let mut g = [[0.0; 2]; 3];
    for i in 0..3 {
        for d in 0..2 {
            g[i][d] = k * (sign * 0.5 * d2a[i][d] * s - 0.5 * a2.abs() * ds[i][d]) / (s * s);
        }
    }
    (f, g)
}
