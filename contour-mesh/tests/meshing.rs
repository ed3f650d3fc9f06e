//! The classical mesher against independent checks: mesh-metrics' topology of the mesh and
//! of the thresholded image, soft-raster's exact hard raster at the pixel centres.

use contour_mesh::{
    ContourError, ImageMesh, MeshOptions, Threshold, drop_specks, ink_mask, mesh_image,
};
use mesh_metrics::{binary_image_topology, mesh_topology};
use proptest::prelude::*;

/// Everything a mesh of `px` must satisfy; `exact` also asks for every centre on its side.
fn check(px: &[f64], w: usize, h: usize, m: &ImageMesh, opts: &MeshOptions, exact: bool) {
    m.check(w, h).unwrap();
    let mask: Vec<bool> = px.iter().map(|&v| v >= opts.threshold).collect();
    assert!(
        m.vertices.len() <= opts.max_vertices,
        "{} vertices",
        m.vertices.len()
    );
    for p in &m.vertices {
        assert!(
            (0.0..=w as f64).contains(&p[0]) && (0.0..=h as f64).contains(&p[1]),
            "{p:?}"
        );
    }
    for f in &m.faces {
        let [a, b, c] = f.map(|i| m.vertices[i as usize]);
        let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        assert!(area2 > 0.0, "face {f:?} has signed area {area2}");
    }
    let t = mesh_topology(m.vertices.len(), &m.faces).unwrap();
    assert_eq!(t.non_manifold_edges, 0);
    assert_eq!(t.non_manifold_vertices, 0, "bowtie vertices");
    assert_eq!(t.vertices, m.vertices.len(), "unused vertices");
    let ndc: Vec<[f64; 2]> = m
        .vertices
        .iter()
        .map(|p| [-1.0 + 2.0 * p[0] / w as f64, -1.0 + 2.0 * p[1] / h as f64])
        .collect();
    let cover = soft_raster::hard_coverage(&ndc, &m.faces, None, w, h).unwrap();
    assert!(cover.iter().all(|&c| c <= 1), "overlapping faces");
    let wrong = cover
        .iter()
        .zip(&mask)
        .filter(|(c, m)| (**c > 0) != **m)
        .count();
    assert_eq!(
        wrong, m.mismatched_centres,
        "the mesh and the rings disagree"
    );
    if exact {
        assert_eq!(wrong, 0);
        let it = binary_image_topology(&mask, w, h).unwrap();
        assert_eq!((t.components, t.holes), (it.components, it.holes));
    }
}

/// Random images: discs and bars (blobs) or independent noise (saddles everywhere).
fn image() -> impl Strategy<Value = (usize, usize, Vec<f64>)> {
    (4usize..24, 4usize..24, any::<u64>(), 0u8..3).prop_map(|(w, h, seed, kind)| {
        let mut s = seed | 1;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut px = vec![0.0; w * h];
        match kind {
            0 => {
                for v in px.iter_mut() {
                    *v = if rnd() < 0.4 {
                        rnd() * 0.5 + 0.5
                    } else {
                        rnd() * 0.5
                    };
                }
            }
            _ => {
                for _ in 0..1 + (rnd() * 5.0) as usize {
                    let (cx, cy, r) = (rnd() * w as f64, rnd() * h as f64, 0.5 + rnd() * 5.0);
                    let ring = kind == 2 && rnd() < 0.5;
                    for y in 0..h {
                        for x in 0..w {
                            let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2))
                                .sqrt();
                            let v = if ring {
                                (1.0 - (d - r).abs()).max(0.0)
                            } else {
                                (r - d + 0.5).clamp(0.0, 1.0)
                            };
                            px[y * w + x] = f64::max(px[y * w + x], v);
                        }
                    }
                }
            }
        }
        (w, h, px)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// With room for every contour vertex: pixel-exact, manifold, positively oriented,
    /// inside the frame, with the image's components and holes.
    #[test]
    fn unbounded_meshes_are_exact_and_manifold((w, h, px) in image()) {
        let opts = MeshOptions::DEFAULT.with_max_vertices(100_000).with_boundary_share(1.0);
        let m = mesh_image(&px, w, h, &opts).unwrap();
        check(&px, w, h, &m, &opts, true);
    }

    /// Without a budget, at 30°: pixel-exact, refinement completes, and every triangle
    /// with a corner under 30° lies next to the contours: it has a contour vertex, or a
    /// vertex of a face that has one (spade's refinement settles the interior; beside
    /// contour segments, which it must keep, a few such corners remain, none at MNIST's
    /// digits, as benches/triangle_compare.py counts).
    #[test]
    fn without_a_budget_the_angle_limit_holds_away_from_the_contours((w, h, px) in image()) {
        let opts = MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET).with_angle_limit(30.0);
        let m = mesh_image(&px, w, h, &opts).unwrap();
        check(&px, w, h, &m, &opts, true);
        prop_assert!(m.refinement_complete);
        let angle = |f: &[u32; 3], i: usize| {
            let [a, b, c] = [f[i], f[(i + 1) % 3], f[(i + 2) % 3]].map(|k| m.vertices[k as usize]);
            let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]);
            (u[0] * v[1] - u[1] * v[0]).abs().atan2(u[0] * v[0] + u[1] * v[1]).to_degrees()
        };
        let mut corner = vec![0.0; m.vertices.len()];
        for f in &m.faces {
            for i in 0..3 {
                corner[f[i] as usize] += angle(f, i);
            }
        }
        let on_contour: Vec<bool> = corner.iter().map(|&c| c < 360.0 - 1e-6).collect();
        // The vertices of the faces that touch the contours: the band beside them.
        let mut beside = on_contour.clone();
        for f in m.faces.iter().filter(|f| f.iter().any(|&v| on_contour[v as usize])) {
            f.iter().for_each(|&v| beside[v as usize] = true);
        }
        for f in &m.faces {
            let touches = f.iter().any(|&v| beside[v as usize]);
            for i in 0..3 {
                let a = angle(f, i);
                prop_assert!(a >= 30.0 - 1e-6 || touches, "a {}° corner inside, in face {:?}", a, f);
            }
        }
    }

    /// With a boundary tolerance: the invariants and the image's components and holes, and
    /// every centre that changed side within the tolerance of the contours.
    #[test]
    fn tolerant_meshes_move_only_centres_near_their_contours(
        (w, h, px) in image(), tolerance in prop::sample::select(vec![0.3, 1.0, 2.5]),
    ) {
        let opts = MeshOptions::DEFAULT
            .with_max_vertices(MeshOptions::NO_BUDGET)
            .with_tolerance(tolerance);
        let m = mesh_image(&px, w, h, &opts).unwrap();
        check(&px, w, h, &m, &opts, false);
        let mask: Vec<bool> = px.iter().map(|&v| v >= 0.5).collect();
        let t = mesh_topology(m.vertices.len(), &m.faces).unwrap();
        let it = binary_image_topology(&mask, w, h).unwrap();
        prop_assert_eq!((t.components, t.holes), (it.components, it.holes));
        let inside = |p: [f64; 2]| {
            m.rings.iter().map(|r| {
                (0..r.len()).filter(|&k| {
                    let (a, b) = (r[k], r[(k + 1) % r.len()]);
                    (a[1] <= p[1]) != (b[1] <= p[1])
                        && p[0] < a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0])
                }).count()
            }).sum::<usize>() % 2 == 1
        };
        let near = |p: [f64; 2]| m.rings.iter().flat_map(|r| (0..r.len()).map(move |k| (r[k], r[(k + 1) % r.len()])))
            .map(|(a, b)| {
                let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
                let u = (((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
                (p[0] - a[0] - u * ex).hypot(p[1] - a[1] - u * ey)
            })
            .fold(f64::INFINITY, f64::min);
        for r in 0..h {
            for c in 0..w {
                let p = [c as f64 + 0.5, r as f64 + 0.5];
                if inside(p) != mask[r * w + c] {
                    prop_assert!(near(p) <= tolerance + 1e-9, "centre {:?} moved, {} away", p, near(p));
                }
            }
        }
    }

    /// Under the default budget: every invariant but exactness, and the mismatch reported
    /// truthfully.
    #[test]
    fn budgeted_meshes_keep_the_invariants((w, h, px) in image(), budget in 3usize..90) {
        let opts = MeshOptions::DEFAULT.with_max_vertices(budget).with_drop_smallest(true);
        let m = mesh_image(&px, w, h, &opts).unwrap();
        check(&px, w, h, &m, &opts, false);
    }
}

fn from_rows(rows: &[&str]) -> (usize, usize, Vec<f64>) {
    let w = rows[0].len();
    let px = rows
        .iter()
        .flat_map(|r| r.bytes().map(|b| if b == b'#' { 1.0 } else { 0.0 }))
        .collect();
    (w, rows.len(), px)
}

#[test]
fn special_shapes_mesh_with_their_topology() {
    let cases: &[(&str, &[&str], usize, i64)] = &[
        ("one pixel", &["...", ".#.", "..."], 1, 0),
        ("touching every border", &["###", "#.#", "###"], 1, 1),
        (
            "diagonal one-pixel stroke",
            &["#...", ".#..", "..#.", "...#"],
            1,
            0,
        ),
        (
            "two shapes meeting at a corner",
            &["##..", "##..", "..##", "..##"],
            1,
            0,
        ),
        (
            "a blob inside a hole",
            &[
                "#######", "#.....#", "#.###.#", "#.###.#", "#.###.#", "#.....#", "#######",
            ],
            2,
            1,
        ),
        ("a ring of diagonal contacts", &[".#.", "#.#", ".#."], 1, 1),
    ];
    for (what, rows, components, holes) in cases {
        let (w, h, px) = from_rows(rows);
        let m = mesh_image(&px, w, h, &MeshOptions::DEFAULT).unwrap();
        check(&px, w, h, &m, &MeshOptions::DEFAULT, true);
        let t = mesh_topology(m.vertices.len(), &m.faces).unwrap();
        assert_eq!((t.components, t.holes), (*components, *holes), "{what}");
    }
}

#[test]
fn an_empty_image_gives_an_empty_mesh() {
    let m = mesh_image(&[0.0; 12], 4, 3, &MeshOptions::DEFAULT).unwrap();
    assert!(m.vertices.is_empty() && m.faces.is_empty() && m.rings.is_empty());
    assert_eq!(m.mismatched_centres, 0);
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let o = MeshOptions::DEFAULT;
    assert!(matches!(
        mesh_image::<f64>(&[], 0, 0, &o),
        Err(ContourError::InvalidImageSize { .. })
    ));
    assert!(matches!(
        mesh_image(&[0.0; 5], 2, 3, &o),
        Err(ContourError::PixelCount {
            expected: 6,
            got: 5,
            ..
        })
    ));
    assert!(matches!(
        mesh_image(&[0.0, f64::NAN], 2, 1, &o),
        Err(ContourError::NonFinitePixel { index: 1, .. })
    ));
    // Over the size limit: refused before anything is allocated.
    assert!(matches!(
        mesh_image(&[0.0; 4], 5000, 5000, &o),
        Err(ContourError::InvalidImageSize { .. })
    ));
    for bad in [
        o.with_max_vertices(2),
        o.with_angle_limit(40.0),
        o.with_threshold(f64::INFINITY),
        o.with_margin(0.5),
        o.with_boundary_share(0.0),
        o.with_tolerance(-1.0),
        o.with_tolerance(f64::NAN),
    ] {
        let e = mesh_image(&[1.0; 4], 2, 2, &bad).unwrap_err();
        assert!(matches!(e, ContourError::InvalidOption { .. }), "{e}");
        assert!(e.to_string().contains("out of range"));
    }
    // A tolerance wider than a component or hole does not swallow it: each keeps its
    // contour (a ring of at least three vertices) and the mesh the image's topology.
    let (w, h, px) = from_rows(&[
        "..........",
        ".#.######.",
        "....#..#..",
        "....####..",
        "..........",
    ]);
    let m = mesh_image(
        &px,
        w,
        h,
        &o.with_tolerance(50.0)
            .with_max_vertices(MeshOptions::NO_BUDGET),
    )
    .unwrap();
    let t = mesh_topology(m.vertices.len(), &m.faces).unwrap();
    assert_eq!((m.rings.len(), t.components, t.holes), (3, 2, 1));
}

#[test]
fn the_budget_binds_and_says_what_moved() {
    // A 40 × 40 checkerboard of 2 × 2 blocks needs far more than 20 vertices.
    let (w, h) = (40, 40);
    let px: Vec<f64> = (0..w * h)
        .map(|i| {
            if ((i % w) / 4 + (i / w) / 4) % 2 == 0 {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let opts = MeshOptions::DEFAULT
        .with_max_vertices(20)
        .with_drop_smallest(true);
    let m = mesh_image(&px, w, h, &opts).unwrap();
    check(&px, w, h, &m, &opts, false);
    assert!(m.mismatched_centres > 0);
}

/// `n × n` dots of 2 × 2 ink pixels, 4 pixels apart.
fn dots(n: usize) -> (usize, usize, Vec<f64>) {
    let side = 4 * n;
    let px = (0..side * side)
        .map(|i| {
            let (r, c) = (i / side, i % side);
            ((1..3).contains(&(r % 4)) && (1..3).contains(&(c % 4))) as u8 as f64
        })
        .collect();
    (side, side, px)
}

#[test]
fn a_budget_that_cannot_hold_every_contour_fails_and_names_what_it_would_drop() {
    // 36 dots need at least 3 vertices each: 108 at the contours' share.
    let (w, h, px) = dots(6);
    let opts = MeshOptions::DEFAULT.with_max_vertices(81);
    match mesh_image(&px, w, h, &opts) {
        Err(
            e @ ContourError::BudgetTooSmall {
                contours,
                needed,
                max_vertices,
                ..
            },
        ) => {
            assert_eq!((contours, max_vertices), (36, 81));
            assert!(needed > 81, "{needed}");
            let ContourError::BudgetTooSmall { would_drop, .. } = &e else {
                unreachable!()
            };
            assert!(!would_drop.is_empty() && would_drop.len() < 36);
            assert!(
                would_drop
                    .iter()
                    .all(|d| d.starts_with("ink of 4 pixels at columns ")),
                "{would_drop:?}"
            );
            assert!(
                would_drop.contains(&"ink of 4 pixels at columns 1–2, rows 1–2".to_string()),
                "{would_drop:?}"
            );
            let m = e.to_string();
            assert!(
                m.contains("36 contours need about") && m.contains("allow dropping"),
                "{m}"
            );
        }
        r => panic!("{r:?}"),
    }
    // Asked to drop: the mesh keeps the rest and names what it left out.
    let m = mesh_image(&px, w, h, &opts.with_drop_smallest(true)).unwrap();
    assert!(!m.dropped.is_empty());
    assert_eq!(m.rings.len() + m.dropped.len(), 36);
    assert!(m.dropped.iter().all(|d| !d.hole && d.pixels == 4));
    // The budget it asked for holds them all.
    let needed = match mesh_image(&px, w, h, &opts) {
        Err(ContourError::BudgetTooSmall { needed, .. }) => needed,
        r => panic!("{r:?}"),
    };
    let all = mesh_image(&px, w, h, &opts.with_max_vertices(needed)).unwrap();
    assert!(all.dropped.is_empty());
    assert_eq!(all.rings.len(), 36);
    // No budget at all: every contour pixel-exact.
    let free = mesh_image(&px, w, h, &opts.with_max_vertices(MeshOptions::NO_BUDGET)).unwrap();
    assert_eq!((free.rings.len(), free.mismatched_centres), (36, 0));
    // The smallest budget, asked to drop: one contour kept as a triangle, the other 35
    // named, and every centre they held counted as moved (against the raster, by check).
    let tiny = opts.with_max_vertices(3).with_drop_smallest(true);
    let one = mesh_image(&px, w, h, &tiny).unwrap();
    check(&px, w, h, &one, &tiny, false);
    assert_eq!((one.rings.len(), one.dropped.len()), (1, 35));
    assert!(
        one.mismatched_centres >= 35 * 4,
        "{}",
        one.mismatched_centres
    );
}

/// A ring photographed on paper whose lighting falls from 0.95 to 0.45 across the frame,
/// brought ink-bright (1 − grey): the ink is 30 % of the light that reaches it.
fn ring_under_uneven_light() -> (usize, usize, Vec<f64>, Vec<bool>) {
    let (w, h) = (64, 48);
    let mut truth = vec![false; w * h];
    let px = (0..w * h)
        .map(|i| {
            let (r, c) = (i / w, i % w);
            let light = 0.95 - 0.5 * c as f64 / (w - 1) as f64;
            let d = ((c as f64 + 0.5 - 32.0).powi(2) + (r as f64 + 0.5 - 24.0).powi(2)).sqrt();
            let ink = (10.0..15.0).contains(&d);
            truth[i] = ink;
            1.0 - if ink { 0.3 * light } else { light }
        })
        .collect();
    (w, h, px, truth)
}

#[test]
fn a_local_threshold_finds_the_ring_where_a_fixed_level_takes_the_dark_paper() {
    let (w, h, px, truth) = ring_under_uneven_light();
    let fixed = ink_mask(&px, w, h, &Threshold::DEFAULT).unwrap();
    let paper_as_ink = fixed.iter().zip(&truth).filter(|&(&m, &t)| m && !t).count();
    assert!(paper_as_ink > 200, "{paper_as_ink}");
    let local = ink_mask(
        &px,
        w,
        h,
        &Threshold::Local {
            window: 31,
            offset: 0.1,
        },
    )
    .unwrap();
    let wrong = local.iter().zip(&truth).filter(|(m, t)| m != t).count();
    assert!(
        wrong * 50 < truth.iter().filter(|&&t| t).count(),
        "{wrong} pixels wrong"
    );
    // Meshed, it is one ring: an outline and a hole.
    let binary: Vec<f64> = local.iter().map(|&b| b as u8 as f64).collect();
    let m = mesh_image(
        &binary,
        w,
        h,
        &MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET),
    )
    .unwrap();
    assert_eq!(m.rings.len(), 2);
    // Otsu's single level cannot undo the gradient either.
    let otsu = ink_mask(&px, w, h, &Threshold::Otsu).unwrap();
    assert!(otsu.iter().zip(&truth).filter(|(m, t)| m != t).count() > wrong);
}

#[test]
fn thresholds_are_validated() {
    let px = [0.0; 4];
    for t in [
        Threshold::Level(f64::NAN),
        Threshold::Local {
            window: 4,
            offset: 0.1,
        },
        Threshold::Local {
            window: 1,
            offset: 0.1,
        },
        Threshold::Local {
            window: 5,
            offset: f64::INFINITY,
        },
    ] {
        let e = ink_mask(&px, 2, 2, &t).unwrap_err();
        assert!(
            matches!(e, ContourError::InvalidOption { .. }),
            "{t:?}: {e}"
        );
    }
    assert!(matches!(
        ink_mask(&px, 3, 2, &Threshold::Otsu),
        Err(ContourError::PixelCount { .. })
    ));
}

#[test]
fn specks_below_the_minimum_go_and_are_named() {
    let (w, h0, px) = dots(3);
    // Three more rows below the dots, and a single-pixel speck in the last.
    let h = h0 + 3;
    let mut mask = ink_mask(&px, w, h0, &Threshold::DEFAULT).unwrap();
    mask.resize(w * h, false);
    mask[(h - 1) * w + w - 1] = true;
    let gone = drop_specks(&mut mask, w, h, 2);
    assert_eq!(gone.len(), 1);
    assert_eq!(
        gone[0].to_string(),
        format!("ink of 1 pixel at column {}, row {}", w - 1, h - 1)
    );
    assert_eq!(mask.iter().filter(|&&b| b).count(), 9 * 4);
    // A minimum above the dots' size takes them all, largest first.
    let gone = drop_specks(&mut mask, w, h, 5);
    assert_eq!(gone.len(), 9);
    assert!(mask.iter().all(|&b| !b));
    assert!(gone.windows(2).all(|p| p[0].pixels >= p[1].pixels));
}
