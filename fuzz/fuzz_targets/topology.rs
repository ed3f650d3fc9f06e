#![no_main]
//! Mesh and image topology on arbitrary faces and masks: a typed error, or counts that obey
//! their identities.
use libfuzzer_sys::fuzz_target;
use mesh_metrics::{binary_image_topology, mesh_topology};

fuzz_target!(|data: &[u8]| {
    if data.is_empty() {
        return;
    }
    let n = data[0] as usize % 32;
    let faces: Vec<[u32; 3]> = data[1..]
        .chunks_exact(3)
        .map(|c| [c[0] as u32 % 34, c[1] as u32 % 34, c[2] as u32 % 34])
        .collect();
    if let Ok(t) = mesh_topology(n, &faces) {
        assert_eq!(
            t.euler_characteristic,
            t.vertices as i64 - t.edges as i64 + t.faces as i64
        );
        assert!(t.boundary_edges + t.non_manifold_edges <= t.edges);
        assert!(t.components <= t.vertices);
        assert_eq!(t.holes, t.components as i64 - t.euler_characteristic);
    }
    let w = (data[0] % 9) as usize + 1;
    let mask: Vec<bool> = data[1..].iter().map(|b| b & 1 == 1).collect();
    let h = mask.len() / w;
    if let Ok(t) = binary_image_topology(&mask[..w * h], w, h) {
        assert!(t.components <= w * h && t.holes >= 0);
    }
});
