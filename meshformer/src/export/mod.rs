//! Mesh files: SVG (over the image), PNG, OBJ and JSON, and for simulation and graphics
//! tools MSH, VTU, PLY and OFF (`fem.rs`). Each file states its frame.
//!
//! - JSON: `vertices` in the image's NDC (x right, y down, the image covering `[-1, 1]²`)
//!   and `vertices_px` in its pixel frame (x right, y down, origin at the top-left corner,
//!   pixel `(r, c)` centred at `(c + 0.5, r + 0.5)`), so a mesh overlays the original file;
//!   `width`, `height` and a `frame` note beside them; `regions`, each face's region (1
//!   for a silhouette), and for a label image's mesh `region_values`, the image value of
//!   each region (`region_values[k − 1]` for region `k`), and for a colour label image's
//!   `region_colours`, each region's RGBA (empty otherwise).
//! - SVG: the pixel frame (`viewBox="0 0 width height"`), the image under the mesh.
//! - OBJ: a y-up frame for 3D tools — x right, y up, z = 0, in pixels, origin at the
//!   image's bottom-left corner — faces counter-clockwise seen from +z (normal `vn 0 0 1`
//!   at every vertex), texture coordinates mapping the image.
//! - MSH, VTU, PLY, OFF: the same y-up frame; MSH and VTU carry the region of each face,
//!   MSH the boundary edges and the interfaces between regions as line elements.
//! - PNG: the image with filled visible faces and the wireframe of hidden ones.
//!
//! A new format is a variant of [`Format`] and one `to_*` function here. `route.rs` is the
//! way from image files to these files ([`read_inputs`], [`write_meshes`]).
//!
//! Imports: the mesh (its [`crate::PredictedMesh`] and the meshers), the model (a mesher's
//! argument), `io` (images, their frames, atomic writes) and the error.

use crate::error::Error;
use crate::io::data::ndc_to_pixel;
use crate::mesh::predict::PredictedMesh;

mod fem;
mod route;
pub use fem::{to_msh, to_off, to_ply, to_vtu};
pub use route::{MeshJob, WriteOptions, Written, read_inputs, write_meshes};
use serde_json::json;
use soft_raster::{Rgba, Style, draw_mesh};
use std::fmt::Write;

/// The file formats of `meshformer mesh`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// The mesh over the image, scalable.
    Svg,
    /// The mesh over the image, as a picture.
    Png,
    /// Wavefront OBJ, y up.
    Obj,
    /// Vertices (NDC and pixels) and faces.
    Json,
    /// Gmsh MSH 4.1, y up: region and boundary as physical groups.
    Msh,
    /// VTK XML unstructured grid, y up: region as cell data.
    Vtu,
    /// PLY, y up.
    Ply,
    /// OFF, y up.
    Off,
}

crate::error::named!(Format, "format");

impl Format {
    /// Its name on the command line: its file extension.
    pub fn name(self) -> &'static str {
        self.extension()
    }

    /// Every format.
    pub const ALL: [Format; 8] = [
        Format::Svg,
        Format::Png,
        Format::Obj,
        Format::Json,
        Format::Msh,
        Format::Vtu,
        Format::Ply,
        Format::Off,
    ];

    /// The formats `mesh` writes unless told: the pictures, OBJ and JSON.
    pub const DEFAULT: [Format; 4] = [Format::Svg, Format::Png, Format::Obj, Format::Json];

    /// The file extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Svg => "svg",
            Format::Png => "png",
            Format::Obj => "obj",
            Format::Json => "json",
            Format::Msh => "msh",
            Format::Vtu => "vtu",
            Format::Ply => "ply",
            Format::Off => "off",
        }
    }

    /// The file's bytes for `mesh` of the `width × height` `image`.
    pub fn encode(
        self,
        mesh: &PredictedMesh,
        image: &[f32],
        width: usize,
        height: usize,
        scale: u32,
    ) -> Result<Vec<u8>, Error> {
        Ok(match self {
            Format::Svg => to_svg(mesh, image, width, height).into_bytes(),
            Format::Png => to_png(mesh, image, width, height, scale)?,
            Format::Obj => to_obj(mesh, width, height).into_bytes(),
            Format::Json => to_json(mesh, width, height).into_bytes(),
            Format::Msh => to_msh(mesh, width, height).into_bytes(),
            Format::Vtu => to_vtu(mesh, width, height).into_bytes(),
            Format::Ply => to_ply(mesh, width, height).into_bytes(),
            Format::Off => to_off(mesh, width, height).into_bytes(),
        })
    }
}

/// The JSON object (visible faces only): `vertices` (NDC), `vertices_px`, `faces`,
/// `width`, `height`, `frame`.
pub fn to_json(mesh: &PredictedMesh, width: usize, height: usize) -> String {
    let px: Vec<[f64; 2]> = mesh
        .vertices
        .iter()
        .map(|&p| ndc_to_pixel(p, width, height))
        .collect();
    json!({
        "frame": "vertices: NDC, x right, y down, the image covering [-1, 1]^2; vertices_px: pixels, x right, y down, origin at the image's top-left corner, pixel (r, c) centred at (c + 0.5, r + 0.5)",
        "width": width,
        "height": height,
        "vertices": mesh.vertices,
        "vertices_px": px,
        "faces": mesh.faces,
        "regions": (0..mesh.faces.len()).map(|k| mesh.region(k)).collect::<Vec<_>>(),
        "region_values": mesh.region_values,
        "region_colours": mesh.region_colours,
    })
    .to_string()
}

/// Wavefront OBJ in the y-up frame of the module docs (1-based indices).
pub fn to_obj(mesh: &PredictedMesh, width: usize, height: usize) -> String {
    let mut s = format!(
        "# meshformer mesh of a {width}x{height} image\n# frame: x right, y up, z = 0, in pixels, origin at the image's bottom-left corner\n# faces counter-clockwise seen from +z; vt maps the image (u right, v up)\n"
    );
    let (points, faces) = fem::y_up(mesh, width, height);
    for p in &points {
        let _ = writeln!(s, "v {} {} 0", p[0], p[1]);
    }
    for &v in &mesh.vertices {
        let p = ndc_to_pixel(v, width, height);
        let _ = writeln!(
            s,
            "vt {} {}",
            p[0] / width as f64,
            1.0 - p[1] / height as f64
        );
    }
    // One normal per vertex (all +z), so that readers which keep normals as per-vertex
    // data (meshio) find as many as there are vertices.
    for _ in &mesh.vertices {
        s.push_str("vn 0 0 1\n");
    }
    for f in &faces {
        let [a, b, c] = f.map(|i| i + 1);
        let _ = writeln!(s, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}");
    }
    s
}

/// SVG of the mesh over the `width × height` image, in its pixel frame.
pub fn to_svg(mesh: &PredictedMesh, image: &[f32], width: usize, height: usize) -> String {
    let long = width.max(height).max(1) as f64;
    let (dw, dh) = (
        (448.0 * width as f64 / long).round(),
        (448.0 * height as f64 / long).round(),
    );
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {width} {height}\" width=\"{dw}\" height=\"{dh}\" shape-rendering=\"crispEdges\">\n<!-- meshformer: pixel frame, x right, y down, origin at the image's top-left corner -->\n"
    );
    let grey = |r: usize, c: usize| {
        (image
            .get(r * width + c)
            .copied()
            .unwrap_or(0.0)
            .clamp(0.0, 1.0)
            * 255.0)
            .round() as u8
    };
    // One rectangle per run of equal grey in a row: a drawing is mostly background.
    for r in 0..height {
        let mut c = 0;
        while c < width {
            let g = grey(r, c);
            let mut e = c + 1;
            while e < width && grey(r, e) == g {
                e += 1;
            }
            let _ = writeln!(
                s,
                "<rect x=\"{c}\" y=\"{r}\" width=\"{}\" height=\"1\" fill=\"rgb({g},{g},{g})\"/>",
                e - c
            );
            c = e;
        }
    }
    let stroke = long / 250.0;
    let _ = writeln!(
        s,
        "<g fill=\"rgba(230,90,40,0.55)\" stroke=\"#ffe650\" stroke-width=\"{stroke:.4}\" shape-rendering=\"geometricPrecision\">"
    );
    for f in &mesh.faces {
        let p: Vec<String> = f
            .iter()
            .map(|&i| {
                let q = ndc_to_pixel(mesh.vertices[i as usize], width, height);
                format!("{:.4},{:.4}", q[0], q[1])
            })
            .collect();
        let _ = writeln!(s, "<polygon points=\"{}\"/>", p.join(" "));
    }
    s.push_str("</g>\n</svg>\n");
    s
}

/// PNG picture of the mesh over the image, `scale` picture pixels per image pixel.
pub fn to_png(
    mesh: &PredictedMesh,
    image: &[f32],
    width: usize,
    height: usize,
    scale: u32,
) -> Result<Vec<u8>, Error> {
    Ok(picture(mesh, image, width, height, scale)?.to_png()?)
}

/// The picture behind [`to_png`]: filled visible faces, wireframe of hidden ones.
pub fn picture(
    mesh: &PredictedMesh,
    image: &[f32],
    width: usize,
    height: usize,
    scale: u32,
) -> Result<Rgba, Error> {
    let grey: Vec<f64> = image.iter().map(|&v| v as f64 * 0.6).collect();
    let base = Rgba::from_grey(&grey, width, height, scale);
    let visible: Vec<bool> = mesh.s_surf.iter().map(|s| *s > 0.0).collect();
    Ok(draw_mesh(
        &base,
        &mesh.vertices,
        &mesh.all_faces,
        Some(&visible),
        &Style::default(),
    )?)
}
