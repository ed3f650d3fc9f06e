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
//! Gradient: `∂L/∂x = −w_q/|F| · ∂q/∂x / q² + w_c · ∂P/∂x`. Adam steps with a
//! cosine-decayed rate. A step is taken only if no face inverts, no more centres disagree
//! with the threshold than at the start and no centre is covered twice (contour-mesh's
//! `CentreCoverage`, which rechecks only the centres the boundary's edges swept); otherwise it is halved, up to six times, then skipped. Every few
//! steps, interior edges are flipped where that raises the worse shape of their two faces
//! (contour-mesh's `flip_for_quality`, which leaves the covered region unchanged).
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
use crate::optim::Adam;
use contour_mesh::{
    CentreCoverage, Clearance, Face, boundary_edges, flip_for_quality, flip_within_regions,
    interface_edges, shape_signed,
};
use mesh_metrics::knupp_shape_grad;

/// Settings of [`refine_mesh`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct RefinedConfig {
    /// Adam steps.
    pub steps: usize,
    /// Peak step length in pixels (Adam's rate), decayed by a cosine to a tenth.
    pub lr: f64,
    /// Clearance `m` between the boundary and the pixel centres, in pixels.
    pub margin: f64,
    /// Weight `w_c` of the clearance term.
    pub clearance_weight: f64,
    /// Weight `w_q` of the quality term.
    pub quality_weight: f64,
    /// Steps between edge-flip passes (and between updates of the centres near the
    /// boundary).
    pub flip_every: usize,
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
        steps: 150,
        lr: 0.05,
        margin: 0.15,
        clearance_weight: 0.3,
        quality_weight: 1.0,
        flip_every: 10,
        start_angle_deg: 30.0,
        start_boundary_share: 0.65,
    };

    /// With another number of steps.
    pub fn with_steps(mut self, steps: usize) -> Self {
        self.steps = steps;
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
    /// Steps taken (not skipped).
    pub steps_taken: usize,
    /// Edge flips in all.
    pub flips: usize,
    /// Quality term `mean (1/q − 1)` at the start and in the result.
    pub quality_start: f64,
    /// See `quality_start`.
    pub quality_end: f64,
}

/// Quality term `mean_f (1/q_f − 1)`; `w` times its gradient added into `grad` when given.
fn quality(x: &[[f64; 2]], faces: &[Face], weight: f64, grad: Option<&mut [[f64; 2]]>) -> f64 {
    let n = faces.len().max(1) as f64;
    let mut total = 0.0;
    let mut grad = grad;
    for f in faces {
        let (q, dq) = knupp_shape_grad(f.map(|i| x[i as usize]));
        let q = q.max(1e-9);
        total += 1.0 / q - 1.0;
        if let Some(g) = grad.as_deref_mut() {
            let s = -weight / (n * q * q);
            for k in 0..3 {
                g[f[k] as usize][0] += s * dq[k][0];
                g[f[k] as usize][1] += s * dq[k][1];
            }
        }
    }
    total / n
}

/// Pixel centres (pixel frame) within `reach` of a boundary edge's bounding box.
fn centres_near(
    x: &[[f64; 2]],
    edges: &[[u32; 2]],
    reach: f64,
    width: usize,
    height: usize,
) -> Vec<[f64; 2]> {
    let mut near = vec![false; width * height];
    for e in edges {
        let (a, b) = (x[e[0] as usize], x[e[1] as usize]);
        let range = |lo: f64, hi: f64, n: usize| {
            let l = (lo - reach - 0.5).ceil().max(0.0) as usize;
            let h = ((hi + reach - 0.5).floor().max(-1.0) + 1.0).min(n as f64) as usize;
            l..h.max(l)
        };
        for r in range(a[1].min(b[1]), a[1].max(b[1]), height) {
            for c in range(a[0].min(b[0]), a[0].max(b[0]), width) {
                near[r * width + c] = true;
            }
        }
    }
    (0..width * height)
        .filter(|&k| near[k])
        .map(|k| [(k % width) as f64 + 0.5, (k / width) as f64 + 0.5])
        .collect()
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
    let q0 = quality(&x, &faces, 1.0, None);
    let mut stats = RefinedStats {
        start_mismatch,
        quality_start: q0,
        quality_end: q0,
        ..RefinedStats::default()
    };
    if faces.is_empty() || cfg.steps == 0 {
        return Ok((x, faces, stats));
    }
    let n = x.len();
    let mut adam = Adam::new(2 * n);
    let mut best = (q0, x.clone(), faces.clone());
    let (mut g, mut dir) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
    let mut grad = vec![[0.0; 2]; n];
    let mut near = Clearance::new(&[], cfg.margin)?;
    // Flips inside regions only, when there are regions; they keep face indices, so the
    // labels stay with their faces.
    let flip = |x: &[[f64; 2]], faces: &mut [Face]| match labels {
        Some(l) => flip_within_regions(x, faces, l),
        None => flip_for_quality(x, faces),
    };
    for step in 0..cfg.steps {
        if step % cfg.flip_every.max(1) == 0 {
            if cfg.flip_every > 0 {
                stats.flips += flip(&x, &mut faces)?;
            }
            near = Clearance::new(
                &centres_near(&x, edges, cfg.margin + 1.5, width, height),
                cfg.margin,
            )?;
        }
        grad.fill([0.0; 2]);
        // The state this step starts from (the last step's result, flipped) competes for
        // the best, its quality a by-product of the gradient.
        let q = quality(&x, &faces, cfg.quality_weight, Some(&mut grad));
        if q < best.0 {
            best = (q, x.clone(), faces.clone());
        }
        near.penalty(&x, edges, cfg.clearance_weight, Some(&mut grad))?;
        for i in 0..n {
            g[2 * i] = grad[i][0];
            g[2 * i + 1] = grad[i][1];
        }
        adam.direction(&g, &mut dir);
        let progress = step as f64 / cfg.steps as f64;
        let mut lr = cfg.lr * (0.1 + 0.45 * (1.0 + (std::f64::consts::PI * progress).cos()));
        for _ in 0..6 {
            let proposal: Vec<[f64; 2]> = (0..n)
                .map(|i| {
                    let step = |k: usize, side: f64| {
                        if pinned[i][k] {
                            x[i][k]
                        } else {
                            (x[i][k] - lr * dir[2 * i + k]).clamp(0.0, side)
                        }
                    };
                    [step(0, width as f64), step(1, height as f64)]
                })
                .collect();
            let inverted = faces.iter().any(|f| {
                shape_signed(
                    proposal[f[0] as usize],
                    proposal[f[1] as usize],
                    proposal[f[2] as usize],
                ) <= 1e-3
            });
            if !inverted {
                let (wrong, folds) = cover
                    .iter_mut()
                    .map(|c| c.propose(&x, &proposal))
                    .fold((0, 0), |(w, f), (a, b)| (w + a, f + b));
                if wrong <= start_mismatch && folds <= start_folds {
                    cover.iter_mut().for_each(CentreCoverage::accept);
                    x = proposal;
                    stats.steps_taken += 1;
                    break;
                }
            }
            lr *= 0.5;
        }
    }
    let q = quality(&x, &faces, 1.0, None);
    if q < best.0 {
        best = (q, x.clone(), faces.clone());
    }
    // Flips after the last motion, kept if they help (they never change the coverage).
    let mut last = best.2.clone();
    flip(&best.1, &mut last)?;
    let q = quality(&best.1, &last, 1.0, None);
    if q < best.0 {
        best = (q, best.1, last);
    }
    stats.quality_end = best.0;
    Ok((best.1, best.2, stats))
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

        /// The value is `mean(1/q − 1)` by mesh-metrics' own shape, and the gradient (`w`
        /// times the value's) matches central differences (f64, h = 1e-6; tolerance
        /// 1e-6 · (1 + |g|): the truncation error h²·|∂³L| of well-shaped faces and the
        /// rounding ε/h).
        #[test]
        fn quality_term_and_its_gradient(
            rs in proptest::collection::vec(1.0f64..4.0, 3..9),
            cx in 4.8f64..5.2, cy in 4.8f64..5.2, w in 0.1f64..3.0,
        ) {
            let (x, faces) = fan(&rs, [cx, cy]);
            let want = faces.iter()
                .map(|f| 1.0 / mesh_metrics::knupp_shape(f.map(|i| x[i as usize])) - 1.0)
                .sum::<f64>() / faces.len() as f64;
            let mut g = vec![[0.0; 2]; x.len()];
            let got = quality(&x, &faces, w, Some(&mut g));
            prop_assert!((got - want).abs() <= 1e-12 * (1.0 + want.abs()), "{got} vs {want}");
            prop_assert_eq!(quality(&x, &faces, w, None), got);
            let h = 1e-6;
            for i in 0..x.len() {
                for c in 0..2 {
                    let (mut xp, mut xm) = (x.clone(), x.clone());
                    xp[i][c] += h;
                    xm[i][c] -= h;
                    // The gradient is the weighted term's.
                    let fd = w * (quality(&xp, &faces, w, None) - quality(&xm, &faces, w, None)) / (2.0 * h);
                    prop_assert!((g[i][c] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                        "vertex {i}.{c}: {} vs {fd}", g[i][c]);
                }
            }
            // The gradient adds into what is there.
            let mut twice = g.clone();
            quality(&x, &faces, w, Some(&mut twice));
            for (a, b) in twice.iter().zip(&g) {
                prop_assert!((a[0] - 2.0 * b[0]).abs() <= 1e-12 * (1.0 + b[0].abs()));
                prop_assert!((a[1] - 2.0 * b[1]).abs() <= 1e-12 * (1.0 + b[1].abs()));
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
        ) {
            let x: Vec<[f64; 2]> = pts.iter().map(|&(a, b)| [a, b]).collect();
            let edges: Vec<[u32; 2]> = (1..x.len() as u32).map(|k| [k - 1, k]).collect();
            let got = centres_near(&x, &edges, reach, w, h);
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
        assert_eq!(st.quality_start, quality(&v, &f, 1.0, None));
        assert_eq!(st.quality_end, quality(&v1, &f1, 1.0, None));
        assert!(
            st.quality_end < 0.8 * st.quality_start,
            "quality term {} → {}",
            st.quality_start,
            st.quality_end
        );
        assert!(
            st.steps_taken > cfg.steps / 2,
            "{} steps taken",
            st.steps_taken
        );
        assert!(st.flips > 0);
        assert_eq!((v1.len(), f1.len()), (v.len(), f.len()));
        // Without flip passes none is counted, and the motion alone still helps.
        let (_, _, still) = refine_mesh(
            &v,
            &f,
            &mask,
            28,
            28,
            &RefinedConfig {
                flip_every: 0,
                ..cfg
            },
        )
        .unwrap();
        assert_eq!(still.flips, 0);
        assert!(still.quality_end < st.quality_start);
        // No steps: the start, untouched.
        let (v0, f0, none) = refine_mesh(&v, &f, &mask, 28, 28, &cfg.with_steps(0)).unwrap();
        assert_eq!((v0, f0), (v.clone(), f.clone()));
        assert_eq!((none.steps_taken, none.flips), (0, 0));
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
        let cfg = RefinedConfig::DEFAULT.with_steps(60);
        let (v, f, st) =
            refine_regions(&m.vertices, &m.faces, &m.labels, &labels, w, h, &cfg).unwrap();
        assert!(
            st.steps_taken > 0 && st.quality_end < st.quality_start,
            "{st:?}"
        );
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
    fn with_steps_changes_the_steps_only() {
        let c = RefinedConfig::DEFAULT.with_steps(7);
        assert_eq!(c.steps, 7);
        assert_eq!(RefinedConfig { steps: 150, ..c }, RefinedConfig::DEFAULT);
    }
}
