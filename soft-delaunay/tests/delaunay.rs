//! Triangulation invariants, inclusion-score properties, gradients against finite
//! differences, ties, and degenerate or bad input.

use proptest::prelude::*;
use soft_delaunay::*;

fn points_strategy(n: std::ops::Range<usize>) -> impl Strategy<Value = Vec<Point>> {
    prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), n)
        .prop_map(|v| v.into_iter().map(|(x, y)| [x, y]).collect())
}

/// Each point's `min(k, n − 1)` nearest others by sorting all distances, ties to the lower
/// index.
fn full_sort_neighbours(pts: &[Point], k: usize) -> Vec<u32> {
    let n = pts.len();
    let kk = k.min(n.saturating_sub(1));
    let mut out = Vec::new();
    for i in 0..n {
        let mut all: Vec<(f64, u32)> = (0..n)
            .filter(|&j| j != i)
            .map(|j| {
                let d = (pts[j][0] - pts[i][0]).powi(2) + (pts[j][1] - pts[i][1]).powi(2);
                (d, j as u32)
            })
            .collect();
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        out.extend(all[..kk].iter().map(|x| x.1));
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn delaunay_faces_are_ccw_with_empty_circumcircles(pts in points_strategy(3..40)) {
        let t = triangulate(&pts).unwrap();
        t.check(&pts).map_err(|e| TestCaseError::fail(e.to_string()))?;
        // Snapped to a lattice: duplicates and co-circular ties everywhere.
        let snapped: Vec<Point> = pts.iter().map(|p| [(p[0] * 3.0).round() / 3.0, (p[1] * 3.0).round() / 3.0]).collect();
        let t = triangulate(&snapped).unwrap();
        t.check(&snapped).map_err(|e| TestCaseError::fail(e.to_string()))?;
    }

    /// The score against its definition, computed the slow way: for each corner `v`, its
    /// `k` nearest points other than the triangle's corners, and the smallest signed
    /// distance `L/2 − (o − p_v)·n` of the circumcentre `o` from their bisectors.
    #[test]
    fn scores_match_the_definition_with_exactly_k_neighbours(
        pts in points_strategy(6..20),
        picks in prop::collection::vec((0usize..1000, 0usize..1000, 0usize..1000), 1..8),
        k in 1usize..4,
    ) {
        let n = pts.len();
        let faces: Vec<Face> = picks
            .iter()
            .map(|&(a, b, c)| [a % n, b % n, c % n].map(|i| i as u32))
            .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
            .collect();
        let got = inclusion_scores(&pts, &faces, k).unwrap();
        for (f, &s) in faces.iter().zip(&got) {
            let [a, b, c] = f.map(|i| pts[i as usize]);
            let Some((o, _)) = circumcenter(a, b, c) else {
                prop_assert_eq!(s, DEGENERATE_SCORE);
                continue;
            };
            let mut want = f64::INFINITY;
            for &v in f {
                let pv = pts[v as usize];
                let d2 = |q: Point| (q[0] - pv[0]).powi(2) + (q[1] - pv[1]).powi(2);
                let mut others: Vec<usize> = (0..n).filter(|&l| !f.contains(&(l as u32))).collect();
                others.sort_by(|&l, &m| d2(pts[l]).total_cmp(&d2(pts[m])));
                for &l in others.iter().take(k) {
                    let len = d2(pts[l]).sqrt();
                    let nrm = [(pts[l][0] - pv[0]) / len, (pts[l][1] - pv[1]) / len];
                    want = want.min(len / 2.0 - ((o[0] - pv[0]) * nrm[0] + (o[1] - pv[1]) * nrm[1]));
                }
            }
            prop_assert!((s - want).abs() <= 1e-9 * (1.0 + want.abs()), "{:?}: {} vs {}", f, s, want);
        }
    }

    #[test]
    fn with_full_neighbourhoods_positive_score_means_delaunay(pts in points_strategy(4..14)) {
        let n = pts.len();
        let t = triangulate(&pts).unwrap();
        let all = candidates(&pts, &t, CandidateSet::Dst { k: n - 1 }).unwrap();
        prop_assert_eq!(all.len(), n * (n - 1) * (n - 2) / 6);
        let s = inclusion_scores(&pts, &all, n - 1).unwrap();
        let mut delaunay: Vec<[u32; 3]> = t.faces().iter().map(|f| { let mut f = *f; f.sort(); f }).collect();
        delaunay.sort();
        let mut positive: Vec<[u32; 3]> = all.iter().zip(&s).filter(|(_, s)| **s > 0.0).map(|(f, _)| { let mut f = *f; f.sort(); f }).collect();
        positive.sort();
        prop_assert_eq!(positive, delaunay);
    }

    #[test]
    fn flipped_diagonals_score_at_most_zero(pts in points_strategy(4..40)) {
        // With full neighbourhoods (with truncated ones, the point that invalidates a
        // flipped triangle may be outside every corner's K nearest, see the crate docs).
        let k = pts.len() - 1;
        let t = triangulate(&pts).unwrap();
        let c = candidates(&pts, &t, CandidateSet::DelaunayAndFlips).unwrap();
        let s = inclusion_scores(&pts, &c, k).unwrap();
        let m = t.faces().len();
        prop_assert!(c.len() <= m + 2 * t.interior_edges().len());
        for (i, v) in s[m..].iter().enumerate() {
            prop_assert!(*v <= 0.0, "flipped candidate {i} scores {v}");
        }
    }

    #[test]
    fn nearest_neighbours_match_a_full_sort(
        pts in points_strategy(1..30),
        snap in 0u32..3,
        k in 1usize..35,
    ) {
        // Snapping to a coarse lattice makes exact distance ties and duplicates common.
        let pts: Vec<Point> = match snap {
            0 => pts,
            s => pts.iter().map(|p| p.map(|v| (v * 2.0 * s as f64).round())).collect(),
        };
        prop_assert_eq!(nearest_neighbours(&pts, k), full_sort_neighbours(&pts, k));
    }

    #[test]
    fn nearest_neighbours_of_large_sets_match_a_full_sort(
        pts in points_strategy(500..1300),
        shape in 0u32..6,
        k in 1usize..14,
    ) {
        // Large enough for the grid search: uniform, snapped (ties and duplicates, points on
        // cell boundaries), clustered in a corner, on a line, on a vertical line, and
        // most points on one spot.
        let pts: Vec<Point> = pts.iter().enumerate().map(|(i, p)| match shape {
            0 => *p,
            1 => p.map(|v| (v * 8.0).round() / 8.0),
            2 => p.map(|v| v.powi(5)),
            3 => [p[0], 0.25],
            4 => [-0.5, p[1]],
            _ => if i % 10 == 0 { *p } else { [0.1, 0.2] },
        }).collect();
        prop_assert_eq!(nearest_neighbours(&pts, k), full_sort_neighbours(&pts, k));
    }

    #[test]
    fn circumcentre_jacobians_sum_to_identity(pts in points_strategy(3..4), g in (-1.0f64..1.0, -1.0f64..1.0)) {
        let (a, b, c) = (pts[0], pts[1], pts[2]);
        if let Some((o, x)) = circumcenter(a, b, c) {
            let d = circumcenter_backward(a, b, c, o, x, [g.0, g.1]);
            let sum = [d[0][0] + d[1][0] + d[2][0], d[0][1] + d[1][1] + d[2][1]];
            let scale = 1.0 + d.iter().map(|v| v[0].abs() + v[1].abs()).sum::<f64>();
            prop_assert!((sum[0] - g.0).abs() < 1e-9 * scale && (sum[1] - g.1).abs() < 1e-9 * scale);
        }
    }

    #[test]
    fn inclusion_backward_matches_finite_differences(pts in points_strategy(6..16), k in 2usize..10) {
        let t = triangulate(&pts).unwrap();
        let tris = candidates(&pts, &t, CandidateSet::DelaunayAndFlips).unwrap();
        let w: Vec<f64> = (0..tris.len()).map(|i| ((i * 31 % 7) as f64) / 7.0 - 0.3).collect();
        let f = |p: &[Point]| -> f64 { inclusion_scores(p, &tris, k).unwrap().iter().zip(&w).map(|(s, w)| s * w).sum() };
        let mut sc = InclusionScores::default();
        sc.compute(&pts, &tris, k).unwrap();
        let mut d = vec![[0.0; 2]; pts.len()];
        sc.backward(&pts, &tris, &w, &mut d).unwrap();
        let h = 1e-7;
        for i in 0..pts.len() {
            for c in 0..2 {
                let (mut pp, mut pm) = (pts.clone(), pts.clone());
                pp[i][c] += h;
                pm[i][c] -= h;
                let fd = (f(&pp) - f(&pm)) / (2.0 * h);
                // Skip kinks: an arg-min switch inside ±h (rare) makes the one-sided slopes differ.
                let (f0, fp) = (f(&pts), f(&pp));
                let one_sided = (fp - f0) / h;
                prop_assume!((one_sided - fd).abs() < 1e-3 * (1.0 + fd.abs()));
                prop_assert!((fd - d[i][c]).abs() < 1e-4 * (1.0 + fd.abs()), "point {i}.{c}: {} vs {fd}", d[i][c]);
            }
        }
    }

    #[test]
    fn face_score_chain_matches_finite_differences(pts in points_strategy(6..14), seed in 0u64..1000) {
        let n = pts.len();
        let smat: Vec<f64> = (0..n * n).map(|i| {
            let (r, c) = (i / n, i % n);
            let (a, b) = (r.min(c) as u64, r.max(c) as u64);
            (((a * 7919 + b * 104729 + seed) % 1000) as f64 / 1000.0 - 0.5) * 0.02
        }).collect();
        let opts = ScoreOptions::DEFAULT.with_candidates(CandidateSet::Delaunay).with_k(6);
        let mut fs = FaceScores::default();
        fs.compute(&pts, &smat, opts).unwrap();
        let tris = fs.triangles.clone();
        let w: Vec<f64> = (0..tris.len()).map(|i| ((i * 13 % 5) as f64) / 5.0 - 0.4).collect();
        let value = |p: &[Point], s: &[f64]| -> f64 {
            let st = inclusion_scores(p, &tris, opts.k).unwrap();
            let ss = surface_scores(s, n, &tris).unwrap();
            face_scores(&st, &ss, opts.tau).unwrap().iter().zip(&w).map(|(a, b)| a * b).sum()
        };
        let (mut dp, mut ds) = (vec![[0.0; 2]; n], vec![0.0; n * n]);
        fs.backward(&pts, &w, &mut dp, &mut ds).unwrap();
        for i in 0..n * n {
            prop_assert!((ds[i] - ds[(i % n) * n + i / n]).abs() < 1e-15, "dS not symmetric");
        }
        let h = 1e-7;
        for e in [(0usize, 1usize), (1, 2), (n - 1, 0)] {
            let idx = e.0 * n + e.1;
            let (mut sp, mut sm) = (smat.clone(), smat.clone());
            sp[idx] += h;
            sm[idx] -= h;
            let fd = (value(&pts, &sp) - value(&pts, &sm)) / (2.0 * h);
            prop_assume!(((value(&pts, &sp) - value(&pts, &smat)) / h - fd).abs() < 1e-3);
            prop_assert!((fd - ds[idx]).abs() < 1e-5 * (1.0 + fd.abs()), "dS[{idx}]: {} vs {fd}", ds[idx]);
        }
        for i in 0..n {
            for c in 0..2 {
                let (mut pp, mut pm) = (pts.clone(), pts.clone());
                pp[i][c] += h;
                pm[i][c] -= h;
                let fd = (value(&pp, &smat) - value(&pm, &smat)) / (2.0 * h);
                prop_assume!(((value(&pp, &smat) - value(&pts, &smat)) / h - fd).abs() < 1e-3 * (1.0 + fd.abs()));
                prop_assert!((fd - dp[i][c]).abs() < 1e-4 * (1.0 + fd.abs()), "point {i}.{c}: {} vs {fd}", dp[i][c]);
            }
        }
    }
}

#[test]
fn ties_give_a_valid_subgradient() {
    // s_triag/τ == s_surf exactly: the subgradient is one of the two one-sided gradients.
    let st = [0.02, -0.01];
    let ss = [2.0, -1.0];
    let (mut dt, mut du) = ([0.0; 2], [0.0; 2]);
    face_scores_backward(&st, &ss, 1e-2, &[1.0, 1.0], &mut dt, &mut du).unwrap();
    for i in 0..2 {
        assert!(dt[i].is_finite() && du[i].is_finite());
        assert!((dt[i] == 100.0 && du[i] == 0.0) || (dt[i] == 0.0 && du[i] == 1.0));
    }
    // Co-circular points (a square): both diagonals tie at s_triag = 0; no NaN anywhere.
    let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
    let mut fs = FaceScores::default();
    fs.compute(&sq, &[0.5; 16], ScoreOptions::default())
        .unwrap();
    assert!(fs.s_triag.iter().all(|s| s.abs() < 1e-12));
    let (mut dp, mut ds) = (vec![[0.0; 2]; 4], vec![0.0; 16]);
    fs.backward(&sq, &vec![1.0; fs.triangles.len()], &mut dp, &mut ds)
        .unwrap();
    assert!(dp.iter().flatten().chain(ds.iter()).all(|v| v.is_finite()));
}

#[test]
fn degenerate_point_sets() {
    for n in 0..3 {
        let pts: Vec<Point> = (0..n).map(|i| [i as f64, 0.5]).collect();
        let t = triangulate(&pts).unwrap();
        assert!(t.faces().is_empty());
    }
    let line: Vec<Point> = (0..10).map(|i| [i as f64 * 0.1, i as f64 * 0.2]).collect();
    assert!(triangulate(&line).unwrap().faces().is_empty());
    // Duplicates are kept once, the first index represents them.
    let dup = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 0.0], [-0.0, 0.0]];
    let t = triangulate(&dup).unwrap();
    assert_eq!(t.representative(), &[0, 1, 2, 1, 0]);
    assert_eq!(t.duplicate_count(), 2);
    assert_eq!(t.faces().len(), 1);
    // Scores of triangles with a repeated point are the degenerate sentinel, no NaN.
    let s = inclusion_scores(&dup, &[[0, 1, 3], [0, 1, 2]], 4).unwrap();
    assert_eq!(s[0], DEGENERATE_SCORE);
    assert!(s[1].is_finite() || s[1] == f64::INFINITY);
    // Huge but valid coordinates work; out-of-range ones are typed errors naming the point.
    let big = [[0.0, 0.0], [1e29, 0.0], [0.0, 1e29], [1e29, 1e29 + 1e25]];
    assert_eq!(triangulate(&big).unwrap().faces().len(), 2);
    assert!(matches!(
        triangulate(&[[0.0, 0.0], [1e31, 0.0], [0.0, 1.0]]),
        Err(DelaunayError::OutOfRange { index: 1, .. })
    ));
    assert!(matches!(
        triangulate(&[[0.0, 0.0], [1.0, f64::NAN], [0.0, 1.0]]),
        Err(DelaunayError::NonFinite { index: 1, .. })
    ));
    assert!(matches!(
        triangulate(&[[1e-300, 0.0]]),
        Err(DelaunayError::OutOfRange { index: 0, .. })
    ));
    assert!(matches!(
        inclusion_scores(&dup, &[[0, 1, 9]], 3),
        Err(DelaunayError::FaceIndexOutOfRange { .. })
    ));
    assert!(matches!(
        inclusion_scores(&dup, &[[0, 1, 2]], 0),
        Err(DelaunayError::InvalidK)
    ));
    assert!(matches!(
        face_scores(&[1.0], &[1.0], 0.0),
        Err(DelaunayError::InvalidValue { .. })
    ));
}

#[test]
fn flatness_is_measured_against_the_longest_edge_whichever_it_is() {
    // a sits d off the midpoint of the diagonal b–c, the longest edge (|b − c|² = 2):
    // twice the area is √2·d, flat when it is at most DEGENERATE_RELATIVE_AREA · 2.
    for scale in [1.0, 1e3] {
        let tri = |d: f64| {
            let e = d / std::f64::consts::SQRT_2;
            let p = |x: f64, y: f64| [scale * x, scale * y];
            circumcenter(p(0.5 - e, 0.5 + e), p(0.0, 0.0), p(1.0, 1.0))
        };
        let limit = 2.0 * DEGENERATE_RELATIVE_AREA / std::f64::consts::SQRT_2;
        assert!(tri(0.85 * limit).is_none(), "scale {scale}: flat");
        assert!(tri(1.15 * limit).is_some(), "scale {scale}: not flat");
    }
    // A flat triangle's face stays invisible under the largest surface score and τ.
    let s = inclusion_scores(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], &[[0, 1, 2]], 2).unwrap();
    assert!(face_scores(&s, &[1e6], 1e2).unwrap()[0] < 0.0, "{s:?}");
}

#[test]
fn batch_matches_single() {
    let a: Vec<Point> = (0..20)
        .map(|i| [((i * 37) % 11) as f64 / 11.0, ((i * 17) % 13) as f64 / 13.0])
        .collect();
    let b: Vec<Point> = a.iter().map(|p| [p[1], -p[0]]).collect();
    let s = vec![0.1; 400];
    let mut out = Vec::new();
    score_batch(&[(&a, &s), (&b, &s)], ScoreOptions::default(), &mut out).unwrap();
    let mut one = FaceScores::default();
    one.compute(&b, &s, ScoreOptions::default()).unwrap();
    assert_eq!(out[1].s, one.s);
}

#[test]
fn geometry_then_surface_equals_compute_and_reads_only_candidate_edges() {
    let p: Vec<Point> = (0..30)
        .map(|i| [((i * 37) % 17) as f64 / 17.0, ((i * 23) % 19) as f64 / 19.0])
        .collect();
    let n = p.len();
    let s: Vec<f64> = (0..n * n)
        .map(|k| {
            let (i, j) = (k / n, k % n);
            ((i * j) % 7) as f64 / 7.0 - 0.4 + ((i + j) % 3) as f64 * 0.1
        })
        .collect();
    let mut whole = FaceScores::default();
    whole.compute(&p, &s, ScoreOptions::default()).unwrap();
    let mut split = FaceScores::default();
    split.compute_geometry(&p, ScoreOptions::default()).unwrap();
    // Keep S only on the candidates' edges: the scores must not change.
    let mut sparse = vec![0.0; n * n];
    for t in &split.triangles {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let (a, b) = (a as usize, b as usize);
            sparse[a * n + b] = s[a * n + b];
            sparse[b * n + a] = s[b * n + a];
        }
    }
    split.compute_surface(&sparse, n).unwrap();
    assert_eq!(whole.triangles, split.triangles);
    assert_eq!(whole.s, split.s);
    assert!(whole.s.iter().any(|&v| v > 0.0) && whole.s.iter().any(|&v| v < 0.0));
    // Surface before geometry, and backward before the surface half, are errors.
    assert!(FaceScores::default().compute_surface(&s, n).is_err());
    assert!(FaceScores::default().compute_surface_edges(&[]).is_err());
    let mut half = FaceScores::default();
    half.compute_geometry(&p, ScoreOptions::default()).unwrap();
    let d = vec![1.0; half.triangles.len()];
    let (mut dp, mut ds) = (vec![[0.0; 2]; n], vec![0.0; n * n]);
    assert!(half.backward(&p, &d, &mut dp, &mut ds).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// S on the candidates' edges gives what the symmetric matrix gives, bit for bit: the
    /// scores, `∂L/∂points`, and per matrix entry pair the sum of its edges' gradients.
    #[test]
    fn surface_on_edges_is_the_symmetric_matrix(
        pts in points_strategy(3..40),
        seed in 0u64..1000,
        flips in proptest::bool::ANY,
    ) {
        let n = pts.len();
        let val = |i: usize, j: usize| {
            let h = (i.min(j) * 7919 + i.max(j) * 104_729) as u64 ^ seed.wrapping_mul(0x9E37_79B9);
            ((h % 2001) as f64 - 1000.0) / 400.0
        };
        let s: Vec<f64> = (0..n * n).map(|k| val(k / n, k % n)).collect();
        let opts = ScoreOptions::DEFAULT.with_candidates(if flips {
            CandidateSet::DelaunayAndFlips
        } else {
            CandidateSet::Delaunay
        });
        let mut dense = FaceScores::default();
        dense.compute(&pts, &s, opts).unwrap();
        let mut edges = FaceScores::default();
        edges.compute_geometry(&pts, opts).unwrap();
        let ev: Vec<f64> = edges.triangles.iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .map(|(a, b)| val(a as usize, b as usize))
            .collect();
        edges.compute_surface_edges(&ev).unwrap();
        prop_assert_eq!(&dense.s_surf, &edges.s_surf);
        prop_assert_eq!(&dense.s, &edges.s);
        let d: Vec<f64> = (0..dense.s.len()).map(|t| ((t * 37 % 11) as f64 - 5.0) / 3.0).collect();
        let (mut dp_dense, mut ds) = (vec![[0.0; 2]; n], vec![0.0; n * n]);
        dense.backward(&pts, &d, &mut dp_dense, &mut ds).unwrap();
        let mut dp_edges = vec![[0.0; 2]; n];
        let d_surf = edges.backward_edges(&pts, &d, &mut dp_edges).unwrap().to_vec();
        prop_assert_eq!(dp_dense, dp_edges);
        let mut by_pair = vec![0.0; n * n];
        for (slot, (a, b)) in edges.triangles.iter()
            .flat_map(|t| [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])])
            .enumerate()
        {
            let (a, b) = (a.min(b) as usize, a.max(b) as usize);
            by_pair[a * n + b] += d_surf[slot / 3];
        }
        for i in 0..n {
            for j in i + 1..n {
                prop_assert_eq!(by_pair[i * n + j], ds[i * n + j] + ds[j * n + i], "pair {} {}", i, j);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// The contract the rendering pipeline relies on: for every candidate set, the first
    /// candidates are exactly the Delaunay faces, in the triangulation's order, and no
    /// triangle is listed twice.
    #[test]
    fn candidates_start_with_the_delaunay_faces(
        pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 3..40),
        k in 1usize..12,
    ) {
        let p: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        let t = soft_delaunay::triangulate(&p).unwrap();
        for set in [CandidateSet::Delaunay, CandidateSet::DelaunayAndFlips, CandidateSet::Dst { k }] {
            let c = soft_delaunay::candidates(&p, &t, set).unwrap();
            prop_assert_eq!(&c[..t.faces().len()], t.faces());
            let mut keys: Vec<[u32; 3]> = c.iter().map(|f| { let mut s = *f; s.sort_unstable(); s }).collect();
            keys.sort_unstable();
            let n = keys.len();
            keys.dedup();
            prop_assert_eq!(keys.len(), n);
        }
    }
}

/// xorshift64: a reproducible stream for tests that count outcomes over many draws.
fn xorshift(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed | 1;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The face score `min(s_triag/τ, s_surf)` with S drawn on the scale of `s_triag/τ`, so that
/// both sides of the min are taken often: the share of faces on the `s_triag` side over all
/// 160 point sets is asserted to lie in [0.25, 0.75], and every point set's chain gradient
/// (into the points, through the inclusion score, and into S) is checked against central
/// differences. (With S at ±0.01, as training starts, the s_triag side is almost never
/// taken, so a test drawn that way cannot see its gradient.)
#[test]
fn face_score_chain_takes_both_sides_of_the_min() {
    let mut rnd = xorshift(0x5eed);
    let (mut triag_side, mut all) = (0usize, 0usize);
    let (mut checked, mut tried) = (0usize, 0usize);
    for _case in 0..160 {
        let n = 6 + (rnd() * 8.0) as usize;
        let pts: Vec<Point> = (0..n)
            .map(|_| [rnd() * 2.0 - 1.0, rnd() * 2.0 - 1.0])
            .collect();
        let opts = ScoreOptions::DEFAULT
            .with_candidates(CandidateSet::DelaunayAndFlips)
            .with_k(6);
        let mut fs = FaceScores::default();
        if fs.compute_geometry(&pts, opts).is_err() || fs.triangles.is_empty() {
            continue;
        }
        // s_triag/τ is O(1..100) here; S entries of a third of its median size put s_surf
        // on both sides of it.
        let mut mags: Vec<f64> = fs.s_triag.iter().map(|s| (s / opts.tau).abs()).collect();
        mags.sort_by(f64::total_cmp);
        let scale = mags[mags.len() / 2].max(1e-3);
        let mut smat = vec![0.0; n * n];
        for r in 0..n {
            for c in r + 1..n {
                let v = (rnd() * 2.0 - 1.0) * scale * 0.7;
                smat[r * n + c] = v;
                smat[c * n + r] = v;
            }
        }
        fs.compute_surface(&smat, n).unwrap();
        for (st, ss) in fs.s_triag.iter().zip(&fs.s_surf) {
            all += 1;
            if st / opts.tau < *ss {
                triag_side += 1;
            }
        }
        let tris = fs.triangles.clone();
        // Degenerate candidates score DEGENERATE_SCORE/τ = −1e5 with zero gradient; weighting
        // them would only drown the differences in rounding.
        let w: Vec<f64> = fs
            .s_triag
            .iter()
            .map(|&st| {
                if st <= DEGENERATE_SCORE / 2.0 {
                    0.0
                } else {
                    rnd() - 0.5
                }
            })
            .collect();
        let value = |p: &[Point], s: &[f64]| -> f64 {
            let st = inclusion_scores(p, &tris, opts.k).unwrap();
            let ss = surface_scores(s, n, &tris).unwrap();
            face_scores(&st, &ss, opts.tau)
                .unwrap()
                .iter()
                .zip(&w)
                .map(|(a, b)| a * b)
                .sum()
        };
        let (mut dp, mut ds) = (vec![[0.0; 2]; n], vec![0.0; n * n]);
        fs.backward(&pts, &w, &mut dp, &mut ds).unwrap();
        let h = 1e-7;
        let central = |f: &dyn Fn(f64) -> f64| -> Option<f64> {
            let (p, z, m) = (f(h), f(0.0), f(-h));
            // Skip a step that straddles a switch of the min or of the inclusion argmin: there
            // the one-sided slopes differ, and the central difference is off by half that
            // difference, so the guard is kept below the assertions' tolerances.
            (((p - z) / h - (z - m) / h).abs() < 1e-5 * (1.0 + ((p - m) / (2.0 * h)).abs()))
                .then_some((p - m) / (2.0 * h))
        };
        for i in 0..n {
            for c in 0..2 {
                let f = |d: f64| {
                    let mut q = pts.clone();
                    q[i][c] += d;
                    value(&q, &smat)
                };
                tried += 1;
                if let Some(fd) = central(&f) {
                    checked += 1;
                    assert!(
                        (fd - dp[i][c]).abs() < 1e-4 * (1.0 + fd.abs()),
                        "point {i}.{c}: {} vs {fd}",
                        dp[i][c]
                    );
                }
            }
        }
        for idx in [1, n + 2, 2 * n + 3, n * n - 2] {
            let f = |d: f64| {
                let mut s = smat.clone();
                s[idx] += d;
                value(&pts, &s)
            };
            tried += 1;
            if let Some(fd) = central(&f) {
                checked += 1;
                assert!(
                    (fd - ds[idx]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "dS[{idx}]: {} vs {fd}",
                    ds[idx]
                );
            }
        }
    }
    let share = triag_side as f64 / all as f64;
    assert!(all > 1000, "only {all} faces scored");
    assert!(
        4 * checked >= 3 * tried,
        "only {checked} of {tried} coordinates were smooth"
    );
    eprintln!("s_triag side {share:.3} of {all} faces; {checked} of {tried} coordinates checked");
    assert!(
        (0.25..=0.75).contains(&share),
        "s_triag side taken by {share:.3} of {all} faces"
    );
}

/// At and on either side of a tie `s_triag/τ = s_surf`: just below, the gradient goes to
/// s_triag (×1/τ); just above and at the tie itself, to s_surf (the documented convention).
#[test]
fn face_score_ties_and_both_sides_of_them() {
    let tau = 1e-2;
    let ss = 1.5;
    for (st, want_triag) in [
        (ss * tau - 1e-12, true),
        (ss * tau, false),
        (ss * tau + 1e-12, false),
    ] {
        let (mut dt, mut du) = ([0.0], [0.0]);
        face_scores_backward(&[st], &[ss], tau, &[1.0], &mut dt, &mut du).unwrap();
        if want_triag {
            assert_eq!((dt[0], du[0]), (1.0 / tau, 0.0), "s_triag = {st}");
        } else {
            assert_eq!((dt[0], du[0]), (0.0, 1.0), "s_triag = {st}");
        }
        assert_eq!(
            face_scores(&[st], &[ss], tau).unwrap()[0],
            (st / tau).min(ss)
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// `circumcenter_backward` directly: ∂(g·o)/∂(a, b, c) against central differences on
    /// random triangles, thin ones included.
    #[test]
    fn circumcenter_backward_matches_central_differences(
        pts in points_strategy(3..4),
        g in (-1.0f64..1.0, -1.0f64..1.0),
    ) {
        let (a, b, c) = (pts[0], pts[1], pts[2]);
        let Some((o, x)) = circumcenter(a, b, c) else { return Ok(()); };
        // Far circumcentres amplify rounding; keep triangles whose circumradius is sane.
        prop_assume!((o[0] - a[0]).hypot(o[1] - a[1]) < 50.0);
        let g = [g.0, g.1];
        let d = circumcenter_backward(a, b, c, o, x, g);
        let h = 1e-7;
        for k in 0..3 {
            for axis in 0..2 {
                let at = |e: f64| {
                    let mut t = [a, b, c];
                    t[k][axis] += e;
                    circumcenter(t[0], t[1], t[2]).map(|(o, _)| g[0] * o[0] + g[1] * o[1])
                };
                let (Some(p), Some(m)) = (at(h), at(-h)) else { continue };
                let fd = (p - m) / (2.0 * h);
                prop_assert!((fd - d[k][axis]).abs() <= 1e-5 * (1.0 + fd.abs()),
                    "corner {k}.{axis}: {} vs {fd}", d[k][axis]);
            }
        }
    }
}
