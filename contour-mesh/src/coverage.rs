//! Which pixel centres a moving mesh covers, updated from the boundary's motion alone.
//!
//! With every face positively oriented, the number of faces over a point `p` equals the
//! winding number of the boundary around `p`: summed over the faces, each interior edge
//! appears once in each direction and cancels. When the vertices move along straight lines
//! from `x` to `x′`, the boundary sweeps, edge by edge, the quads `a b b′ a′`, and
//!
//! ```text
//! w′(p) = w(p) − Σ_{e = (a, b) on the boundary} wind(a → b → b′ → a′, p)
//! ```
//!
//! (summed round a boundary loop, the quads' sides `b → b′` and `a′ → a` cancel, leaving
//! the old loop minus the new one). A quad lies in the box of its four corners, so only the
//! centres in those boxes can change: a step is checked at a cost that follows the
//! boundary's length and the step's length, not the image's area.
//!
//! Windings use the half-open crossing rule with exact orientation tests, so the update is
//! exact: the counts after any sequence of steps are those computed from scratch.

use crate::error::{ContourError, validate_faces};
use crate::simplify::{bounds, orient, winding};
use crate::{Face, Point};

/// The faces-over-each-centre counts of a mesh of a `width × height` image and how many
/// centres disagree with a mask, kept in step with vertex motion (module docs). Faces
/// must stay positively oriented; the caller checks that (for example with
/// [`shape_signed`](crate::shape_signed)) before [`CentreCoverage::propose`].
///
/// ```
/// use contour_mesh::CentreCoverage;
/// // A 4 × 2 image whose left half is ink, meshed by a square over it.
/// let mask = [true, true, false, false, true, true, false, false];
/// let x = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
/// let faces = [[0, 1, 2], [0, 2, 3]];
/// let mut cover = CentreCoverage::new(&x, &faces, &mask, 4, 2)?;
/// assert_eq!((cover.wrong(), cover.folds()), (0, 0));
/// // Widening the square over column 2 puts two background centres under it.
/// let wider = [[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]];
/// assert_eq!(cover.propose(&x, &wider), (2, 0));
/// cover.reject();
/// assert_eq!(cover.wrong(), 0);
/// // Naming the moved vertices (1 and 2) spares the look over the others.
/// assert_eq!(cover.propose_moved(&x, &wider, &[1, 2]), (2, 0));
/// cover.accept();
/// assert_eq!(cover.wrong(), 2);
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
#[derive(Debug, Clone)]
pub struct CentreCoverage {
    width: usize,
    height: usize,
    /// The mask, one bit per centre (row-major, 64 to a word).
    ink: Vec<u64>,
    /// Boundary edges as their faces list them (the mesh on their left).
    edges: Vec<[u32; 2]>,
    /// The boundary edges at each vertex (indices into `edges`, compressed rows over
    /// `edges_at`), so that a step visits the moved vertices' edges only.
    vertex_edges: Vec<u32>,
    edges_at: Vec<usize>,
    /// Scratch: the edges a step moves.
    moved_edges: Vec<u32>,
    /// Faces over each centre (the boundary's winding number), row-major.
    count: Vec<i32>,
    /// The proposed step's winding changes as `(centre, change)`: one entry per swept
    /// quad and centre it winds round while the step is swept, then merged, sorted by
    /// centre, one entry per centre whose count changes. Sparse, because a step changes a
    /// few centres near the moved vertices; per-centre arrays would be the image's size.
    touched: Vec<(u32, i32)>,
    wrong: usize,
    folds: usize,
    /// `wrong` and `folds` after the proposed step.
    pending: (usize, usize),
}

/// Up to eight flags as the low bits of a number, the first flag lowest: the flags as the
/// bytes 0 and 1 of one word, gathered into its top byte by one multiplication (byte `i`
/// lands on bit `56 + i`, and no two products carry into each other).
fn pack_bits(flags: &[bool]) -> u64 {
    let bytes: [u8; 8] = std::array::from_fn(|j| u8::from(flags.get(j) == Some(&true)));
    u64::from_le_bytes(bytes).wrapping_mul(0x0102_0408_1020_4080) >> 56
}

/// Whether a centre covered `n` times disagrees with its mask value, and whether it is
/// covered more than once.
fn tally(n: i32, ink: bool) -> (usize, usize) {
    (((n > 0) != ink) as usize, (n > 1) as usize)
}

impl CentreCoverage {
    /// The counts of the mesh `(x, faces)` (pixel frame, faces positively oriented) over
    /// the centres of a `width × height` image, against `mask` (row-major, `true` = should
    /// be covered).
    pub fn new(
        x: &[Point],
        faces: &[Face],
        mask: &[bool],
        width: usize,
        height: usize,
    ) -> Result<Self, ContourError> {
        if mask.len() != width * height {
            return Err(ContourError::PixelCount {
                width,
                height,
                expected: width * height,
                got: mask.len(),
            });
        }
        let edges = crate::clearance::boundary_edges(x.len(), faces)?;
        validate_faces(x.len(), faces)?;
        let count = scanline_winding(x, &edges, width, height);
        let (mut wrong, mut folds) = (0, 0);
        let mut ink = vec![0u64; mask.len().div_ceil(64)];
        // A word of the mask at a time, so that the tally vectorises and the mask's bits
        // are packed eight at a time.
        for ((n, m), word) in count.chunks(64).zip(mask.chunks(64)).zip(&mut ink) {
            // Counted in 32-bit lanes, as wide as the counts.
            let (mut w, mut f) = (0u32, 0u32);
            for (&n, &m) in n.iter().zip(m) {
                let (a, b) = tally(n, m);
                w += a as u32;
                f += b as u32;
            }
            wrong += w as usize;
            folds += f as usize;
            *word = (m.chunks(8).enumerate()).fold(0, |w, (i, c)| w | pack_bits(c) << (8 * i));
        }
        let mut edges_at = vec![0usize; x.len() + 1];
        for e in &edges {
            e.iter().for_each(|&v| edges_at[v as usize + 1] += 1);
        }
        for v in 0..x.len() {
            edges_at[v + 1] += edges_at[v];
        }
        let mut vertex_edges = vec![0u32; edges_at[x.len()]];
        let mut fill = edges_at.clone();
        for (k, e) in edges.iter().enumerate() {
            for &v in e {
                vertex_edges[fill[v as usize]] = k as u32;
                fill[v as usize] += 1;
            }
        }
        Ok(CentreCoverage {
            width,
            height,
            ink,
            edges,
            vertex_edges,
            edges_at,
            moved_edges: Vec::new(),
            count,
            touched: Vec::new(),
            wrong,
            folds,
            pending: (wrong, folds),
        })
    }

    /// Centres whose coverage disagrees with the mask.
    pub fn wrong(&self) -> usize {
        self.wrong
    }

    /// Centres covered by more than one face.
    pub fn folds(&self) -> usize {
        self.folds
    }

    /// Faces over each centre, row-major.
    pub fn counts(&self) -> &[i32] {
        &self.count
    }

    /// The `(wrong, folds)` the mesh would have with its vertices moved from `from` (the
    /// positions the counts are of) to `to`; [`accept`](Self::accept) or
    /// [`reject`](Self::reject) it next. Both slices hold every vertex.
    pub fn propose(&mut self, from: &[Point], to: &[Point]) -> (usize, usize) {
        let moved: Vec<u32> = (0..from.len().min(to.len()) as u32)
            .filter(|&i| from[i as usize] != to[i as usize])
            .collect();
        self.propose_moved(from, to, &moved)
    }

    /// [`propose`](Self::propose) when only the vertices in `moved` differ between `from`
    /// and `to` (which the caller guarantees; an index past the mesh's vertices is ignored):
    /// the step costs the moved vertices' boundary edges, not a pass over the whole boundary.
    pub fn propose_moved(&mut self, from: &[Point], to: &[Point], moved: &[u32]) -> (usize, usize) {
        self.reject();
        let (w, h) = (self.width as i64, self.height as i64);
        let mut edges = std::mem::take(&mut self.moved_edges);
        edges.clear();
        for &v in moved {
            // A vertex the mesh does not have has no boundary edge.
            if let (Some(&lo), Some(&hi)) = (
                self.edges_at.get(v as usize),
                self.edges_at.get(v as usize + 1),
            ) {
                edges.extend_from_slice(&self.vertex_edges[lo..hi]);
            }
        }
        // An edge between two moved vertices sweeps one quad, counted once.
        if moved.len() > 1 {
            edges.sort_unstable();
            edges.dedup();
        }
        for &k in &edges {
            let e = self.edges[k as usize];
            let (a, b) = (e[0] as usize, e[1] as usize);
            let (ta, tb) = (to[a], to[b]);
            if from[a] == ta && from[b] == tb {
                continue;
            }
            let quad = [from[a], from[b], tb, ta];
            // The quad lies within the farther corner's move of the old edge's line, so
            // centres beyond it are skipped on a rounded (squared) distance with room to
            // spare; the rest get the exact test.
            let moved2 = |i: usize, t: Point| {
                let (dx, dy) = (t[0] - from[i][0], t[1] - from[i][1]);
                dx * dx + dy * dy
            };
            let (ex, ey) = (from[b][0] - from[a][0], from[b][1] - from[a][1]);
            let len2 = ex * ex + ey * ey;
            let reach2 = (moved2(a, ta).max(moved2(b, tb)) * (1.0 + 1e-8) + 1e-18) * len2;
            let (lo, hi) = bounds(quad.iter().copied());
            // Centres k + 0.5 within [lo, hi].
            let c0 = ((lo[0] - 0.5).ceil() as i64).max(0);
            let c1 = ((hi[0] - 0.5).floor() as i64).min(w - 1);
            let r0 = ((lo[1] - 0.5).ceil() as i64).max(0);
            let r1 = ((hi[1] - 0.5).floor() as i64).min(h - 1);
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let p = [c as f64 + 0.5, r as f64 + 0.5];
                    let cross = ex * (p[1] - from[a][1]) - ey * (p[0] - from[a][0]);
                    // (A degenerate edge has cross = reach2 = 0 and is never skipped.)
                    if cross * cross > reach2 {
                        continue;
                    }
                    let wind = winding(quad.iter().copied(), p);
                    if wind != 0 {
                        self.touched.push(((r * w + c) as u32, wind));
                    }
                }
            }
        }
        self.moved_edges = edges;
        merge_changes(&mut self.touched);
        let (mut wrong, mut folds) = (self.wrong, self.folds);
        for &(k, delta) in &self.touched {
            let (n, ink) = (self.count[k as usize], self.ink(k as usize));
            let (w0, f0) = tally(n, ink);
            let (w1, f1) = tally(n - delta, ink);
            wrong = wrong + w1 - w0;
            folds = folds + f1 - f0;
        }
        self.pending = (wrong, folds);
        self.pending
    }

    /// Takes the proposed step: the counts become those of its `to` positions.
    pub fn accept(&mut self) {
        for &(k, delta) in &self.touched {
            self.count[k as usize] -= delta;
        }
        self.touched.clear();
        (self.wrong, self.folds) = self.pending;
    }

    /// Drops the proposed step (a no-op without one).
    pub fn reject(&mut self) {
        self.touched.clear();
        self.pending = (self.wrong, self.folds);
    }

    fn ink(&self, k: usize) -> bool {
        self.ink[k / 64] >> (k % 64) & 1 == 1
    }
}

/// Sorts `(centre, change)` pairs by centre and sums each centre's into one entry, dropping
/// those that sum to zero.
fn merge_changes(changes: &mut Vec<(u32, i32)>) {
    changes.sort_unstable_by_key(|&(k, _)| k);
    let mut out = 0;
    for i in 0..changes.len() {
        let (k, d) = changes[i];
        if out > 0 && changes[out - 1].0 == k {
            changes[out - 1].1 += d;
        } else {
            changes[out] = (k, d);
            out += 1;
        }
    }
    changes.truncate(out);
    changes.retain(|&(_, d)| d != 0);
}

/// The winding number of the directed `edges` around every centre, row by row: an edge
/// crossing a row (half-open in y) adds its sign to the centres left of the crossing,
/// found with the same exact test as [`winding`]. The edges are a mesh's boundary, closed
/// loops, so the signs of the edges crossing a row sum to zero.
fn scanline_winding(x: &[Point], edges: &[[u32; 2]], width: usize, height: usize) -> Vec<i32> {
    // Per row, a difference array over columns, in the counts' own buffer: an edge
    // counting the centres before column k puts −s at k (its +s at column 0 is cancelled
    // by the other crossings'; k = width, past the row, changes no centre).
    let mut count = vec![0i32; width * height];
    for e in edges {
        let (a, b) = (x[e[0] as usize], x[e[1] as usize]);
        let (lo, hi) = (a[1].min(b[1]), a[1].max(b[1]));
        let r0 = ((lo - 0.5).ceil().max(0.0)) as usize;
        let r1 = (((hi - 0.5).ceil()).min(height as f64)).max(0.0) as usize;
        for r in r0..r1.max(r0) {
            let y = r as f64 + 0.5;
            let s = if a[1] <= y && b[1] > y {
                1
            } else if a[1] > y && b[1] <= y {
                -1
            } else {
                continue;
            };
            // The crossing rule's side test: an edge crossing in increasing y counts the
            // centres with orient > 0, one crossing in decreasing y those with orient < 0.
            let counts = |c: usize| {
                let o = orient(a, b, [c as f64 + 0.5, y]);
                if s > 0 { o > 0.0 } else { o < 0.0 }
            };
            // The centres that count are a prefix of the row: start at the crossing, then
            // settle the one or two centres next to it exactly.
            let xc = a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            let mut k = ((xc - 0.5).ceil().clamp(0.0, width as f64)) as usize;
            while k > 0 && !counts(k - 1) {
                k -= 1;
            }
            while k < width && counts(k) {
                k += 1;
            }
            if k < width {
                count[r * width + k] -= s;
            }
        }
    }
    for row in count.chunks_mut(width.max(1)) {
        let mut run = 0;
        for n in row {
            run += *n;
            *n = run;
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Faces over each centre, counted face by face with the crossing rule.
    fn brute(x: &[Point], faces: &[Face], width: usize, height: usize) -> Vec<i32> {
        let mut out = vec![0; width * height];
        for r in 0..height {
            for c in 0..width {
                let p = [c as f64 + 0.5, r as f64 + 0.5];
                out[r * width + c] = faces
                    .iter()
                    .map(|f| winding(f.iter().map(|&i| x[i as usize]), p))
                    .sum();
            }
        }
        out
    }

    /// A `n × n` grid of vertices over `[o, o + (n − 1)·s]²` (two faces per square),
    /// positively oriented in the pixel frame.
    fn grid(n: usize, s: f64, o: f64) -> (Vec<Point>, Vec<Face>) {
        let x = (0..n * n)
            .map(|i| [o + (i % n) as f64 * s, o + (i / n) as f64 * s])
            .collect();
        let mut faces = Vec::new();
        for r in 0..n - 1 {
            for c in 0..n - 1 {
                let v = |dr: usize, dc: usize| ((r + dr) * n + c + dc) as u32;
                faces.push([v(0, 0), v(0, 1), v(1, 1)]);
                faces.push([v(0, 0), v(1, 1), v(1, 0)]);
            }
        }
        (x, faces)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        #[test]
        fn steps_keep_the_counts_of_the_moved_mesh(
            moves in proptest::collection::vec(
                proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 16), 1..6),
            reach in prop::sample::select(vec![0.2, 0.9, 3.0]),
            accept in proptest::collection::vec(any::<bool>(), 6),
            snap in any::<bool>(),
            origin in prop::sample::select(vec![1.0, 1.5, 1.25]),
        ) {
            // Moves that may fold the grid: counts are windings, so they stay exact
            // (negative or above one) even where faces invert.
            let (w, h) = (14, 13);
            // An origin at 1.5 puts vertices on rows and columns of centres, so the first
            // count meets the crossing rule's ties.
            let (mut x, faces) = grid(4, 3.0, origin);
            let mask: Vec<bool> = (0..w * h).map(|k| k % 3 == 0).collect();
            let mut cover = CentreCoverage::new(&x, &faces, &mask, w, h).unwrap();
            prop_assert_eq!(cover.counts(), &brute(&x, &faces, w, h)[..]);
            for (m, &take) in moves.iter().zip(&accept) {
                let to: Vec<Point> = x
                    .iter()
                    .zip(m)
                    .map(|(p, d)| {
                        // Snapped moves land vertices on half-pixels, so edges run through
                        // centres and the tie rule is exercised.
                        let q = [p[0] + reach * d.0, p[1] + reach * d.1];
                        if snap { q.map(|v| (v * 2.0).round() / 2.0) } else { q }
                    })
                    .collect();
                let after = brute(&to, &faces, w, h);
                let wrong = after.iter().zip(&mask).filter(|(n, m)| (**n > 0) != **m).count();
                let folds = after.iter().filter(|&&n| n > 1).count();
                let moved: Vec<u32> = (0..x.len() as u32)
                    .filter(|&i| x[i as usize] != to[i as usize])
                    .collect();
                prop_assert_eq!(cover.propose_moved(&x, &to, &moved), (wrong, folds));
                prop_assert_eq!(cover.propose(&x, &to), (wrong, folds));
                if take {
                    cover.accept();
                    x = to;
                    prop_assert_eq!(cover.counts(), &after[..]);
                } else {
                    cover.reject();
                }
                prop_assert_eq!(cover.counts(), &brute(&x, &faces, w, h)[..]);
                prop_assert_eq!(cover.wrong(), cover.counts().iter().zip(&mask)
                    .filter(|(n, m)| (**n > 0) != **m).count());
                prop_assert_eq!(cover.folds(), cover.counts().iter().filter(|&&n| n > 1).count());
            }
        }
    }

    proptest! {
        /// On any mask, rows of any width (several words of the mask's bits, and tails of
        /// words and bytes), the first counts and a step's are those counted centre by
        /// centre against the mask.
        #[test]
        fn the_counts_against_any_mask_are_those_counted_by_hand(
            (w, h) in (1usize..150, 1usize..12),
            bits in proptest::collection::vec(any::<bool>(), 150 * 12),
            scale in 0.5f64..40.0,
            step in proptest::collection::vec((-2.0f64..2.0, -2.0f64..2.0), 16),
        ) {
            let mask = &bits[..w * h];
            let (x, faces) = grid(4, scale, 0.3);
            let mut cover = CentreCoverage::new(&x, &faces, mask, w, h).unwrap();
            let tallied = |counts: &[i32]| {
                let wrong = counts.iter().zip(mask).filter(|(n, m)| (**n > 0) != **m).count();
                (wrong, counts.iter().filter(|&&n| n > 1).count())
            };
            prop_assert_eq!((cover.wrong(), cover.folds()), tallied(&brute(&x, &faces, w, h)));
            let to: Vec<Point> = x.iter().zip(&step).map(|(p, d)| [p[0] + d.0, p[1] + d.1]).collect();
            prop_assert_eq!(cover.propose(&x, &to), tallied(&brute(&to, &faces, w, h)));
        }
    }

    #[test]
    fn a_moved_index_past_the_vertices_is_ignored() {
        let (x, faces) = grid(3, 2.0, 1.0);
        let mask = vec![true; 36];
        let mut cover = CentreCoverage::new(&x, &faces, &mask, 6, 6).unwrap();
        let mut to = x.clone();
        to[2][0] += 0.7;
        let want = cover.propose_moved(&x, &to, &[2]);
        assert_eq!(cover.propose_moved(&x, &to, &[2, 9, u32::MAX]), want);
        assert_ne!(want, (cover.wrong(), cover.folds()));
    }

    #[test]
    fn a_mask_of_the_wrong_size_is_refused() {
        let (x, faces) = grid(2, 1.0, 0.0);
        let e = CentreCoverage::new(&x, &faces, &[true; 3], 2, 2).unwrap_err();
        assert!(matches!(e, ContourError::PixelCount { got: 3, .. }));
    }
}
