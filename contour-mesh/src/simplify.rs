//! Simplification of the traced rings that keeps every pixel centre on its side.
//!
//! **Exact pass.** A chain of ring vertices `v_a … v_b` may be replaced by the straight
//! shortcut `v_a v_b` when
//! 1. every cell of the centre grid whose interior the shortcut crosses has its ink
//!    corners at least `margin` to the shortcut's left and its background corners at least
//!    `margin` to its right (so the shortcut separates ink from background wherever it
//!    goes, and never passes through a saddle cell, where no straight line can);
//! 2. the shortcut touches no other segment of any ring (rings stay simple and disjoint);
//! 3. no other ring, and no other part of its own ring, lies inside the loop formed by the
//!    chain and the shortcut (a ring always encloses a centre, so a swallowed ring would
//!    move centres across).
//!
//! Between two such separators no centre can lie without a contour between them, and 2–3
//! exclude contours there, so the pass changes the side of no centre.
//!
//! On traced rings 1 implies 2–3, so the exact pass tests 1 alone. A traced vertex lies
//! inside a cell edge whose centres differ (a mixed edge), and traced segment `k` runs
//! through cell `C_k` from vertex `k`'s edge to vertex `k + 1`'s, ink on its left. A
//! shortcut meeting 1 crosses only mixed, non-saddle cells, each through its two mixed edges
//! (crossing an edge whose centres agree would split them), so it follows the ring's cells
//! one by one. It cannot follow them backwards: in `C_{a−1}` it would split the corners as
//! segment `a − 1` does, in the opposite direction, with the ink on its right. So it crosses
//! exactly `C_a … C_{j−1}`, the cells of the chain it replaces, meeting their boundaries
//! only on the chain's own mixed edges. Every segment of every ring (traced, or a shortcut
//! so taken) lies in the closed cells of its chain, a non-saddle cell holds one segment, and
//! a mixed edge one contour point, so the shortcut meets no other segment (2); the loop of
//! chain and shortcut is a sum of loops, one in each closed cell `C_a … C_{j−1}`, none of
//! which holds another vertex (3). With a tolerance none of this holds, and 2–3 are tested. With a boundary
//! tolerance `t > 0`, criterion 1 becomes: every replaced vertex within `t` of the shortcut
//! (so the two are within `t` in Hausdorff distance); 2–3 still hold, so no contour is lost
//! or made to touch another. Each ring is walked
//! greedily from its leftmost vertex, taking the farthest shortcut each time.
//!
//! **Budget pass.** If the rings still hold more vertices than the budget, vertices are
//! removed one at a time, each time the one whose removal moves the fewest centres across
//! (the centres strictly inside the triangle it cuts off, then its area), never making
//! segments touch and never running through a centre. A ring down to 3 vertices is dropped whole only if nothing else can go.

use crate::Point;
use crate::clearance::{ceil, floor, segment_distance};
use crate::trace::{InkGrid, ring_area};

/// Orientation of `c` relative to `a → b`: positive when `c` is to the left, exact sign.
#[inline]
pub(crate) fn orient(a: Point, b: Point, c: Point) -> f64 {
    robust::orient2d(
        robust::Coord { x: a[0], y: a[1] },
        robust::Coord { x: b[0], y: b[1] },
        robust::Coord { x: c[0], y: c[1] },
    )
}

fn on_segment(a: Point, b: Point, p: Point) -> bool {
    p[0] >= a[0].min(b[0])
        && p[0] <= a[0].max(b[0])
        && p[1] >= a[1].min(b[1])
        && p[1] <= a[1].max(b[1])
}

/// Whether closed segments `pq` and `rs` share any point (exact predicates).
pub(crate) fn segments_touch(p: Point, q: Point, r: Point, s: Point) -> bool {
    let (o1, o2) = (orient(p, q, r), orient(p, q, s));
    let (o3, o4) = (orient(r, s, p), orient(r, s, q));
    if ((o1 > 0.0 && o2 < 0.0) || (o1 < 0.0 && o2 > 0.0))
        && ((o3 > 0.0 && o4 < 0.0) || (o3 < 0.0 && o4 > 0.0))
    {
        return true;
    }
    (o1 == 0.0 && on_segment(p, q, r))
        || (o2 == 0.0 && on_segment(p, q, s))
        || (o3 == 0.0 && on_segment(r, s, p))
        || (o4 == 0.0 && on_segment(r, s, q))
}

/// Winding number of the closed polygon `poly` around `p`.
pub(crate) fn winding(poly: impl Iterator<Item = Point> + Clone, p: Point) -> i32 {
    let mut w = 0;
    let mut it = poly.clone();
    let Some(first) = it.next() else { return 0 };
    let mut prev = first;
    for q in it.chain(std::iter::once(first)) {
        if prev[1] <= p[1] {
            if q[1] > p[1] && orient(prev, q, p) > 0.0 {
                w += 1;
            }
        } else if q[1] <= p[1] && orient(prev, q, p) < 0.0 {
            w -= 1;
        }
        prev = q;
    }
    w
}

/// Criterion 1 of the module docs for the shortcut `a → b` (pixel frame).
pub(crate) fn separates(grid: &InkGrid, a: Point, b: Point, margin: f64) -> bool {
    corners_ok(|x, y| Some(grid.at(x, y)), a, b, margin, true)
}

/// Whether every centre at the corners of the cells `a → b` crosses is at least `margin`
/// from its line (either side, so no grid is read): the budget pass's segments never pass
/// through a centre, so which side a centre is on never depends on a tie rule.
pub(crate) fn clear_of_centres(a: Point, b: Point, margin: f64) -> bool {
    corners_ok(|_, _| None, a, b, margin, false)
}

/// Whether the shortcut `a b` may replace a chain whose inner vertices are `replaced` at a
/// boundary `tolerance` (rings and label chains alike): each replaced vertex within the
/// tolerance of the shortcut makes the Hausdorff distance between them at most the
/// tolerance (the chain's projection covers the shortcut), and the shortcut runs through
/// no centre, so no side depends on a tie rule.
pub(crate) fn within_tolerance(
    a: Point,
    b: Point,
    mut replaced: impl Iterator<Item = Point>,
    tolerance: f64,
) -> bool {
    replaced.all(|p| segment_distance(a, b, p).0 <= tolerance)
        && clear_of_centres(a, b, TIE_CLEARANCE)
}

/// Whether a simplified ring keeps at least three vertices and the traced ring's
/// orientation (a loose tolerance may leave a small ring so few that it turns over).
pub(crate) fn keeps_orientation(new: &[Point], traced: &[Point]) -> bool {
    new.len() >= 3 && (ring_area(new) > 0.0) == (ring_area(traced) > 0.0)
}

/// The line through `a → b` in the grid frame (pixel centres at integers) and the
/// clearance `margin` asks of a corner, as a cross product with the direction: what
/// criterion 1 computes, one way for both of its tests.
#[derive(Clone, Copy)]
struct GridLine {
    ax: f64,
    ay: f64,
    dx: f64,
    dy: f64,
    need: f64,
}

impl GridLine {
    /// `None` when `a` and `b` coincide.
    fn new(a: Point, b: Point, margin: f64) -> Option<Self> {
        let (ax, ay, bx, by) = (a[0] + 0.5, a[1] + 0.5, b[0] + 0.5, b[1] + 0.5);
        let (dx, dy) = (bx - ax, by - ay);
        let len = (dx * dx + dy * dy).sqrt();
        (len != 0.0).then_some(GridLine {
            ax,
            ay,
            dx,
            dy,
            need: margin * len,
        })
    }

    /// `(b − a) × (p − a)`: positive when the grid point `p` is to the left.
    #[inline]
    fn cross(&self, x: f64, y: f64) -> f64 {
        self.dx * (y - self.ay) - self.dy * (x - self.ax)
    }
}

/// The corners of the cells the segment `a → b` crosses, each checked. With `sides`, the
/// grid point `(x, y)` (grid frame) must be at least `margin` to the left when
/// `side(x, y)` is `Some(true)`, to the right when `Some(false)`, and `None` fails; without,
/// every corner must be `margin` away.
pub(crate) fn corners_ok(
    side: impl Fn(i64, i64) -> Option<bool>,
    a: Point,
    b: Point,
    margin: f64,
    sides: bool,
) -> bool {
    let Some(line) = GridLine::new(a, b, margin) else {
        return false;
    };
    let GridLine {
        ax,
        ay,
        dx,
        dy,
        need,
    } = line;
    let (bx, by) = (b[0] + 0.5, b[1] + 0.5);
    let side_ok = |x: i64, y: i64| -> bool {
        let cross = line.cross(x as f64, y as f64);
        if !sides {
            return cross.abs() > need;
        }
        match side(x, y) {
            Some(true) => cross > need,
            Some(false) => cross < -need,
            None => false,
        }
    };
    let (xmin, xmax) = (ax.min(bx), ax.max(bx));
    let c0 = floor(xmin);
    let c1 = (ceil(xmax) - 1).max(c0);
    for c in c0..=c1 {
        let (lo, hi) = (xmin.max(c as f64), xmax.min(c as f64 + 1.0));
        if dx != 0.0 && hi <= lo {
            continue;
        }
        let (ylo, yhi) = if dx == 0.0 {
            (ay.min(by), ay.max(by))
        } else {
            let y_at = |x: f64| ay + (x - ax) / dx * dy;
            let (y0, y1) = (y_at(lo), y_at(hi));
            (y0.min(y1), y0.max(y1))
        };
        let r0 = floor(ylo);
        let r1 = (ceil(yhi) - 1).max(r0);
        for r in r0..=r1 {
            if dy != 0.0 && yhi.min(r as f64 + 1.0) <= ylo.max(r as f64) {
                continue;
            }
            if !(side_ok(c, r) && side_ok(c + 1, r) && side_ok(c + 1, r + 1) && side_ok(c, r + 1)) {
                return false;
            }
        }
    }
    true
}

/// The corners of the cells a traced ring's segments run through, in ring order, each
/// with the side it lies on: the corners criterion 1 reads for a shortcut of the ring,
/// found once per ring instead of by walking the grid along every shortcut.
///
/// A shortcut `v_a v_j` that separates every corner of `C_a … C_{j−1}` at the margin runs
/// through exactly those cells (module docs: it enters `C_a` as segment `a` does and leaves
/// each cell through its one other mixed edge), so these corners are the ones
/// [`separates`] visits, and the two decide alike at any margin above rounding (a property
/// test). Segment `k` lies in `C_k`, whose interior holds the midpoint of its ends (they
/// lie inside two different edges of it). Consecutive cells share the edge that holds the
/// vertex between their segments; each cell lists those two corners first, so a chain reads
/// the first cell's four and then only each later cell's other two.
pub(crate) struct ChainCorners {
    /// `x, y, ±1` per corner (grid frame; +1 for ink, which must lie on the left), four
    /// per cell.
    corners: Vec<[f64; 3]>,
}

impl ChainCorners {
    /// The cells of segments `v(k) → v(k + 1)`, `k < n`, of a traced ring.
    pub(crate) fn new(grid: &InkGrid, v: &impl Fn(usize) -> Point, n: usize) -> Self {
        let cell = |k: usize| {
            let (p, q) = (v(k), v(k + 1));
            let (x, y) = (
                floor((p[0] + q[0]) * 0.5 + 0.5),
                floor((p[1] + q[1]) * 0.5 + 0.5),
            );
            [(x, y), (x + 1, y), (x + 1, y + 1), (x, y + 1)]
        };
        let mut corners = Vec::with_capacity(4 * n);
        let mut before: Option<[(i64, i64); 4]> = None;
        for k in 0..n {
            let now = cell(k);
            // Shared corners to the front, the others to the back.
            let mut order = now;
            let (mut front, mut back) = (0, 4);
            for c in now {
                if before.is_some_and(|b| b.contains(&c)) {
                    order[front] = c;
                    front += 1;
                } else {
                    back -= 1;
                    order[back] = c;
                }
            }
            debug_assert!(
                k == 0 || front == 2,
                "cells {} and {k} share an edge",
                k - 1
            );
            corners.extend(order.iter().map(|&(x, y)| {
                let side = if grid.at(x, y) { 1.0 } else { -1.0 };
                [x as f64, y as f64, side]
            }));
            before = Some(now);
        }
        ChainCorners { corners }
    }

    /// Criterion 1 for the shortcut `v(a) → v(j)` (`a < j ≤ n`): every corner of cells
    /// `a … j − 1` at least `margin` on its side of the line, computed as [`corners_ok`]
    /// computes it, bit for bit.
    pub(crate) fn separates(&self, pa: Point, pb: Point, a: usize, j: usize, margin: f64) -> bool {
        let Some(line) = GridLine::new(pa, pb, margin) else {
            return false;
        };
        let clear = |c: &[f64; 3]| c[2] * line.cross(c[0], c[1]) > line.need;
        self.corners[4 * a..4 * a + 4].iter().all(clear)
            && (a + 1..j).all(|k| self.corners[4 * k + 2..4 * k + 4].iter().all(clear))
    }
}

/// The segments of every ring but `skip`, for crossing tests.
fn other_segments(rings: &[Vec<Point>], skip: usize) -> Vec<[Point; 2]> {
    rings
        .iter()
        .enumerate()
        .filter(|&(i, _)| i != skip)
        .flat_map(|(_, r)| ring_segments(r))
        .collect()
}

pub(crate) fn touches_any(segs: impl IntoIterator<Item = [Point; 2]>, a: Point, b: Point) -> bool {
    let (xmin, xmax) = (a[0].min(b[0]), a[0].max(b[0]));
    let (ymin, ymax) = (a[1].min(b[1]), a[1].max(b[1]));
    segs.into_iter().any(|s| {
        s[0][0].max(s[1][0]) >= xmin
            && s[0][0].min(s[1][0]) <= xmax
            && s[0][1].max(s[1][1]) >= ymin
            && s[0][1].min(s[1][1]) <= ymax
            && segments_touch(a, b, s[0], s[1])
    })
}

/// Segments (and points, as segments of length 0) bucketed on a square grid, tagged by
/// the ring or chain they belong to, so that the crossing and containment tests of a
/// shortcut visit only what lies near it. Each cell is a list threaded through one arena
/// (a head index per cell), so that a grid over a large image costs four bytes a cell and
/// no allocation per cell.
pub(crate) struct Buckets {
    size: f64,
    origin: Point,
    cols: usize,
    rows: usize,
    /// Per cell, its most recent entry ([`NIL`]: none).
    heads: Vec<u32>,
    entries: Vec<Entry>,
}

/// One segment in one cell: the next (older) entry of the cell, its tag ([`REMOVED`] once
/// removed) and the segment.
#[derive(Clone, Copy)]
struct Entry {
    next: u32,
    tag: u32,
    segment: [Point; 2],
}

const NIL: u32 = u32::MAX;
const REMOVED: u32 = u32::MAX;

impl Buckets {
    /// Buckets over the image `[0, width] × [0, height]`.
    pub(crate) fn new(width: usize, height: usize) -> Self {
        Buckets::over([0.0; 2], [width as f64, height as f64])
    }

    /// Buckets over the box `[lo, hi]` (entries outside it land in its border cells).
    pub(crate) fn over(lo: Point, hi: Point) -> Self {
        let size = 4.0;
        let cols = ((hi[0] - lo[0]).max(0.0) / size) as usize + 2;
        let rows = ((hi[1] - lo[1]).max(0.0) / size) as usize + 2;
        Buckets {
            size,
            origin: lo,
            cols,
            rows,
            heads: vec![NIL; cols * rows],
            entries: Vec::new(),
        }
    }

    fn span(&self, a: Point, b: Point) -> (usize, usize, usize, usize) {
        let cell = |v: f64, o: f64, n: usize| (((v - o).max(0.0) / self.size) as usize).min(n - 1);
        let [ox, oy] = self.origin;
        (
            cell(a[0].min(b[0]), ox, self.cols),
            cell(a[0].max(b[0]), ox, self.cols),
            cell(a[1].min(b[1]), oy, self.rows),
            cell(a[1].max(b[1]), oy, self.rows),
        )
    }

    /// The entries of cell `k`, newest first, removed ones included.
    fn cell(&self, k: usize) -> impl Iterator<Item = &Entry> {
        let mut at = self.heads[k];
        std::iter::from_fn(move || {
            let e = self.entries.get(at as usize)?;
            at = e.next;
            Some(e)
        })
    }

    pub(crate) fn insert(&mut self, chain: u32, s: [Point; 2]) {
        let (c0, c1, r0, r1) = self.span(s[0], s[1]);
        for r in r0..=r1 {
            for c in c0..=c1 {
                let k = r * self.cols + c;
                let next = self.heads[k];
                self.heads[k] = self.entries.len() as u32;
                self.entries.push(Entry {
                    next,
                    tag: chain,
                    segment: s,
                });
            }
        }
    }

    pub(crate) fn remove(&mut self, chain: u32, s: [Point; 2]) {
        let (c0, c1, r0, r1) = self.span(s[0], s[1]);
        for r in r0..=r1 {
            for c in c0..=c1 {
                let mut at = self.heads[r * self.cols + c];
                while let Some(e) = self.entries.get_mut(at as usize) {
                    if e.tag == chain && e.segment == s {
                        e.tag = REMOVED;
                    }
                    at = e.next;
                }
            }
        }
    }

    /// Whether any entry of another ring or chain than `own` in the box of `a b` satisfies `hit`.
    pub(crate) fn any(
        &self,
        own: u32,
        a: Point,
        b: Point,
        hit: impl Fn([Point; 2]) -> bool,
    ) -> bool {
        self.any_tagged(a, b, |k, s| k != own && hit(s))
    }

    /// Whether any entry in the box of `a b` satisfies `hit(tag, segment)`.
    pub(crate) fn any_tagged(
        &self,
        a: Point,
        b: Point,
        hit: impl Fn(u32, [Point; 2]) -> bool,
    ) -> bool {
        let (c0, c1, r0, r1) = self.span(a, b);
        (r0..=r1).any(|r| {
            (c0..=c1).any(|c| {
                self.cell(r * self.cols + c)
                    .any(|e| e.tag != REMOVED && hit(e.tag, e.segment))
            })
        })
    }
}

/// The greedy pass over a ring or chain `v(0) … v(last)`: from vertex 0, the farthest
/// shortcut `ok(kept, a, j)` allows each time; the kept indices, 0 first. A closed ring
/// (`v(last)` is `v(0)`) keeps at least three vertices and does not list `last`.
pub(crate) fn greedy_shortcuts(
    last: usize,
    closed: bool,
    mut ok: impl FnMut(&[usize], usize, usize) -> bool,
) -> Vec<usize> {
    let mut kept = vec![0usize];
    let mut a = 0;
    while a < last {
        let mut best = a + 1;
        let mut j = a + 2;
        while j <= last {
            if closed && j == last && kept.len() < 3 {
                break;
            }
            if !ok(&kept, a, j) {
                break;
            }
            best = j;
            j += 1;
        }
        if best == last && closed {
            break;
        }
        kept.push(best);
        a = best;
    }
    kept
}

/// The segments `v(k) → v(k + 1)`, `k < last`, of the ring or chain being shortened, and
/// the shortcuts kept so far, bucketed, so that a shortcut's test against what is left of
/// it visits the segments near it, not the whole ring.
pub(crate) struct OwnSegments {
    original: Buckets,
    kept: Buckets,
    /// How many kept vertices `kept` holds the segments between.
    filed: usize,
}

impl OwnSegments {
    pub(crate) fn new(v: &impl Fn(usize) -> Point, last: usize) -> Self {
        let (lo, hi) = bounds((0..=last).map(v));
        let mut original = Buckets::over(lo, hi);
        for k in 0..last {
            original.insert(k as u32, [v(k), v(k + 1)]);
        }
        OwnSegments {
            original,
            kept: Buckets::over(lo, hi),
            filed: 0,
        }
    }

    /// Whether the shortcut `pa → pb` ending at index `j` touches what is left after it:
    /// the kept segments before it (`kept` only grows between calls), and the original
    /// ones from `j` on; segments sharing an endpoint with it are not counted.
    pub(crate) fn rest_touches(
        &mut self,
        v: &impl Fn(usize) -> Point,
        kept: &[usize],
        j: usize,
        pa: Point,
        pb: Point,
    ) -> bool {
        while self.filed + 1 < kept.len() {
            let (a, b) = (kept[self.filed], kept[self.filed + 1]);
            self.kept.insert(0, [v(a), v(b)]);
            self.filed += 1;
        }
        let apart = |s: &[Point; 2]| s[0] != pa && s[1] != pa && s[0] != pb && s[1] != pb;
        let touches = |s: [Point; 2]| apart(&s) && segments_touch(pa, pb, s[0], s[1]);
        self.kept.any_tagged(pa, pb, |_, s| touches(s))
            || (self.original).any_tagged(pa, pb, |k, s| k as usize >= j && touches(s))
    }
}

/// The exact pass over every ring, as traced from `grid` (module docs). Rings keep their
/// orientation.
pub(crate) fn simplify_exact(
    grid: &InkGrid,
    rings: &mut [Vec<Point>],
    margin: f64,
    tolerance: f64,
) {
    simplify_rings(grid, rings, margin, tolerance, true);
}

/// [`simplify_exact`] on the traced rings of `grid`; without `implied`, every shortcut is
/// checked against criteria 2–3 as well (which the exact pass need not do).
fn simplify_rings(
    grid: &InkGrid,
    rings: &mut [Vec<Point>],
    margin: f64,
    tolerance: f64,
    implied: bool,
) {
    let size = (grid.wp - 2, grid.hp - 2);
    // Built when a shortcut first needs criteria 2–3 (with a tolerance), then kept in step
    // with the rings.
    let mut shared: Option<Shared> = None;
    for ri in 0..rings.len() {
        let ring = &rings[ri];
        let n = ring.len();
        if n <= 3 {
            continue;
        }
        // Start at the leftmost (then topmost) vertex, which any simplification keeps
        // cheaply: it is a convex corner of the ring's hull.
        let s = (0..n)
            .min_by(|&i, &j| {
                ring[i][0]
                    .total_cmp(&ring[j][0])
                    .then(ring[i][1].total_cmp(&ring[j][1]))
            })
            .unwrap_or(0);
        // The ring from its start, closed (v(n) = v(0)): the tests index it directly.
        let rotated: Vec<Point> = (0..=n).map(|i| ring[(s + i) % n]).collect();
        let v = |i: usize| rotated[i];
        let mut own: Option<OwnSegments> = None;
        let cells = (tolerance == 0.0).then(|| ChainCorners::new(grid, &v, n));
        let clear = Clearance {
            grid,
            margin,
            tolerance,
            own: ri as u32,
            implied,
            cells: cells.as_ref(),
        };
        let kept = greedy_shortcuts(n, true, |kept, a, j| {
            shortcut_ok(&clear, &v, n, kept, a, j, || {
                let shared = shared.get_or_insert_with(|| Shared::of(rings, size));
                (&*shared, own.get_or_insert_with(|| OwnSegments::new(&v, n)))
            })
        });
        let new: Vec<Point> = kept.iter().map(|&i| v(i)).collect();
        // A ring that would turn over stays as traced.
        if keeps_orientation(&new, ring) {
            if let Some(shared) = &mut shared {
                shared.replace(ri as u32, &rings[ri], &new);
            }
            rings[ri] = new;
        }
    }
}

/// Every ring's segments and one vertex of each (for containment), bucketed and tagged by
/// ring: what criteria 2–3 test a shortcut against.
struct Shared {
    segments: Buckets,
    probes: Buckets,
}

impl Shared {
    fn of(rings: &[Vec<Point>], (width, height): (usize, usize)) -> Self {
        let mut shared = Shared {
            segments: Buckets::new(width, height),
            probes: Buckets::new(width, height),
        };
        for (i, r) in rings.iter().enumerate() {
            shared.insert(i as u32, r);
        }
        shared
    }

    fn insert(&mut self, ring: u32, r: &[Point]) {
        ring_segments(r).for_each(|s| self.segments.insert(ring, s));
        self.probes.insert(ring, [r[0]; 2]);
    }

    fn replace(&mut self, ring: u32, old: &[Point], new: &[Point]) {
        ring_segments(old).for_each(|s| self.segments.remove(ring, s));
        self.probes.remove(ring, [old[0]; 2]);
        self.insert(ring, new);
    }
}

/// The closed ring's segments, `r[k] → r[k + 1]` and back to the start.
fn ring_segments(r: &[Point]) -> impl Iterator<Item = [Point; 2]> + '_ {
    (0..r.len()).map(|k| [r[k], r[(k + 1) % r.len()]])
}

/// The ring being shortened and what its shortcuts must keep clear of: the pixel centres
/// (at `margin`) and, through [`Shared`], the other rings.
struct Clearance<'a> {
    grid: &'a InkGrid,
    margin: f64,
    /// With a tolerance > 0, criterion 1 becomes: the chain lies within it of the shortcut.
    tolerance: f64,
    own: u32,
    /// Whether the exact pass takes a shortcut on criterion 1 alone, which implies 2–3 on
    /// traced rings (module docs); off only to test that claim.
    implied: bool,
    /// The ring's cells, from which the exact pass reads criterion 1 (without them it
    /// walks the grid along each shortcut).
    cells: Option<&'a ChainCorners>,
}

/// Criteria 1–3 for replacing original vertices `a+1 … j−1` of the ring `v` (indices
/// relative to the start; `kept` are the vertices kept before `a`, all `≤ a`); `full`
/// gives what criteria 2–3 read, when they must be checked.
fn shortcut_ok<'s>(
    clear: &Clearance<'_>,
    v: &impl Fn(usize) -> Point,
    n: usize,
    kept: &[usize],
    a: usize,
    j: usize,
    full: impl FnOnce() -> (&'s Shared, &'s mut OwnSegments),
) -> bool {
    let Clearance {
        grid,
        margin,
        tolerance,
        own: ring,
        implied,
        cells,
    } = *clear;
    let (pa, pb) = (v(a), v(j));
    let close = if tolerance > 0.0 {
        within_tolerance(pa, pb, (a + 1..j).map(v), tolerance)
    } else if let Some(cells) = cells {
        cells.separates(pa, pb, a, j, margin)
    } else {
        separates(grid, pa, pb, margin)
    };
    if !close {
        return false;
    }
    if tolerance == 0.0 && implied {
        return true;
    }
    let (shared, own_segments) = full();
    if (shared.segments).any(ring, pa, pb, |s| segments_touch(pa, pb, s[0], s[1])) {
        return false;
    }
    // Own ring after the replacement: the kept chain up to a, then the original from j
    // back round to the start.
    if own_segments.rest_touches(v, kept, j, pa, pb) {
        return false;
    }
    // Criterion 3: no other ring, nor the rest of this one, inside the loop chain + shortcut.
    let chain = (a..=j).map(v);
    let rest = (j + 1 < n)
        .then(|| v(j + 1))
        .into_iter()
        .chain((kept.len() >= 2).then(|| v(kept[kept.len() - 2])));
    if rest.into_iter().any(|p| winding(chain.clone(), p) != 0) {
        return false;
    }
    let (lo, hi) = bounds(chain.clone());
    !(shared.probes).any(ring, lo, hi, |t| winding(chain.clone(), t[0]) != 0)
}

/// The smallest box holding `points`: its lowest and highest corners.
pub(crate) fn bounds(points: impl Iterator<Item = Point>) -> (Point, Point) {
    points.fold(
        ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    )
}

/// Centres strictly inside triangle `t` (pixel frame), counted on the grid.
fn centres_inside(t: [Point; 3]) -> usize {
    let o = orient(t[0], t[1], t[2]);
    if o == 0.0 {
        return 0;
    }
    let s = o.signum();
    let ([xmin, ymin], [xmax, ymax]) = bounds(t.iter().copied());
    let mut count = 0;
    // Centres in the pixel frame are at k + 0.5.
    let (c0, c1) = ((xmin - 0.5).ceil() as i64, (xmax - 0.5).floor() as i64);
    let (r0, r1) = ((ymin - 0.5).ceil() as i64, (ymax - 0.5).floor() as i64);
    for r in r0..=r1 {
        for c in c0..=c1 {
            let p = [c as f64 + 0.5, r as f64 + 0.5];
            if s * orient(t[0], t[1], p) > 0.0
                && s * orient(t[1], t[2], p) > 0.0
                && s * orient(t[2], t[0], p) > 0.0
            {
                count += 1;
            }
        }
    }
    count
}

/// Least distance, in pixels, between a budget-pass segment and any centre: far above
/// rounding, far below anything visible. It only rules out segments that run exactly
/// through centres (two crossings on one row of centres), whose side would then depend on
/// how a consumer rounds.
const TIE_CLEARANCE: f64 = 1e-6;

/// The budget pass (module docs): at most `budget` vertices in all rings. Returns the rings
/// it had to drop as they were before the pass (pixel-exact), in the order dropped, and how
/// many vertices the rings held when the first had to go (what keeping them all would
/// need; 0 when none was dropped).
pub(crate) fn reduce_to_budget(
    rings: &mut Vec<Vec<Point>>,
    budget: usize,
) -> (Vec<Vec<Point>>, usize) {
    let mut dropped = Vec::new();
    let mut needed = 0;
    // Each ring's exact form, in step with `rings` as rings are dropped.
    let mut exact: Vec<Vec<Point>> = rings.clone();
    let total = |rings: &Vec<Vec<Point>>| rings.iter().map(Vec::len).sum::<usize>();
    let cost_of = |ring: &[Point], k: usize| -> (usize, f64) {
        let n = ring.len();
        let t = [ring[(k + n - 1) % n], ring[k], ring[(k + 1) % n]];
        (centres_inside(t), orient(t[0], t[1], t[2]).abs())
    };
    let mut costs: Vec<Vec<Option<(usize, f64)>>> = rings
        .iter()
        .map(|r| (0..r.len()).map(|k| Some(cost_of(r, k))).collect())
        .collect();
    while total(rings) > budget {
        let mut best: Option<(usize, usize, (usize, f64))> = None;
        for (ri, r) in rings.iter().enumerate() {
            if r.len() <= 3 {
                continue;
            }
            for (k, c) in costs[ri].iter().enumerate() {
                if let Some(c) = *c
                    && best.is_none_or(|(_, _, b)| (c.0, c.1) < (b.0, b.1))
                {
                    best = Some((ri, k, c));
                }
            }
        }
        let Some((ri, k, _)) = best else {
            // Only triangles (or blocked vertices) left: drop the ring of smallest area.
            let Some(ri) = (0..rings.len()).min_by(|&a, &b| {
                ring_area(&rings[a])
                    .abs()
                    .total_cmp(&ring_area(&rings[b]).abs())
            }) else {
                return (dropped, needed);
            };
            if dropped.is_empty() {
                needed = total(rings);
            }
            rings.remove(ri);
            dropped.push(exact.remove(ri));
            costs.remove(ri);
            continue;
        };
        let n = rings[ri].len();
        let (p, q) = (rings[ri][(k + n - 1) % n], rings[ri][(k + 1) % n]);
        let mut segs = other_segments(rings, ri);
        let r = &rings[ri];
        for m in 0..n {
            let (s0, s1) = (r[m], r[(m + 1) % n]);
            if s0 != p && s1 != p && s0 != q && s1 != q && s0 != r[k] && s1 != r[k] {
                segs.push([s0, s1]);
            }
        }
        if !clear_of_centres(p, q, TIE_CLEARANCE) || touches_any(segs.iter().copied(), p, q) {
            costs[ri][k] = None;
            continue;
        }
        rings[ri].remove(k);
        costs[ri].remove(k);
        let n = rings[ri].len();
        let (kp, kn) = ((k + n - 1) % n, k % n);
        costs[ri][kp] = Some(cost_of(&rings[ri], kp));
        costs[ri][kn] = Some(cost_of(&rings[ri], kn));
    }
    (dropped, needed)
}

/// Number of pixel centres of the `width × height` image whose side of the rings (even–odd)
/// differs from the grid's ink.
pub(crate) fn mismatched_centres(grid: &InkGrid, rings: &[Vec<Point>]) -> usize {
    let (w, h) = (grid.wp - 2, grid.hp - 2);
    // Each segment's crossings with the rows of centres, filed by row: the work follows the
    // rings' length, and each row then reads its own crossings only.
    let mut rows: Vec<Vec<f64>> = vec![Vec::new(); h];
    for ring in rings {
        let n = ring.len();
        for k in 0..n {
            let (a, b) = (ring[k], ring[(k + 1) % n]);
            let (lo, hi) = (a[1].min(b[1]), a[1].max(b[1]));
            let first = ((lo - 0.5).floor().max(0.0) as usize).min(h);
            let last = ((hi - 0.5).ceil().max(0.0) as usize + 1).min(h);
            for (r, xs) in rows.iter_mut().enumerate().take(last).skip(first) {
                let y = r as f64 + 0.5;
                if (a[1] <= y) != (b[1] <= y) {
                    xs.push(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
                }
            }
        }
    }
    // The first column whose centre lies right of `x` (the tie rule of the crossing test:
    // a crossing exactly at a centre does not count for it).
    let column = |x: f64| -> usize {
        let mut c = ((x - 0.5).floor() + 1.0).clamp(0.0, w as f64) as usize;
        while c > 0 && (c - 1) as f64 + 0.5 > x {
            c -= 1;
        }
        while c < w && c as f64 + 0.5 <= x {
            c += 1;
        }
        c
    };
    let mut wrong = 0;
    for (r, xs) in rows.iter_mut().enumerate() {
        xs.sort_by(f64::total_cmp);
        let ink = grid.image_row(r + 1);
        // Between two crossings every centre is on one side: count the run's ink at once.
        let mut run = |from: usize, to: usize, inside: bool| {
            let ones: usize = ink[from..to].iter().map(|&b| usize::from(b)).sum();
            wrong += if inside { to - from - ones } else { ones };
        };
        let (mut inside, mut from) = (false, 0);
        for &x in xs.iter() {
            let to = column(x);
            run(from, to, inside);
            (inside, from) = (!inside, to);
        }
        run(from, w, inside);
    }
    wrong
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::trace_rings;
    use proptest::prelude::*;

    /// A disc or ring of ink: centre, radius, whether a ring.
    type Blob = (f64, f64, f64, bool);

    /// Grey discs and rings, or noise (saddles everywhere) when `noise` is given, `w × h`.
    fn picture(w: usize, h: usize, blobs: &[Blob], noise: Option<&[f64]>) -> Vec<f64> {
        if let Some(noise) = noise {
            return noise[..w * h].to_vec();
        }
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
                blobs.iter().fold(0.0, |ink: f64, &(cx, cy, r, ring)| {
                    let d = (x - cx).hypot(y - cy);
                    ink.max(if ring {
                        (1.0 - (d - r).abs()).max(0.0)
                    } else {
                        (r - d + 0.5).clamp(0.0, 1.0)
                    })
                })
            })
            .collect()
    }

    fn blobs() -> impl Strategy<Value = Vec<Blob>> {
        proptest::collection::vec((0.0..24.0, 0.0..24.0, 0.5..6.0, any::<bool>()), 1..5)
    }

    fn noise() -> impl Strategy<Value = Option<Vec<f64>>> {
        proptest::option::of(proptest::collection::vec(0.0..1.0, 24 * 24))
    }

    fn traced(px: &[f64], w: usize, h: usize) -> (InkGrid, Vec<Vec<Point>>) {
        let grid = InkGrid::new(px, w, h, 0.5).expect("finite");
        let rings = trace_rings(&grid, px, 0.5);
        (grid, rings)
    }

    /// `shortcut_ok` for ring `ri` of the traced `rings`, read from index `start`, with
    /// every traced vertex up to `a` kept.
    fn full_check(
        grid: &InkGrid,
        rings: &[Vec<Point>],
        ri: usize,
        start: usize,
        implied: bool,
    ) -> impl Fn(usize, usize) -> bool {
        let ring = &rings[ri];
        let n = ring.len();
        let rotated: Vec<Point> = (0..=n).map(|i| ring[(start + i) % n]).collect();
        let shared = Shared::of(rings, (grid.wp - 2, grid.hp - 2));
        let clear = Clearance {
            grid,
            margin: 0.05,
            tolerance: 0.0,
            own: ri as u32,
            implied,
            cells: None,
        };
        move |a, j| {
            let v = |i: usize| rotated[i];
            let kept: Vec<usize> = (0..=a).collect();
            let mut own = OwnSegments::new(&v, n);
            shortcut_ok(&clear, &v, n, &kept, a, j, || (&shared, &mut own))
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        /// The module docs' claim: on traced rings a shortcut that meets criterion 1 meets
        /// 2–3, for every pair of vertices of every ring.
        #[test]
        fn a_separating_shortcut_meets_every_criterion(
            w in 3usize..14, h in 3usize..14, blobs in blobs(), noise in noise(),
        ) {
            let px = picture(w, h, &blobs, noise.as_deref());
            let (grid, rings) = traced(&px, w, h);
            for (ri, ring) in rings.iter().enumerate() {
                let n = ring.len();
                let full = full_check(&grid, &rings, ri, 0, false);
                let v = |i: usize| ring[i % n];
                for a in 0..n {
                    for j in a + 2..=n {
                        if separates(&grid, v(a), v(j), 0.05) {
                            prop_assert!(full(a, j), "ring {ri}, shortcut {a} → {j} of {n}");
                        }
                    }
                }
            }
        }

        /// Criterion 1 read from the ring's own cells decides every shortcut of every
        /// traced ring as the walk along the shortcut's cells does, at any margin above
        /// rounding (at 0 a shortcut through a centre, up to rounding, leaves the walk's
        /// cells to rounding; the ring's cells then refuse it).
        #[test]
        fn the_chains_cells_decide_criterion_one_as_the_walk_does(
            w in 3usize..20, h in 3usize..20, blobs in blobs(), noise in noise(),
            margin in prop_oneof![Just(0.05), Just(1e-9), 1e-9..0.07],
        ) {
            let px = picture(w, h, &blobs, noise.as_deref());
            let (grid, rings) = traced(&px, w, h);
            for ring in &rings {
                let n = ring.len();
                for start in [0, n / 2] {
                    let v = |i: usize| ring[(start + i) % n];
                    let cells = ChainCorners::new(&grid, &v, n);
                    for a in 0..n {
                        for j in a + 1..=n {
                            prop_assert_eq!(
                                cells.separates(v(a), v(j), a, j, margin),
                                separates(&grid, v(a), v(j), margin),
                                "shortcut {} → {} of {}, margin {}", a, j, n, margin
                            );
                        }
                    }
                }
            }
        }

        /// The exact pass with the implied criteria skipped gives the rings it gives when
        /// every shortcut is checked in full.
        #[test]
        fn skipping_the_implied_criteria_changes_no_ring(
            w in 3usize..24, h in 3usize..24, blobs in blobs(), noise in noise(),
        ) {
            let px = picture(w, h, &blobs, noise.as_deref());
            let (grid, rings) = traced(&px, w, h);
            let (mut fast, mut checked) = (rings.clone(), rings);
            simplify_rings(&grid, &mut fast, 0.05, 0.0, true);
            simplify_rings(&grid, &mut checked, 0.05, 0.0, false);
            prop_assert_eq!(fast, checked);
        }
    }

    /// At margin 0 a shortcut through a pixel centre is refused, whatever the side of the
    /// centre's ink. On binary pictures the traced vertices lie at the middles of cell
    /// edges, and many shortcuts run exactly through a centre: 200 of them, at random.
    #[test]
    fn at_margin_zero_a_shortcut_through_a_centre_is_refused() {
        use proptest::test_runner::{RngAlgorithm, TestRng};
        let mut rng = TestRng::deterministic_rng(RngAlgorithm::ChaCha);
        let mut bit = || rng.next_u32() & 1 == 1;
        let (w, h) = (9, 7);
        let mut through = 0;
        for _ in 0..200 {
            let px: Vec<f64> = (0..w * h).map(|_| f64::from(u8::from(bit()))).collect();
            let (grid, rings) = traced(&px, w, h);
            for ring in &rings {
                let n = ring.len();
                let v = |i: usize| ring[i % n];
                let cells = ChainCorners::new(&grid, &v, n);
                for a in 0..n {
                    for j in a + 2..=n {
                        // The whole ring (a = 0, j = n) closes on itself: no line.
                        let Some(line) = GridLine::new(v(a), v(j), 0.0) else {
                            continue;
                        };
                        let on_line = (a..j).any(|k| {
                            cells.corners[4 * k..4 * k + 4]
                                .iter()
                                .any(|c| line.cross(c[0], c[1]) == 0.0)
                        });
                        if on_line {
                            through += 1;
                            assert!(!cells.separates(v(a), v(j), a, j, 0.0), "{a} → {j} of {n}");
                        }
                    }
                }
            }
        }
        assert!(through > 100, "only {through} shortcuts through a centre");
    }

    /// Along a straight side a shortcut separates ink from background forward; backwards
    /// (round the start) it runs the same cells with the ink on its right: criterion 1
    /// alone refuses it, which is why the exact pass needs no more.
    #[test]
    fn a_shortcut_backwards_along_a_side_does_not_separate() {
        let (w, h) = (16, 8);
        let px: Vec<f64> = (0..w * h)
            .map(|i| {
                let (r, c) = (i / w, i % w);
                let bar = (2..=5).contains(&r) && (2..=13).contains(&c);
                f64::from(u8::from(bar && !((3..=4).contains(&r) && c == 7)))
            })
            .collect();
        let (grid, rings) = traced(&px, w, h);
        assert_eq!(rings.len(), 2);
        let ring = rings.iter().find(|r| ring_area(r) > 0.0).unwrap();
        let n = ring.len();
        // Start in the middle of the top side, so that vertices 1 and n − 1 lie either side.
        let start = (0..n)
            .find(|&i| ring[i][1] == 2.0 && (ring[i][0] - 8.0).abs() < 0.6)
            .unwrap();
        let v = |i: usize| ring[(start + i) % n];
        assert_eq!(v(n - 1)[1], 2.0);
        assert!(!separates(&grid, v(1), v(n - 1), 0.05));
        assert!(separates(&grid, v(n - 1), v(1), 0.05));
        assert!(separates(&grid, v(1), v(4), 0.05));
    }
}
