//! Edge flips that raise the worse of two triangles' shape.
//!
//! An interior edge `uv` with faces `(u, v, a)` and `(v, u, b)` is replaced by `ab` — faces
//! `(u, b, a)` and `(b, v, a)` — when both new faces have positive area (the quad is convex),
//! `ab` is not already an edge, and the smaller Knupp shape `f = 4√3·A/Σl²` of the pair
//! rises. The union of the two faces is the same quad before and after, so a flip changes
//! neither the covered region nor the boundary; every flip raises the pair's minimum, so
//! the passes end.

use crate::error::{ContourError, validate_faces};
use crate::{Face, Point};
use rustc_hash::FxHashMap;

/// Knupp's shape `4√3·A/Σl²` with the signed area (≤ 0 for inverted or flat faces).
///
/// ```
/// use contour_mesh::shape_signed;
/// let h = 3f64.sqrt() / 2.0;
/// assert!((shape_signed([0.0, 0.0], [1.0, 0.0], [0.5, h]) - 1.0).abs() < 1e-12);
/// assert!(shape_signed([0.0, 0.0], [0.5, h], [1.0, 0.0]) < 0.0); // listed clockwise
/// ```
pub fn shape_signed(a: Point, b: Point, c: Point) -> f64 {
    let area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    let l2 = |p: Point, q: Point| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
    let s = l2(a, b) + l2(b, c) + l2(c, a);
    if s > 0.0 {
        2.0 * 3f64.sqrt() * area2 / s
    } else {
        0.0
    }
}

/// Flips interior edges of `faces` (positively oriented, as [`crate::mesh_image`] gives them)
/// while a flip raises the smaller shape of its two faces by more than `1e-9`. Returns the
/// number of flips; faces that list one directed edge twice are not one oriented surface
/// and are refused ([`ContourError::NonManifoldEdge`]).
///
/// ```
/// use contour_mesh::flip_for_quality;
/// // A thin rhombus split along its long diagonal: one flip makes it two fat triangles.
/// let v = [[0.0, 0.0], [2.0, -0.5], [4.0, 0.0], [2.0, 0.5]];
/// let mut f = vec![[0, 1, 2], [0, 2, 3]];
/// assert_eq!(flip_for_quality(&v, &mut f)?, 1);
/// let mut edges: Vec<[u32; 2]> = f.iter().flat_map(|t| [[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]]).map(|[a, b]| [a.min(b), a.max(b)]).collect();
/// edges.sort();
/// assert!(edges.windows(2).any(|w| w[0] == w[1] && w[0] == [1, 3]));
/// // Two faces that both list the edge 0 → 1 (one of them turned over): refused.
/// let e = flip_for_quality(&v, &mut vec![[0, 1, 2], [0, 1, 3]]).unwrap_err();
/// let named = contour_mesh::ContourError::NonManifoldEdge { first: 0, second: 1, edge: [0, 1] };
/// assert_eq!(e, named);
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn flip_for_quality(vertices: &[Point], faces: &mut [Face]) -> Result<usize, ContourError> {
    flip_where(vertices, faces, |_, _| true)
}

/// [`flip_for_quality`] on a mesh of regions, `labels` holding each face's: only edges
/// between two faces of one region flip (both new faces keep it), so every region covers
/// the same area and the boundaries between regions stay.
///
/// ```
/// use contour_mesh::flip_within_regions;
/// let v = [[0.0, 0.0], [2.0, -0.5], [4.0, 0.0], [2.0, 0.5]];
/// // The thin rhombus of `flip_for_quality`, its halves in two regions: nothing flips.
/// let mut f = vec![[0, 1, 2], [0, 2, 3]];
/// assert_eq!(flip_within_regions(&v, &mut f, &[1, 2])?, 0);
/// assert_eq!(flip_within_regions(&v, &mut f, &[1, 1])?, 1);
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn flip_within_regions(
    vertices: &[Point],
    faces: &mut [Face],
    labels: &[u32],
) -> Result<usize, ContourError> {
    if labels.len() != faces.len() {
        return Err(ContourError::InvalidOption {
            name: "labels length",
            value: labels.len() as f64,
            expected: "one label per face",
        });
    }
    flip_where(vertices, faces, |k, k2| labels[k] == labels[k2])
}

/// The flip passes over the interior edges whose faces `k`, `k2` satisfy `may(k, k2)`.
fn flip_where(
    vertices: &[Point],
    faces: &mut [Face],
    may: impl Fn(usize, usize) -> bool,
) -> Result<usize, ContourError> {
    validate_faces(vertices.len(), faces)?;
    // Each directed edge's face (Fx hashing: SipHash was half the flips' time in the
    // refined mesher), asked only whether a flip's new diagonal exists; the passes read
    // each face's neighbour across each of its edges from `across`, kept in step.
    let mut owner: FxHashMap<(u32, u32), usize> =
        FxHashMap::with_capacity_and_hasher(3 * faces.len(), Default::default());
    for (k, f) in faces.iter().enumerate() {
        for i in 0..3 {
            let (a, b) = (f[i], f[(i + 1) % 3]);
            if let Some(first) = owner.insert((a, b), k) {
                return Err(ContourError::NonManifoldEdge {
                    first,
                    second: k,
                    edge: [a, b],
                });
            }
        }
    }
    let twin = |f: Face, i: usize| (f[(i + 1) % 3], f[i]);
    let mut across: Vec<u32> = (faces.iter())
        .flat_map(|&f| (0..3).map(move |i| twin(f, i)))
        .map(|e| owner.get(&e).map_or(NONE, |&k| k as u32))
        .collect();
    let shape = |f: Face| {
        shape_signed(
            vertices[f[0] as usize],
            vertices[f[1] as usize],
            vertices[f[2] as usize],
        )
    };
    // Each face's shape, kept in step with the flips (the test reads both faces' for every
    // edge it visits, twice a pass).
    let mut shapes: Vec<f64> = faces.iter().map(|&f| shape(f)).collect();
    let mut flips = 0;
    for _pass in 0..64 {
        let mut changed = false;
        for k in 0..faces.len() {
            for i in 0..3 {
                let f1 = faces[k];
                let (u, v, a) = (f1[i], f1[(i + 1) % 3], f1[(i + 2) % 3]);
                let k2 = across[3 * k + i];
                if k2 == NONE || !may(k, k2 as usize) {
                    continue;
                }
                let k2 = k2 as usize;
                let f2 = faces[k2];
                let j = (0..3).find(|&j| f2[j] == v).unwrap_or(0);
                let b = f2[(j + 2) % 3];
                if a == b {
                    continue;
                }
                let (n1, n2) = ([u, b, a], [b, v, a]);
                let (q1, q2) = (shape(n1), shape(n2));
                if q1 <= 0.0 || q2 <= 0.0 || q1.min(q2) <= shapes[k].min(shapes[k2]) + 1e-9 {
                    continue;
                }
                if owner.contains_key(&(a, b)) || owner.contains_key(&(b, a)) {
                    continue;
                }
                for f in [f1, f2] {
                    for m in 0..3 {
                        owner.remove(&(f[m], f[(m + 1) % 3]));
                    }
                }
                faces[k] = n1;
                faces[k2] = n2;
                (shapes[k], shapes[k2]) = (q1, q2);
                for (idx, f) in [(k, n1), (k2, n2)] {
                    for m in 0..3 {
                        owner.insert((f[m], f[(m + 1) % 3]), idx);
                    }
                }
                // The quad's four sides keep their outer faces: (u, b) and (a, u) now
                // border n1 (at k), (b, v) and (v, a) n2 (at k2).
                let side = |f: usize, e: usize| across[3 * f + e % 3];
                let (va, au) = (side(k, i + 1), side(k, i + 2));
                let (ub, bv) = (side(k2, j + 1), side(k2, j + 2));
                across[3 * k..3 * k + 3].copy_from_slice(&[ub, k2 as u32, au]);
                across[3 * k2..3 * k2 + 3].copy_from_slice(&[bv, va, k as u32]);
                for (outer, edge, now) in [(va, (a, v), k2), (ub, (b, u), k)] {
                    if outer == NONE {
                        continue;
                    }
                    let f = faces[outer as usize];
                    if let Some(m) = (0..3).find(|&m| (f[m], f[(m + 1) % 3]) == edge) {
                        across[3 * outer as usize + m] = now as u32;
                    }
                }
                flips += 1;
                changed = true;
                break;
            }
        }
        if !changed {
            break;
        }
    }
    Ok(flips)
}

/// No face across this edge (the mesh's boundary).
const NONE: u32 = u32::MAX;
