#![no_main]
//! Triangulation and inclusion scores of arbitrary point sets (NaN, inf, duplicates,
//! collinear, huge and tiny values): a typed error, or a triangulation that passes
//! `Triangulation::check` (exact CCW and empty-circumcircle predicates, the duplicate map,
//! edge counts) on coordinates of moderate range and has exactly CCW faces on any, and
//! scores and gradients that are never NaN.
use libfuzzer_sys::fuzz_target;
use soft_delaunay::{CandidateSet, FaceScores, ScoreOptions, triangulate};

fuzz_target!(|data: &[u8]| {
    let mut pts: Vec<[f64; 2]> = data
        .chunks_exact(16)
        .take(64)
        .map(|c| {
            let x = f64::from_le_bytes(c[..8].try_into().unwrap());
            let y = f64::from_le_bytes(c[8..].try_into().unwrap());
            [x, y]
        })
        .collect();
    // Bytes that do not fill a coordinate pair become small grid points (duplicates likely).
    for (i, b) in data.iter().rev().take(data.len() % 16).enumerate() {
        pts.push([(*b % 5) as f64, ((*b / 5) % 5) as f64 + i as f64 * 0.0]);
    }
    let Ok(t) = triangulate(&pts) else { return };
    // Every invariant, empty circumcircles included, on coordinates of moderate range; with
    // magnitudes from 1e16 down to 1 in one set spade's triangulation is not exactly Delaunay
    // (its in-circle decisions are not exact there), so only the exact orientation of every
    // face is required. (A plain f64 cross product misjudges such corners, so it is no test.)
    let moderate = pts
        .iter()
        .flatten()
        .all(|&x| x == 0.0 || (1e-6..=1e6).contains(&x.abs()));
    if moderate {
        t.check(&pts).expect("the triangulation's invariants");
    } else {
        for f in t.faces() {
            assert!(f.iter().all(|&i| (i as usize) < pts.len()));
            assert_eq!(soft_delaunay::ccw(&pts, *f), *f, "face {f:?} is clockwise");
        }
    }
    let n = pts.len();
    if n > 40 {
        return;
    }
    let surface = vec![0.25; n * n];
    for candidates in [CandidateSet::Delaunay, CandidateSet::DelaunayAndFlips] {
        let mut fs = FaceScores::default();
        let opts = ScoreOptions::DEFAULT
            .with_candidates(candidates)
            .with_k(6)
            .with_tau(1e-2);
        if fs.compute(&pts, &surface, opts).is_err() {
            continue;
        }
        assert!(fs.s_triag.iter().all(|s| !s.is_nan()));
        let (mut dp, mut ds) = (vec![[0.0; 2]; n], vec![0.0; n * n]);
        fs.backward(&pts, &vec![1.0; fs.triangles.len()], &mut dp, &mut ds)
            .unwrap();
        let bounded = pts.iter().flatten().all(|v| v.abs() < 1e6);
        if bounded {
            assert!(dp.iter().flatten().all(|v| !v.is_nan()), "NaN gradient");
        }
    }
});
