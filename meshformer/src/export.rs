//! Mesh files: SVG (over the image), PNG, OBJ (z = 0) and JSON, all in the workspace's
//! coordinate convention (NDC, x right, y down, the image covering [-1, 1]²).

use crate::error::Error;
use crate::eval::PredictedMesh;
use serde_json::json;
use soft_raster::{Rgba, Style, draw_mesh};
use std::fmt::Write;

/// `{"vertices": [[x, y], ...], "faces": [[i, j, k], ...]}` (visible faces).
pub fn to_json(mesh: &PredictedMesh) -> String {
    json!({"vertices": mesh.vertices, "faces": mesh.faces}).to_string()
}

/// Wavefront OBJ with z = 0 (1-based indices).
pub fn to_obj(mesh: &PredictedMesh) -> String {
    let mut s = String::from("# meshformer: NDC coordinates, x right, y down, z = 0\n");
    for v in &mesh.vertices {
        let _ = writeln!(s, "v {} {} 0", v[0], v[1]);
    }
    for f in &mesh.faces {
        let _ = writeln!(s, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1);
    }
    s
}

/// SVG of the mesh over the 28×28 image (viewBox = the NDC square).
pub fn to_svg(mesh: &PredictedMesh, image: &[f32]) -> String {
    let mut s = String::from(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"-1 -1 2 2\" width=\"448\" height=\"448\" shape-rendering=\"crispEdges\">\n",
    );
    let px = 2.0 / 28.0;
    for r in 0..28 {
        for c in 0..28 {
            let g = (image
                .get(r * 28 + c)
                .copied()
                .unwrap_or(0.0)
                .clamp(0.0, 1.0)
                * 255.0)
                .round() as u8;
            let _ = writeln!(
                s,
                "<rect x=\"{:.5}\" y=\"{:.5}\" width=\"{px:.5}\" height=\"{px:.5}\" fill=\"rgb({g},{g},{g})\"/>",
                -1.0 + c as f64 * px,
                -1.0 + r as f64 * px
            );
        }
    }
    s.push_str("<g fill=\"rgba(230,90,40,0.55)\" stroke=\"#ffe650\" stroke-width=\"0.008\" shape-rendering=\"geometricPrecision\">\n");
    for f in &mesh.faces {
        let p: Vec<String> = f
            .iter()
            .map(|&i| {
                format!(
                    "{:.5},{:.5}",
                    mesh.vertices[i as usize][0], mesh.vertices[i as usize][1]
                )
            })
            .collect();
        let _ = writeln!(s, "<polygon points=\"{}\"/>", p.join(" "));
    }
    s.push_str("</g>\n</svg>\n");
    s
}

/// PNG picture of the mesh over the image, `scale` picture pixels per image pixel.
pub fn to_png(mesh: &PredictedMesh, image: &[f32], scale: u32) -> Result<Vec<u8>, Error> {
    Ok(picture(mesh, image, scale)?.to_png()?)
}

/// The picture behind [`to_png`]: filled visible faces, wireframe of hidden ones.
pub fn picture(mesh: &PredictedMesh, image: &[f32], scale: u32) -> Result<Rgba, Error> {
    let grey: Vec<f64> = image.iter().map(|&v| v as f64 * 0.6).collect();
    let base = Rgba::from_grey(&grey, 28, 28, scale);
    let visible: Vec<bool> = mesh
        .all_faces
        .iter()
        .zip(&mesh.s_surf)
        .map(|(_, s)| *s > 0.0)
        .collect();
    Ok(draw_mesh(
        &base,
        &mesh.vertices,
        &mesh.all_faces,
        Some(&visible),
        &Style::default(),
    )?)
}
