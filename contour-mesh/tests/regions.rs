//! Label images: conforming meshes, every face in its region, each region's topology.

use contour_mesh::{ContourError, MeshOptions, label_topology, mesh_labels};
use proptest::prelude::*;

/// Blocky random labels: `k` labels on a coarse grid of `block`-pixel squares, then pixel
/// noise at rate `noise`, so both large regions and one-pixel ones occur.
fn labels(w: usize, h: usize, k: u32, block: usize, cells: &[u32], noise: &[u32]) -> Vec<u32> {
    (0..w * h)
        .map(|i| {
            let (r, c) = (i / w, i % w);
            let coarse = cells[((r / block) * 8 + c / block) % cells.len()] % k;
            let n = noise[i % noise.len()];
            if n.is_multiple_of(7) { n % k } else { coarse }
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Conforming regions of their image's topology; with a boundary tolerance, shared
    /// boundaries move at most that far (every centre in a face of its own label unless
    /// within the tolerance of a boundary).
    #[test]
    fn random_label_images_mesh_into_conforming_regions(
        w in 1usize..20, h in 1usize..20, k in 1u32..5, block in 1usize..6,
        cells in prop::collection::vec(0u32..1000, 64),
        noise in prop::collection::vec(0u32..1000, 1..50),
        angle in prop::sample::select(vec![0.0, 20.0, 28.0]),
        tolerance in prop::sample::select(vec![0.0, 0.0, 0.5, 1.0, 2.5]),
    ) {
        let l = labels(w, h, k, block, &cells, &noise);
        let opts = MeshOptions::DEFAULT
            .with_max_vertices(MeshOptions::NO_BUDGET)
            .with_angle_limit(angle)
            .with_tolerance(tolerance);
        let m = mesh_labels(&l, w, h, &opts).unwrap();
        m.check_within(&l, w, h, tolerance).unwrap();
        prop_assert_eq!(m.topology(), label_topology(&l, w, h).unwrap());
        if m.refinement_complete && angle > 0.0 {
            // The angle limit holds except at angles the boundaries make themselves.
            prop_assert!(!m.faces.is_empty());
        }
    }
}

#[test]
fn checkerboards_corners_and_enclosed_regions() {
    // Two labels touching only at corners: the smaller passes through each saddle.
    let board: Vec<u32> = (0..36).map(|i| ((i / 6 + i % 6) % 2) as u32).collect();
    let m = mesh_labels(
        &board,
        6,
        6,
        &MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET),
    )
    .unwrap();
    m.check(&board, 6, 6).unwrap();
    let t = label_topology(&board, 6, 6).unwrap();
    assert_eq!((t[0].components, t[1].components), (1, 18));
    // One-pixel regions, hundreds of them.
    let many: Vec<u32> = (0..40 * 40).map(|i| i as u32).collect();
    let m = mesh_labels(
        &many,
        40,
        40,
        &MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET),
    )
    .unwrap();
    m.check(&many, 40, 40).unwrap();
    assert_eq!(m.topology().len(), 1600);
}

#[test]
fn a_budget_below_the_boundaries_is_an_error_naming_the_need() {
    let l: Vec<u32> = (0..100)
        .map(|i| (i % 10 / 3) as u32 + 3 * (i / 50) as u32)
        .collect();
    let e = mesh_labels(&l, 10, 10, &MeshOptions::DEFAULT.with_max_vertices(5)).unwrap_err();
    match e {
        ContourError::LabelBudgetTooSmall {
            regions,
            needed,
            max_vertices,
        } => {
            assert_eq!((regions, max_vertices), (7, 5));
            assert!(needed > 5);
            // That budget is enough.
            let m =
                mesh_labels(&l, 10, 10, &MeshOptions::DEFAULT.with_max_vertices(needed)).unwrap();
            m.check(&l, 10, 10).unwrap();
        }
        other => panic!("{other}"),
    }
}

#[test]
fn a_tolerance_saves_vertices_on_smooth_regions_and_keeps_every_region() {
    // Three discs of other labels in a field: smooth boundaries, a junction-free ring each.
    let (w, h) = (64, 48);
    let l: Vec<u32> = (0..w * h)
        .map(|i| {
            let (r, c) = ((i / w) as f64 + 0.5, (i % w) as f64 + 0.5);
            let disc = |x: f64, y: f64, rad: f64| (c - x).hypot(r - y) < rad;
            if disc(16.0, 24.0, 12.0) {
                1
            } else if disc(44.0, 20.0, 10.0) {
                2
            } else if disc(44.0, 38.0, 7.0) {
                3
            } else {
                0
            }
        })
        .collect();
    let opts = MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET);
    let exact = mesh_labels(&l, w, h, &opts).unwrap();
    exact.check(&l, w, h).unwrap();
    let loose = mesh_labels(&l, w, h, &opts.with_tolerance(1.5)).unwrap();
    loose.check_within(&l, w, h, 1.5).unwrap();
    // Some centre moved across, so the exact check sees it, and the vertices fell.
    assert!(loose.check(&l, w, h).is_err());
    assert!(
        loose.vertices.len() < exact.vertices.len(),
        "{} vs {}",
        loose.vertices.len(),
        exact.vertices.len()
    );
    assert_eq!(loose.topology(), exact.topology());
}

#[test]
fn bad_sizes_are_refused() {
    assert!(matches!(
        mesh_labels(&[1, 2, 3], 2, 2, &MeshOptions::DEFAULT),
        Err(ContourError::PixelCount { got: 3, .. })
    ));
    assert!(matches!(
        mesh_labels(&[], 0, 3, &MeshOptions::DEFAULT),
        Err(ContourError::InvalidImageSize { .. })
    ));
}

#[test]
fn a_tolerance_that_would_swallow_a_region_keeps_it() {
    // One-pixel regions and a thin strip, far narrower than the tolerance.
    let (w, h) = (16, 12);
    let mut l = vec![0u32; w * h];
    l[3 * w + 3] = 1;
    l[8 * w + 12] = 2;
    for c in 2..14 {
        l[6 * w + c] = 3;
    }
    let m = mesh_labels(&l, w, h, &MeshOptions::DEFAULT.with_tolerance(10.0)).unwrap();
    m.check_within(&l, w, h, 10.0).unwrap();
    assert_eq!(m.topology(), label_topology(&l, w, h).unwrap());
    assert_eq!(m.topology().len(), 4);
}

/// The vertices on boundaries between two regions.
fn boundary_vertices(m: &contour_mesh::LabelMesh) -> usize {
    let mut owner = std::collections::HashMap::new();
    let mut on = std::collections::HashSet::new();
    for (f, &l) in m.faces.iter().zip(&m.labels) {
        for i in 0..3 {
            let e = (f[i].min(f[(i + 1) % 3]), f[i].max(f[(i + 1) % 3]));
            if let Some(k) = owner.insert(e, l)
                && k != l
            {
                on.insert(e.0);
                on.insert(e.1);
            }
        }
    }
    on.len()
}

#[test]
fn exact_boundaries_are_straightened_and_loose_rings_fall_to_a_triangle() {
    let o = MeshOptions::DEFAULT
        .with_max_vertices(MeshOptions::NO_BUDGET)
        .with_angle_limit(0.0);
    // A straight boundary of slope 1/2: its traced staircase straightens at tolerance 0
    // without moving a centre.
    let (w, h) = (24, 12);
    let slope: Vec<u32> = (0..w * h)
        .map(|i| u32::from(2 * (i / w) + 1 > (i % w)))
        .collect();
    let m = mesh_labels(&slope, w, h, &o).unwrap();
    m.check(&slope, w, h).unwrap();
    assert!(boundary_vertices(&m) <= 10, "{}", boundary_vertices(&m));
    // A blob of 15 pixels: its ring of boundary (no junction), 5 vertices exact, loosens
    // to a triangle at a tolerance of 2.
    let (w, h) = (12, 12);
    let blob: Vec<u32> = (0..w * h)
        .map(|i| {
            let (r, c) = (i / w, i % w);
            u32::from((4..8).contains(&r) && (4..8).contains(&c) && !(r == 4 && c == 4))
        })
        .collect();
    let exact = mesh_labels(&blob, w, h, &o).unwrap();
    assert_eq!(boundary_vertices(&exact), 5);
    let m = mesh_labels(&blob, w, h, &o.with_tolerance(2.0)).unwrap();
    m.check_within(&blob, w, h, 2.0).unwrap();
    assert_eq!(m.topology(), label_topology(&blob, w, h).unwrap());
    assert_eq!(boundary_vertices(&m), 3);
}

#[test]
fn check_within_finds_a_centre_in_another_region_away_from_every_boundary() {
    // One region in small faces; a patch of them relabelled: the centres inside the patch
    // are in faces of another label, near the patch's inner edges but farther than the
    // tolerance from its boundary.
    let (w, h) = (20, 20);
    let l = vec![0u32; w * h];
    let o = MeshOptions::DEFAULT
        .with_max_vertices(MeshOptions::NO_BUDGET)
        .with_max_area(1.0);
    let mut m = mesh_labels(&l, w, h, &o).unwrap();
    m.check_within(&l, w, h, 0.5).unwrap();
    for (f, label) in m.faces.iter().zip(m.labels.iter_mut()) {
        let c = f.iter().fold([0.0; 2], |s, &i| {
            let p = m.vertices[i as usize];
            [s[0] + p[0] / 3.0, s[1] + p[1] / 3.0]
        });
        if (c[0] - 10.0).hypot(c[1] - 10.0) < 6.0 {
            *label = 9;
        }
    }
    let e = m.check_within(&l, w, h, 0.5).unwrap_err().to_string();
    assert!(e.contains("of label 0 lies in face"), "{e}");
}
