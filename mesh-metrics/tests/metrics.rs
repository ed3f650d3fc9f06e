//! Known values for every metric, invariances, and topology of known meshes and images.

use mesh_metrics::quality::*;
use mesh_metrics::*;
use proptest::prelude::*;

const H: f64 = 0.866_025_403_784_438_6; // √3/2

fn equilateral() -> Tri {
    [[0.0, 0.0], [1.0, 0.0], [0.5, H]]
}
fn right_isosceles() -> Tri {
    [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
}
fn needle() -> Tri {
    [[0.0, 0.0], [1.0, 0.0], [1.0, 0.01]]
}
fn cap() -> Tri {
    [[0.0, 0.0], [1.0, 0.0], [0.5, 0.01]]
}
fn flat() -> Tri {
    [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn equilateral_values() {
    let t = equilateral();
    for (name, v, want) in [
        ("shape", knupp_shape(t), 1.0),
        ("shape signed", knupp_shape_signed(t), 1.0),
        ("aspect ratio", aspect_ratio(t), 1.0),
        ("aspect frobenius", aspect_frobenius(t), 1.0),
        ("radius ratio", radius_ratio(t), 1.0),
        ("edge ratio", edge_ratio(t), 1.0),
        ("min angle", min_angle(t), 60.0),
        ("max angle", max_angle(t), 60.0),
        ("scaled jacobian", scaled_jacobian(t), 1.0),
        ("equiangle skew", equiangle_skew(t), 0.0),
        ("relative size", relative_size_squared(t, area(t)), 1.0),
        ("shape and size", shape_and_size(t, area(t)), 1.0),
    ] {
        assert!(close(v, want, 1e-12), "{name}: {v} vs {want}");
    }
}

#[test]
fn right_isosceles_values() {
    let t = right_isosceles();
    // Σl² = 1 + 1 + 2 = 4, A = 1/2: shape = 4√3·0.5/4 = √3/2.
    assert!(close(knupp_shape(t), H, 1e-12));
    assert!(close(aspect_frobenius(t), 1.0 / H, 1e-12));
    // l_max·perimeter/(4√3 A) = √2(2 + √2)/(2√3)
    let s2 = 2f64.sqrt();
    assert!(close(
        aspect_ratio(t),
        s2 * (2.0 + s2) / (2.0 * 3f64.sqrt()),
        1e-12
    ));
    // R = √2/2, r = (2 − √2)/2: R/(2r) = √2/(2(2 − √2))
    assert!(close(radius_ratio(t), s2 / (2.0 * (2.0 - s2)), 1e-12));
    assert!(close(edge_ratio(t), s2, 1e-12));
    assert!(close(min_angle(t), 45.0, 1e-12));
    assert!(close(max_angle(t), 90.0, 1e-12));
    assert!(close(
        scaled_jacobian(t),
        2.0 / 3f64.sqrt() * (45f64).to_radians().sin(),
        1e-12
    ));
    assert!(close(equiangle_skew(t), 0.25, 1e-12));
    assert!(close(relative_size_squared(t, 0.25), 0.25, 1e-12));
}

#[test]
fn needle_and_cap_are_bad_in_their_own_ways() {
    let (n, c) = (needle(), cap());
    // Needle: one tiny edge → huge edge ratio; cap: no tiny edge but a ~180° angle.
    assert!(edge_ratio(n) > 90.0 && edge_ratio(c) < 2.1);
    assert!(max_angle(c) > 177.0 && max_angle(n) < 91.0);
    assert!(min_angle(n) < 0.6 && min_angle(c) < 1.2);
    for t in [n, c] {
        assert!(knupp_shape(t) < 0.03 && knupp_shape(t) > 0.0);
        assert!(aspect_ratio(t) > 30.0 && radius_ratio(t) > 20.0);
        assert!(scaled_jacobian(t) < 0.03);
        assert!(equiangle_skew(t) > 0.95);
    }
}

#[test]
fn zero_area_values_are_documented_never_nan() {
    let t = flat();
    assert_eq!(knupp_shape(t), 0.0);
    assert_eq!(knupp_shape_signed(t), 0.0);
    assert_eq!(aspect_ratio(t), f64::INFINITY);
    assert_eq!(aspect_frobenius(t), f64::INFINITY);
    assert_eq!(radius_ratio(t), f64::INFINITY);
    assert_eq!(scaled_jacobian(t), 0.0);
    assert_eq!(relative_size_squared(t, 1.0), 0.0);
    // A reference area that is not a positive finite number gives 0, whatever the triangle.
    let right = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    for bad in [-0.5, 0.0, f64::NAN, f64::INFINITY] {
        assert_eq!(relative_size_squared(right, bad), 0.0, "mean area {bad}");
    }
    // Shape times size, not shape over size: ½-area triangle against a reference of 1.
    assert!(close(
        shape_and_size(right, 1.0),
        3f64.sqrt() / 2.0 * 0.25,
        1e-12
    ));
    assert!(close(max_angle(t), 180.0, 1e-12) && min_angle(t) == 0.0);
    let point = [[1.0, 1.0]; 3];
    // Every edge of zero length: no 0/0 anywhere.
    assert_eq!(knupp_shape(point), 0.0);
    assert_eq!(aspect_ratio(point), f64::INFINITY);
    assert_eq!(aspect_frobenius(point), f64::INFINITY);
    assert_eq!(radius_ratio(point), f64::INFINITY);
    assert_eq!(scaled_jacobian(point), 0.0);
    assert_eq!(knupp_shape_grad(point), (0.0, [[0.0; 2]; 3]));
    // Zero area with distinct corners: the gradient of |A| is taken as 0 on either side.
    assert_eq!(knupp_shape_grad(t).1, [[0.0; 2]; 3]);
    assert_eq!(edge_ratio(point), f64::INFINITY);
    assert_eq!(min_angle(point), 0.0);
    assert_eq!(max_angle(point), 180.0);
    assert_eq!(equiangle_skew(point), 1.0);
    // Inverted (clockwise) faces score 0 with the signed shape.
    let cw = [[0.0, 0.0], [0.5, H], [1.0, 0.0]];
    assert_eq!(knupp_shape_signed(cw), 0.0);
    assert!(close(knupp_shape(cw), 1.0, 1e-12));
}

fn all_metrics(t: Tri) -> Vec<f64> {
    vec![
        knupp_shape(t),
        aspect_ratio(t),
        aspect_frobenius(t),
        radius_ratio(t),
        edge_ratio(t),
        min_angle(t),
        max_angle(t),
        scaled_jacobian(t),
        equiangle_skew(t),
    ]
}

proptest! {
    #[test]
    fn shape_metrics_are_similarity_and_relabelling_invariant(
        p in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 3),
        dx in -5.0f64..5.0, dy in -5.0f64..5.0, angle in 0.0f64..6.3, scale in 0.01f64..100.0,
    ) {
        let t: Tri = [[p[0].0, p[0].1], [p[1].0, p[1].1], [p[2].0, p[2].1]];
        prop_assume!(area(t) > 1e-3);
        let (c, s) = (angle.cos(), angle.sin());
        let moved: Tri = t.map(|q| [scale * (c * q[0] - s * q[1]) + dx, scale * (s * q[0] + c * q[1]) + dy]);
        let relabelled: Tri = [t[2], t[0], t[1]];
        let base = all_metrics(t);
        for other in [all_metrics(moved), all_metrics(relabelled)] {
            for (a, b) in base.iter().zip(&other) {
                prop_assert!(close(*a, *b, 1e-7), "{a} vs {b}");
            }
        }
        prop_assert!((0.0..=1.0).contains(&knupp_shape(t)));
        prop_assert!(aspect_ratio(t) >= 1.0 - 1e-12 && radius_ratio(t) >= 1.0 - 1e-12);
    }
}

#[test]
fn summaries() {
    let s = Summary::of(&[3.0, 1.0, 2.0, 4.0, f64::NAN]).unwrap();
    assert_eq!(
        (s.count, s.min, s.max, s.mean, s.median),
        (4, 1.0, 4.0, 2.5, 2.5)
    );
    assert!(close(s.quantile(0.25), 1.75, 1e-12));
    assert_eq!(s.fraction_below(2.5), 0.5);
    assert_eq!(s.histogram(4, 0.0, 4.0), vec![0, 1, 1, 2]);
    assert!(Summary::of(&[]).is_none());
}

#[test]
fn agreement() {
    let p = [true, true, false, false];
    let t = [true, false, true, false];
    let a = image_agreement(&p, &t).unwrap();
    assert_eq!(
        (
            a.true_positive,
            a.false_positive,
            a.false_negative,
            a.true_negative
        ),
        (1, 1, 1, 1)
    );
    assert_eq!(
        (a.pixel_accuracy, a.precision, a.recall, a.f1),
        (0.5, 0.5, 0.5, 0.5)
    );
    assert!(close(a.iou, 1.0 / 3.0, 1e-12));
    assert_eq!(image_agreement(&[false; 3], &[false; 3]).unwrap().iou, 1.0);
    assert!(image_agreement(&p, &t[..3]).is_err());
    assert_eq!(threshold(&[0.2f32, 0.5, 0.9], 0.5), vec![false, true, true]);
}

/// An n×n grid of vertices; faces of the unit squares whose cell passes `keep`.
fn grid_mesh(n: usize, keep: impl Fn(usize, usize) -> bool) -> (usize, Vec<[u32; 3]>) {
    let id = |r: usize, c: usize| (r * n + c) as u32;
    let mut f = Vec::new();
    for r in 0..n - 1 {
        for c in 0..n - 1 {
            if keep(r, c) {
                f.push([id(r, c), id(r, c + 1), id(r + 1, c + 1)]);
                f.push([id(r, c), id(r + 1, c + 1), id(r + 1, c)]);
            }
        }
    }
    (n * n, f)
}

#[test]
fn topology_of_known_meshes() {
    let (n, disc) = grid_mesh(4, |_, _| true);
    let t = mesh_topology(n, &disc).unwrap();
    assert_eq!(
        (
            t.components,
            t.holes,
            t.euler_characteristic,
            t.boundary_loops
        ),
        (1, 0, 1, 1)
    );
    assert_eq!(
        (
            t.boundary_edges,
            t.non_manifold_edges,
            t.non_manifold_vertices
        ),
        (12, 0, 0)
    );
    let (n, annulus) = grid_mesh(4, |r, c| !(r == 1 && c == 1));
    let t = mesh_topology(n, &annulus).unwrap();
    assert_eq!(
        (
            t.components,
            t.holes,
            t.euler_characteristic,
            t.boundary_loops
        ),
        (1, 1, 0, 2)
    );
    let (n, two) = grid_mesh(5, |_, c| c != 2 && c != 1 || c == 0);
    let t = mesh_topology(n, &two).unwrap();
    assert_eq!((t.components, t.holes), (2, 0));
    // Bowtie: two triangles sharing only vertex 2.
    let bow = [[0, 1, 2], [2, 3, 4]];
    let t = mesh_topology(5, &bow).unwrap();
    assert_eq!(
        (
            t.components,
            t.holes,
            t.non_manifold_vertices,
            t.euler_characteristic
        ),
        (1, 0, 1, 1)
    );
    // A vertex with three faces in two fans (two sharing edge 0–2, one apart) is a bowtie.
    let fans = [[0, 1, 2], [0, 2, 3], [0, 4, 5]];
    assert_eq!(mesh_topology(6, &fans).unwrap().non_manifold_vertices, 1);
    // Three faces on one edge.
    let fin = [[0, 1, 2], [0, 1, 3], [0, 1, 4]];
    assert_eq!(mesh_topology(5, &fin).unwrap().non_manifold_edges, 1);
    let empty = mesh_topology(3, &[]).unwrap();
    assert_eq!((empty.components, empty.holes), (0, 0));
    assert!(mesh_topology(2, &[[0, 1, 2]]).is_err());
}

fn parse(img: &[&str]) -> (Vec<bool>, usize, usize) {
    let w = img[0].len();
    (
        img.iter()
            .flat_map(|r| r.chars().map(|c| c == '#'))
            .collect(),
        w,
        img.len(),
    )
}

#[test]
fn topology_of_known_images() {
    let zero = [
        "........", "..####..", ".#....#.", ".#....#.", ".#....#.", "..####..", "........",
    ];
    let eight = [
        "........", "..###...", "..#.#...", "..###...", "..#.#...", "..###...", "........",
    ];
    let one = [
        "........", "...#....", "...#....", "....#...", "....#...", "........",
    ];
    for (img, comps, holes) in [(&zero[..], 1, 1), (&eight[..], 1, 2), (&one[..], 1, 0)] {
        let (m, w, h) = parse(img);
        let t = binary_image_topology(&m, w, h).unwrap();
        assert_eq!((t.components, t.holes), (comps, holes), "{img:?}");
    }
    // The diagonal step in "1" is one component under 8-connectivity; a diagonal gap in a
    // ring does not open its hole under 4-connected background.
    assert!(matches!(
        binary_image_topology(&[true; 5], 3, 2),
        Err(MetricsError::LengthMismatch {
            what: "mask",
            expected: 6,
            got: 5
        })
    ));
}

proptest! {
    /// Components and holes do not change when the image is turned a quarter or mirrored,
    /// nor when a border of background is added: every side of the border counts alike.
    #[test]
    fn image_topology_is_the_same_turned_mirrored_and_padded(
        bits in prop::collection::vec(any::<bool>(), 1..64),
        width in 1usize..9,
    ) {
        let height = bits.len().div_ceil(width);
        let at = |r: usize, c: usize| bits.get(r * width + c).copied().unwrap_or(false);
        let image = |w: usize, h: usize, f: &dyn Fn(usize, usize) -> bool| {
            let m: Vec<bool> = (0..w * h).map(|k| f(k / w, k % w)).collect();
            let t = binary_image_topology(&m, w, h).unwrap();
            (t.components, t.holes)
        };
        let plain = image(width, height, &|r, c| at(r, c));
        let turned = image(height, width, &|r, c| at(height - 1 - c, r));
        let mirrored = image(width, height, &|r, c| at(r, width - 1 - c));
        let flipped = image(width, height, &|r, c| at(height - 1 - r, c));
        let padded = image(width + 2, height + 2, &|r, c| {
            r > 0 && c > 0 && r <= height && c <= width && at(r - 1, c - 1)
        });
        prop_assert_eq!(plain, turned);
        prop_assert_eq!(plain, mirrored);
        prop_assert_eq!(plain, flipped);
        prop_assert_eq!(plain, padded);
    }
}

#[cfg(feature = "serde")]
#[test]
fn report_serialises() {
    let (n, disc) = grid_mesh(3, |_, _| true);
    let v: Vec<Point> = (0..n).map(|i| [(i % 3) as f64, (i / 3) as f64]).collect();
    let r = MeshReport::new(&v, &disc).unwrap();
    assert_eq!(r.topology.faces, 8);
    assert!(close(r.area, 4.0, 1e-12));
    let json = serde_json::to_string(&r).unwrap();
    assert!(json.contains("\"holes\":0"));
}

proptest! {
    #[test]
    fn knupp_shape_gradient_matches_finite_differences(p in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 3)) {
        let t: Tri = [[p[0].0, p[0].1], [p[1].0, p[1].1], [p[2].0, p[2].1]];
        prop_assume!(area(t) > 1e-4);
        let (f, g) = knupp_shape_grad(t);
        prop_assert!((f - knupp_shape(t)).abs() < 1e-12);
        let h = 1e-7;
        for i in 0..3 {
            for d in 0..2 {
                let (mut tp, mut tm) = (t, t);
                tp[i][d] += h;
                tm[i][d] -= h;
                let fd = (knupp_shape(tp) - knupp_shape(tm)) / (2.0 * h);
                prop_assert!((fd - g[i][d]).abs() < 1e-5 * (1.0 + fd.abs()), "{i}.{d}: {} vs {fd}", g[i][d]);
            }
        }
    }
}

#[test]
fn knupp_shape_gradient_of_nasty_triangles_is_finite() {
    for t in [flat(), needle(), cap(), [[0.5, 0.5]; 3], equilateral()] {
        let (f, g) = knupp_shape_grad(t);
        assert!(
            f.is_finite() && g.iter().flatten().all(|v| v.is_finite()),
            "{t:?}"
        );
    }
    // At the equilateral optimum the gradient vanishes.
    let (_, g) = knupp_shape_grad(equilateral());
    assert!(g.iter().flatten().all(|v| v.abs() < 1e-12));
}

/// The groups of faces joined as `remove_small_features` joins them, by breadth-first
/// search: visible faces through shared vertices, invisible ones through shared edges.
/// Returns each face's group area and whether its group has a face on the hull.
fn groups_by_search(v: &[Point], f: &[[u32; 3]], visible: &[bool]) -> Vec<(f64, bool)> {
    let shared = |a: &[u32; 3], b: &[u32; 3]| a.iter().filter(|x| b.contains(x)).count();
    let on_hull = |k: usize| {
        (0..3).any(|i| {
            let e = [f[k][i], f[k][(i + 1) % 3]];
            (0..f.len())
                .filter(|&j| e.iter().all(|x| f[j].contains(x)))
                .count()
                == 1
        })
    };
    (0..f.len())
        .map(|start| {
            let need = if visible[start] { 1 } else { 2 };
            let (mut seen, mut stack) = (vec![false; f.len()], vec![start]);
            seen[start] = true;
            let (mut area_sum, mut hull) = (0.0, false);
            while let Some(k) = stack.pop() {
                area_sum += area(f[k].map(|i| v[i as usize]));
                hull |= on_hull(k);
                for j in 0..f.len() {
                    if !seen[j] && visible[j] == visible[start] && shared(&f[k], &f[j]) >= need {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            (area_sum, hull)
        })
        .collect()
}

#[test]
fn small_features_of_known_meshes() {
    // A 6×6 grid of unit cells (two faces each): a visible block of 3×3 cells with one
    // face off in its middle cell, and one visible face apart.
    let (n, f) = grid_mesh(7, |_, _| true);
    let v: Vec<Point> = (0..n).map(|i| [(i % 7) as f64, (i / 7) as f64]).collect();
    let cell = |k: usize| (k / 2 / 6, k / 2 % 6);
    let areas: Vec<f64> = f.iter().map(|t| area(t.map(|i| v[i as usize]))).collect();
    let original: Vec<bool> = (0..f.len())
        .map(|k| {
            let (r, c) = cell(k);
            (k == 2 * (5 * 6 + 5))
                || ((1..4).contains(&r) && (1..4).contains(&c) && k != 2 * (2 * 6 + 2))
        })
        .collect();
    let t = |vis: &[bool]| {
        let shown: Vec<[u32; 3]> = (0..f.len()).filter(|&k| vis[k]).map(|k| f[k]).collect();
        let t = mesh_topology(n, &shown).unwrap();
        (t.components, t.holes)
    };
    assert_eq!(t(&original), (2, 1));
    // A feature exactly at the limit stays: only smaller ones go.
    for (min_area, expected) in [
        (0.4, (2, 1)),
        (0.5, (2, 1)),
        (0.6, (1, 0)),
        (8.0, (1, 0)),
        (9.0, (0, 0)),
    ] {
        let mut vis = original.clone();
        remove_small_features(n, &f, &areas, &mut vis, min_area).unwrap();
        assert_eq!(t(&vis), expected, "min_area {min_area}");
    }
    let mut short = vec![true; 3];
    assert!(matches!(
        remove_small_features(n, &f, &areas, &mut short, 1.0),
        Err(MetricsError::LengthMismatch {
            what: "visible",
            ..
        })
    ));
    assert!(matches!(
        remove_small_features(n, &f, &areas[..3], &mut original.clone(), 1.0),
        Err(MetricsError::LengthMismatch { what: "sizes", .. })
    ));
    assert!(matches!(
        remove_small_features(3, &f, &areas, &mut original.clone(), 1.0),
        Err(MetricsError::FaceIndexOutOfRange { .. })
    ));
}

proptest! {
    #[test]
    fn small_features_go_and_nothing_else_does(
        seen in prop::collection::vec(any::<bool>(), 2 * 25),
        jitter in prop::collection::vec((-0.3f64..0.3, -0.3f64..0.3), 36),
        min_area in 0.0f64..4.0,
    ) {
        let (n, f) = grid_mesh(6, |_, _| true);
        let v: Vec<Point> = (0..n)
            .map(|i| [(i % 6) as f64 + jitter[i].0, (i / 6) as f64 + jitter[i].1])
            .collect();
        let areas: Vec<f64> = f.iter().map(|t| area(t.map(|i| v[i as usize]))).collect();
        let mut vis = seen.clone();
        remove_small_features(n, &f, &areas, &mut vis, min_area).unwrap();
        let before = groups_by_search(&v, &f, &seen);
        // A face changes only if its group was small (and, for a hole, off the hull).
        for k in 0..f.len() {
            if vis[k] != seen[k] {
                prop_assert!(before[k].0 < min_area, "face {k}: group area {}", before[k].0);
                prop_assert!(seen[k] || !before[k].1, "face {k}: filled, but on the hull");
            }
        }
        // What remains has no small component and no small hole, and a second pass keeps it.
        for (k, (a, hull)) in groups_by_search(&v, &f, &vis).into_iter().enumerate() {
            prop_assert!(a >= min_area || (!vis[k] && hull), "face {k}: group area {a}");
        }
        let mut again = vis.clone();
        remove_small_features(n, &f, &areas, &mut again, min_area).unwrap();
        prop_assert_eq!(again, vis);
    }
}
