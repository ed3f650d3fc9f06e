//! Label images: every region of a segmented picture in one conforming mesh.
//!
//! **Boundaries.** The grid is the pixel centres padded by one ring of an outside label. A
//! cell (the square between four centres) whose corners carry different labels holds a
//! piece of boundary: a crossing at the midpoint of every side whose two centres differ,
//! joined within the cell by one rule —
//! - a label on two diagonal corners whose other two corners differ from it passes through
//!   the cell (regions are 8-connected), cutting the other two corners off; when both
//!   diagonals qualify (a checkerboard of two labels), the smaller label passes;
//! - otherwise equal labels are contiguous round the cell: two sides crossed are joined by
//!   a segment, three or four meet at a junction at the cell's centre.
//!
//! The pieces form chains between junctions, and rings. Each chain separates two labels and
//! is simplified as the binary contours are (`simplify`'s exact pass: every crossed cell's
//! corners on their own label's side with the margin, no chain touched, none swallowed),
//! junctions kept, so neighbouring regions share one boundary. The outside's boundary runs
//! along the frame with its corners cut at 45° (its chains simplified along the frame's
//! sides only), a convex outline, so the constrained
//! Delaunay triangulation of every chain (refined to the angle limit and maximum area) has
//! no face outside it; faces between the same chains form one piece, labelled by the side
//! of a chain it lies on.
//!
//! **Tolerance.** With a boundary tolerance `t > 0` a chain's shortcut need only keep the
//! replaced vertices within `t` of it and run through no centre (instead of keeping every
//! crossed cell's corners on their label's side): each shared boundary moves at most `t`
//! (Hausdorff), no chain touches or swallows another, so every region keeps its topology,
//! and only centres within `t` of a boundary can change region ([`LabelMesh::check_within`]).
//!
//! **Budget.** Region boundaries are never simplified past the tolerance: a budget that
//! cannot hold them is
//! [`ContourError::LabelBudgetTooSmall`], never a silent loss; what is left of the budget
//! goes to refinement.

use crate::clearance::segment_distance;
use crate::error::{ContourError, validate_size};
use crate::options::MeshOptions;
use crate::simplify::{
    Buckets, OwnSegments, bounds, corners_ok, greedy_shortcuts, keeps_orientation, orient,
    segments_touch, winding, within_tolerance,
};
use crate::{Face, ImageMesh, Point};
use rustc_hash::FxHashMap;
use spade::{ConstrainedDelaunayTriangulation, Point2, PositionInTriangulation, Triangulation};

/// The label of the padding: never a pixel's (pixels carry `u32` labels).
const OUT: u64 = u64::MAX;

/// A mesh of a label image: every face carries the label of the region it lies in, and
/// neighbouring regions share their boundary edges. Pixel frame, as [`ImageMesh`].
///
/// ```
/// use contour_mesh::{MeshOptions, mesh_labels};
/// // Two labels side by side in a 4 × 2 image.
/// let labels = [7, 7, 3, 3, 7, 7, 3, 3];
/// let m = mesh_labels(&labels, 4, 2, &MeshOptions::DEFAULT)?;
/// m.check(&labels, 4, 2)?;
/// assert!(m.labels.contains(&7) && m.labels.contains(&3));
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LabelMesh {
    /// Vertex positions; every vertex is used by a face.
    pub vertices: Vec<Point>,
    /// Faces, positively oriented in the pixel frame.
    pub faces: Vec<Face>,
    /// The label of each face's region.
    pub labels: Vec<u32>,
    /// Whether refinement met the angle limit and maximum area everywhere before the budget
    /// ran out.
    pub refinement_complete: bool,
}

/// A region's components and holes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RegionTopology {
    /// The region's label.
    pub label: u32,
    /// Connected pieces.
    pub components: usize,
    /// Holes in them.
    pub holes: usize,
}

/// Labels of a padded grid point (grid frame: pixel `(r, c)` at `(c + 1, r + 1)`).
struct Labels<'a> {
    labels: &'a [u32],
    width: usize,
    height: usize,
}

impl Labels<'_> {
    fn at(&self, x: i64, y: i64) -> u64 {
        if x < 1 || y < 1 || x > self.width as i64 || y > self.height as i64 {
            OUT
        } else {
            self.labels[(y as usize - 1) * self.width + x as usize - 1] as u64
        }
    }

    /// The corners of cell `(x, y)` in positive order: top-left, top-right, bottom-right,
    /// bottom-left.
    fn corners(&self, x: i64, y: i64) -> [u64; 4] {
        [
            self.at(x, y),
            self.at(x + 1, y),
            self.at(x + 1, y + 1),
            self.at(x, y + 1),
        ]
    }
}

/// Which diagonal passes through a cell with corner labels `l` (module docs): corners 0–2,
/// corners 1–3, or neither.
fn passing(l: [u64; 4]) -> (bool, bool) {
    let d02 = l[0] == l[2] && l[1] != l[0] && l[3] != l[0];
    let d13 = l[1] == l[3] && l[0] != l[1] && l[2] != l[1];
    if d02 && d13 {
        (l[0] < l[1], l[1] < l[0])
    } else {
        (d02, d13)
    }
}

/// A cell's pieces of boundary as pairs of its sides (side `k` runs from corner `k` to
/// corner `k + 1`; [`CENTRE`] is the junction at its centre).
const CENTRE: u8 = 4;

fn cell_links(l: [u64; 4], out: &mut Vec<[u8; 2]>) {
    out.clear();
    let crossed: Vec<u8> = (0..4u8)
        .filter(|&k| l[k as usize] != l[(k as usize + 1) % 4])
        .collect();
    match (crossed.len(), passing(l)) {
        (0, _) => {}
        // Corners 1 and 3 cut off: each joins its two sides.
        (_, (true, _)) => out.extend([[0, 1], [2, 3]]),
        (_, (_, true)) => out.extend([[3, 0], [1, 2]]),
        (2, _) => out.push([crossed[0], crossed[1]]),
        _ => out.extend(crossed.iter().map(|&k| [k, CENTRE])),
    }
}

/// The topology [`mesh_labels`] gives each region (module docs' connectivity: 4-adjacent
/// pixels of a label connected, diagonal ones where their label passes through the cell;
/// a hole is a piece of the rest, connected the dual way, that does not reach the frame),
/// one entry per label, in increasing label order.
///
/// ```
/// use contour_mesh::{RegionTopology, label_topology};
/// // A ring of 1s round a 2, in the middle of 0s.
/// let l = [0, 0, 0, 0, 0,
///          0, 1, 1, 1, 0,
///          0, 1, 2, 1, 0,
///          0, 1, 1, 1, 0,
///          0, 0, 0, 0, 0];
/// let t = label_topology(&l, 5, 5)?;
/// assert_eq!(t[1], RegionTopology { label: 1, components: 1, holes: 1 });
/// assert_eq!(t[0].holes, 1); // the 0s hold the ring, which holds the 2
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn label_topology(
    labels: &[u32],
    width: usize,
    height: usize,
) -> Result<Vec<RegionTopology>, ContourError> {
    validate_size(labels.len(), width, height)?;
    let grid = Labels {
        labels,
        width,
        height,
    };
    let mut distinct: Vec<u32> = labels.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    let (wp, hp) = (width + 2, height + 2);
    let mut out = Vec::with_capacity(distinct.len());
    // Union–find over the padded grid: the region's points and the rest's, one buffer
    // reset for each label.
    let mut parent: Vec<u32> = vec![0; wp * hp];
    for &label in &distinct {
        let l = label as u64;
        parent
            .iter_mut()
            .enumerate()
            .for_each(|(i, p)| *p = i as u32);
        fn find(p: &mut [u32], mut i: u32) -> u32 {
            while p[i as usize] != i {
                p[i as usize] = p[p[i as usize] as usize];
                i = p[i as usize];
            }
            i
        }
        let join = |p: &mut Vec<u32>, a: usize, b: usize| {
            let (ra, rb) = (find(p, a as u32), find(p, b as u32));
            p[ra as usize] = rb;
        };
        let id = |x: usize, y: usize| y * wp + x;
        for y in 0..hp - 1 {
            for x in 0..wp - 1 {
                let c = grid.corners(x as i64, y as i64);
                let ids = [id(x, y), id(x + 1, y), id(x + 1, y + 1), id(x, y + 1)];
                let inside = c.map(|v| v == l);
                for k in 0..4 {
                    if inside[k] == inside[(k + 1) % 4] {
                        join(&mut parent, ids[k], ids[(k + 1) % 4]);
                    }
                }
                let (d02, d13) = passing(c);
                // The region's diagonal joins where it passes; the rest's where the
                // region's other diagonal does not pass across it.
                let (region_02, region_13) = (inside[0] && d02, inside[1] && d13);
                if region_02 {
                    join(&mut parent, ids[0], ids[2]);
                }
                if region_13 {
                    join(&mut parent, ids[1], ids[3]);
                }
                if !(inside[0] || inside[2] || region_13) {
                    join(&mut parent, ids[0], ids[2]);
                }
                if !(inside[1] || inside[3] || region_02) {
                    join(&mut parent, ids[1], ids[3]);
                }
            }
        }
        let frame = find(&mut parent, 0);
        let mut roots_in = Vec::new();
        let mut roots_out = Vec::new();
        for y in 0..hp {
            for x in 0..wp {
                let r = find(&mut parent, id(x, y) as u32);
                if grid.at(x as i64, y as i64) == l {
                    roots_in.push(r);
                } else if r != frame {
                    roots_out.push(r);
                }
            }
        }
        roots_in.sort_unstable();
        roots_in.dedup();
        roots_out.sort_unstable();
        roots_out.dedup();
        out.push(RegionTopology {
            label,
            components: roots_in.len(),
            holes: roots_out.len(),
        });
    }
    Ok(out)
}

/// A chain of boundary between two junctions (or a ring, `closed`), with the label on its
/// left and on its right.
struct Chain {
    points: Vec<Point>,
    /// Junction node ids at the two ends (open chains).
    ends: Option<[u32; 2]>,
    left: u64,
    right: u64,
}

/// The boundary graph's chains (module docs), junction positions by node id.
fn trace_chains(grid: &Labels<'_>) -> (Vec<Chain>, Vec<(u32, Point)>) {
    let (wp, hp) = (grid.width + 2, grid.height + 2);
    let n_h = hp * (wp - 1);
    let n_edges = (n_h + (hp - 1) * wp) as u32;
    let mut links: Vec<(u32, u32)> = Vec::new();
    let mut pieces = Vec::new();
    for y in 0..hp - 1 {
        for x in 0..wp - 1 {
            let l = grid.corners(x as i64, y as i64);
            cell_links(l, &mut pieces);
            let sides = [
                y * (wp - 1) + x,
                n_h + y * wp + x + 1,
                (y + 1) * (wp - 1) + x,
                n_h + y * wp + x,
            ];
            let node = |k: u8| {
                if k == CENTRE {
                    n_edges + (y * (wp - 1) + x) as u32
                } else {
                    sides[k as usize] as u32
                }
            };
            for p in &pieces {
                links.push((node(p[0]), node(p[1])));
                links.push((node(p[1]), node(p[0])));
            }
        }
    }
    links.sort_unstable();
    // The grid points at the ends of a side (grid frame).
    let side_ends = |e: u32| -> ([i64; 2], [i64; 2]) {
        let e = e as usize;
        if e < n_h {
            let (y, x) = ((e / (wp - 1)) as i64, (e % (wp - 1)) as i64);
            ([x, y], [x + 1, y])
        } else {
            let (y, x) = (((e - n_h) / wp) as i64, ((e - n_h) % wp) as i64);
            ([x, y], [x, y + 1])
        }
    };
    let position = |node: u32| -> Point {
        if node >= n_edges {
            let c = (node - n_edges) as usize;
            // The cell's centre, grid (x + ½, y + ½), is pixel (x, y).
            [(c % (wp - 1)) as f64, (c / (wp - 1)) as f64]
        } else {
            let (a, b) = side_ends(node);
            [
                (a[0] + b[0]) as f64 / 2.0 - 0.5,
                (a[1] + b[1]) as f64 / 2.0 - 0.5,
            ]
        }
    };
    let range = |node: u32| {
        let lo = links.partition_point(|&(a, _)| a < node);
        let hi = links.partition_point(|&(a, _)| a <= node);
        lo..hi
    };
    let link_index = |a: u32, b: u32| links.binary_search(&(a, b)).expect("links are symmetric");
    let mut used = vec![false; links.len()];
    let mut chains = Vec::new();
    let mut junctions = Vec::new();
    // Walks from `start` along link `first` until a junction, or back to `start`.
    let walk = |first: usize, used: &mut Vec<bool>| -> (Vec<u32>, bool) {
        let (start, mut cur) = links[first];
        let mut nodes = vec![start];
        used[first] = true;
        used[link_index(cur, start)] = true;
        let mut prev = start;
        loop {
            nodes.push(cur);
            if cur >= n_edges || cur == start {
                // A ring returns to its crossing; a chain may also end at its own junction.
                return (nodes, cur == start && start < n_edges);
            }
            let r = range(cur);
            let next = links[r]
                .iter()
                .map(|&(_, b)| b)
                .find(|&b| b != prev)
                .expect("a crossing has two neighbours");
            used[link_index(cur, next)] = true;
            used[link_index(next, cur)] = true;
            prev = cur;
            cur = next;
        }
    };
    let mut node_starts: Vec<usize> = (0..links.len())
        .filter(|&i| i == 0 || links[i].0 != links[i - 1].0)
        .collect();
    // Junctions first, so that every open chain starts at one.
    node_starts.sort_by_key(|&i| links[i].0 < n_edges);
    let mut chain_nodes = Vec::new();
    for &s in &node_starts {
        let node = links[s].0;
        if node >= n_edges {
            junctions.push((node, position(node)));
        }
        for i in range(node) {
            if !used[i] {
                chain_nodes.push(walk(i, &mut used));
            }
        }
    }
    for (mut nodes, closed) in chain_nodes {
        if closed {
            nodes.pop();
        }
        // The labels either side, from a crossing and the next point.
        let k = if closed { 0 } else { 1 };
        let (a, b) = side_ends(nodes[k]);
        let m = position(nodes[k]);
        let n = position(nodes[(k + 1) % nodes.len()]);
        let pa = [a[0] as f64 - 0.5, a[1] as f64 - 0.5];
        let (la, lb) = (grid.at(a[0], a[1]), grid.at(b[0], b[1]));
        let (left, right) = if orient(m, n, pa) > 0.0 {
            (la, lb)
        } else {
            (lb, la)
        };
        let ends = (!closed).then(|| [nodes[0], *nodes.last().expect("a chain has nodes")]);
        chains.push(Chain {
            points: nodes.iter().map(|&v| position(v)).collect(),
            ends,
            left,
            right,
        });
    }
    (chains, junctions)
}

/// The exact pass over every chain (module docs): each chain's kept vertices.
fn simplify_chains(grid: &Labels<'_>, chains: &mut [Chain], margin: f64, tolerance: f64) {
    let mut segs = Buckets::new(grid.width, grid.height);
    let mut probes = Buckets::new(grid.width, grid.height);
    let segments = |c: &Chain| -> Vec<[Point; 2]> {
        let n = c.points.len();
        let m = if c.ends.is_some() { n - 1 } else { n };
        (0..m)
            .map(|k| [c.points[k], c.points[(k + 1) % n]])
            .collect()
    };
    // A chain's probe: a vertex that is no junction (containment is decided there).
    let probe = |c: &Chain| c.points[usize::from(c.ends.is_some())];
    for (i, c) in chains.iter().enumerate() {
        for s in segments(c) {
            segs.insert(i as u32, s);
        }
        probes.insert(i as u32, [probe(c); 2]);
    }
    for ci in 0..chains.len() {
        let chain = &chains[ci];
        let n = chain.points.len();
        let closed = chain.ends.is_none();
        if (closed && n <= 3) || (!closed && n <= 2) {
            continue;
        }
        let (left, right) = (chain.left, chain.right);
        let side = |x: i64, y: i64| {
            let l = grid.at(x, y);
            (l == left)
                .then_some(true)
                .or((l == right).then_some(false))
        };
        // Rings start at their leftmost vertex, a convex corner any simplification keeps.
        let s = if closed {
            (0..n)
                .min_by(|&i, &j| {
                    let (p, q) = (chain.points[i], chain.points[j]);
                    p[0].total_cmp(&q[0]).then(p[1].total_cmp(&q[1]))
                })
                .unwrap_or(0)
        } else {
            0
        };
        let v = |i: usize| chain.points[(s + i) % n];
        let last = if closed { n } else { n - 1 };
        let own = ci as u32;
        // The outside's chains stay on the frame's outline, so that it stays convex: their
        // shortcuts run along one side of the frame.
        let (w, h) = (grid.width as f64, grid.height as f64);
        let frame = left == OUT || right == OUT;
        let along = |p: Point, q: Point| {
            (p[0] == q[0] && (p[0] == 0.0 || p[0] == w))
                || (p[1] == q[1] && (p[1] == 0.0 || p[1] == h))
        };
        let mut own_segments = OwnSegments::new(&v, last);
        let ok = |kept: &[usize], a: usize, j: usize| -> bool {
            let (pa, pb) = (v(a), v(j));
            // With a tolerance, as the binary contours: the replaced vertices within it of
            // the shortcut, which runs through no centre.
            let close = if tolerance > 0.0 {
                within_tolerance(pa, pb, (a + 1..j).map(v), tolerance)
            } else {
                corners_ok(side, pa, pb, margin, true)
            };
            if (frame && !along(pa, pb))
                || !close
                || segs.any(own, pa, pb, |t| segments_touch(pa, pb, t[0], t[1]))
            {
                return false;
            }
            if own_segments.rest_touches(&v, kept, j, pa, pb) {
                return false;
            }
            let loop_ = (a..=j).map(v);
            let (lo, hi) = bounds(loop_.clone());
            let own_rest = (j < last)
                .then(|| v(j + 1))
                .into_iter()
                .chain((kept.len() >= 2).then(|| v(kept[kept.len() - 2])));
            if own_rest.into_iter().any(|p| winding(loop_.clone(), p) != 0) {
                return false;
            }
            !probes.any(own, lo, hi, |t| winding(loop_.clone(), t[0]) != 0)
        };
        let kept = greedy_shortcuts(last, closed, ok);
        let new: Vec<Point> = kept.iter().map(|&i| v(i)).collect();
        // A ring that would turn over stays as traced.
        if closed && !keeps_orientation(&new, &chain.points) {
            continue;
        }
        for t in segments(&chains[ci]) {
            segs.remove(own, t);
        }
        probes.remove(own, [probe(&chains[ci]); 2]);
        chains[ci].points = new;
        for t in segments(&chains[ci]) {
            segs.insert(own, t);
        }
        probes.insert(own, [probe(&chains[ci]); 2]);
    }
}

/// Edge `i` of face `f` (from its corner `i`), smaller vertex first.
fn edge(f: &Face, i: usize) -> (u32, u32) {
    let (a, b) = (f[i], f[(i + 1) % 3]);
    (a.min(b), a.max(b))
}

/// Faces joined across edges that are no boundary: each inner face's piece (by face index
/// − 1), and how many pieces.
fn pieces_of(cdt: &ConstrainedDelaunayTriangulation<Point2<f64>>) -> (Vec<u32>, usize) {
    let mut piece = vec![u32::MAX; cdt.num_inner_faces()];
    let mut pieces = 0u32;
    for f in cdt.inner_faces() {
        let i = f.fix().index() - 1;
        if piece[i] != u32::MAX {
            continue;
        }
        piece[i] = pieces;
        let mut stack = vec![f];
        while let Some(g) = stack.pop() {
            for e in g.adjacent_edges() {
                if e.is_constraint_edge() {
                    continue;
                }
                if let Some(h) = e.rev().face().as_inner() {
                    let j = h.fix().index() - 1;
                    if piece[j] == u32::MAX {
                        piece[j] = pieces;
                        stack.push(h);
                    }
                }
            }
        }
        pieces += 1;
    }
    (piece, pieces as usize)
}

/// Meshes a label image (row-major `height × width`, any `u32` per pixel): one region per
/// label, boundaries shared (pixel-exact, or within `opts.tolerance` pixels of it),
/// triangles refined to `opts.angle_limit_deg` and `opts.max_area` within
/// `opts.max_vertices` (module docs). The threshold, boundary share and dropping options
/// do not apply.
///
/// ```
/// use contour_mesh::{MeshOptions, label_topology, mesh_labels};
/// // A 2 inside a ring of 1s, inside 0s.
/// let mut l = vec![0u32; 49];
/// for r in 1..6 { for c in 1..6 { l[r * 7 + c] = 1; } }
/// l[3 * 7 + 3] = 2;
/// let m = mesh_labels(&l, 7, 7, &MeshOptions::DEFAULT)?;
/// m.check(&l, 7, 7)?; // conforming, every face in its region, each region's topology
/// assert_eq!(m.topology(), label_topology(&l, 7, 7)?);
/// # Ok::<(), contour_mesh::ContourError>(())
/// ```
pub fn mesh_labels(
    labels: &[u32],
    width: usize,
    height: usize,
    opts: &MeshOptions,
) -> Result<LabelMesh, ContourError> {
    validate_size(labels.len(), width, height)?;
    opts.validate()?;
    let grid = Labels {
        labels,
        width,
        height,
    };
    let (mut chains, junctions) = trace_chains(&grid);
    simplify_chains(&grid, &mut chains, opts.margin.max(1e-9), opts.tolerance);
    // Vertices: the junctions, then each chain's own.
    let mut points: Vec<Point2<f64>> = junctions
        .iter()
        .map(|(_, p)| Point2::new(p[0], p[1]))
        .collect();
    let junction_index = |node: u32| -> usize {
        junctions
            .binary_search_by_key(&node, |&(n, _)| n)
            .expect("every chain end is a junction")
    };
    let mut edges = Vec::new();
    for c in &chains {
        let base = points.len();
        match c.ends {
            None => {
                let n = c.points.len();
                points.extend(c.points.iter().map(|p| Point2::new(p[0], p[1])));
                edges.extend((0..n).map(|i| [base + i, base + (i + 1) % n]));
            }
            Some([s, e]) => {
                let inner = &c.points[1..c.points.len() - 1];
                points.extend(inner.iter().map(|p| Point2::new(p[0], p[1])));
                let mut ids = vec![junction_index(s)];
                ids.extend(base..base + inner.len());
                ids.push(junction_index(e));
                edges.extend(ids.windows(2).map(|w| [w[0], w[1]]));
            }
        }
    }
    let boundary = points.len();
    if boundary > opts.max_vertices {
        let mut distinct = labels.to_vec();
        distinct.sort_unstable();
        distinct.dedup();
        return Err(ContourError::LabelBudgetTooSmall {
            regions: distinct.len(),
            needed: boundary,
            max_vertices: opts.max_vertices,
        });
    }
    let mut cdt = crate::mesh::constrained(points, edges, "region boundary")?;
    // Each piece's label, from the side of a boundary chain it lies on (so it holds
    // whatever the tolerance let the chains cut off), found before the refinement splits
    // the chains' segments; a point inside each piece carries it across.
    let key = |p: Point2<f64>| [p.x.to_bits(), p.y.to_bits()];
    let mut sides: FxHashMap<([u64; 2], [u64; 2]), (u64, u64)> = FxHashMap::default();
    for c in &chains {
        let n = c.points.len();
        let m = if c.ends.is_some() { n - 1 } else { n };
        for k in 0..m {
            let (p, q) = (c.points[k], c.points[(k + 1) % n]);
            let (p, q) = (Point2::new(p[0], p[1]), Point2::new(q[0], q[1]));
            sides.insert((key(p), key(q)), (c.left, c.right));
        }
    }
    let (piece, pieces) = pieces_of(&cdt);
    let mut seeds: Vec<Option<(Point2<f64>, u32)>> = vec![None; pieces];
    for f in cdt.inner_faces() {
        let k = piece[f.fix().index() - 1] as usize;
        if seeds[k].is_some() {
            continue;
        }
        // A face's directed edges have it on their left.
        let label = f.adjacent_edges().into_iter().find_map(|e| {
            if !e.is_constraint_edge() {
                return None;
            }
            let (a, b) = (key(e.from().position()), key(e.to().position()));
            sides
                .get(&(a, b))
                .map(|&(l, _)| l)
                .or_else(|| sides.get(&(b, a)).map(|&(_, r)| r))
        });
        if let Some(l) = label.filter(|&l| l != OUT) {
            seeds[k] = Some((f.center(), l as u32));
        }
    }
    let params = opts
        .refinement(boundary, width * height)
        .exclude_outer_faces(false);
    let result = cdt.refine(params);
    let (piece, pieces) = pieces_of(&cdt);
    let mut label_of = vec![None::<u32>; pieces];
    for seed in &seeds {
        let Some((p, l)) = *seed else {
            return Err(ContourError::Invariant(
                "a piece of the mesh borders no region boundary".into(),
            ));
        };
        let face = match cdt.locate(p) {
            PositionInTriangulation::OnFace(f) => Some(f),
            PositionInTriangulation::OnEdge(e) => {
                cdt.directed_edge(e).face().as_inner().map(|f| f.fix())
            }
            PositionInTriangulation::OnVertex(v) => cdt
                .vertex(v)
                .out_edges()
                .find_map(|e| e.face().as_inner())
                .map(|f| f.fix()),
            _ => None,
        };
        let Some(face) = face else {
            return Err(ContourError::Invariant(format!(
                "a piece's inner point {p:?} is in no face after refinement"
            )));
        };
        label_of[piece[face.index() - 1] as usize] = Some(l);
    }
    let mut index = vec![u32::MAX; cdt.num_vertices()];
    let mut mesh = LabelMesh {
        refinement_complete: result.refinement_complete,
        ..LabelMesh::default()
    };
    for face in cdt.inner_faces() {
        let Some(label) = label_of[piece[face.fix().index() - 1] as usize] else {
            return Err(ContourError::Invariant(
                "a piece of the mesh holds no pixel centre".into(),
            ));
        };
        let mut f = [0u32; 3];
        for (k, v) in face.vertices().iter().enumerate() {
            let i = v.fix().index();
            if index[i] == u32::MAX {
                index[i] = mesh.vertices.len() as u32;
                let p = v.position();
                mesh.vertices.push([p.x, p.y]);
            }
            f[k] = index[i];
        }
        let [a, b, c] = f.map(|i| mesh.vertices[i as usize]);
        if orient(a, b, c) < 0.0 {
            f.swap(1, 2);
        }
        mesh.faces.push(f);
        mesh.labels.push(label);
    }
    Ok(mesh)
}

impl LabelMesh {
    /// Each region's components and holes, as [`label_topology`] lists the image's.
    pub fn topology(&self) -> Vec<RegionTopology> {
        let mut distinct = self.labels.clone();
        distinct.sort_unstable();
        distinct.dedup();
        distinct
            .iter()
            .map(|&label| {
                let faces: Vec<Face> = self
                    .faces
                    .iter()
                    .zip(&self.labels)
                    .filter(|&(_, &l)| l == label)
                    .map(|(f, _)| *f)
                    .collect();
                let mut verts: Vec<u32> = faces.iter().flatten().copied().collect();
                verts.sort_unstable();
                verts.dedup();
                let mut edges: Vec<(u32, u32, usize)> = faces
                    .iter()
                    .enumerate()
                    .flat_map(|(k, f)| {
                        (0..3).map(move |i| {
                            let (a, b) = edge(f, i);
                            (a, b, k)
                        })
                    })
                    .collect();
                edges.sort_unstable();
                let mut parent: Vec<usize> = (0..faces.len()).collect();
                fn find(p: &mut [usize], mut i: usize) -> usize {
                    while p[i] != i {
                        p[i] = p[p[i]];
                        i = p[i];
                    }
                    i
                }
                let mut distinct_edges = 0;
                for w in edges.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
                    distinct_edges += 1;
                    for pair in w.windows(2) {
                        let (a, b) = (find(&mut parent, pair[0].2), find(&mut parent, pair[1].2));
                        parent[a] = b;
                    }
                }
                let components = (0..faces.len())
                    .filter(|&k| find(&mut parent, k) == k)
                    .count();
                let euler = verts.len() as i64 - distinct_edges + faces.len() as i64;
                RegionTopology {
                    label,
                    components,
                    holes: (components as i64 - euler).max(0) as usize,
                }
            })
            .collect()
    }

    /// Checks what [`mesh_labels`] promises of a mesh of `labels` (`width × height`): the
    /// invariants of [`ImageMesh::check`]; one label per face; conforming (an edge of one
    /// face only on the frame's outline); every pixel centre inside a face of its own label
    /// (exact predicates; centres on an edge count for the faces either side); each
    /// region's components and holes those of [`label_topology`]. The one checker of the
    /// tests and the fuzz target.
    pub fn check(&self, labels: &[u32], width: usize, height: usize) -> Result<(), ContourError> {
        self.check_within(labels, width, height, 0.0)
    }

    /// [`LabelMesh::check`] of a mesh made with a boundary `tolerance` in pixels: a pixel
    /// centre may lie in a face of another label when it is within the tolerance of a
    /// boundary between two regions (where a chain moved past it).
    ///
    /// ```
    /// use contour_mesh::{MeshOptions, mesh_labels};
    /// // A disc of 2s in 1s: with a 1-pixel tolerance its boundary needs fewer vertices.
    /// let l: Vec<u32> = (0..24 * 24)
    ///     .map(|i| { let (r, c) = ((i / 24) as f64 - 11.5, (i % 24) as f64 - 11.5); if r.hypot(c) < 8.0 { 2 } else { 1 } })
    ///     .collect();
    /// let exact = mesh_labels(&l, 24, 24, &MeshOptions::DEFAULT)?;
    /// let loose = mesh_labels(&l, 24, 24, &MeshOptions::DEFAULT.with_tolerance(1.0))?;
    /// loose.check_within(&l, 24, 24, 1.0)?;
    /// assert!(loose.vertices.len() < exact.vertices.len());
    /// # Ok::<(), contour_mesh::ContourError>(())
    /// ```
    pub fn check_within(
        &self,
        labels: &[u32],
        width: usize,
        height: usize,
        tolerance: f64,
    ) -> Result<(), ContourError> {
        let broken = |what: String| Err(ContourError::Invariant(what));
        validate_size(labels.len(), width, height)?;
        ImageMesh {
            vertices: self.vertices.clone(),
            faces: self.faces.clone(),
            ..ImageMesh::default()
        }
        .check(width, height)?;
        if self.labels.len() != self.faces.len() {
            return broken(format!(
                "{} labels for {} faces",
                self.labels.len(),
                self.faces.len()
            ));
        }
        let (w, h) = (width as f64, height as f64);
        let on_outline = |p: Point| {
            let near = |a: f64, b: f64| (a - b).abs() <= 1e-9;
            near(p[0], 0.0)
                || near(p[1], 0.0)
                || near(p[0], w)
                || near(p[1], h)
                || [
                    p[0] + p[1],
                    w - p[0] + p[1],
                    w - p[0] + h - p[1],
                    p[0] + h - p[1],
                ]
                .iter()
                .any(|&d| near(d, 0.5))
        };
        let mut edges: Vec<(u32, u32)> = self
            .faces
            .iter()
            .flat_map(|f| (0..3).map(move |i| edge(f, i)))
            .collect();
        edges.sort_unstable();
        // Edges between faces of two labels, for the tolerance.
        let mut owners: FxHashMap<(u32, u32), u32> = FxHashMap::default();
        let mut between = Vec::new();
        if tolerance > 0.0 {
            for (f, &l) in self.faces.iter().zip(&self.labels) {
                for i in 0..3 {
                    let e = edge(f, i);
                    match owners.insert(e, l) {
                        Some(m) if m != l => {
                            between.push([self.vertices[e.0 as usize], self.vertices[e.1 as usize]])
                        }
                        _ => {}
                    }
                }
            }
        }
        let near_boundary = |p: Point| {
            between
                .iter()
                .any(|s| segment_distance(s[0], s[1], p).0 <= tolerance)
        };
        for w in edges.chunk_by(|x, y| x == y) {
            if w.len() == 1 {
                let (a, b) = w[0];
                let (pa, pb) = (self.vertices[a as usize], self.vertices[b as usize]);
                let mid = [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0];
                if !(on_outline(pa) && on_outline(pb) && on_outline(mid)) {
                    return broken(format!(
                        "edge {a}–{b} from {pa:?} to {pb:?} has one face but is not on the frame"
                    ));
                }
            }
        }
        let mut covered = vec![0u32; width * height];
        for (k, f) in self.faces.iter().enumerate() {
            let t = f.map(|i| self.vertices[i as usize]);
            let (lo, hi) = bounds(t.iter().copied());
            let c0 = ((lo[0] - 0.5).ceil().max(0.0)) as usize;
            let r0 = ((lo[1] - 0.5).ceil().max(0.0)) as usize;
            let c1 = ((hi[0] - 0.5).floor().min(w - 1.0)) as i64;
            let r1 = ((hi[1] - 0.5).floor().min(h - 1.0)) as i64;
            for r in r0 as i64..=r1 {
                for c in c0 as i64..=c1 {
                    let p = [c as f64 + 0.5, r as f64 + 0.5];
                    let inside = (0..3).all(|i| orient(t[i], t[(i + 1) % 3], p) >= 0.0);
                    if !inside {
                        continue;
                    }
                    let pixel = labels[r as usize * width + c as usize];
                    if pixel != self.labels[k] && !near_boundary(p) {
                        return broken(format!(
                            "pixel ({r}, {c}) of label {pixel} lies in face {k} of label {}",
                            self.labels[k]
                        ));
                    }
                    covered[r as usize * width + c as usize] += 1;
                }
            }
        }
        if let Some(k) = covered.iter().position(|&n| n == 0) {
            return broken(format!(
                "pixel ({}, {})'s centre is in no face",
                k / width,
                k % width
            ));
        }
        let (got, want) = (self.topology(), label_topology(labels, width, height)?);
        if got != want {
            return broken(format!(
                "region topology {got:?} differs from the image's {want:?}"
            ));
        }
        Ok(())
    }
}
