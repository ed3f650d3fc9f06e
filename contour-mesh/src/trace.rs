//! Marching squares: the iso-line `value = threshold` of an image as closed rings.
//!
//! The grid is the image's pixel centres padded by one ring of background, so every
//! contour closes, also for ink touching the border. A cell is the square between four
//! centres; on each cell edge whose two centres are on opposite sides of the threshold the
//! contour crosses at the linearly interpolated point, kept at least [`CLEARANCE`] of the
//! edge away from either centre so that no centre ever lies on the contour.
//!
//! **Ink is 8-connected, background 4-connected** (the pairing under which the digital
//! Jordan theorem holds, and the one `mesh-metrics` uses for image topology): in a saddle
//! cell (two diagonal ink centres) the contour cuts off the two background corners, so the
//! ink passes through the cell and the two curves never touch. Walking a cell's corners in
//! positive order (top-left, top-right, bottom-right, bottom-left), each crossing where the
//! walk leaves ink is joined to the next crossing where it enters ink: that one rule gives
//! every case, saddles included, and orients every ring with the ink on its left, so outer
//! boundaries have positive and hole boundaries negative signed area.

use crate::{Pixel, Point};

/// Fraction of a cell edge kept between a crossing and the edge's centres.
pub(crate) const CLEARANCE: f64 = 0.1;

/// Which padded centres are ink. Padded centre `(R, C)` is image pixel `(R − 1, C − 1)`;
/// in the grid frame (`g = pixel frame + 0.5`) it sits at the integer point `(C, R)`.
#[derive(Debug, Clone)]
pub(crate) struct InkGrid {
    /// Padded width (image width + 2).
    pub wp: usize,
    /// Padded height (image height + 2).
    pub hp: usize,
    /// Row-major, `hp × wp`: 1 for ink, 0 for background (bytes, so that the tracer reads
    /// eight centres at once).
    pub ink: Vec<u8>,
}

impl InkGrid {
    /// The grid of a row-major `height × width` image at `threshold`, or `None` when a
    /// pixel is not finite (one pass checks both).
    pub(crate) fn new<T: Pixel>(
        pixels: &[T],
        width: usize,
        height: usize,
        threshold: f64,
    ) -> Option<Self> {
        let (wp, hp) = (width + 2, height + 2);
        let mut ink = vec![0u8; wp * hp];
        let mut finite = true;
        for (row, px) in ink[wp..]
            .chunks_exact_mut(wp)
            .zip(pixels.chunks_exact(width))
        {
            finite &= T::ink_row(px, threshold, &mut row[1..=width]);
        }
        finite.then_some(InkGrid { wp, hp, ink })
    }

    /// Ink at integer grid point `(x, y)` (false outside the padded grid).
    #[inline]
    pub(crate) fn at(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.wp
            && (y as usize) < self.hp
            && self.ink[y as usize * self.wp + x as usize] != 0
    }

    /// Number of ink centres.
    pub(crate) fn ink_count(&self) -> usize {
        self.ink.iter().filter(|&&b| b != 0).count()
    }

    /// The image pixels of padded row `y` (`1 ≤ y ≤ hp − 2`), one byte each.
    pub(crate) fn image_row(&self, y: usize) -> &[u8] {
        &self.ink[y * self.wp + 1..(y + 1) * self.wp - 1]
    }
}

/// The threshold's iso-line of the image `grid` was made from (`pixels`, row-major, at
/// `threshold`) as closed rings in the pixel frame (x right, y down, pixel `(r, c)` centred
/// at `(c + 0.5, r + 0.5)`), ink on the left of each ring. The image must have been
/// validated.
pub(crate) fn trace_rings<T: Pixel>(
    grid: &InkGrid,
    pixels: &[T],
    threshold: f64,
) -> Vec<Vec<Point>> {
    let (wp, hp) = (grid.wp, grid.hp);
    let width = wp - 2;
    let ink = &grid.ink;
    let value = |x: usize, y: usize| -> f64 {
        if x == 0 || y == 0 || x == wp - 1 || y == hp - 1 {
            f64::NEG_INFINITY
        } else {
            pixels[(y - 1) * width + x - 1].into()
        }
    };
    // Edge ids: horizontal edge (x, y)–(x+1, y) is y·(wp−1) + x; vertical edge
    // (x, y)–(x, y+1) is n_h + y·wp + x. A crossed edge is an exit (the positive walk
    // round a cell leaves ink there) of exactly one of its two cells, and its successor is
    // that cell's next entry; the walk finds it from the four corners, so nothing follows
    // the image's area but one bit per edge (walked or not).
    let n_h = hp * (wp - 1);
    let at = |x: usize, y: usize| ink[y * wp + x] != 0;
    // Cell (x, y)'s edges in the positive walk: top, right, bottom, left.
    let cell_edges = |x: usize, y: usize| {
        [
            y * (wp - 1) + x,
            n_h + y * wp + x + 1,
            (y + 1) * (wp - 1) + x,
            n_h + y * wp + x,
        ]
    };
    let successor = |e: usize| -> usize {
        // The cell (x, y) of which `e` is exit k.
        let (x, y, k) = if e < n_h {
            let (y, x) = (e / (wp - 1), e % (wp - 1));
            if at(x, y) { (x, y, 0) } else { (x, y - 1, 2) }
        } else {
            let (y, x) = ((e - n_h) / wp, (e - n_h) % wp);
            if at(x, y) { (x - 1, y, 1) } else { (x, y, 3) }
        };
        let inks = [at(x, y), at(x + 1, y), at(x + 1, y + 1), at(x, y + 1)];
        let edges = cell_edges(x, y);
        let entry = (1..4)
            .map(|d| (k + d) % 4)
            .find(|&m| !inks[m] && inks[(m + 1) % 4])
            .expect("a cell with an exit has an entry");
        edges[entry]
    };
    let mut starts = Vec::new();
    let word = |s: &[u8]| u64::from_le_bytes(s.try_into().expect("eight bytes"));
    for y in 0..hp - 1 {
        let (top, bottom) = (&ink[y * wp..(y + 1) * wp], &ink[(y + 1) * wp..(y + 2) * wp]);
        let mut cell = |x: usize| {
            let inks = [top[x], top[x + 1], bottom[x + 1], bottom[x]].map(|b| b != 0);
            let edges = cell_edges(x, y);
            for k in 0..4 {
                // Edge k runs from corner k to corner k+1 in the positive walk.
                if inks[k] && !inks[(k + 1) % 4] {
                    starts.push(edges[k] as u32);
                }
            }
        };
        // Eight cells at once: byte j of `d` is non-zero where the corners of cell 8k + j
        // disagree (the row against itself shifted by one centre and against the row
        // below), and only those cells are visited, in order.
        let blocks = (wp - 1) / 8;
        for (k, (((t0, t1), b0), b1)) in top
            .chunks_exact(8)
            .zip(top[1..].chunks_exact(8))
            .zip(bottom.chunks_exact(8))
            .zip(bottom[1..].chunks_exact(8))
            .take(blocks)
            .enumerate()
        {
            let t = word(t0);
            let mut d = (t ^ word(t1)) | (t ^ word(b0)) | (t ^ word(b1));
            while d != 0 {
                let j = d.trailing_zeros() as usize / 8;
                cell(8 * k + j);
                d &= !(0xff << (8 * j));
            }
        }
        for x in 8 * blocks..wp - 1 {
            cell(x);
        }
    }
    let position = |e: usize| -> Point {
        let (a, b) = if e < n_h {
            let (y, x) = (e / (wp - 1), e % (wp - 1));
            ((x, y), (x + 1, y))
        } else {
            let (y, x) = ((e - n_h) / wp, (e - n_h) % wp);
            ((x, y), (x, y + 1))
        };
        let (va, vb) = (value(a.0, a.1), value(b.0, b.1));
        // An edge to the padding crosses at its midpoint, which is the frame itself.
        let t = if va.is_infinite() || vb.is_infinite() {
            0.5
        } else {
            ((threshold - va) / (vb - va)).clamp(CLEARANCE, 1.0 - CLEARANCE)
        };
        // Grid frame to pixel frame: subtract the padding's half-pixel offset.
        [
            a.0 as f64 + t * (b.0 as f64 - a.0 as f64) - 0.5,
            a.1 as f64 + t * (b.1 as f64 - a.1 as f64) - 0.5,
        ]
    };
    let mut walked = vec![0u64; (n_h + hp * wp).div_ceil(64)];
    let mut take = |e: usize| {
        let (w, b) = (e / 64, 1u64 << (e % 64));
        let first = walked[w] & b == 0;
        walked[w] |= b;
        first
    };
    let mut rings = Vec::new();
    for &s in &starts {
        // The successors form cycles: walking one from any of its edges (and marking the
        // edges walked) gives its ring.
        let s = s as usize;
        if !take(s) {
            continue;
        }
        let mut ring = vec![position(s)];
        let mut next = successor(s);
        while next != s {
            take(next);
            ring.push(position(next));
            next = successor(next);
        }
        rings.push(ring);
    }
    rings
}

/// Signed area of a closed ring (shoelace), positive for the positive (ink-left outer) order.
pub(crate) fn ring_area(ring: &[Point]) -> f64 {
    let n = ring.len();
    (0..n)
        .map(|i| {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        * 0.5
}
