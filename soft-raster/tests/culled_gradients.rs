//! The backward in the modes training runs: culling on (ε > 0) and the per-pixel face limit.
//!
//! 1. Against central differences of the *culled* forward, where that forward is smooth:
//!    culling drops a pair the moment its `α` falls below ε, and the face limit switches
//!    pairs where two `α` are equal, so the culled loss jumps there. A coordinate whose
//!    one-sided differences disagree at every step tried has such a switch (or a medial-axis
//!    kink) within the step and is skipped; the test asserts that most are checked.
//! 2. Against the unculled (ε = 0) gradient, within a bound computed from the pairs culling
//!    drops: for a loss `L = Σ_p w_p I_p`, a pair `(k, p)` with `α_k(p) < ε` is dropped,
//!    and its own term is at most `|w_p|·ε` for the logit and `|w_p|·ε/σ` for each vertex
//!    coordinate (Euclidean distance moves at most as fast as a vertex); a kept pair's
//!    transmittance misses the `m_p` dropped factors `1 − α ≥ 1 − ε` of its pixel, so its
//!    term changes by at most `m_p·ε` times its largest size, `|w_p|/4` for the logit and
//!    `|w_p|/(4σ)` for a vertex coordinate. Summed over the pixels of a face, that bound is
//!    zero where nothing is dropped, so a backward that leaves out a term fails it.

use proptest::prelude::*;
use soft_raster::{DistanceMode, SoftOptions, SoftRaster};

mod common;
use common::{H, W, loss, weights};

fn opts(sigma: f64, epsilon: f64, limit: Option<usize>) -> SoftOptions {
    SoftOptions::DEFAULT
        .with_size(W, H)
        .with_sigma(sigma)
        .with_distance(DistanceMode::Euclidean)
        .with_epsilon(epsilon)
        .with_max_faces_per_pixel(limit)
}

fn gradients(
    o: SoftOptions,
    v: &[[f64; 2]],
    f: &[[u32; 3]],
    l: &[f64],
) -> (Vec<[f64; 2]>, Vec<f64>) {
    let mut r = SoftRaster::new(o).unwrap();
    r.forward(v, f, l).unwrap();
    let (mut dv, mut dl) = (vec![[0.0; 2]; v.len()], vec![0.0; l.len()]);
    r.backward(&weights(), &mut dv, &mut dl).unwrap();
    (dv, dl)
}

/// The central difference of `g` at 0 where `g` is smooth, or `None` at a switch or kink.
fn smooth_fd(g: impl Fn(f64) -> f64, tol: f64) -> Option<f64> {
    let mut h = 1e-6;
    for _ in 0..3 {
        let (p, z, m) = (g(h), g(0.0), g(-h));
        let (fwd, bwd) = ((p - z) / h, (z - m) / h);
        if (fwd - bwd).abs() <= tol * (1.0 + fwd.abs()) {
            return Some((p - m) / (2.0 * h));
        }
        h /= 10.0;
    }
    None
}

/// Checks every coordinate and logit where the culled loss is smooth; returns how many were
/// checked and how many there were.
fn check(
    o: SoftOptions,
    v: &[[f64; 2]],
    f: &[[u32; 3]],
    l: &[f64],
) -> Result<(usize, usize), TestCaseError> {
    let tol = 2e-5;
    let (dv, dl) = gradients(o, v, f, l);
    let (mut checked, mut total) = (0, 0);
    for i in 0..v.len() {
        for c in 0..2 {
            total += 1;
            let at = |dx: f64| {
                let mut w = v.to_vec();
                w[i][c] += dx;
                loss(o, &w, f, l)
            };
            if let Some(fd) = smooth_fd(at, tol) {
                checked += 1;
                prop_assert!(
                    (fd - dv[i][c]).abs() <= tol * (1.0 + fd.abs()),
                    "vertex {i}.{c}: analytic {} vs fd {fd} ({o:?})",
                    dv[i][c]
                );
            }
        }
    }
    for k in 0..l.len() {
        total += 1;
        let at = |dx: f64| {
            let mut m = l.to_vec();
            m[k] += dx;
            loss(o, v, f, &m)
        };
        if let Some(fd) = smooth_fd(at, tol) {
            checked += 1;
            prop_assert!(
                (fd - dl[k]).abs() <= tol * (1.0 + fd.abs()),
                "logit {k}: analytic {} vs fd {fd} ({o:?})",
                dl[k]
            );
        }
    }
    Ok((checked, total))
}

fn coord() -> impl Strategy<Value = f64> {
    -1.2f64..1.2
}

/// Five vertices, three overlapping faces.
fn mesh() -> impl Strategy<Value = (Vec<[f64; 2]>, Vec<f64>)> {
    (
        prop::collection::vec((coord(), coord()), 5),
        prop::collection::vec(-3.0f64..3.0, 3),
    )
        .prop_map(|(v, l)| (v.into_iter().map(|(x, y)| [x, y]).collect(), l))
}

const FACES: [[u32; 3]; 3] = [[0, 1, 2], [2, 3, 4], [0, 3, 1]];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]

    /// Culling on (ε from the training default 1e-4 up to 1e-2), with and without a face
    /// limit: the backward is the derivative of the culled forward wherever that exists.
    #[test]
    fn culled_backward_is_the_derivative_of_the_culled_forward(
        (v, l) in mesh(),
        sigma in 0.03f64..0.3,
        eps_exp in -4.0f64..-2.0,
        limit in prop_oneof![Just(None), Just(Some(1)), Just(Some(2))],
    ) {
        let o = opts(sigma, 10f64.powf(eps_exp), limit);
        let (checked, total) = check(o, &v, &FACES, &l)?;
        // Switches are measure-zero: nearly every coordinate is smooth at a random point.
        prop_assert!(4 * checked >= 3 * total, "only {checked} of {total} coordinates smooth");
        let (dv, dl) = gradients(o, &v, &FACES, &l);
        prop_assume!(dl.iter().any(|g| g.abs() > 1e-9) || dv.iter().flatten().any(|g| g.abs() > 1e-9));
    }

    /// The culled gradient is within the bound of the module docs of the unculled one.
    #[test]
    fn culled_gradient_is_within_its_bound_of_the_unculled(
        (v, l) in mesh(),
        sigma in 0.03f64..0.3,
        eps_exp in -4.0f64..-2.0,
    ) {
        let eps = 10f64.powf(eps_exp);
        let (dv_c, dl_c) = gradients(opts(sigma, eps, None), &v, &FACES, &l);
        let (dv_d, dl_d) = gradients(opts(sigma, 0.0, None), &v, &FACES, &l);
        // α of every (face, pixel) pair: each face rendered alone, unculled.
        let alpha: Vec<Vec<f64>> = (0..FACES.len())
            .map(|k| {
                let mut r = SoftRaster::new(opts(sigma, 0.0, None)).unwrap();
                r.forward(&v, &FACES[k..k + 1], &l[k..k + 1]).unwrap().to_vec()
            })
            .collect();
        let w = weights();
        let dropped = |k: usize, p: usize| alpha[k][p] < eps;
        let m: Vec<usize> = (0..W * H).map(|p| (0..FACES.len()).filter(|&k| dropped(k, p)).count()).collect();
        let mut bound_logit = vec![0.0; FACES.len()];
        let mut bound_vertex = vec![0.0; v.len()];
        for k in 0..FACES.len() {
            for p in 0..W * H {
                let (own, others) = if dropped(k, p) { (1.0, 0.0) } else { (0.0, m[p] as f64) };
                bound_logit[k] += w[p].abs() * eps * (own + others / 4.0);
                let bv = w[p].abs() * eps / sigma * (own + others / 4.0);
                for &vi in &FACES[k] {
                    bound_vertex[vi as usize] += bv;
                }
            }
        }
        // Rounding: the two runs sum the same terms in the same order except the dropped ones.
        let slack = 1e-12;
        for k in 0..FACES.len() {
            prop_assert!((dl_c[k] - dl_d[k]).abs() <= bound_logit[k] + slack,
                "logit {k}: |{} − {}| > {}", dl_c[k], dl_d[k], bound_logit[k]);
        }
        for i in 0..v.len() {
            for c in 0..2 {
                prop_assert!((dv_c[i][c] - dv_d[i][c]).abs() <= bound_vertex[i] + slack,
                    "vertex {i}.{c}: |{} − {}| > {}", dv_c[i][c], dv_d[i][c], bound_vertex[i]);
            }
        }
    }
}
