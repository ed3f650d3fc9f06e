//! Topology of triangle meshes and of binary images, so a caller can ask whether a mesh has
//! the topology of the shape it was made from (same components, same holes).
//!
//! **Mesh.** Only vertices used by a face count. Edges are unordered vertex pairs. Faces are
//! connected when they share a *vertex* (the analogue of 8-connectivity in images, so two
//! triangles touching at a corner are one component). The Euler characteristic is
//! `χ = V − E + F`; for a planar mesh without overlapping faces each component contributes
//! `1 − holes`, so `holes = components − χ`. Boundary loops are the connected components of
//! the graph of boundary edges (edges with one face).
//!
//! **Image.** Foreground components are 8-connected; background components are
//! 4-connected (the pairing that makes the digital Jordan theorem hold); holes are the
//! background components that do not touch the image border.

use crate::{Face, MetricsError};

/// Topology of a triangle mesh.
///
/// ```
/// use mesh_metrics::mesh_topology;
/// // Two triangles meeting only at vertex 2: one component, a bowtie vertex.
/// let t = mesh_topology(5, &[[0, 1, 2], [2, 3, 4]])?;
/// assert_eq!((t.components, t.non_manifold_vertices, t.boundary_edges), (1, 1, 6));
/// # Ok::<(), mesh_metrics::MetricsError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MeshTopology {
    /// Vertices used by at least one face.
    pub vertices: usize,
    /// Faces.
    pub faces: usize,
    /// Distinct edges.
    pub edges: usize,
    /// Edges with exactly one face.
    pub boundary_edges: usize,
    /// Edges with more than two faces.
    pub non_manifold_edges: usize,
    /// Vertices whose faces form more than one edge-connected fan ("bowties").
    pub non_manifold_vertices: usize,
    /// Connected components (faces sharing a vertex).
    pub components: usize,
    /// Loops of boundary edges.
    pub boundary_loops: usize,
    /// Holes, `components − χ` (planar meshes).
    pub holes: i64,
    /// `V − E + F`.
    pub euler_characteristic: i64,
}

struct Dsu(Vec<usize>);

impl Dsu {
    fn new(n: usize) -> Self {
        Dsu((0..n).collect())
    }
    fn find(&mut self, mut x: usize) -> usize {
        while self.0[x] != x {
            self.0[x] = self.0[self.0[x]];
            x = self.0[x];
        }
        x
    }
    fn union(&mut self, a: usize, b: usize) {
        let (a, b) = (self.find(a), self.find(b));
        if a != b {
            self.0[a.max(b)] = a.min(b);
        }
    }
}

/// Topology of `faces` over `n_vertices` vertices. Degenerate faces (a repeated index) are
/// counted as faces but contribute only their distinct edges.
///
/// ```
/// use mesh_metrics::mesh_topology;
/// // A square annulus of 8 triangles around a hole: χ = 0, one hole, two boundary loops.
/// let f = [[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]];
/// let t = mesh_topology(8, &f)?;
/// assert_eq!((t.euler_characteristic, t.holes, t.boundary_loops), (0, 1, 2));
/// # Ok::<(), mesh_metrics::MetricsError>(())
/// ```
pub fn mesh_topology(n_vertices: usize, faces: &[Face]) -> Result<MeshTopology, MetricsError> {
    check_indices(n_vertices, faces)?;
    // Edges as sorted (min, max) pairs; runs of equal pairs are the faces of one edge.
    let mut half: Vec<(u32, u32)> = Vec::with_capacity(3 * faces.len());
    let mut used = vec![false; n_vertices];
    let mut dsu = Dsu::new(n_vertices);
    for f in faces {
        for i in 0..3 {
            used[f[i] as usize] = true;
            let (a, b) = (f[i], f[(i + 1) % 3]);
            if a != b {
                half.push((a.min(b), a.max(b)));
            }
            dsu.union(f[0] as usize, f[i] as usize);
        }
    }
    half.sort_unstable();
    let mut edges = 0;
    let mut non_manifold_edges = 0;
    let mut boundary: Vec<(u32, u32)> = Vec::new();
    let mut i = 0;
    while i < half.len() {
        let mut j = i + 1;
        while j < half.len() && half[j] == half[i] {
            j += 1;
        }
        edges += 1;
        match j - i {
            1 => boundary.push(half[i]),
            2 => {}
            _ => non_manifold_edges += 1,
        }
        i = j;
    }
    let vertices = used.iter().filter(|&&u| u).count();
    let mut roots: Vec<usize> = (0..n_vertices)
        .filter(|&v| used[v])
        .map(|v| dsu.find(v))
        .collect();
    roots.sort_unstable();
    roots.dedup();
    let components = roots.len();
    // Boundary loops: components of the boundary-edge graph.
    let mut bd = Dsu::new(n_vertices);
    let mut on_boundary = vec![false; n_vertices];
    for &(a, b) in &boundary {
        bd.union(a as usize, b as usize);
        on_boundary[a as usize] = true;
        on_boundary[b as usize] = true;
    }
    let mut broots: Vec<usize> = (0..n_vertices)
        .filter(|&v| on_boundary[v])
        .map(|v| bd.find(v))
        .collect();
    broots.sort_unstable();
    broots.dedup();
    // Bowties: per vertex, fans of incident faces joined through edges at that vertex.
    let mut start = vec![0usize; n_vertices + 1];
    for f in faces {
        for (i, &v) in f.iter().enumerate() {
            if !f[..i].contains(&v) {
                start[v as usize + 1] += 1;
            }
        }
    }
    for v in 0..n_vertices {
        start[v + 1] += start[v];
    }
    let mut incident = vec![0usize; start[n_vertices]];
    let mut cursor = start.clone();
    for (k, f) in faces.iter().enumerate() {
        for (i, &v) in f.iter().enumerate() {
            if !f[..i].contains(&v) {
                incident[cursor[v as usize]] = k;
                cursor[v as usize] += 1;
            }
        }
    }
    let mut non_manifold_vertices = 0;
    let mut fan: Vec<usize> = Vec::new();
    for v in 0..n_vertices {
        let inc = &incident[start[v]..start[v + 1]];
        if inc.len() < 2 {
            continue;
        }
        // Union-find over the vertex's faces, joined when they share an edge at v.
        fan.clear();
        fan.extend(0..inc.len());
        let root = |fan: &mut Vec<usize>, mut x: usize| {
            while fan[x] != x {
                fan[x] = fan[fan[x]];
                x = fan[x];
            }
            x
        };
        for x in 0..inc.len() {
            for y in x + 1..inc.len() {
                let (fx, fy) = (faces[inc[x]], faces[inc[y]]);
                if fx.iter().any(|&a| a as usize != v && fy.contains(&a)) {
                    let (rx, ry) = (root(&mut fan, x), root(&mut fan, y));
                    if rx != ry {
                        fan[rx.max(ry)] = rx.min(ry);
                    }
                }
            }
        }
        let fans = (0..inc.len()).filter(|&i| root(&mut fan, i) == i).count();
        if fans > 1 {
            non_manifold_vertices += 1;
        }
    }
    let euler = vertices as i64 - edges as i64 + faces.len() as i64;
    Ok(MeshTopology {
        vertices,
        faces: faces.len(),
        edges,
        boundary_edges: boundary.len(),
        non_manifold_edges,
        non_manifold_vertices,
        components,
        boundary_loops: broots.len(),
        holes: components as i64 - euler,
        euler_characteristic: euler,
    })
}

/// Removes the features of a triangulation's visible part smaller than `min_size`: every
/// visible component (faces sharing a vertex, as [`mesh_topology`] counts them) whose faces'
/// `sizes` sum below it is made invisible, then every hole whose faces' sizes sum below it
/// is made visible. A size is what the caller measures features by: a face's area, or the
/// pixel centres it covers (with `min_size` 1, the features no pixel shows).
///
/// `faces` is the whole triangulation (every face, including invisible ones) over
/// `n_vertices` vertices, and `visible` says which faces are shown. A hole is a group of
/// invisible faces joined through edges (the dual of vertex connectivity, as 4- pairs with
/// 8-connectivity in images) that has no face on the triangulation's hull, an edge of a
/// single face. Why: with many small faces a single face off inside a stroke is a hole, one
/// stray face a component, and features smaller than a pixel are ones an image cannot show.
///
/// ```
/// use mesh_metrics::remove_small_features;
/// // A unit square split in four around its centre 4, with one face off: a notch, not a
/// // hole (its face is on the hull), so it stays; and a tiny triangle apart from it goes.
/// let f = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [5, 6, 7]];
/// let sizes = [0.25, 0.25, 0.25, 0.25, 0.005];
/// let mut visible = [true, true, false, true, true];
/// remove_small_features(8, &f, &sizes, &mut visible, 0.1)?;
/// assert_eq!(visible, [true, true, false, true, false]);
/// # Ok::<(), mesh_metrics::MetricsError>(())
/// ```
pub fn remove_small_features(
    n_vertices: usize,
    faces: &[Face],
    sizes: &[f64],
    visible: &mut [bool],
    min_size: f64,
) -> Result<(), MetricsError> {
    for (what, got) in [("visible", visible.len()), ("sizes", sizes.len())] {
        if got != faces.len() {
            return Err(MetricsError::LengthMismatch {
                what,
                expected: faces.len(),
                got,
            });
        }
    }
    check_indices(n_vertices, faces)?;
    let mut half: Vec<(u32, u32, usize)> = Vec::with_capacity(3 * faces.len());
    for (k, f) in faces.iter().enumerate() {
        for i in 0..3 {
            let (a, b) = (f[i], f[(i + 1) % 3]);
            half.push((a.min(b), a.max(b), k));
        }
    }
    half.sort_unstable();
    let mut neighbours: Vec<(usize, usize)> = Vec::new();
    let mut on_hull = vec![false; faces.len()];
    for run in half.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
        match run {
            [(_, _, k)] => on_hull[*k] = true,
            [(_, _, j), (_, _, k)] => neighbours.push((*j, *k)),
            _ => {}
        }
    }
    // Visible components through shared vertices; each face's group is its first vertex's.
    let mut dsu = Dsu::new(n_vertices);
    for (f, _) in faces.iter().zip(visible.iter()).filter(|(_, v)| **v) {
        dsu.union(f[0] as usize, f[1] as usize);
        dsu.union(f[0] as usize, f[2] as usize);
    }
    let group: Vec<usize> = faces.iter().map(|f| dsu.find(f[0] as usize)).collect();
    drop_groups(&group, sizes, visible, |_| false, true, min_size);
    // Holes through edges among the faces now invisible.
    let mut dsu = Dsu::new(faces.len());
    for &(j, k) in &neighbours {
        if !visible[j] && !visible[k] {
            dsu.union(j, k);
        }
    }
    let group: Vec<usize> = (0..faces.len()).map(|k| dsu.find(k)).collect();
    drop_groups(&group, sizes, visible, |k| on_hull[k], false, min_size);
    Ok(())
}

/// Flips the faces whose `visible` is `state` in every group (faces with one `group` value)
/// whose sizes sum below `min_size` and that has no face where `keep` holds.
fn drop_groups(
    group: &[usize],
    sizes: &[f64],
    visible: &mut [bool],
    keep: impl Fn(usize) -> bool,
    state: bool,
    min_size: f64,
) {
    let mut total = vec![0.0; group.iter().max().map_or(0, |g| g + 1)];
    let mut kept = vec![false; total.len()];
    for k in (0..group.len()).filter(|&k| visible[k] == state) {
        total[group[k]] += sizes[k];
        kept[group[k]] |= keep(k);
    }
    for k in 0..group.len() {
        if visible[k] == state && !kept[group[k]] && total[group[k]] < min_size {
            visible[k] = !state;
        }
    }
}

/// Every face's indices below `n_vertices`.
fn check_indices(n_vertices: usize, faces: &[Face]) -> Result<(), MetricsError> {
    for (face, f) in faces.iter().enumerate() {
        if let Some(&vertex) = f.iter().find(|&&v| v as usize >= n_vertices) {
            return Err(MetricsError::FaceIndexOutOfRange {
                face,
                vertex,
                vertices: n_vertices,
            });
        }
    }
    Ok(())
}

/// Topology of a binary image.
///
/// ```
/// use mesh_metrics::binary_image_topology;
/// // Two pixels touching at a corner are one 8-connected component.
/// let t = binary_image_topology(&[true, false, false, true], 2, 2)?;
/// assert_eq!((t.components, t.holes), (1, 0));
/// # Ok::<(), mesh_metrics::MetricsError>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ImageTopology {
    /// 8-connected foreground components.
    pub components: usize,
    /// 4-connected background components not touching the border.
    pub holes: i64,
}

/// Components and holes of a row-major `height × width` mask.
///
/// ```
/// use mesh_metrics::{MetricsError, binary_image_topology};
/// // A ring of diagonal contacts encloses a 4-connected hole.
/// let m = [false, true, false, true, false, true, false, true, false];
/// assert_eq!(binary_image_topology(&m, 3, 3)?.holes, 1);
/// assert!(matches!(binary_image_topology(&m, 2, 2), Err(MetricsError::LengthMismatch { .. })));
/// # Ok::<(), MetricsError>(())
/// ```
pub fn binary_image_topology(
    mask: &[bool],
    width: usize,
    height: usize,
) -> Result<ImageTopology, MetricsError> {
    if mask.len() != width * height {
        return Err(MetricsError::LengthMismatch {
            what: "mask",
            expected: width * height,
            got: mask.len(),
        });
    }
    let mut label = vec![false; mask.len()];
    let mut stack = Vec::new();
    let mut count = |fg: bool, eight: bool, label: &mut Vec<bool>| -> (usize, usize) {
        let (mut comps, mut interior) = (0, 0);
        for start in 0..mask.len() {
            if mask[start] != fg || label[start] {
                continue;
            }
            comps += 1;
            let mut touches = false;
            label[start] = true;
            stack.push(start);
            while let Some(p) = stack.pop() {
                let (r, c) = ((p / width) as i64, (p % width) as i64);
                if r == 0 || c == 0 || r + 1 == height as i64 || c + 1 == width as i64 {
                    touches = true;
                }
                for dr in -1..=1i64 {
                    for dc in -1..=1i64 {
                        if (dr == 0 && dc == 0) || (!eight && dr != 0 && dc != 0) {
                            continue;
                        }
                        let (nr, nc) = (r + dr, c + dc);
                        if nr < 0 || nc < 0 || nr >= height as i64 || nc >= width as i64 {
                            continue;
                        }
                        let q = nr as usize * width + nc as usize;
                        if mask[q] == fg && !label[q] {
                            label[q] = true;
                            stack.push(q);
                        }
                    }
                }
            }
            if !touches {
                interior += 1;
            }
        }
        (comps, interior)
    };
    let (components, _) = count(true, true, &mut label);
    let (_, holes) = count(false, false, &mut label);
    Ok(ImageTopology {
        components,
        holes: holes as i64,
    })
}
