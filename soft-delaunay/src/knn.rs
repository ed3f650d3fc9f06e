//! The K nearest neighbours of every point (the reduced Voronoi cells of the inclusion
//! score read them), with its working buffers.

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
    /// `offered[j] == i`: point `j` was already offered while searching for point `i`.
    offered: Vec<u32>,
    dist: Vec<f64>,
    survivors: Vec<u32>,
}

impl KnnScratch {
    pub(crate) fn fill(&mut self, points: &[Point], k: usize, out: &mut Vec<u32>) {
        let n = points.len();
        let kk = k.min(n.saturating_sub(1));
        out.clear();
        if kk == 0 {
            return;
        }
        out.reserve(n * kk);
        // Per point, a sorted list of the `kk` best (distance, index) so far, filled by
        // threshold insertion. It is seeded with the previous point and that point's
        // neighbours: when index order follows space (the model's deformed grid) they are
        // near, so after seeding the list's last distance is already a tight bound. The other
        // points are then filtered against that bound without branches (all distances first,
        // then a compaction), and only the few survivors are offered. Comparing (distance,
        // index) pairs makes the result independent of the offer order. A NaN distance (from
        // non-finite input) counts as infinitely far. 1.3× faster than a selection over all
        // distances at n = 81.
        let KnnScratch {
            best,
            offered,
            dist,
            survivors,
        } = self;
        offered.clear();
        offered.resize(n, u32::MAX);
        dist.resize(n, 0.0);
        survivors.resize(n, 0);
        for (i, pi) in points.iter().enumerate() {
            for (d, p) in dist.iter_mut().zip(points) {
                let (dx, dy) = (p[0] - pi[0], p[1] - pi[1]);
                let v = dx * dx + dy * dy;
                *d = if v.is_nan() { f64::INFINITY } else { v };
            }
            best.clear();
            best.resize(kk, (f64::INFINITY, u32::MAX));
            let stamp = i as u32;
            offered[i] = stamp;
            if i > 0 {
                let prev = i - 1;
                offered[prev] = stamp;
                offer(best, (dist[prev], prev as u32));
                for x in prev * kk..i * kk {
                    let j = out[x] as usize;
                    if offered[j] != stamp {
                        offered[j] = stamp;
                        offer(best, (dist[j], j as u32));
                    }
                }
            }
            let bound = best[kk - 1].0;
            let mut m = 0;
            for (j, &d) in dist.iter().enumerate() {
                survivors[m] = j as u32;
                m += (d <= bound) as usize;
            }
            for &j in &survivors[..m] {
                if offered[j as usize] != stamp {
                    offer(best, (dist[j as usize], j));
                }
            }
            out.extend(best.iter().map(|e| e.1));
        }
    }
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
