#![no_main]
//! The classical mesher on arbitrary small images, budgets and tolerances, checked by independent
//! means: soft-raster's exact hard raster at the pixel centres and mesh-metrics' topology
//! of the mesh and of the thresholded image.
use contour_mesh::{ContourError, MeshOptions, mesh_image};
use libfuzzer_sys::fuzz_target;
use mesh_metrics::{binary_image_topology, mesh_topology};

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let w = (data[0] % 16) as usize + 1;
    let budget = (data[1] as usize % 120).max(3);
    let px: Vec<f64> = data[2..].iter().map(|&b| b as f64 / 255.0).collect();
    let h = px.len() / w;
    if h == 0 {
        return;
    }
    let px = &px[..w * h];
    let exact = data[1] >= 128;
    // Under a budget, half the inputs may drop contours; the others must fail, if at all,
    // by saying the budget cannot hold them.
    let drop = data[1] % 2 == 0;
    let opts = if exact {
        MeshOptions::DEFAULT
            .with_max_vertices(100_000)
            .with_boundary_share(1.0)
    } else {
        // Some budgeted inputs also take a boundary tolerance (0 to 3.75 pixels).
        MeshOptions::DEFAULT
            .with_max_vertices(budget)
            .with_drop_smallest(drop)
            .with_tolerance((data[0] >> 4) as f64 / 4.0)
    };
    let m = match mesh_image(px, w, h, &opts) {
        Ok(m) => m,
        Err(ContourError::BudgetTooSmall { .. }) if !exact && !drop => return,
        Err(e) => panic!("valid input meshes: {e}"),
    };
    if !drop || exact {
        assert!(m.dropped.is_empty(), "dropped without leave");
    }
    m.check(w, h).expect("the mesher's invariants");
    assert!(m.vertices.len() <= opts.max_vertices);
    let ndc: Vec<[f64; 2]> = m
        .vertices
        .iter()
        .map(|p| {
            assert!((0.0..=w as f64).contains(&p[0]) && (0.0..=h as f64).contains(&p[1]));
            [-1.0 + 2.0 * p[0] / w as f64, -1.0 + 2.0 * p[1] / h as f64]
        })
        .collect();
    // Positive areas (exactly) are part of `check` above.
    let cover = soft_raster::hard_coverage(&ndc, &m.faces, None, w, h).unwrap();
    assert!(cover.iter().all(|&c| c <= 1), "faces overlap");
    let mask: Vec<bool> = px.iter().map(|&v| v >= 0.5).collect();
    let wrong = cover
        .iter()
        .zip(&mask)
        .filter(|(c, m)| (**c > 0) != **m)
        .count();
    assert_eq!(wrong, m.mismatched_centres);
    let t = mesh_topology(m.vertices.len(), &m.faces).unwrap();
    assert_eq!(t.non_manifold_edges + t.non_manifold_vertices, 0);
    if exact {
        assert_eq!(wrong, 0);
        let it = binary_image_topology(&mask, w, h).unwrap();
        assert_eq!((t.components, t.holes), (it.components, it.holes));
    }
});
