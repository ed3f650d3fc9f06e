//! Boundary smoothing of a predicted mesh: a fixed step of the boundary's Laplacian, part of
//! what a model's mesh is (like dropping its small features), not a fit to the image.
//!
//! A vertex on exactly two boundary edges of the visible faces, at `p` with boundary
//! neighbours `a` and `b`, moves half-way to their midpoint in each step (Jacobi: every
//! move of a step reads the positions before it):
//!
//! ```text
//! p ← p/2 + (a + b)/4
//! ```
//!
//! A mesh fitted to each pixel's square of ink draws its boundary as a staircase; a step
//! rounds the stair's corners (a corner between two neighbours one pixel away moves a
//! quarter of the way along its diagonal, and the centre of its pixel stays inside), towards
//! the smooth ink that a finer evaluation grid compares with. Vertices where boundaries
//! meet (more than two boundary edges) and the interior stay. A move that
//! would turn over or flatten any face of the triangulation, visible or not, is taken back
//! (with every other move of that face, until no face turns), so the faces stay a
//! triangulation of the same orientation.

use crate::error::Error;
use contour_mesh::{ContourError, boundary_edges};
use mesh_metrics::quality::signed_area;

/// The sign of `f`'s area: 1, −1, or 0 for a flat face.
fn side(v: &[[f64; 2]], f: &[u32; 3]) -> i8 {
    let area = signed_area(f.map(|i| v[i as usize]));
    (area > 0.0) as i8 - (area < 0.0) as i8
}

/// The vertices after `steps` steps of boundary smoothing of the visible `faces`, guarded
/// by every face of `all_faces` (the triangulation the visible faces are taken from); a
/// face index out of range is an error.
pub(crate) fn smooth_boundary(
    vertices: &[[f64; 2]],
    faces: &[[u32; 3]],
    all_faces: &[[u32; 3]],
    steps: usize,
) -> Result<Vec<[f64; 2]>, Error> {
    let n = vertices.len();
    if let Some((face, &vertex)) = (all_faces.iter().enumerate())
        .find_map(|(k, f)| f.iter().find(|&&i| i as usize >= n).map(|i| (k, i)))
    {
        return Err(ContourError::FaceIndexOutOfRange {
            face,
            vertex,
            vertices: n,
        }
        .into());
    }
    let mut v = vertices.to_vec();
    if steps == 0 || faces.is_empty() {
        return Ok(v);
    }
    let mut around: Vec<Vec<u32>> = vec![Vec::new(); n];
    for [a, b] in boundary_edges(n, faces)? {
        around[a as usize].push(b);
        around[b as usize].push(a);
    }
    let moving: Vec<(usize, [u32; 2])> = (around.iter().enumerate())
        .filter_map(|(i, nb)| match nb[..] {
            [a, b] => Some((i, [a, b])),
            _ => None,
        })
        .collect();
    let mut faces_of: Vec<Vec<u32>> = vec![Vec::new(); n];
    for (k, f) in all_faces.iter().enumerate() {
        for &i in f {
            faces_of[i as usize].push(k as u32);
        }
    }
    let sides: Vec<i8> = all_faces.iter().map(|f| side(vertices, f)).collect();
    for _ in 0..steps {
        let old = v.clone();
        for &(i, [a, b]) in &moving {
            let (p, pa, pb) = (old[i], old[a as usize], old[b as usize]);
            v[i] = [
                0.5 * p[0] + 0.25 * (pa[0] + pb[0]),
                0.5 * p[1] + 0.25 * (pa[1] + pb[1]),
            ];
        }
        // Take back the moves of every face that turned, until none does: each round
        // restores at least one vertex, and the positions before the step turn none.
        let mut check: Vec<u32> = moving
            .iter()
            .flat_map(|&(i, _)| faces_of[i].iter().copied())
            .collect();
        while !check.is_empty() {
            check.sort_unstable();
            check.dedup();
            let turned: Vec<u32> = check
                .into_iter()
                .filter(|&k| side(&v, &all_faces[k as usize]) != sides[k as usize])
                .collect();
            check = Vec::new();
            for k in turned {
                for &i in &all_faces[k as usize] {
                    if v[i as usize] != old[i as usize] {
                        v[i as usize] = old[i as usize];
                        check.extend(&faces_of[i as usize]);
                    }
                }
            }
        }
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The vertices of `faces` on exactly two boundary edges, with those two neighbours,
    /// counted the slow way (every edge against every face).
    fn boundary_pairs(n: usize, faces: &[[u32; 3]]) -> Vec<Option<[u32; 2]>> {
        let has = |f: &[u32; 3], a: u32, b: u32| f.contains(&a) && f.contains(&b);
        let mut around = vec![Vec::new(); n];
        for f in faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                if faces.iter().filter(|g| has(g, a, b)).count() == 1 {
                    around[a as usize].push(b);
                    around[b as usize].push(a);
                }
            }
        }
        around
            .into_iter()
            .map(|nb| match nb[..] {
                [a, b] => Some([a, b]),
                _ => None,
            })
            .collect()
    }

    /// Twice the signed area of `f`, computed here rather than by the code under test.
    fn twice_area(v: &[[f64; 2]], f: &[u32; 3]) -> f64 {
        let [a, b, c] = f.map(|i| v[i as usize]);
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    }

    /// Two visible faces with every vertex on the boundary, and a face outside them that
    /// vertex 2's move (to `(1, 1)`) would turn over: vertex 2 stays, the others move to
    /// `p/2 + (a + b)/4` of the positions before the step.
    #[test]
    fn a_move_that_turns_a_face_is_taken_back() {
        let v = [
            [0.0, 0.0],
            [2.0, 0.0],
            [1.0, 2.0],
            [1.0, 1.2],
            [0.5, 1.5],
            [1.5, 1.5],
        ];
        let visible = [[0, 3, 2], [3, 1, 2]];
        let all = [[0, 3, 2], [3, 1, 2], [2, 4, 5]];
        let got = smooth_boundary(&v, &visible, &all, 1).unwrap();
        assert_eq!(
            got,
            vec![
                [0.5, 0.8],
                [1.5, 0.8],
                [1.0, 2.0],
                [1.0, 0.6],
                [0.5, 1.5],
                [1.5, 1.5]
            ]
        );
        // A move that would flatten a face outside (vertex 2 onto the line through 4 and
        // 5), of either orientation, is taken back too.
        let on_line = [
            [0.0, 0.0],
            [2.0, 0.0],
            [1.0, 2.0],
            [1.0, 1.2],
            [0.5, 1.0],
            [1.5, 1.0],
        ];
        for outside in [[2, 4, 5], [2, 5, 4]] {
            let all = [[0, 3, 2], [3, 1, 2], outside];
            assert_eq!(
                smooth_boundary(&on_line, &visible, &all, 1).unwrap()[2],
                [1.0, 2.0]
            );
        }
        // Without the face outside, vertex 2 moves too.
        let free = smooth_boundary(&v, &visible, &visible, 1).unwrap();
        assert_eq!(free[2], [1.0, 1.0]);
        assert_eq!(free[..2], got[..2]);
    }

    proptest! {
        /// On Delaunay triangulations of random points (a grid's, jittered, so that
        /// neighbours are close as a template's are) with random visible faces, one step
        /// keeps every face of the triangulation on its side, moves each vertex with two
        /// boundary neighbours to `p/2 + (a + b)/4` or leaves it where it was, and moves no
        /// other vertex; `steps` steps are that many single ones.
        #[test]
        fn a_step_moves_only_boundary_vertices_and_turns_no_face(
            jitter in prop::collection::vec((-0.45f64..0.45, -0.45f64..0.45), 36),
            shown in prop::collection::vec(any::<bool>(), 60),
            steps in 1usize..4,
        ) {
            let v: Vec<[f64; 2]> = (0..36)
                .map(|i| [(i % 6) as f64 + jitter[i].0, (i / 6) as f64 + jitter[i].1])
                .collect();
            let all = soft_delaunay::triangulate(&v).unwrap().faces().to_vec();
            let faces: Vec<[u32; 3]> = all
                .iter()
                .zip(shown.iter().cycle())
                .filter(|(_, s)| **s)
                .map(|(f, _)| *f)
                .collect();
            let once = smooth_boundary(&v, &faces, &all, 1).unwrap();
            let pairs = boundary_pairs(v.len(), &faces);
            for (i, (p, q)) in v.iter().zip(&once).enumerate() {
                match pairs[i] {
                    Some([a, b]) if p != q => {
                        let (pa, pb) = (v[a as usize], v[b as usize]);
                        let want = [0.5 * p[0] + 0.25 * (pa[0] + pb[0]), 0.5 * p[1] + 0.25 * (pa[1] + pb[1])];
                        prop_assert_eq!(*q, want);
                    }
                    Some(_) => {}
                    None => prop_assert_eq!(p, q, "vertex {} is not on two boundary edges", i),
                }
            }
            for f in &all {
                let (before, after) = (twice_area(&v, f), twice_area(&once, f));
                prop_assert!(before * after > 0.0 || before == 0.0, "{:?} turned: {} to {}", f, before, after);
            }
            let mut again = v.clone();
            for _ in 0..steps {
                again = smooth_boundary(&again, &faces, &all, 1).unwrap();
            }
            prop_assert_eq!(smooth_boundary(&v, &faces, &all, steps).unwrap(), again);
        }
    }
}
