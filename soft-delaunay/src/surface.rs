//! The surface score `s_surf` (paper eq. 5) and the face score `s` (eq. 6), with backward.
//!
//! `s_surf(j, k, l) = S_jk + S_kl + S_lj` for a symmetric `n × n` matrix `S`. It is evaluated
//! as `½ Σ_edges (S_xy + S_yx)`, identical for symmetric `S`, so its gradient with respect to
//! the matrix is symmetric: each edge sends half of `∂L/∂s_surf` to each of its two entries.
//!
//! The face score is `s = min(s_triag / τ, s_surf)`: `s_triag` is a length and `s_surf` a
//! logit, so the temperature `τ` turns the former into a logit. Its subgradient goes to the
//! smaller argument; on an exact tie it goes to `s_surf`.

use crate::Face;
use crate::error::DelaunayError;
use crate::validate::{check_len, validate_triangles};

/// `s_surf` for every triangle, with `s` the row-major `n × n` surface matrix.
///
/// ```
/// use soft_delaunay::surface_scores;
/// // S over 3 vertices, row-major; the face (0, 1, 2) scores S01 + S12 + S20.
/// let s = [0.0, 1.0, 2.0, 1.0, 0.0, 3.0, 2.0, 3.0, 0.0];
/// assert_eq!(surface_scores(&s, 3, &[[0, 1, 2]])?, vec![6.0]);
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub fn surface_scores(s: &[f64], n: usize, triangles: &[Face]) -> Result<Vec<f64>, DelaunayError> {
    check_len("surface matrix", n * n, s.len())?;
    validate_triangles(n, triangles)?;
    Ok(triangles
        .iter()
        .map(|t| {
            let e = |x: u32, y: u32| {
                0.5 * (s[x as usize * n + y as usize] + s[y as usize * n + x as usize])
            };
            e(t[0], t[1]) + e(t[1], t[2]) + e(t[2], t[0])
        })
        .collect())
}

/// Backward of [`surface_scores`]: adds `∂L/∂S` (symmetric) into `d_s`.
///
/// ```
/// use soft_delaunay::{surface_scores, surface_scores_backward};
/// let mut d_s = vec![0.0; 9];
/// surface_scores_backward(3, &[[0, 1, 2]], &[1.0], &mut d_s)?;
/// // Linear in S: the gradient dotted with S is the score itself.
/// let s = [0.0, 1.0, 2.0, 1.0, 0.0, 3.0, 2.0, 3.0, 0.0];
/// let dot: f64 = d_s.iter().zip(&s).map(|(g, v)| g * v).sum();
/// assert_eq!(dot, surface_scores(&s, 3, &[[0, 1, 2]])?[0]);
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub fn surface_scores_backward(
    n: usize,
    triangles: &[Face],
    d_scores: &[f64],
    d_s: &mut [f64],
) -> Result<(), DelaunayError> {
    check_len("d_s", n * n, d_s.len())?;
    check_len("d_scores", triangles.len(), d_scores.len())?;
    validate_triangles(n, triangles)?;
    for (t, &g) in triangles.iter().zip(d_scores) {
        for (x, y) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            d_s[x as usize * n + y as usize] += 0.5 * g;
            d_s[y as usize * n + x as usize] += 0.5 * g;
        }
    }
    Ok(())
}

/// Face scores `s = min(s_triag/τ, s_surf)`.
///
/// ```
/// use soft_delaunay::face_scores;
/// // min(s_triag/τ, s_surf) with τ = 0.01.
/// let s = face_scores(&[0.01, -0.02], &[0.5, 3.0], 0.01)?;
/// assert_eq!(s, vec![0.5, -2.0]);
/// assert!(face_scores(&[0.0], &[0.0], 0.0).is_err());
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub fn face_scores(s_triag: &[f64], s_surf: &[f64], tau: f64) -> Result<Vec<f64>, DelaunayError> {
    check_tau(tau)?;
    check_len("s_surf", s_triag.len(), s_surf.len())?;
    Ok(s_triag
        .iter()
        .zip(s_surf)
        .map(|(&t, &s)| (t / tau).min(s))
        .collect())
}

fn check_tau(tau: f64) -> Result<(), DelaunayError> {
    if tau > 0.0 && tau.is_finite() {
        Ok(())
    } else {
        Err(DelaunayError::InvalidValue {
            what: "tau",
            value: tau,
        })
    }
}

/// Backward of [`face_scores`]: writes `∂L/∂s_triag` and `∂L/∂s_surf` (overwriting).
///
/// ```
/// use soft_delaunay::face_scores_backward;
/// let (mut dt, mut ds) = ([0.0; 2], [0.0; 2]);
/// face_scores_backward(&[0.01, -0.02], &[0.5, 3.0], 0.01, &[1.0, 1.0], &mut dt, &mut ds)?;
/// // Face 0 takes the s_surf side, face 1 the s_triag side (∂/∂s_triag = 1/τ).
/// assert_eq!((dt, ds), ([0.0, 100.0], [1.0, 0.0]));
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub fn face_scores_backward(
    s_triag: &[f64],
    s_surf: &[f64],
    tau: f64,
    d_s: &[f64],
    d_triag: &mut [f64],
    d_surf: &mut [f64],
) -> Result<(), DelaunayError> {
    check_tau(tau)?;
    let m = s_triag.len();
    check_len("s_surf", m, s_surf.len())?;
    check_len("d_s", m, d_s.len())?;
    check_len("d_triag", m, d_triag.len())?;
    check_len("d_surf", m, d_surf.len())?;
    for i in 0..m {
        if s_triag[i] / tau < s_surf[i] {
            d_triag[i] = d_s[i] / tau;
            d_surf[i] = 0.0;
        } else {
            d_triag[i] = 0.0;
            d_surf[i] = d_s[i];
        }
    }
    Ok(())
}
