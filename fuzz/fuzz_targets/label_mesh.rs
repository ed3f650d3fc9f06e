#![no_main]
//! The label mesher on arbitrary small label images, budgets, angle limits and boundary
//! tolerances, checked by `LabelMesh::check_within` (conforming, every pixel centre in a
//! face of its label unless within the tolerance of a boundary, each region's topology the
//! image's), the one checker its tests use; soft-raster's exact hard raster confirms that
//! no two faces overlap.
use contour_mesh::{ContourError, MeshOptions, mesh_labels};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 4 {
        return;
    }
    let w = (data[0] % 16) as usize + 1;
    let budget = match data[1] {
        0..=127 => MeshOptions::NO_BUDGET,
        b => b as usize,
    };
    let angle = [0.0, 20.0, 30.0][data[2] as usize % 3];
    let tolerance = [0.0, 0.0, 0.7, 2.0][(data[2] / 3) as usize % 4];
    // Few labels usually (large regions), any byte sometimes (one-pixel regions).
    let kinds = (data[3] % 8) as u32 + 1;
    let labels: Vec<u32> = data[4..]
        .iter()
        .map(|&b| {
            if kinds == 8 {
                b as u32
            } else {
                b as u32 % kinds
            }
        })
        .collect();
    let h = labels.len() / w;
    if h == 0 {
        return;
    }
    let labels = &labels[..w * h];
    let opts = MeshOptions::DEFAULT
        .with_max_vertices(budget)
        .with_angle_limit(angle)
        .with_tolerance(tolerance);
    let m = match mesh_labels(labels, w, h, &opts) {
        Ok(m) => m,
        Err(ContourError::LabelBudgetTooSmall { needed, .. })
            if budget != MeshOptions::NO_BUDGET =>
        {
            assert!(needed > budget);
            return;
        }
        Err(e) => panic!("valid input meshes: {e}"),
    };
    m.check_within(labels, w, h, tolerance)
        .expect("the label mesher's invariants");
    assert!(m.vertices.len() <= budget);
    let ndc: Vec<[f64; 2]> = m
        .vertices
        .iter()
        .map(|p| [-1.0 + 2.0 * p[0] / w as f64, -1.0 + 2.0 * p[1] / h as f64])
        .collect();
    let cover = soft_raster::hard_coverage(&ndc, &m.faces, None, w, h).unwrap();
    assert!(cover.iter().all(|&c| c == 1), "every centre covered once");
});
