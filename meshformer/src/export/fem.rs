//! Files for simulation and graphics tools: Gmsh MSH 4.1, VTK XML `.vtu`, PLY and OFF.
//!
//! All four use the y-up frame of OBJ: x right, y up, z = 0, in pixels, origin at the
//! image's bottom-left corner, and every triangle counter-clockwise seen from +z (positive
//! area, as finite-element codes expect). Each file states that frame where its format has
//! room for a note: a `$MeshformerFrame` section in MSH (Gmsh skips sections it does not
//! know), an XML comment in VTU, `comment` lines in PLY, `#` lines in OFF.
//!
//! Regions: each face's region ([`PredictedMesh::region`]: 1 for a silhouette's mesh, one
//! per grey level for a label image's) is an MSH physical surface `k` named "region k", on
//! surface entity `k`, and VTU cell data `region`. Boundary: the edges of one face only,
//! oriented with the mesh on their left, are MSH line elements in physical curve 1
//! "boundary"; the edges between faces of two regions, oriented as the face of the smaller
//! region lists them, are line elements in physical curve 2 "interface" (present only
//! where regions meet).

use crate::io::data::ndc_to_pixel;
use crate::mesh::predict::PredictedMesh;
use std::fmt::Write;

/// The frame note of these files.
const FRAME: &str = "x right, y up, z = 0, in pixels, origin at the image's bottom-left corner; triangles counter-clockwise seen from +z";

/// The vertices in the y-up pixel frame and the faces counter-clockwise in it.
pub(crate) fn y_up(
    mesh: &PredictedMesh,
    width: usize,
    height: usize,
) -> (Vec<[f64; 2]>, Vec<[u32; 3]>) {
    let points = mesh
        .vertices
        .iter()
        .map(|&v| {
            let p = ndc_to_pixel(v, width, height);
            [p[0], height as f64 - p[1]]
        })
        .collect();
    // Flipping y reverses orientation: list the corners in reverse to stay CCW.
    let faces = mesh.faces.iter().map(|f| [f[0], f[2], f[1]]).collect();
    (points, faces)
}

/// The edges of one face only, each as that face lists it (the mesh on its left).
pub(crate) fn boundary(n_vertices: usize, faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
    // The faces index the mesh's own vertices, so they always validate.
    contour_mesh::boundary_edges(n_vertices, faces).unwrap_or_default()
}

/// The vertex lines (`x y 0`) and face lines (`3 a b c`, 0-based) shared by PLY and OFF.
fn push_vertices_and_faces(s: &mut String, points: &[[f64; 2]], faces: &[[u32; 3]]) {
    for p in points {
        let _ = writeln!(s, "{} {} 0", p[0], p[1]);
    }
    for t in faces {
        let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
    }
}

/// Gmsh MSH 4.1 (ASCII): nodes on the first region's surface entity, each region's
/// triangles on its own surface entity in its physical surface, boundary edges as 2-node
/// lines on curve entity 1 in physical curve 1 ("boundary"), interfaces on curve entity 2
/// in physical curve 2 ("interface"). Node tags start at 1 in the order of the mesh's
/// vertices; element tags in the order of its faces (which list each region's together),
/// then boundary edges, then interfaces.
pub fn to_msh(mesh: &PredictedMesh, width: usize, height: usize) -> String {
    let (points, faces) = y_up(mesh, width, height);
    let edges = boundary(points.len(), &faces);
    let regions_of: Vec<u32> = (0..faces.len()).map(|k| mesh.region(k)).collect();
    // The faces index the mesh's own vertices, one region each, so they always validate.
    let between =
        contour_mesh::interface_edges(points.len(), &faces, &regions_of).unwrap_or_default();
    // Runs of faces of one region (the faces list each region's together), one block each.
    let tagged: Vec<(usize, u32)> = regions_of.iter().copied().enumerate().collect();
    let runs: Vec<&[(usize, u32)]> = tagged.chunk_by(|a, b| a.1 == b.1).collect();
    let mut distinct = regions_of.clone();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.is_empty() {
        distinct.push(1);
    }
    let (n, f, e, i) = (points.len(), faces.len(), edges.len(), between.len());
    let curves: Vec<(u32, &str, &[[u32; 2]])> = std::iter::once((1, "boundary", &edges[..]))
        .chain((i > 0).then_some((2, "interface", &between[..])))
        .collect();
    let mut s = String::from("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
    let _ = write!(
        s,
        "$MeshformerFrame\nmeshformer mesh of a {width}x{height} image\n{FRAME}\n$EndMeshformerFrame\n"
    );
    let _ = writeln!(s, "$PhysicalNames\n{}", curves.len() + distinct.len());
    for (tag, name, _) in &curves {
        let _ = writeln!(s, "1 {tag} \"{name}\"");
    }
    for r in &distinct {
        let _ = writeln!(s, "2 {r} \"region {r}\"");
    }
    s.push_str("$EndPhysicalNames\n");
    let (lo, hi) = points.iter().fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    );
    let (lo, hi) = if n == 0 {
        ([0.0; 2], [0.0; 2])
    } else {
        (lo, hi)
    };
    let bbox = format!("{} {} 0 {} {} 0", lo[0], lo[1], hi[0], hi[1]);
    let _ = writeln!(s, "$Entities\n0 {} {} 0", curves.len(), distinct.len());
    for (tag, _, _) in &curves {
        let _ = writeln!(s, "{tag} {bbox} 1 {tag} 0");
    }
    for r in &distinct {
        let _ = writeln!(s, "{r} {bbox} 1 {r} 0");
    }
    s.push_str("$EndEntities\n");
    let _ = write!(
        s,
        "$Nodes\n1 {n} {} {n}\n2 {} 0 {n}\n",
        n.min(1),
        distinct[0]
    );
    for t in 1..=n {
        let _ = writeln!(s, "{t}");
    }
    for p in &points {
        let _ = writeln!(s, "{} {} 0", p[0], p[1]);
    }
    s.push_str("$EndNodes\n");
    let total = f + e + i;
    let blocks = runs.len().max(1) + curves.len();
    let _ = writeln!(s, "$Elements\n{blocks} {total} {} {total}", total.min(1));
    if runs.is_empty() {
        // An empty mesh still has its surface's (empty) block.
        let _ = writeln!(s, "2 {} 2 0", distinct[0]);
    }
    for run in &runs {
        let _ = writeln!(s, "2 {} 2 {}", run[0].1, run.len());
        for &(j, _) in run.iter() {
            let t = faces[j];
            let _ = writeln!(s, "{} {} {} {}", j + 1, t[0] + 1, t[1] + 1, t[2] + 1);
        }
    }
    let mut tag = f;
    for (curve, _, lines) in &curves {
        let _ = writeln!(s, "1 {curve} 1 {}", lines.len());
        for l in lines.iter() {
            tag += 1;
            let _ = writeln!(s, "{tag} {} {}", l[0] + 1, l[1] + 1);
        }
    }
    s.push_str("$EndElements\n");
    s
}

/// VTK XML unstructured grid (ASCII): triangles (VTK type 5) with the cell data `region`.
pub fn to_vtu(mesh: &PredictedMesh, width: usize, height: usize) -> String {
    let (points, faces) = y_up(mesh, width, height);
    let (n, f) = (points.len(), faces.len());
    let mut s = format!(
        "<?xml version=\"1.0\"?>\n<!-- meshformer mesh of a {width}x{height} image; frame: {FRAME} -->\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<UnstructuredGrid>\n<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{f}\">\n<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n"
    );
    for p in &points {
        let _ = writeln!(s, "{} {} 0", p[0], p[1]);
    }
    s.push_str("</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    for t in &faces {
        let _ = writeln!(s, "{} {} {}", t[0], t[1], t[2]);
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    for k in 1..=f {
        let _ = writeln!(s, "{}", 3 * k);
    }
    s.push_str("</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    for _ in 0..f {
        s.push_str("5\n");
    }
    s.push_str("</DataArray>\n</Cells>\n<CellData Scalars=\"region\">\n<DataArray type=\"Int32\" Name=\"region\" format=\"ascii\">\n");
    for k in 0..f {
        let _ = writeln!(s, "{}", mesh.region(k));
    }
    s.push_str("</DataArray>\n</CellData>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    s
}

/// PLY (ASCII): `vertex` with double x, y, z and `face` with `vertex_indices`.
pub fn to_ply(mesh: &PredictedMesh, width: usize, height: usize) -> String {
    let (points, faces) = y_up(mesh, width, height);
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment meshformer mesh of a {width}x{height} image\ncomment frame: {FRAME}\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        points.len(),
        faces.len()
    );
    push_vertices_and_faces(&mut s, &points, &faces);
    s
}

/// OFF: the vertex, face and edge counts (edges 0, as is usual), then vertices and faces.
pub fn to_off(mesh: &PredictedMesh, width: usize, height: usize) -> String {
    let (points, faces) = y_up(mesh, width, height);
    let mut s = format!(
        "OFF\n# meshformer mesh of a {width}x{height} image\n# frame: {FRAME}\n{} {} 0\n",
        points.len(),
        faces.len()
    );
    push_vertices_and_faces(&mut s, &points, &faces);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square of two faces in NDC over a 4×4 image.
    fn square() -> PredictedMesh {
        PredictedMesh::from_faces(
            vec![[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]],
            vec![[0, 1, 2], [0, 2, 3]],
        )
    }

    #[test]
    fn faces_are_counter_clockwise_in_the_y_up_frame() {
        let (p, f) = y_up(&square(), 4, 4);
        assert_eq!(p[0], [1.0, 3.0]);
        for t in f {
            let [a, b, c] = t.map(|i| p[i as usize]);
            let area = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
            assert!(area > 0.0, "{t:?}");
        }
    }

    #[test]
    fn the_boundary_is_the_edges_of_one_face_with_the_mesh_on_their_left() {
        let (p, f) = y_up(&square(), 4, 4);
        let b = boundary(p.len(), &f);
        assert_eq!(b.len(), 4);
        let centre = [2.0, 2.0];
        for e in &b {
            let (a, c) = (p[e[0] as usize], p[e[1] as usize]);
            let left = (c[0] - a[0]) * (centre[1] - a[1]) - (centre[0] - a[0]) * (c[1] - a[1]);
            assert!(left > 0.0, "{e:?}");
        }
        assert!(!b.contains(&[0, 2]) && !b.contains(&[2, 0]));
    }

    #[test]
    fn each_file_counts_what_it_holds() {
        let m = square();
        let msh = to_msh(&m, 4, 4);
        assert!(msh.contains("$Nodes\n1 4 1 4\n2 1 0 4\n"));
        assert!(msh.contains("$Elements\n2 6 1 6\n2 1 2 2\n"));
        assert!(msh.contains("1 1 1 4\n"));
        let vtu = to_vtu(&m, 4, 4);
        assert!(vtu.contains("NumberOfPoints=\"4\" NumberOfCells=\"2\""));
        assert!(
            to_ply(&m, 4, 4).contains("element vertex 4\n")
                && to_ply(&m, 4, 4).contains("element face 2\n")
        );
        assert!(to_off(&m, 4, 4).contains("\n4 2 0\n"));
        // An empty mesh is still a well-formed file.
        let empty = PredictedMesh::from_faces(Vec::new(), Vec::new());
        assert!(to_msh(&empty, 4, 4).contains("$Nodes\n1 0 0 0\n"));
        assert!(to_vtu(&empty, 4, 4).contains("NumberOfPoints=\"0\" NumberOfCells=\"0\""));
    }
}
