//! The pieces for improving a mesh: the clearance penalty's gradient against central finite
//! differences, and flips that keep the region while raising quality.

use contour_mesh::{boundary_edges, clearance_penalty, flip_for_quality, shape_signed};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// ∂P/∂vertices against central differences in f64, on random polylines and centres
    /// (some within the margin of several edges, some exactly at a vertex's projection).
    #[test]
    fn clearance_gradient_matches_central_differences(
        pts in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0), 2..6),
        centres in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0), 1..12),
        margin in 0.2f64..1.5,
        weight in 0.1f64..3.0,
    ) {
        let v: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        let e: Vec<[u32; 2]> = (0..v.len() as u32 - 1).map(|i| [i, i + 1]).collect();
        let c: Vec<[f64; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
        let mut g = vec![[0.0; 2]; v.len()];
        let p = clearance_penalty(&v, &e, &c, margin, weight, Some(&mut g)).unwrap();
        prop_assert!(p >= 0.0);
        let h = 1e-6;
        for i in 0..v.len() {
            for k in 0..2 {
                let f = |d: f64| {
                    let mut w = v.clone();
                    w[i][k] += d;
                    clearance_penalty(&w, &e, &c, margin, weight, None).unwrap()
                };
                // The penalty is C¹ except where a distance crosses the margin or a
                // nearest point changes between segment interior and end: there the
                // one-sided slopes differ, so compare only where they agree.
                let (fp, f0, fm) = (f(h), f(0.0), f(-h));
                let (right, left) = ((fp - f0) / h, (f0 - fm) / h);
                if (right - left).abs() > 1e-4 * (1.0 + right.abs()) {
                    continue;
                }
                let fd = (fp - fm) / (2.0 * h);
                prop_assert!((fd - g[i][k]).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "vertex {i} axis {k}: analytic {} vs fd {fd}", g[i][k]);
            }
        }
    }
}

#[test]
fn clearance_is_zero_beyond_the_margin_and_rejects_bad_input() {
    let v = [[0.0, 0.0], [1.0, 0.0]];
    let mut g = vec![[0.0; 2]; 2];
    let p = clearance_penalty(&v, &[[0, 1]], &[[0.5, 0.6]], 0.5, 1.0, Some(&mut g)).unwrap();
    assert_eq!(p, 0.0);
    assert_eq!(g, vec![[0.0; 2]; 2]);
    assert!(clearance_penalty(&v, &[[0, 2]], &[], 0.5, 1.0, None).is_err());
    assert!(clearance_penalty(&v, &[[0, 1]], &[], 0.0, 1.0, None).is_err());
    assert!(clearance_penalty(&v, &[[0, 1]], &[], 0.5, 1.0, Some(&mut [[0.0; 2]])).is_err());
}

fn area(v: &[[f64; 2]], faces: &[[u32; 3]]) -> f64 {
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| v[i as usize]);
            0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        })
        .sum()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// On a jittered grid of quads, split along random diagonals: flips keep the total area,
    /// the boundary and positive orientation, and never lower the worst shape.
    #[test]
    fn flips_keep_the_region_and_raise_the_worst_shape(
        n in 2usize..6,
        jitter in prop::collection::vec((-0.3f64..0.3, -0.3f64..0.3), 36),
        diag in prop::collection::vec(any::<bool>(), 25),
    ) {
        let idx = |r: usize, c: usize| (r * (n + 1) + c) as u32;
        let mut v = Vec::new();
        for r in 0..=n {
            for c in 0..=n {
                let (jx, jy) = jitter[(r * (n + 1) + c) % jitter.len()];
                let interior = r > 0 && c > 0 && r < n && c < n;
                let (jx, jy) = if interior { (jx, jy) } else { (0.0, 0.0) };
                v.push([c as f64 + jx, r as f64 + jy * 3.0]);
            }
        }
        let mut faces = Vec::new();
        for r in 0..n {
            for c in 0..n {
                let (a, b, cc, d) = (idx(r, c), idx(r, c + 1), idx(r + 1, c + 1), idx(r + 1, c));
                if diag[(r * n + c) % diag.len()] {
                    faces.push([a, b, cc]);
                    faces.push([a, cc, d]);
                } else {
                    faces.push([a, b, d]);
                    faces.push([b, cc, d]);
                }
            }
        }
        prop_assume!(faces.iter().all(|f| shape_signed(v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]) > 0.0));
        let worst = |f: &[[u32; 3]]| f.iter().map(|t| shape_signed(v[t[0] as usize], v[t[1] as usize], v[t[2] as usize])).fold(f64::INFINITY, f64::min);
        let (a0, w0) = (area(&v, &faces), worst(&faces));
        let mut b0 = boundary_edges(v.len(), &faces).unwrap();
        let mut after = faces.clone();
        flip_for_quality(&v, &mut after).unwrap();
        prop_assert!((area(&v, &after) - a0).abs() < 1e-9);
        prop_assert!(worst(&after) >= w0 - 1e-12);
        let mut b1 = boundary_edges(v.len(), &after).unwrap();
        b0.sort();
        b1.sort();
        prop_assert_eq!(b0, b1);
        let t = mesh_metrics::mesh_topology(v.len(), &after).unwrap();
        prop_assert_eq!(t.non_manifold_edges, 0);
        prop_assert_eq!(t.non_manifold_vertices, 0);
    }
}
