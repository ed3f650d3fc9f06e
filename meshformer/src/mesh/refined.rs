//! The `refined` mesher: the classical mesh, then vertex motion and edge flips driven by a
//! differentiable loss until the triangles are well shaped, without giving up a pixel.
//!
//! Loss over the vertex positions `x` (pixel frame), faces fixed between flips:
//!
//! ```text
//! L(x) = w_q · mean_f (1/q_f(x) − 1)  +  w_c · Σ_{c, e : d < m} ((m − d(c, e))/m)²
//! ```
//!
//! - `q_f` is Knupp's shape of face `f` (mesh-metrics' `knupp_shape_grad`, its gradient
//!   next to it); `1/q − 1`, the condition number less one, grows without bound as a face
//!   flattens, so it is also a barrier against inversion.
//! - The second term is contour-mesh's `clearance_penalty` over the boundary edges `e` and
//!   the pixel centres `c` near the boundary: it holds the boundary at least `m` pixels
//!   from every centre, so boundary vertices may slide along the silhouette but not across
//!   a centre.
//!
//! Gradient: `∂L/∂x = −w_q/|F| · ∂q/∂x / q² + w_c · ∂P/∂x`.
//!
//! **Vertex sweeps** (Gauss–Seidel descent). Each sweep flips interior edges where that
//! raises the worse shape of their two faces (contour-mesh's `flip_for_quality`, which
//! leaves the covered region unchanged), then visits the vertices in order. A vertex moves
//! along its own gradient — `L` restricted to its star's faces and its own boundary edges,
//! the only terms it changes — by a step length of its own: `step` pixels at first, ×1.5
//! (at most 2 px) after a taken move, halved after a refused one, up to four tries. A move
//! is taken if it lowers that local loss, inverts no face of its star (shape ≤ 1e-3) and,
//! for a vertex on a tracked boundary, passes the step test: no more centres disagree with
//! the threshold than at the start and no centre is covered twice (contour-mesh's
//! `CentreCoverage`, which rechecks only the centres the moved edges swept). An interior
//! vertex needs no coverage test: with no face inverted, the count of faces over a centre
//! is the boundary's winding number, which it does not change. A move costs its star, not
//! the mesh, so a sweep costs what one global step would, and converges in a few sweeps
//! where the global descent took 150 steps.
//!
//! **Why not the soft silhouette.** Rendering the faces with the soft rasterizer and
//! comparing with the image was the first loss tried: the soft union of two faces is
//! `1 − (1 − ½)² = ¾` on their shared edge, so the coverage term pulls every *interior*
//! edge apart and made the triangles worse (190 of 200 test digits kept their start). The
//! clearance term acts on the boundary only.
//!
//! **Guarantee.** Every state taken satisfies the step test above, so the result covers
//! the same centres as the start (tolerance: none), has no folds, and — faces never added
//! or removed, flips keeping the edge graph manifold — the start's components and holes.
//! The result is the state with the smallest quality term seen.

use crate::error::Error;
use contour_mesh::{
    CentreCoverage, Clearance, Face, boundary_edges, flip_for_quality, flip_within_regions,
    interface_edges, shape_signed,
};
use mesh_metrics::knupp_shape_grad;

/// Settings of [`refine_mesh`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct RefinedConfig {
    /// Sweeps over the vertices (module docs).
    pub sweeps: usize,
    /// Each vertex's first step length, in pixels.
    pub step: f64,
    /// Clearance `m` between the boundary and the pixel centres, in pixels.
    pub margin: f64,
    /// Weight `w_c` of the clearance term.
    pub clearance_weight: f64,
    /// Weight `w_q` of the quality term.
    pub quality_weight: f64,
    /// Whether each sweep starts with an edge-flip pass.
    pub flips: bool,
    /// Angle limit of the classical mesh the optimisation starts from (degrees): higher
    /// than the classical method's 20°, since the optimisation repairs what it leaves.
    pub start_angle_deg: f64,
    /// Share of the vertex budget the start's contours may keep (contour-mesh's
    /// `boundary_share`): below the classical method's 0.8, so that where the budget binds
    /// (large images) the optimisation has interior vertices to work with. MNIST digits
    /// never need that many, so there it changes nothing.
    pub start_boundary_share: f64,
}

impl RefinedConfig {
    /// The tuned defaults (docs/performance.md has the sweep).
    pub const DEFAULT: RefinedConfig = RefinedConfig {
        sweeps: 6,
        step: 0.25,
        margin: 0.05,
        clearance_weight: 0.3,
        quality_weight: 1.0,
        flips: true,
        start_angle_deg: 30.0,
        start_boundary_share: 0.65,
    };

    /// With another number of sweeps.
    pub fn with_sweeps(mut self, sweeps: usize) -> Self {
        self.sweeps = sweeps;
        self
    }
}

impl Default for RefinedConfig {
    fn default() -> Self {
        RefinedConfig::DEFAULT
    }
}

/// What [`refine_mesh`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefinedStats {
    /// Centres on the wrong side at the start (and, by the guarantee, at most that many in
    /// the result).
    pub start_mismatch: usize,
    /// Vertex moves taken.
    pub moves: usize,
    /// Edge flips in all.
    pub flips: usize,
    /// Quality term `mean (1/q − 1)` at the start and in the result.
    pub quality_start: f64,
    /// See `quality_start`.
    pub quality_end: f64,
}

/// Quality term `mean_f (1/q_f − 1)`.
fn quality(x: &[[f64; 2]], faces: &[Face]) -> f64 {
    let total: f64 = faces
        .iter()
        .map(|f| 1.0 / mesh_metrics::knupp_shape(f.map(|i| x[i as usize])).max(1e-9) - 1.0)
        .sum();
    total / faces.len().max(1) as f64
}

/// Pixel centres (pixel frame) within `reach` of a boundary edge's bounding box, in
/// row-major order. `seen` is scratch of one bit per pixel (rows of `width.div_ceil(64)`
/// words), all clear, and left so: the boxes' pixels are set as bits, then read back row by
/// row, a word at a time, over the rows and columns the boxes span, so the cost follows
/// the edges' boxes (and no sort of the centres is needed), not the image.
fn centres_near(
    x: &[[f64; 2]],
    edges: &[[u32; 2]],
    reach: f64,
    [width, height]: [usize; 2],
    seen: &mut [u64],
) -> Vec<[f64; 2]> {
    let words = width.div_ceil(64);
    // The span of the boxes, in rows and in words of a row.
    let (mut rows, mut cols) = ((usize::MAX, 0), (usize::MAX, 0));
    for e in edges {
        let (a, b) = (x[e[0] as usize], x[e[1] as usize]);
        let range = |lo: f64, hi: f64, n: usize| {
            let l = (lo - reach - 0.5).ceil().max(0.0) as usize;
            let h = ((hi + reach - 0.5).floor().max(-1.0) + 1.0).min(n as f64) as usize;
            l..h.max(l)
        };
        let (rr, cc) = (
            range(a[1].min(b[1]), a[1].max(b[1]), height),
            range(a[0].min(b[0]), a[0].max(b[0]), width),
        );
        if rr.is_empty() || cc.is_empty() {
            continue;
        }
        let (w0, w1) = (cc.start / 64, (cc.end - 1) / 64);
        rows = (rows.0.min(rr.start), rows.1.max(rr.end - 1));
        cols = (cols.0.min(w0), cols.1.max(w1));
        for r in rr {
            for w in w0..=w1 {
                // The bits of columns `cc` within word `w`.
                let lo = cc.start.max(64 * w) - 64 * w;
                let hi = cc.end.min(64 * w + 64) - 64 * w;
                seen[r * words + w] |= (u64::MAX >> (64 - (hi - lo))) << lo;
            }
        }
    }
    let mut near = Vec::new();
    if rows.0 > rows.1 {
        return near;
    }
    for r in rows.0..=rows.1 {
        for w in cols.0..=cols.1 {
            let mut bits = std::mem::take(&mut seen[r * words + w]);
            while bits != 0 {
                let c = 64 * w + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                near.push([c as f64 + 0.5, r as f64 + 0.5]);
            }
        }
    }
    near
}

/// Improves the triangles of a mesh of `mask` (row-major `height × width`, the thresholded
/// image) by the optimisation of the module docs. `vertices` are in the pixel frame and
/// `faces` positively oriented, as contour-mesh returns them. Returns the new vertices and
/// faces (same counts, some flipped) and what happened.
pub fn refine_mesh(
    vertices: &[[f64; 2]],
    faces: &[Face],
    mask: &[bool],
    width: usize,
    height: usize,
    cfg: &RefinedConfig,
) -> Result<(Vec<[f64; 2]>, Vec<Face>, RefinedStats), Error> {
    if mask.len() != width * height {
        return Err(Error::Length {
            what: "mask values",
            got: mask.len(),
            expected: width * height,
            of: "pixels of the image",
        });
    }
    let tracked = Tracked {
        cover: vec![CentreCoverage::new(vertices, faces, mask, width, height)?],
        labels: None,
    };
    let edges = boundary_edges(vertices.len(), faces)?;
    refine_covered(vertices, faces, tracked, &edges, [width, height], cfg)
}

/// Most centres the step test of [`refine_regions`] tracks, regions times pixels (a count per
/// region and centre).
pub const REGION_CENTRES_MAX: usize = 1 << 26;

/// [`refine_mesh`] for a mesh of regions (contour-mesh's `mesh_labels`): `face_labels` holds
/// each face's label and `labels` each pixel's (row-major `height × width`). Every region's
/// coverage is kept (a step is taken only if, summed over the regions, no more centres lie
/// outside their own region than at the start, and none is covered twice), boundaries
/// between regions are held off the centres as the outline is, vertices on the frame slide
/// along it, and edges flip only inside a region. Faces keep their labels.
pub fn refine_regions(
    vertices: &[[f64; 2]],
    faces: &[Face],
    face_labels: &[u32],
    labels: &[u32],
    width: usize,
    height: usize,
    cfg: &RefinedConfig,
) -> Result<(Vec<[f64; 2]>, Vec<Face>, RefinedStats), Error> {
    for (what, got, expected, of) in [
        (
            "pixel labels",
            labels.len(),
            width * height,
            "pixels of the image",
        ),
        ("face labels", face_labels.len(), faces.len(), "faces"),
    ] {
        if got != expected {
            return Err(Error::Length {
                what,
                got,
                expected,
                of,
            });
        }
    }
    let mut distinct = face_labels.to_vec();
    distinct.sort_unstable();
    distinct.dedup();
    if distinct.len().saturating_mul(width * height) > REGION_CENTRES_MAX {
        return Err(Error::TooManyRegions {
            regions: distinct.len(),
            limit: REGION_CENTRES_MAX,
            width,
            height,
        });
    }
    let mut cover = Vec::with_capacity(distinct.len());
    for &l in &distinct {
        let own: Vec<Face> = faces
            .iter()
            .zip(face_labels)
            .filter(|&(_, &m)| m == l)
            .map(|(f, _)| *f)
            .collect();
        let mask: Vec<bool> = labels.iter().map(|&m| m == l).collect();
        cover.push(CentreCoverage::new(vertices, &own, &mask, width, height)?);
    }
    let mut edges = boundary_edges(vertices.len(), faces)?;
    edges.extend(interface_edges(vertices.len(), faces, face_labels)?);
    let tracked = Tracked {
        cover,
        labels: Some(face_labels),
    };
    refine_covered(vertices, faces, tracked, &edges, [width, height], cfg)
}

/// What the step test and the flips keep: one coverage per region (or one of the mask),
/// and each face's label when there are regions.
struct Tracked<'a> {
    cover: Vec<CentreCoverage>,
    labels: Option<&'a [u32]>,
}

/// The optimisation of the module docs over a `[width, height]` image, its step test and
/// flips as `tracked` says, its clearance over `edges`.
fn refine_covered(
    vertices: &[[f64; 2]],
    faces: &[Face],
    tracked: Tracked<'_>,
    edges: &[[u32; 2]],
    [width, height]: [usize; 2],
    cfg: &RefinedConfig,
) -> Result<(Vec<[f64; 2]>, Vec<Face>, RefinedStats), Error> {
    let Tracked { mut cover, labels } = tracked;
    // A mesh of regions covers the frame: its vertices on a side of the frame slide along
    // that side only, and those of the cut corners stay, so the outline stays the frame's.
    let pinned: Vec<[bool; 2]> = vertices
        .iter()
        .map(|p| {
            let on = |v: f64, side: usize| labels.is_some() && (v == 0.0 || v == side as f64);
            let near_end = |v: f64, side: usize| v <= 0.5 || v >= side as f64 - 0.5;
            let (x_on, y_on) = (on(p[0], width), on(p[1], height));
            let corner = (x_on && near_end(p[1], height)) || (y_on && near_end(p[0], width));
            [x_on || corner, y_on || corner]
        })
        .collect();
    let mut x = vertices.to_vec();
    let mut faces = faces.to_vec();
    let start_mismatch: usize = cover.iter().map(CentreCoverage::wrong).sum();
    let start_folds: usize = cover.iter().map(CentreCoverage::folds).sum();
    let q0 = quality(&x, &faces);
    let mut stats = RefinedStats {
        start_mismatch,
        quality_start: q0,
        quality_end: q0,
        ..RefinedStats::default()
    };
    if faces.is_empty() || cfg.sweeps == 0 {
        return Ok((x, faces, stats));
    }
    let mut best = (q0, x.clone(), faces.clone());
    // Flips inside regions only, when there are regions; they keep face indices, so the
    // labels stay with their faces.
    let flip = |x: &[[f64; 2]], faces: &mut [Face]| match labels {
        Some(l) => flip_within_regions(x, faces, l),
        None => flip_for_quality(x, faces),
    };
    let mut descent = VertexDescent::new(x.len(), edges, cfg.step);
    let mut seen = vec![0u64; height * width.div_ceil(64)];
    let mut near = Clearance::new(&[], cfg.margin)?;
    for _ in 0..cfg.sweeps {
        if cfg.flips {
            stats.flips += flip(&x, &mut faces)?;
        }
        // The centres the clearance can reach within a sweep's moves (2 px at most each).
        near.reindex(centres_near(
            &x,
            edges,
            cfg.margin + 1.5,
            [width, height],
            &mut seen,
        ));
        descent.set_faces(&faces);
        stats.moves += descent.sweep(
            &mut x,
            &faces,
            &mut cover,
            &near,
            &pinned,
            [width, height],
            (start_mismatch, start_folds),
            cfg,
        )?;
        let q = quality(&x, &faces);
        if q < best.0 {
            best = (q, x.clone(), faces.clone());
        }
    }
    // Flips after the last motion, kept if they help (they never change the coverage).
    let mut last = best.2.clone();
    flip(&best.1, &mut last)?;
    let q = quality(&best.1, &last);
    if q < best.0 {
        best = (q, best.1, last);
    }
    stats.quality_end = best.0;
    Ok((best.1, best.2, stats))
}

/// Vertex-by-vertex descent on the loss of the module docs (Gauss–Seidel): each vertex
/// in turn moves along its own gradient, over only its star's faces and its own boundary
/// edges, by a step length of its own that grows after a taken move and halves after a
/// refused one. A move is taken when it lowers the vertex's share of the loss, inverts no
/// face of its star and, for a vertex on a tracked boundary, passes the step test.
struct VertexDescent {
    /// Faces of each vertex's star (CSR over `star_at`).
    star: Vec<u32>,
    star_at: Vec<usize>,
    /// Boundary edges of each vertex (CSR over `edges_at`), as `[u32; 2]`.
    own_edges: Vec<[u32; 2]>,
    edges_at: Vec<usize>,
    /// Each vertex's step length in pixels.
    step: Vec<f64>,
    trial: Vec<[f64; 2]>,
    grad: Vec<[f64; 2]>,
}

impl VertexDescent {
    fn new(n: usize, edges: &[[u32; 2]], step: f64) -> Self {
        let (edges_at, own_edges) = by_vertex(n, || edges.iter().flat_map(|e| e.map(|v| (v, *e))));
        VertexDescent {
            star: Vec::new(),
            star_at: Vec::new(),
            own_edges,
            edges_at,
            step: vec![step; n],
            trial: Vec::new(),
            grad: vec![[0.0; 2]; n],
        }
    }

    fn set_faces(&mut self, faces: &[Face]) {
        let stars = || {
            faces
                .iter()
                .enumerate()
                .flat_map(|(k, f)| f.map(|v| (v, k as u32)))
        };
        (self.star_at, self.star) = by_vertex(self.step.len(), stars);
    }

    /// One pass over the vertices; returns the moves taken.
    #[allow(clippy::too_many_arguments)]
    fn sweep(
        &mut self,
        x: &mut [[f64; 2]],
        faces: &[Face],
        cover: &mut [CentreCoverage],
        near: &Clearance,
        pinned: &[[bool; 2]],
        [width, height]: [usize; 2],
        (max_wrong, max_folds): (usize, usize),
        cfg: &RefinedConfig,
    ) -> Result<usize, Error> {
        let scale = cfg.quality_weight / faces.len().max(1) as f64;
        let mut taken = 0;
        self.trial.clear();
        self.trial.extend_from_slice(x);
        for i in 0..x.len() {
            if pinned[i] == [true, true] || self.star_at[i] == self.star_at[i + 1] {
                continue;
            }
            let star = &self.star[self.star_at[i]..self.star_at[i + 1]];
            let own = &self.own_edges[self.edges_at[i]..self.edges_at[i + 1]];
            let Some((l0, mut g)) = vertex_loss(
                i,
                x,
                faces,
                star,
                own,
                near,
                cfg,
                scale,
                Some(&mut self.grad),
            )?
            else {
                continue;
            };
            for k in 0..2 {
                if pinned[i][k] {
                    g[k] = 0.0;
                }
            }
            let norm = g[0].hypot(g[1]);
            if !norm.is_finite() || norm <= 0.0 {
                continue;
            }
            let on_boundary = !own.is_empty();
            let mut s = self.step[i];
            let mut moved = false;
            for _ in 0..4 {
                let p = [
                    (x[i][0] - s * g[0] / norm).clamp(0.0, width as f64),
                    (x[i][1] - s * g[1] / norm).clamp(0.0, height as f64),
                ];
                self.trial[i] = p;
                let better =
                    match vertex_loss(i, &self.trial, faces, star, own, near, cfg, scale, None)? {
                        Some((l, _)) => l < l0,
                        None => false,
                    };
                let fits = better
                    && (!on_boundary || {
                        let (wrong, folds) = cover
                            .iter_mut()
                            .map(|c| c.propose_moved(x, &self.trial, &[i as u32]))
                            .fold((0, 0), |(w, f), (a, b)| (w + a, f + b));
                        wrong <= max_wrong && folds <= max_folds
                    });
                if fits {
                    if on_boundary {
                        cover.iter_mut().for_each(CentreCoverage::accept);
                    }
                    x[i] = p;
                    moved = true;
                    break;
                }
                if on_boundary {
                    cover.iter_mut().for_each(CentreCoverage::reject);
                }
                self.trial[i] = x[i];
                s *= 0.5;
            }
            if moved {
                taken += 1;
                self.step[i] = (s * 1.5).min(2.0);
            } else {
                self.step[i] = s;
            }
        }
        Ok(taken)
    }
}

/// `(vertex, value)` pairs grouped by vertex (compressed rows): vertex `v`'s values are
/// `values[at[v]..at[v + 1]]`, in the order `items` gives them. `items` is read twice.
fn by_vertex<T: Copy + Default, I: Iterator<Item = (u32, T)>>(
    n: usize,
    items: impl Fn() -> I,
) -> (Vec<usize>, Vec<T>) {
    let mut at = vec![0usize; n + 1];
    for (v, _) in items() {
        at[v as usize + 1] += 1;
    }
    for k in 0..n {
        at[k + 1] += at[k];
    }
    let mut fill = at.clone();
    let mut values = vec![T::default(); at[n]];
    for (v, t) in items() {
        values[fill[v as usize]] = t;
        fill[v as usize] += 1;
    }
    (at, values)
}

/// Vertex `i`'s share of the loss at `x` (its star's faces, `scale / q` each, and the
/// clearance of its own boundary edges), with its gradient when `grad` is given (scratch
/// of one entry per vertex); `None` when a face of its star is inverted.
#[allow(clippy::too_many_arguments)]
fn vertex_loss(
    i: usize,
    x: &[[f64; 2]],
    faces: &[Face],
    star: &[u32],
    own: &[[u32; 2]],
    near: &Clearance,
    cfg: &RefinedConfig,
    scale: f64,
    grad: Option<&mut [[f64; 2]]>,
) -> Result<Option<(f64, [f64; 2])>, Error> {
    let mut total = 0.0;
    let mut g = [0.0; 2];
    for &k in star {
        let f = faces[k as usize];
        let t = f.map(|v| x[v as usize]);
        if shape_signed(t[0], t[1], t[2]) <= 1e-3 {
            return Ok(None);
        }
        let (q, dq) = knupp_shape_grad(t);
        let q = q.max(1e-9);
        total += scale / q;
        if grad.is_some() {
            let corner = f.iter().position(|&v| v as usize == i).unwrap_or(0);
            let s = -scale / (q * q);
            g[0] += s * dq[corner][0];
            g[1] += s * dq[corner][1];
        }
    }
    if !own.is_empty() {
        match grad {
            Some(gr) => {
                for e in own {
                    gr[e[0] as usize] = [0.0; 2];
                    gr[e[1] as usize] = [0.0; 2];
                }
                total += near.penalty(x, own, cfg.clearance_weight, Some(&mut *gr))?;
                g[0] += gr[i][0];
                g[1] += gr[i][1];
            }
            None => total += near.penalty(x, own, cfg.clearance_weight, None)?,
        }
    }
    Ok(Some((total, g)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A fan of triangles around vertex 0, positively oriented, from a random polygon.
    ///
    /// The polygon's vertices lie at radius ≥ 1 from (5, 5), at most 120° apart, so every
    /// edge is at least 0.5 from (5, 5); a centre within 0.2 of it on each axis keeps every
    /// face's height above 0.2, and the check's conditioning bounded.
    fn fan(rs: &[f64], centre: [f64; 2]) -> (Vec<[f64; 2]>, Vec<Face>) {
        let n = rs.len();
        let mut x = vec![centre];
        for (k, r) in rs.iter().enumerate() {
            let t = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            x.push([5.0 + r * t.cos(), 5.0 + r * t.sin()]);
        }
        let faces = (0..n as u32)
            .map(|k| [0, 1 + k, 1 + (k + 1) % n as u32])
            .collect();
        (x, faces)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// The quality term is `mean(1/q − 1)` by mesh-metrics' own shape.
        #[test]
        fn quality_term_is_the_mean_condition_number_less_one(
            rs in proptest::collection::vec(1.0f64..4.0, 3..9),
            cx in 4.8f64..5.2, cy in 4.8f64..5.2,
        ) {
            let (x, faces) = fan(&rs, [cx, cy]);
            let want = faces.iter()
                .map(|f| 1.0 / mesh_metrics::knupp_shape(f.map(|i| x[i as usize])) - 1.0)
                .sum::<f64>() / faces.len() as f64;
            let got = quality(&x, &faces);
            prop_assert!((got - want).abs() <= 1e-12 * (1.0 + want.abs()), "{got} vs {want}");
        }

        /// A vertex's share of the loss is `scale · Σ_star 1/q` plus the clearance of its
        /// own boundary edges, and its gradient matches central differences (f64, h = 1e-6;
        /// tolerance 1e-6 · (1 + |g|)), for the centre of a fan (star only) and for a rim
        /// vertex (its two rim edges held off pixel centres at margin 0.6).
        #[test]
        fn vertex_loss_and_its_gradient(
            rs in proptest::collection::vec(1.0f64..4.0, 3..9),
            cx in 4.8f64..5.2, cy in 4.8f64..5.2, scale in 0.1f64..3.0,
            shift in 0.0f64..1.0,
        ) {
            let (mut x, faces) = fan(&rs, [cx, cy]);
            for p in &mut x {
                p[0] += shift;
            }
            let n = x.len();
            let centres: Vec<[f64; 2]> = (0..144).map(|k| [(k % 12) as f64 + 0.5, (k / 12) as f64 + 0.5]).collect();
            let cfg = RefinedConfig::DEFAULT;
            let near = Clearance::new(&centres, 0.6).unwrap();
            for i in [0, 1 + rs.len() / 2] {
                let star: Vec<u32> = (0..faces.len() as u32)
                    .filter(|&k| faces[k as usize].contains(&(i as u32)))
                    .collect();
                let own: Vec<[u32; 2]> = if i == 0 {
                    Vec::new()
                } else {
                    let prev = if i == 1 { n - 1 } else { i - 1 };
                    let next = if i == n - 1 { 1 } else { i + 1 };
                    vec![[prev as u32, i as u32], [i as u32, next as u32]]
                };
                let loss = |x: &[[f64; 2]]| {
                    vertex_loss(i, x, &faces, &star, &own, &near, &cfg, scale, None).unwrap().unwrap().0
                };
                let mut scratch = vec![[0.0; 2]; n];
                let (value, g) = vertex_loss(i, &x, &faces, &star, &own, &near, &cfg, scale, Some(&mut scratch))
                    .unwrap()
                    .unwrap();
                let direct = star.iter()
                    .map(|&k| scale / mesh_metrics::knupp_shape(faces[k as usize].map(|v| x[v as usize])))
                    .sum::<f64>()
                    + contour_mesh::clearance_penalty(&x, &own, &centres, 0.6, cfg.clearance_weight, None).unwrap();
                prop_assert!((value - direct).abs() <= 1e-12 * (1.0 + direct.abs()), "{value} vs {direct}");
                prop_assert_eq!(loss(&x), value);
                let h = 1e-6;
                for c in 0..2 {
                    let (mut xp, mut xm) = (x.clone(), x.clone());
                    xp[i][c] += h;
                    xm[i][c] -= h;
                    let fd = (loss(&xp) - loss(&xm)) / (2.0 * h);
                    prop_assert!((g[c] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                        "vertex {i}.{c}: {} vs {fd}", g[c]);
                }
            }
        }
    }

    proptest! {
        /// The centres near the boundary are those inside some edge's bounding box grown by
        /// `reach` (borders included), by brute force; edges may leave the image.
        #[test]
        fn centres_near_are_those_within_reach_of_an_edge_box(
            pts in proptest::collection::vec((-3.0f64..15.0, -3.0f64..12.0), 2..6),
            reach in 0.0f64..2.5, w in 1usize..12, h in 1usize..10,
            // Boxes across several words of a row, and rows wider than the boxes.
            (stretch, extra) in (1.0f64..12.0, 0usize..140),
        ) {
            let x: Vec<[f64; 2]> = pts.iter().map(|&(a, b)| [a * stretch, b]).collect();
            let w = (w as f64 * stretch) as usize + extra;
            let edges: Vec<[u32; 2]> = (1..x.len() as u32).map(|k| [k - 1, k]).collect();
            let mut seen = vec![0u64; h * w.div_ceil(64)];
            let got = centres_near(&x, &edges, reach, [w, h], &mut seen);
            prop_assert!(seen.iter().all(|&s| s == 0), "the scratch is left clear");
            let inside = |c: [f64; 2]| edges.iter().any(|e| {
                let (a, b) = (x[e[0] as usize], x[e[1] as usize]);
                (0..2).all(|k| c[k] >= a[k].min(b[k]) - reach && c[k] <= a[k].max(b[k]) + reach)
            });
            let want: Vec<[f64; 2]> = (0..w * h)
                .map(|k| [(k % w) as f64 + 0.5, (k / w) as f64 + 0.5])
                .filter(|&c| inside(c))
                .collect();
            prop_assert_eq!(got, want);
        }
    }

    /// A ring (a disc with a hole) of `w × w`: its classical mesh and its mask.
    fn ring_mesh(w: usize) -> (Vec<[f64; 2]>, Vec<Face>, Vec<bool>) {
        let c = w as f64 / 2.0;
        let px: Vec<f64> = (0..w * w)
            .map(|k| {
                let (x, y) = ((k % w) as f64 + 0.5 - c, (k / w) as f64 + 0.5 - c * 0.9);
                let r = (x * x + 1.3 * y * y).sqrt();
                f64::from(r < 0.42 * w as f64 && r > 0.15 * w as f64)
            })
            .collect();
        let opts = contour_mesh::MeshOptions::DEFAULT
            .with_max_vertices(81)
            .with_angle_limit(RefinedConfig::DEFAULT.start_angle_deg);
        let m = contour_mesh::mesh_image(&px, w, w, &opts).unwrap();
        (m.vertices, m.faces, px.iter().map(|&v| v > 0.5).collect())
    }

    #[test]
    fn refining_improves_the_shapes_by_motion_and_flips() {
        let (v, f, mask) = ring_mesh(28);
        let cfg = RefinedConfig::DEFAULT;
        let (v1, f1, st) = refine_mesh(&v, &f, &mask, 28, 28, &cfg).unwrap();
        assert_eq!(st.quality_start, quality(&v, &f));
        assert_eq!(st.quality_end, quality(&v1, &f1));
        assert!(
            st.quality_end < 0.8 * st.quality_start,
            "quality term {} → {}",
            st.quality_start,
            st.quality_end
        );
        // Most vertices move in most sweeps.
        assert!(
            st.moves > cfg.sweeps * v.len() / 2,
            "{} moves of {} vertices",
            st.moves,
            v.len()
        );
        assert!(st.flips > 0);
        assert_eq!((v1.len(), f1.len()), (v.len(), f.len()));
        // A corner centre marked as ink, which no face covers, is one more at the start.
        let mut off = mask.clone();
        assert!(!off[0]);
        off[0] = true;
        let (_, _, odd) = refine_mesh(&v, &f, &off, 28, 28, &cfg.with_sweeps(1)).unwrap();
        assert_eq!(odd.start_mismatch, st.start_mismatch + 1);
        // Without flip passes none is counted, and the motion alone still helps.
        let (_, _, still) = refine_mesh(
            &v,
            &f,
            &mask,
            28,
            28,
            &RefinedConfig {
                flips: false,
                ..cfg
            },
        )
        .unwrap();
        assert_eq!(still.flips, 0);
        assert!(still.quality_end < st.quality_start);
        // No sweeps: the start, untouched.
        let (v0, f0, none) = refine_mesh(&v, &f, &mask, 28, 28, &cfg.with_sweeps(0)).unwrap();
        assert_eq!((v0, f0), (v.clone(), f.clone()));
        assert_eq!((none.moves, none.flips), (0, 0));
        assert_eq!(none.quality_end, none.quality_start);
    }

    #[test]
    fn refining_regions_keeps_every_centre_in_its_region_and_improves_them() {
        // Three labels: a disc in a band across paper, the band touching the frame.
        let (w, h) = (24, 18);
        let labels: Vec<u32> = (0..w * h)
            .map(|k| {
                let (x, y) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                if (x - 9.0).hypot(y - 9.0) < 5.0 {
                    2
                } else if (6.0..12.0).contains(&y) {
                    1
                } else {
                    0
                }
            })
            .collect();
        let opts = contour_mesh::MeshOptions::DEFAULT
            .with_max_vertices(contour_mesh::MeshOptions::NO_BUDGET)
            .with_angle_limit(0.0);
        let m = contour_mesh::mesh_labels(&labels, w, h, &opts).unwrap();
        let cfg = RefinedConfig::DEFAULT.with_sweeps(4);
        let (v, f, st) =
            refine_regions(&m.vertices, &m.faces, &m.labels, &labels, w, h, &cfg).unwrap();
        assert!(st.moves > 0 && st.quality_end < st.quality_start, "{st:?}");
        let refined = contour_mesh::LabelMesh {
            vertices: v,
            faces: f,
            labels: m.labels.clone(),
            ..m.clone()
        };
        // Conforming, every centre in a face of its own label, each region's topology.
        refined.check(&labels, w, h).unwrap();
        // A face label that does not match its pixels is refused by the same check.
        let mut wrong = refined.clone();
        wrong.labels[0] ^= 1;
        assert!(wrong.check(&labels, w, h).is_err());
        assert!(matches!(
            refine_regions(&m.vertices, &m.faces, &m.labels[1..], &labels, w, h, &cfg),
            Err(Error::Length {
                what: "face labels",
                ..
            })
        ));
        // Regions × pixels past the limit are refused before anything is allocated.
        let many: Vec<u32> = (0..1025).collect();
        let e = refine_regions(
            &[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]],
            &vec![[0, 1, 2]; many.len()],
            &many,
            &vec![0; 256 * 256],
            256,
            256,
            &cfg,
        )
        .unwrap_err();
        assert!(
            matches!(e, Error::TooManyRegions { regions: 1025, .. }),
            "{e}"
        );
    }

    #[test]
    fn with_sweeps_changes_the_sweeps_only() {
        let c = RefinedConfig::DEFAULT.with_sweeps(7);
        assert_eq!(c.sweeps, 7);
        assert_eq!(
            RefinedConfig {
                sweeps: RefinedConfig::DEFAULT.sweeps,
                ..c
            },
            RefinedConfig::DEFAULT
        );
    }
}
