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

/// An (n + 1) × (n + 1) grid of vertices, interior ones jittered, x scaled by `sx` and y
/// jitter by `sy`, each square split along the diagonal `diag` picks: two triangles, CCW.
fn jittered_grid(
    n: usize,
    jitter: &[(f64, f64)],
    diag: &[bool],
    sx: f64,
    sy: f64,
) -> (Vec<[f64; 2]>, Vec<[u32; 3]>) {
    let idx = |r: usize, c: usize| (r * (n + 1) + c) as u32;
    let mut v = Vec::new();
    for r in 0..=n {
        for c in 0..=n {
            let (jx, jy) = jitter[(r * (n + 1) + c) % jitter.len()];
            let interior = r > 0 && c > 0 && r < n && c < n;
            let (jx, jy) = if interior { (jx, jy) } else { (0.0, 0.0) };
            v.push([(c as f64 + jx) * sx, r as f64 + jy * sy]);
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
    (v, faces)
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
        let (v, faces) = jittered_grid(n, &jitter, &diag, 1.0, 3.0);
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

/// The distance from `c` to segment `ab`, written independently: the minimum over the two
/// end points and, when it falls inside, the foot of the perpendicular.
fn distance_to_segment(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    let d = |p: [f64; 2], q: [f64; 2]| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
    let mut best = d(a, c).min(d(b, c));
    let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
    let len = (ex * ex + ey * ey).sqrt();
    if len > 0.0 {
        let along = ((c[0] - a[0]) * ex + (c[1] - a[1]) * ey) / len;
        if (0.0..=len).contains(&along) {
            best = best.min(((c[0] - a[0]) * ey - (c[1] - a[1]) * ex).abs() / len);
        }
    }
    best
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// The penalty's value against a direct sum over every (centre, edge) pair, with no
    /// bounding-box shortcut; zero-length edges and centres on an edge included.
    #[test]
    fn clearance_value_matches_a_direct_sum(
        pts in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0), 2..6),
        centres in prop::collection::vec((-2.5f64..2.5, -2.5f64..2.5), 1..16),
        margin in 0.2f64..1.5,
        repeat in any::<bool>(),
    ) {
        let mut v: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
        if repeat {
            let last = v[v.len() - 1];
            v.push(last); // a zero-length edge from the last vertex to its copy
        }
        let e: Vec<[u32; 2]> = (0..v.len() as u32 - 1).map(|i| [i, i + 1]).collect();
        let mut c: Vec<[f64; 2]> = centres.iter().map(|&(x, y)| [x, y]).collect();
        c.push([(v[0][0] + v[1][0]) / 2.0, (v[0][1] + v[1][1]) / 2.0]); // on an edge
        let end = v[v.len() - 1];
        c.push([end[0] + 0.05, end[1]]); // near the (maybe zero-length) last edge
        let direct: f64 = e
            .iter()
            .flat_map(|ed| c.iter().map(move |&q| (ed, q)))
            .map(|(ed, q)| {
                let d = distance_to_segment(v[ed[0] as usize], v[ed[1] as usize], q);
                if d < margin { ((margin - d) / margin).powi(2) } else { 0.0 }
            })
            .sum();
        let mut g = vec![[0.0; 2]; v.len()];
        let p = clearance_penalty(&v, &e, &c, margin, 1.0, Some(&mut g)).unwrap();
        prop_assert!((p - direct).abs() <= 1e-9 * (1.0 + direct), "{p} vs {direct}");
        prop_assert!(g.iter().flatten().all(|x| x.is_finite()), "non-finite gradient {g:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// `shape_signed` against mesh-metrics' Knupp shape, written independently: equal for
    /// counter-clockwise triangles, the negative of it (or 0) for clockwise ones.
    #[test]
    fn shape_signed_is_knupps_shape_with_its_sign(
        t in prop::collection::vec((-2.0f64..2.0, -2.0f64..2.0), 3),
    ) {
        let [a, b, c] = [[t[0].0, t[0].1], [t[1].0, t[1].1], [t[2].0, t[2].1]];
        let s = shape_signed(a, b, c);
        let k = mesh_metrics::knupp_shape([a, b, c]);
        let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        let want = if area2 >= 0.0 { k } else { -k };
        prop_assert!((s - want).abs() <= 1e-12, "{s} vs {want}");
        // All three corners at one point: 0, not 0/0.
        prop_assert_eq!(shape_signed(a, a, a), 0.0);
    }

    /// `flip_for_quality` makes exactly the flips, in the same order, of the plain rule it
    /// implements: passes over the faces in order, each face's edges in order, the first
    /// improving flip of a face taken, every edge's neighbour looked up afresh (here in a map
    /// of directed edges, rebuilt from the faces at each look-up). Stretched jittered grids
    /// need many flips, and flips after flips.
    #[test]
    fn flips_are_those_of_the_plain_rule(
        n in 3usize..8,
        jitter in prop::collection::vec((-0.35f64..0.35, -0.35f64..0.35), 64),
        diag in prop::collection::vec(any::<bool>(), 49),
        stretch in prop::sample::select(vec![0.25, 0.5, 2.0, 4.0]),
    ) {
        let (v, faces) = jittered_grid(n, &jitter, &diag, stretch, 1.0);
        let sh = |f: [u32; 3]| shape_signed(v[f[0] as usize], v[f[1] as usize], v[f[2] as usize]);
        prop_assume!(faces.iter().all(|&f| sh(f) > 0.0));
        let mut fast = faces.clone();
        let count = flip_for_quality(&v, &mut fast).unwrap();
        let mut plain = faces;
        let mut flips = 0;
        for _ in 0..64 {
            let mut changed = false;
            for k in 0..plain.len() {
                for i in 0..3 {
                    let f1 = plain[k];
                    let (u, w, a) = (f1[i], f1[(i + 1) % 3], f1[(i + 2) % 3]);
                    let has = |p: u32, q: u32| {
                        plain.iter().position(|f| (0..3).any(|m| (f[m], f[(m + 1) % 3]) == (p, q)))
                    };
                    let Some(k2) = has(w, u) else { continue };
                    let f2 = plain[k2];
                    let j = (0..3).find(|&j| f2[j] == w).unwrap();
                    let b = f2[(j + 2) % 3];
                    let (n1, n2) = ([u, b, a], [b, w, a]);
                    if a == b || has(a, b).is_some() || has(b, a).is_some() {
                        continue;
                    }
                    if sh(n1) <= 0.0 || sh(n2) <= 0.0 || sh(n1).min(sh(n2)) <= sh(f1).min(sh(f2)) + 1e-9 {
                        continue;
                    }
                    plain[k] = n1;
                    plain[k2] = n2;
                    flips += 1;
                    changed = true;
                    break;
                }
            }
            if !changed {
                break;
            }
        }
        prop_assert_eq!(count, flips);
        prop_assert_eq!(fast, plain);
    }

    /// After `flip_for_quality`, no interior edge is left whose flip (to a convex quad's
    /// other diagonal, not already an edge) would raise the worse shape of its two faces:
    /// the flips ran to a local optimum, checked here from scratch. The region, the boundary
    /// and positive orientation are kept.
    #[test]
    fn flips_end_at_a_local_optimum(
        n in 2usize..6,
        jitter in prop::collection::vec((-0.35f64..0.35, -0.35f64..0.35), 36),
        diag in prop::collection::vec(any::<bool>(), 25),
        stretch in 0.3f64..3.0,
    ) {
        let (v, mut faces) = jittered_grid(n, &jitter, &diag, stretch, 1.0);
        let sh = |f: [u32; 3]| mesh_metrics::knupp_shape_signed(f.map(|i| v[i as usize]));
        prop_assume!(faces.iter().all(|&f| sh(f) > 0.0));
        let before = boundary_edges(v.len(), &faces).unwrap();
        flip_for_quality(&v, &mut faces).unwrap();
        prop_assert!(faces.iter().all(|&f| sh(f) > 0.0), "a face lost its orientation");
        let (mut b0, mut b1) = (before, boundary_edges(v.len(), &faces).unwrap());
        b0.sort();
        b1.sort();
        prop_assert_eq!(b0, b1);
        let mut edges: Vec<[u32; 2]> = Vec::new();
        for f in &faces {
            for i in 0..3 {
                let (p, q) = (f[i], f[(i + 1) % 3]);
                edges.push([p.min(q), p.max(q)]);
            }
        }
        for (k1, f1) in faces.iter().enumerate() {
            for f2 in faces.iter().skip(k1 + 1) {
                let shared: Vec<u32> = f1.iter().copied().filter(|x| f2.contains(x)).collect();
                if shared.len() != 2 {
                    continue;
                }
                let a = *f1.iter().find(|x| !shared.contains(x)).unwrap();
                let b = *f2.iter().find(|x| !shared.contains(x)).unwrap();
                if edges.contains(&[a.min(b), a.max(b)]) {
                    continue;
                }
                let (u, w) = (shared[0], shared[1]);
                let orient = |p: u32, q: u32, r: u32| {
                    let [p, q, r] = [p, q, r].map(|i| v[i as usize]);
                    (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
                };
                // The other diagonal's two faces, each oriented counter-clockwise.
                let ccw = |t: [u32; 3]| if orient(t[0], t[1], t[2]) >= 0.0 { t } else { [t[0], t[2], t[1]] };
                let (n1, n2) = (ccw([a, b, u]), ccw([a, b, w]));
                let convex = orient(a, b, u) * orient(a, b, w) < 0.0 && orient(u, w, a) * orient(u, w, b) < 0.0;
                if !convex {
                    continue;
                }
                let now = sh(*f1).min(sh(*f2));
                let then = sh(n1).min(sh(n2));
                prop_assert!(then <= now + 1e-6, "edge {u}-{w}: a flip would raise {now} to {then}");
            }
        }
    }
}

/// A flip whose new diagonal is already an edge (here of a third face lying over the pair)
/// is not made: it would list that edge twice.
#[test]
fn no_flip_lists_an_edge_twice() {
    let v = [[0.0, 0.0], [4.0, 0.0], [2.0, 0.5], [2.0, -0.5], [5.0, 0.0]];
    let mut pair = vec![[0, 1, 2], [1, 0, 3]];
    assert_eq!(flip_for_quality(&v, &mut pair).unwrap(), 1);
    let mut covered = vec![[0, 1, 2], [1, 0, 3], [2, 3, 4]];
    assert_eq!(flip_for_quality(&v, &mut covered).unwrap(), 0);
    assert_eq!(covered, vec![[0, 1, 2], [1, 0, 3], [2, 3, 4]]);
}
