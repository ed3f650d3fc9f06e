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

use crate::Point;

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
    /// Row-major, `hp × wp`.
    pub ink: Vec<bool>,
}

impl InkGrid {
    pub(crate) fn new(pixels: &[f64], width: usize, height: usize, threshold: f64) -> Self {
        let (wp, hp) = (width + 2, height + 2);
        let mut ink = vec![false; wp * hp];
        for r in 0..height {
            for c in 0..width {
                ink[(r + 1) * wp + c + 1] = pixels[r * width + c] >= threshold;
            }
        }
        InkGrid { wp, hp, ink }
    }

    /// Ink at integer grid point `(x, y)` (false outside the padded grid).
    #[inline]
    pub(crate) fn at(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.wp
            && (y as usize) < self.hp
            && self.ink[y as usize * self.wp + x as usize]
    }

    /// Number of ink centres.
    pub(crate) fn ink_count(&self) -> usize {
        self.ink.iter().filter(|&&b| b).count()
    }
}

/// The threshold's iso-line of a row-major `height × width` image as closed rings in the
/// pixel frame (x right, y down, pixel `(r, c)` centred at `(c + 0.5, r + 0.5)`), ink on the
/// left of each ring. Values `>= threshold` are ink. The image must have been validated.
pub(crate) fn trace_rings(
    pixels: &[f64],
    width: usize,
    height: usize,
    threshold: f64,
) -> Vec<Vec<Point>> {
    let (wp, hp) = (width + 2, height + 2);
    let value = |x: usize, y: usize| -> f64 {
        if x == 0 || y == 0 || x == wp - 1 || y == hp - 1 {
            f64::NEG_INFINITY
        } else {
            pixels[(y - 1) * width + x - 1]
        }
    };
    // Which padded centres are ink, once: every cell reads four of them.
    let mut inked = vec![false; wp * hp];
    for r in 0..height {
        for c in 0..width {
            inked[(r + 1) * wp + c + 1] = pixels[r * width + c] >= threshold;
        }
    }
    // Edge ids: horizontal edge (x, y)–(x+1, y) is y·(wp−1) + x; vertical edge
    // (x, y)–(x, y+1) is n_h + y·wp + x.
    let n_h = hp * (wp - 1);
    let n_edges = n_h + (hp - 1) * wp;
    const NONE: u32 = u32::MAX;
    let mut succ = vec![NONE; n_edges];
    let mut starts = Vec::new();
    for y in 0..hp - 1 {
        for x in 0..wp - 1 {
            let i = y * wp + x;
            let inks = [inked[i], inked[i + 1], inked[i + wp + 1], inked[i + wp]];
            if inks == [inks[0]; 4] {
                continue;
            }
            let edges = [
                y * (wp - 1) + x,
                n_h + y * wp + x + 1,
                (y + 1) * (wp - 1) + x,
                n_h + y * wp + x,
            ];
            for k in 0..4 {
                // Edge k runs from corner k to corner k+1 in the positive walk.
                if inks[k] && !inks[(k + 1) % 4] {
                    let entry = (1..4)
                        .map(|d| (k + d) % 4)
                        .find(|&m| !inks[m] && inks[(m + 1) % 4])
                        .expect("a cell with an exit has an entry");
                    succ[edges[k]] = edges[entry] as u32;
                    starts.push(edges[k]);
                }
            }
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
    let mut seen = vec![false; n_edges];
    let mut rings = Vec::new();
    for &s in &starts {
        if seen[s] {
            continue;
        }
        let mut ring = Vec::new();
        let mut e = s;
        while !seen[e] {
            seen[e] = true;
            ring.push(position(e));
            e = succ[e] as usize;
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
