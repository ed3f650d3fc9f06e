#![no_main]
//! Mesh and image topology checked against each other by independent means.
//!
//! The ink of a binary image, as a mesh of closed pixel squares (two triangles each, corners
//! shared), is the same planar set as the image's 8-connected ink, and its bounded
//! complementary regions are the image's 4-connected holes. So `mesh_topology` (Euler
//! characteristic and vertex-sharing components) of that mesh must agree with
//! `binary_image_topology` (flood fills). Arbitrary faces get the counting identities.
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
        assert!(t.components <= t.vertices && t.non_manifold_vertices <= t.vertices);
    }
    let w = (data[0] % 9) as usize + 1;
    let mask: Vec<bool> = data[1..].iter().map(|b| b & 1 == 1).collect();
    let h = mask.len() / w;
    let mask = &mask[..w * h];
    let Ok(it) = binary_image_topology(mask, w, h) else {
        return;
    };
    // Pixel (r, c) is the square with corners (c, r) … (c + 1, r + 1), corner index
    // r·(w + 1) + c.
    let corner = |r: usize, c: usize| (r * (w + 1) + c) as u32;
    let mut squares = Vec::new();
    for r in 0..h {
        for c in 0..w {
            if mask[r * w + c] {
                let (a, b, cc, d) = (
                    corner(r, c),
                    corner(r, c + 1),
                    corner(r + 1, c + 1),
                    corner(r + 1, c),
                );
                squares.push([a, b, cc]);
                squares.push([a, cc, d]);
            }
        }
    }
    let mt = mesh_topology((w + 1) * (h + 1), &squares).unwrap();
    assert_eq!(
        (mt.components, mt.holes),
        (it.components, it.holes),
        "flood fill and Euler characteristic disagree on a {w}x{h} mask"
    );
});
