//! The soft rasterizer's hand-derived backward against central finite differences in f64,
//! on random meshes and on nasty ones, in both distance modes.

use proptest::prelude::*;
use soft_raster::{DistanceMode, SoftOptions, SoftRaster};

mod common;
use common::{H, W, loss, weights};

/// Checks every vertex coordinate and logit; returns the worst relative error.
fn check(
    opts: SoftOptions,
    v: &[[f64; 2]],
    f: &[[u32; 3]],
    l: &[f64],
    tol: f64,
) -> Result<(), TestCaseError> {
    check_h(opts, v, f, l, tol, 1e-6)
}

fn check_h(
    opts: SoftOptions,
    v: &[[f64; 2]],
    f: &[[u32; 3]],
    l: &[f64],
    tol: f64,
    h: f64,
) -> Result<(), TestCaseError> {
    let mut r = SoftRaster::new(opts).unwrap();
    r.forward(v, f, l).unwrap();
    let mut dv = vec![[0.0; 2]; v.len()];
    let mut dl = vec![0.0; l.len()];
    r.backward(&weights(), &mut dv, &mut dl).unwrap();
    for i in 0..v.len() {
        for c in 0..2 {
            // The distance is not differentiable where the nearest edge switches (a medial
            // axis). When the two one-sided differences disagree, such a kink lies within
            // the step, and the central difference is no derivative: shrink the step (the
            // analytic gradient is the one-sided derivative on the pixel's side).
            let mut step = h;
            let fd = loop {
                let at = |dx: f64| {
                    let mut vv = v.to_vec();
                    vv[i][c] += dx;
                    loss(opts, &vv, f, l)
                };
                let (lp, l0, lm) = (at(step), at(0.0), at(-step));
                let (fwd, bwd) = ((lp - l0) / step, (l0 - lm) / step);
                let smooth = (fwd - bwd).abs() <= tol * (1.0 + fwd.abs());
                if smooth || step < h * 1e-2 {
                    break (lp - lm) / (2.0 * step);
                }
                step /= 10.0;
            };
            prop_assert!(
                (fd - dv[i][c]).abs() <= tol * (1.0 + fd.abs()),
                "vertex {i}.{c}: analytic {} vs fd {fd}",
                dv[i][c]
            );
        }
    }
    for k in 0..l.len() {
        let (mut lp, mut lm) = (l.to_vec(), l.to_vec());
        lp[k] += h;
        lm[k] -= h;
        let fd = (loss(opts, v, f, &lp) - loss(opts, v, f, &lm)) / (2.0 * h);
        prop_assert!(
            (fd - dl[k]).abs() <= tol * (1.0 + fd.abs()),
            "logit {k}: analytic {} vs fd {fd}",
            dl[k]
        );
    }
    Ok(())
}

fn opts(mode: DistanceMode, sigma: f64, epsilon: f64) -> SoftOptions {
    SoftOptions::DEFAULT
        .with_size(W, H)
        .with_sigma(sigma)
        .with_distance(mode)
        .with_epsilon(epsilon)
}

fn coord() -> impl Strategy<Value = f64> {
    -1.2f64..1.2
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn random_meshes_euclidean(
        v in prop::collection::vec((coord(), coord()), 5),
        l in prop::collection::vec(-3.0f64..3.0, 3),
        sigma in 0.05f64..0.3,
    ) {
        let v: Vec<[f64; 2]> = v.into_iter().map(|(x, y)| [x, y]).collect();
        let f = [[0, 1, 2], [2, 3, 4], [0, 3, 1]];
        check(opts(DistanceMode::Euclidean, sigma, 0.0), &v, &f, &l, 2e-5)?;
    }

    #[test]
    fn random_meshes_signed_squared(
        v in prop::collection::vec((coord(), coord()), 4),
        l in prop::collection::vec(-3.0f64..3.0, 2),
        sigma in 0.01f64..0.05,
    ) {
        let v: Vec<[f64; 2]> = v.into_iter().map(|(x, y)| [x, y]).collect();
        let f = [[0, 1, 2], [1, 3, 2]];
        check(opts(DistanceMode::SignedSquared, sigma, 0.0), &v, &f, &l, 2e-5)?;
    }

    #[test]
    fn near_degenerate_faces(
        a in (coord(), coord()), b in (coord(), coord()),
        t in 0.1f64..0.9, off in 1e-6f64..1e-4, logit in -2.0f64..2.0,
    ) {
        // The third vertex sits `off` away from segment ab: a sliver.
        let (a, b) = ([a.0, a.1], [b.0, b.1]);
        prop_assume!(((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() > 0.2);
        let c = [a[0] + t * (b[0] - a[0]) - off * (b[1] - a[1]), a[1] + t * (b[1] - a[1]) + off * (b[0] - a[0])];
        // The step must be far below the sliver's width, or it crosses the kink where the
        // nearest edge switches from one long side to the other.
        check_h(opts(DistanceMode::Euclidean, 0.1, 0.0), &[a, b, c], &[[0, 1, 2]], &[logit], 1e-4, off * 1e-3)?;
    }

    #[test]
    fn overlapping_faces(shift in -0.05f64..0.05, l in prop::collection::vec(-1.0f64..4.0, 3)) {
        let v = [[-0.6, -0.5], [0.5, -0.4], [0.0, 0.6], [-0.5 + shift, -0.4], [0.6, -0.45], [0.05, 0.5 + shift]];
        let f = [[0, 1, 2], [3, 4, 5], [0, 1, 2]];
        check(opts(DistanceMode::Euclidean, 0.08, 0.0), &v, &f, &l, 2e-5)?;
    }

    #[test]
    fn faces_at_the_culling_threshold(ratio in 1.0f64..20.0, mode in prop_oneof![Just(DistanceMode::Euclidean), Just(DistanceMode::SignedSquared)]) {
        // Gate g = ε(1 + ratio): the cutoff distance σ·ln(g/ε − 1) lies within a few σ of the
        // edge, so pairs on both sides of the threshold. Finite differences are meaningless
        // across the cut (it jumps by up to ε), so the culled gradient is compared with the
        // exact (unculled) one within the documented bound: per dropped pair, ε for the
        // logit and ε/σ for the distance, scaled by the upstream weights.
        let eps: f64 = 1e-3;
        let g = eps * (1.0 + ratio);
        let logit = (g / (1.0 - g)).ln();
        let sigma = if mode == DistanceMode::Euclidean { 0.1 } else { 0.02 };
        let v = [[-0.7, -0.6], [0.6, -0.5], [0.1, 0.7]];
        let f = [[0, 1, 2]];
        let grads = |e: f64| {
            let mut r = SoftRaster::new(opts(mode, sigma, e)).unwrap();
            r.forward(&v, &f, &[logit]).unwrap();
            let (mut dv, mut dl) = (vec![[0.0; 2]; 3], vec![0.0]);
            r.backward(&weights(), &mut dv, &mut dl).unwrap();
            (dv, dl, r.pair_count())
        };
        let (dv0, dl0, n0) = grads(0.0);
        let (dv1, dl1, n1) = grads(eps);
        prop_assert!(n1 > 0 && n1 < n0, "kept {n1} of {n0} pairs");
        let wsum: f64 = weights().iter().map(|w| w.abs()).sum();
        let scale = if mode == DistanceMode::Euclidean { 1.0 } else { 2.0 * 3.0 };
        prop_assert!((dl0[0] - dl1[0]).abs() <= wsum * eps);
        for i in 0..3 {
            for c in 0..2 {
                prop_assert!((dv0[i][c] - dv1[i][c]).abs() <= wsum * eps * scale / sigma, "{i}.{c}");
            }
        }
        // And the unculled gradient itself matches finite differences.
        check(opts(mode, sigma, 0.0), &v, &f, &[logit], 1e-4)?;
    }
}

#[test]
fn pixel_centres_on_edges() {
    // Vertices on pixel centres of a 12×10 image: edges pass through centres exactly.
    let cx = |c: usize| -1.0 + (2 * c + 1) as f64 / W as f64;
    let cy = |r: usize| -1.0 + (2 * r + 1) as f64 / H as f64;
    // Horizontal and vertical edges run through rows and columns of centres; the corners
    // sit half a pixel past them, so no centre is on a vertex (a cone point of the distance,
    // where no derivative exists).
    let (hx, hy) = (1.0 / W as f64, 1.0 / H as f64);
    let v = [
        [cx(2) - hx, cy(2)],
        [cx(9) + hx, cy(2)],
        [cx(2), cy(8) + hy],
        [cx(9) + hx, cy(8) + hy],
    ];
    let f = [[0, 1, 2], [1, 3, 2]];
    for mode in [DistanceMode::Euclidean, DistanceMode::SignedSquared] {
        let sigma = if mode == DistanceMode::Euclidean {
            0.1
        } else {
            0.02
        };
        check(opts(mode, sigma, 0.0), &v, &f, &[0.5, -0.5], 1e-4).unwrap();
    }
}

#[test]
fn a_vertex_on_a_pixel_centre_gets_a_finite_gradient() {
    // The cone point the test above avoids: the distance has no derivative there, and the
    // backward gives that pixel's share as zero (a subgradient), never inf or NaN.
    let cx = |c: usize| -1.0 + (2 * c + 1) as f64 / W as f64;
    let cy = |r: usize| -1.0 + (2 * r + 1) as f64 / H as f64;
    let v = [[cx(3), cy(2)], [cx(9), cy(4)], [cx(5), cy(8)]];
    for mode in [DistanceMode::Euclidean, DistanceMode::SignedSquared] {
        let mut r = SoftRaster::new(opts(mode, 0.1, 0.0)).unwrap();
        r.forward(&v, &[[0, 1, 2]], &[0.5]).unwrap();
        let (mut dv, mut dl) = (vec![[0.0; 2]; 3], vec![0.0]);
        r.backward(&weights(), &mut dv, &mut dl).unwrap();
        assert!(
            dv.iter().flatten().chain(&dl).all(|g| g.is_finite()),
            "{mode:?}: {dv:?} {dl:?}"
        );
    }
}

#[test]
fn zero_area_faces_render_nothing_and_get_zero_gradient() {
    let v = [[-0.5, -0.5], [0.5, 0.5], [0.0, 0.0]];
    let mut r = SoftRaster::new(opts(DistanceMode::Euclidean, 0.1, 0.0)).unwrap();
    let img = r.forward(&v, &[[0, 1, 2]], &[3.0]).unwrap();
    assert!(img.iter().all(|&x| x == 0.0));
    let mut dv = vec![[1.0; 2]; 3];
    let mut dl = vec![1.0];
    r.backward(&weights(), &mut dv, &mut dl).unwrap();
    assert!(dv.iter().all(|g| *g == [0.0, 0.0]) && dl[0] == 0.0);
}

#[test]
fn per_pixel_face_limit() {
    // Three overlapping faces with ε = 0, so every face reaches every pixel and the limit
    // decides which pairs count. Fixed configurations rather than random ones: where two
    // faces' α are equal at a pixel centre the kept set switches (a kink of the loss), and
    // a random case would, rarely, put one within the finite-difference step.
    let f = [[0, 1, 2], [3, 4, 5], [0, 4, 5]];
    for (shift, k, l) in [
        (0.0, 1, [2.0, -0.5, 0.7]),
        (0.17, 1, [0.3, 1.1, -1.4]),
        (-0.23, 2, [1.5, 0.2, -0.6]),
        (0.09, 2, [-0.8, 2.4, 0.9]),
    ] {
        let v = [
            [-0.8, -0.6],
            [0.6, -0.5],
            [0.0, 0.7],
            [-0.5 + shift, -0.3],
            [0.7, -0.2 + shift],
            [0.1, 0.8],
        ];
        let o = opts(DistanceMode::Euclidean, 0.1, 0.0).with_max_faces_per_pixel(Some(k));
        check(o, &v, &f, &l, 2e-5).unwrap();
    }
}
