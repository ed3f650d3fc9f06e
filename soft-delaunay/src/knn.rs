//! The K nearest neighbours of every point (the reduced Voronoi cells of the inclusion
//! score read them), with its working buffers.
//!
//! The points are bucketed in a uniform grid of about one point per cell, and each point
//! searches the rings of cells around its own, nearest first, until no unsearched cell can
//! hold a nearer point: the cost grows with `n·k`, not `n²` (at the model's 1,089 vertices
//! 4.8× less than a scan of all distances, at 81 the same). Candidates are compared as
//! (squared distance, index) pairs, so the lists do not depend on the order they are
//! offered in. A set with a non-finite coordinate, which no grid can hold, is scanned.

use crate::Point;

/// For each point, its `min(k, n − 1)` nearest other points, sorted by squared distance
/// (ties to the lower index), flattened row by row.
///
/// ```
/// use soft_delaunay::nearest_neighbours;
/// // Points 0, 1, 3 on a line; K = 1: each point's nearest other point.
/// let nn = nearest_neighbours(&[[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]], 1);
/// assert_eq!(nn, vec![1, 0, 1]);
/// ```
pub fn nearest_neighbours(points: &[Point], k: usize) -> Vec<u32> {
    let mut out = Vec::new();
    nearest_neighbours_into(points, k, &mut out);
    out
}

/// [`nearest_neighbours`] into a reused buffer.
pub fn nearest_neighbours_into(points: &[Point], k: usize, out: &mut Vec<u32>) {
    KnnScratch::default().fill(points, k, out);
}

/// The working buffers of the kNN search, kept by [`InclusionScores`] between calls.
#[derive(Debug, Clone, Default)]
pub(crate) struct KnnScratch {
    /// The `kk` best (distance, index) pairs so far, sorted.
    best: Vec<(f64, u32)>,
    cells: Cells,
    /// Candidates offered by the last grid search: what its cost follows.
    offered: usize,
}

impl KnnScratch {
    pub(crate) fn fill(&mut self, points: &[Point], k: usize, out: &mut Vec<u32>) {
        let n = points.len();
        let kk = k.min(n.saturating_sub(1));
        out.clear();
        if kk == 0 {
            return;
        }
        if self.cells.build(points) {
            self.fill_grid(points, kk, out);
        } else {
            self.fill_scan(points, kk, out);
        }
    }

    /// Every other point offered to every point.
    fn fill_scan(&mut self, points: &[Point], kk: usize, out: &mut Vec<u32>) {
        let best = &mut self.best;
        for (i, pi) in points.iter().enumerate() {
            best.clear();
            best.resize(kk, (f64::INFINITY, u32::MAX));
            for (j, p) in points.iter().enumerate() {
                if j != i {
                    offer(best, (squared_distance(p, pi), j as u32));
                }
            }
            out.extend(best.iter().map(|e| e.1));
        }
    }

    /// The rings of grid cells around each point, nearest first, until the `kk`-th best
    /// distance is below the distance to every cell not yet searched. `self.cells` must have
    /// been built for `points`.
    fn fill_grid(&mut self, points: &[Point], kk: usize, out: &mut Vec<u32>) {
        let KnnScratch {
            best,
            cells,
            offered,
        } = self;
        *offered = 0;
        let (gx, gy) = (cells.nx as isize, cells.ny as isize);
        for (i, pi) in points.iter().enumerate() {
            best.clear();
            best.resize(kk, (f64::INFINITY, u32::MAX));
            let (cx, cy) = cells.cell(pi);
            let (cx, cy) = (cx as isize, cy as isize);
            for r in 0isize.. {
                for yy in (cy - r).max(0)..=(cy + r).min(gy - 1) {
                    let edge_row = yy == cy - r || yy == cy + r;
                    let mut visit = |xx: isize| {
                        let c = (yy * gx + xx) as usize;
                        for &j in &cells.items[cells.start[c] as usize..cells.start[c + 1] as usize]
                        {
                            if j as usize != i {
                                *offered += 1;
                                offer(best, (squared_distance(&points[j as usize], pi), j));
                            }
                        }
                    };
                    if edge_row {
                        for xx in (cx - r).max(0)..=(cx + r).min(gx - 1) {
                            visit(xx);
                        }
                    } else {
                        if cx - r >= 0 {
                            visit(cx - r);
                        }
                        if cx + r < gx {
                            visit(cx + r);
                        }
                    }
                }
                // The nearest an unsearched point can be: the gap from `pi` to the searched
                // block's sides that have cells beyond them, less a slack for the rounding of
                // the cell boundaries (a point may sit an ulp outside the cell it was put in).
                let mut gap = f64::INFINITY;
                let lo = |c: isize, o: f64, w: f64| o + c as f64 * w;
                if cx - r > 0 {
                    gap = gap.min(pi[0] - lo(cx - r, cells.x0, cells.w));
                }
                if cx + r < gx - 1 {
                    gap = gap.min(lo(cx + r + 1, cells.x0, cells.w) - pi[0]);
                }
                if cy - r > 0 {
                    gap = gap.min(pi[1] - lo(cy - r, cells.y0, cells.h));
                }
                if cy + r < gy - 1 {
                    gap = gap.min(lo(cy + r + 1, cells.y0, cells.h) - pi[1]);
                }
                if gap == f64::INFINITY {
                    break; // every cell searched
                }
                let safe = gap - cells.slack;
                if safe > 0.0 && best[kk - 1].0 < safe * safe {
                    break;
                }
            }
            out.extend(best.iter().map(|e| e.1));
        }
    }
}

/// A uniform grid over the points' bounding box: the points of cell `c` (row-major) are
/// `items[start[c]..start[c + 1]]`, in index order.
#[derive(Debug, Clone, Default)]
struct Cells {
    nx: usize,
    ny: usize,
    x0: f64,
    y0: f64,
    /// Cell width and height.
    w: f64,
    h: f64,
    /// How far a point may lie outside its cell's computed boundaries by rounding.
    slack: f64,
    start: Vec<u32>,
    items: Vec<u32>,
    /// Working space of the counting sort: each point's cell, each cell's next free slot.
    cell_of: Vec<u32>,
    next: Vec<u32>,
}

impl Cells {
    /// Buckets `points`; `false` (nothing built) when a coordinate or the box's size is not
    /// finite, which the full scan handles.
    fn build(&mut self, points: &[Point]) -> bool {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in points {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return false;
            }
            x0 = x0.min(p[0]);
            y0 = y0.min(p[1]);
            x1 = x1.max(p[0]);
            y1 = y1.max(p[1]);
        }
        let (width, height) = (x1 - x0, y1 - y0);
        if !(width.is_finite() && height.is_finite()) {
            return false;
        }
        let n = points.len();
        // About one point per cell (fewer cells search more points a ring, more cells more
        // rings), the cells as square as the box allows.
        let cells = n.max(1) as f64;
        let (nx, ny) = if width > 0.0 && height > 0.0 {
            let nx = (cells * width / height).sqrt().round().clamp(1.0, cells);
            (nx, (cells / nx).round().clamp(1.0, cells))
        } else if width > 0.0 {
            (cells, 1.0)
        } else if height > 0.0 {
            (1.0, cells)
        } else {
            (1.0, 1.0)
        };
        let (nx, ny) = (nx as usize, ny as usize);
        let w = if width > 0.0 { width / nx as f64 } else { 1.0 };
        let h = if height > 0.0 {
            height / ny as f64
        } else {
            1.0
        };
        (self.nx, self.ny, self.x0, self.y0, self.w, self.h) = (nx, ny, x0, y0, w, h);
        self.slack = 1e-9 * (width + height + x0.abs() + y0.abs());
        // A counting sort by cell keeps each cell's points in index order.
        self.start.clear();
        self.start.resize(nx * ny + 1, 0);
        self.cell_of.clear();
        for p in points {
            let (cx, cy) = self.cell(p);
            let c = cy * nx + cx;
            self.cell_of.push(c as u32);
            self.start[c + 1] += 1;
        }
        for c in 0..nx * ny {
            self.start[c + 1] += self.start[c];
        }
        self.items.clear();
        self.items.resize(n, 0);
        self.next.clear();
        self.next.extend_from_slice(&self.start);
        for (j, &c) in self.cell_of.iter().enumerate() {
            self.items[self.next[c as usize] as usize] = j as u32;
            self.next[c as usize] += 1;
        }
        true
    }

    /// The cell (column, row) holding `p`.
    fn cell(&self, p: &Point) -> (usize, usize) {
        let at = |v: f64, o: f64, s: f64, n: usize| (((v - o) / s) as usize).min(n - 1);
        (
            at(p[0], self.x0, self.w, self.nx),
            at(p[1], self.y0, self.h, self.ny),
        )
    }
}

/// `|p − q|²`, a NaN (from non-finite input) counted as infinitely far.
#[inline(always)]
fn squared_distance(p: &Point, q: &Point) -> f64 {
    let (dx, dy) = (p[0] - q[0], p[1] - q[1]);
    let v = dx * dx + dy * dy;
    if v.is_nan() { f64::INFINITY } else { v }
}

/// Inserts `e` into the sorted list if it comes before its last entry (lexicographically by
/// distance, then index), dropping that entry.
#[inline(always)]
fn offer(best: &mut [(f64, u32)], e: (f64, u32)) {
    let after = |b: (f64, u32)| b.0 > e.0 || (b.0 == e.0 && b.1 > e.1);
    let last = best.len() - 1;
    if !after(best[last]) {
        return;
    }
    let mut pos = last;
    while pos > 0 && after(best[pos - 1]) {
        best[pos] = best[pos - 1];
        pos -= 1;
    }
    best[pos] = e;
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(1024))]

        // The grid search against the scan: snapped sets put points on cell boundaries and
        // tie distances, a narrow band makes the slack exceed the cells.
        #[test]
        fn the_grid_search_is_the_scan(
            pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 2..90),
            shape in 0u32..8,
            k in 1usize..12,
        ) {
            // Uneven densities make the K-th neighbour lie rings away, where a wrong bound
            // on any side of the searched block stops the search too early.
            let pts: Vec<Point> = pts
                .into_iter()
                .map(|(x, y)| match shape {
                    0 => [x, y],
                    1 | 2 => [(x * 2.0 * shape as f64).round(), (y * shape as f64).round()],
                    3 => [x * 1e-12 + 3.0, y],
                    4 => [x.powi(5), y.powi(5)],
                    5 => [x.powi(3) * 5.0, 0.5],
                    6 => [-2.0, (8.0 * y).exp2()],
                    _ => [x.abs().powi(4) + 7.0, -y.abs().powi(4)],
                })
                .collect();
            let kk = k.min(pts.len() - 1);
            let mut scratch = KnnScratch::default();
            let (mut scan, mut grid) = (Vec::new(), Vec::new());
            scratch.fill_scan(&pts, kk, &mut scan);
            prop_assert!(scratch.cells.build(&pts));
            scratch.fill_grid(&pts, kk, &mut grid);
            prop_assert_eq!(grid, scan);
        }
    }

    #[test]
    fn the_grid_search_offers_about_k_points_each() {
        // A jittered grid like the model's template, and uniform points: each point is
        // offered what its own and the next rings hold, about 2.5·K, whatever the set's size.
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for side in [17usize, 33, 65] {
            let jittered: Vec<Point> = (0..side * side)
                .map(|i| {
                    let (r, c) = ((i / side) as f64, (i % side) as f64);
                    [c + 0.4 * (rnd() - 0.5), r + 0.4 * (rnd() - 0.5)]
                })
                .collect();
            let uniform: Vec<Point> = (0..side * side).map(|_| [rnd(), rnd()]).collect();
            for (pts, most) in [(jittered, 24.0), (uniform, 28.0)] {
                let mut scratch = KnnScratch::default();
                scratch.fill(&pts, 10, &mut Vec::new());
                let per = scratch.offered as f64 / pts.len() as f64;
                assert!((10.0..most).contains(&per), "{side}: {per} offers a point");
            }
        }
    }

    #[test]
    fn non_finite_points_take_the_scan() {
        let mut pts: Vec<Point> = (0..40).map(|i| [i as f64, 0.0]).collect();
        assert!(Cells::default().build(&pts));
        pts[3] = [f64::NAN, 0.0];
        assert!(!Cells::default().build(&pts));
        pts[3] = [f64::MAX, 0.0];
        pts[4] = [-f64::MAX, 0.0];
        assert!(!Cells::default().build(&pts)); // the box's width overflows
        // A NaN point is infinitely far from every other: last in each list, and its own
        // list in index order.
        pts[4] = [4.0, 0.0];
        pts[3] = [f64::NAN, 0.0];
        let nn = nearest_neighbours(&pts, 60);
        let kk = 39;
        assert_eq!(nn[3 * kk..3 * kk + 3], [0, 1, 2]);
        assert_eq!(nn[kk - 1], 3);
    }
}
