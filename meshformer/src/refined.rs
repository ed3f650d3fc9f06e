//! The `refined` mesher: the classical mesh, then vertex motion and edge flips through the
//! differentiable pipeline until the triangles are well shaped, without giving up a pixel.
//!
//! Loss over the vertex positions `x` (pixel frame), faces fixed between flips:
//!
//! ```text
//! L(x) = w_c · Σ_p (I_p(x) − T_p)²  +  w_q · mean_f (1/q_f(x) − 1)
//! ```
//!
//! - `I` is the soft silhouette of the faces (soft-raster, gates ≈ 1, σ in pixels) at the
//!   image's own resolution and `T` the thresholded image: the term holds the boundary
//!   away from every pixel centre, on its side.
//! - `q_f` is Knupp's shape of face `f` (mesh-metrics' `knupp_shape_grad`); `1/q − 1`, the
//!   condition number less one, is a barrier that grows without bound as a face flattens.
//!
//! Gradients: `∂L/∂x = w_c · 2(I − T) · ∂I/∂x` from the rasterizer's backward (NDC scaled to
//! pixels by `2/W`, `2/H`) plus `−w_q/|F| · ∂q/∂x / q²`. Adam steps with a cosine-decayed
//! rate; a step that would invert a face is halved until it does not. Every few steps,
//! interior edges are flipped where that raises the worse shape of their two faces
//! (contour-mesh's `flip_for_quality`, which leaves the covered region unchanged).
//!
//! **Guarantee.** Every `check_every` steps the mesh is hard-rasterized at the image's pixel
//! centres. A state counts only if no more centres disagree with the threshold than in the
//! start and no centre is covered twice (no fold); the result is the counted state with the
//! smallest quality term, the start included. Faces are never added or removed and flips
//! keep the edge graph manifold, so components and holes are the start's.

use crate::error::Error;
use crate::optim::Adam;
use contour_mesh::{Face, flip_for_quality, shape_signed};
use mesh_metrics::knupp_shape_grad;
use soft_raster::{SoftOptions, SoftRaster, hard_coverage};

/// Settings of [`refine_mesh`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct RefinedConfig {
    /// Adam steps.
    pub steps: usize,
    /// Peak step length in pixels (Adam's rate), decayed by a cosine to a tenth.
    pub lr: f64,
    /// Soft-raster temperature in pixels.
    pub sigma_px: f64,
    /// Weight `w_c` of the coverage term.
    pub coverage_weight: f64,
    /// Weight `w_q` of the quality term.
    pub quality_weight: f64,
    /// Steps between edge-flip passes.
    pub flip_every: usize,
    /// Steps between hard checks (and candidate results).
    pub check_every: usize,
}

impl RefinedConfig {
    /// The tuned defaults (see the performance page for how they were measured).
    pub const DEFAULT: RefinedConfig = RefinedConfig {
        steps: 150,
        lr: 0.05,
        sigma_px: 0.25,
        coverage_weight: 1.0,
        quality_weight: 1.0,
        flip_every: 10,
        check_every: 10,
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
    /// Centres on the wrong side at the start.
    pub start_mismatch: usize,
    /// Centres on the wrong side in the result.
    pub mismatch: usize,
    /// Step whose state was kept (0: the start).
    pub kept_step: usize,
    /// Edge flips in all.
    pub flips: usize,
}

fn to_ndc(x: &[[f64; 2]], width: usize, height: usize) -> Vec<[f64; 2]> {
    x.iter()
        .map(|p| {
            [
                -1.0 + 2.0 * p[0] / width as f64,
                -1.0 + 2.0 * p[1] / height as f64,
            ]
        })
        .collect()
}

/// Quality term `mean_f (1/q_f − 1)` and, when `grad` is given, its gradient added to it.
fn quality(x: &[[f64; 2]], faces: &[Face], weight: f64, grad: Option<&mut [[f64; 2]]>) -> f64 {
    let n = faces.len().max(1) as f64;
    let mut total = 0.0;
    let mut g = grad;
    for f in faces {
        let t = f.map(|i| x[i as usize]);
        let (q, dq) = knupp_shape_grad(t);
        let q = q.max(1e-9);
        total += 1.0 / q - 1.0;
        if let Some(g) = g.as_deref_mut() {
            let s = -weight / (n * q * q);
            for k in 0..3 {
                g[f[k] as usize][0] += s * dq[k][0];
                g[f[k] as usize][1] += s * dq[k][1];
            }
        }
    }
    weight * total / n
}

/// Pixel centres (of `width × height`) that disagree with `mask`, and those covered twice.
fn hard_check(
    x: &[[f64; 2]],
    faces: &[Face],
    mask: &[bool],
    width: usize,
    height: usize,
) -> Result<(usize, usize), Error> {
    let count = hard_coverage(&to_ndc(x, width, height), faces, None, width, height)?;
    let wrong = count
        .iter()
        .zip(mask)
        .filter(|(c, m)| (**c > 0) != **m)
        .count();
    let folds = count.iter().filter(|&&c| c > 1).count();
    Ok((wrong, folds))
}

/// Improves the triangles of a mesh of `mask` (row-major `height × width`, the thresholded
/// image) by the optimisation of the module docs. `vertices` are in the pixel frame and
/// `faces` positively oriented, as contour-mesh returns them. Returns the new vertices and
/// faces (same count, some flipped) and what happened.
pub fn refine_mesh(
    vertices: &[[f64; 2]],
    faces: &[Face],
    mask: &[bool],
    width: usize,
    height: usize,
    cfg: &RefinedConfig,
) -> Result<(Vec<[f64; 2]>, Vec<Face>, RefinedStats), Error> {
    if mask.len() != width * height {
        return Err(Error::Invalid(format!(
            "mask has {} values for a {width}x{height} image",
            mask.len()
        )));
    }
    let mut x = vertices.to_vec();
    let mut faces = faces.to_vec();
    let (start_mismatch, start_folds) = hard_check(&x, &faces, mask, width, height)?;
    let mut stats = RefinedStats {
        start_mismatch,
        mismatch: start_mismatch,
        ..RefinedStats::default()
    };
    if faces.is_empty() || cfg.steps == 0 {
        return Ok((x, faces, stats));
    }
    let side = width.max(height) as f64;
    let mut raster = SoftRaster::new(SoftOptions {
        width,
        height,
        sigma: cfg.sigma_px * 2.0 / side,
        ..SoftOptions::default()
    })?;
    let target: Vec<f64> = mask.iter().map(|&m| if m { 1.0 } else { 0.0 }).collect();
    let logits = vec![12.0; faces.len()];
    let n = x.len();
    let mut adam = Adam::new(2 * n);
    let mut best = (quality(&x, &faces, 1.0, None), x.clone(), faces.clone());
    let (mut g, mut dir) = (vec![0.0; 2 * n], vec![0.0; 2 * n]);
    let mut d_image = vec![0.0; width * height];
    let mut d_ndc = vec![[0.0; 2]; n];
    let mut d_logits = vec![0.0; faces.len()];
    let mut gq = vec![[0.0; 2]; n];
    let (sx, sy) = (2.0 / width as f64, 2.0 / height as f64);
    for step in 0..cfg.steps {
        if cfg.flip_every > 0 && step % cfg.flip_every == 0 {
            stats.flips += flip_for_quality(&x, &mut faces)?;
        }
        let ndc = to_ndc(&x, width, height);
        let image = raster.forward(&ndc, &faces, &logits)?;
        for ((d, i), t) in d_image.iter_mut().zip(image).zip(&target) {
            *d = cfg.coverage_weight * 2.0 * (i - t);
        }
        raster.backward(&d_image, &mut d_ndc, &mut d_logits)?;
        gq.fill([0.0; 2]);
        quality(&x, &faces, cfg.quality_weight, Some(&mut gq));
        for i in 0..n {
            g[2 * i] = d_ndc[i][0] * sx + gq[i][0];
            g[2 * i + 1] = d_ndc[i][1] * sy + gq[i][1];
        }
        adam.direction(&g, &mut dir);
        let progress = step as f64 / cfg.steps as f64;
        let mut lr = cfg.lr * (0.1 + 0.9 * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos()));
        for _ in 0..6 {
            let proposal: Vec<[f64; 2]> = (0..n)
                .map(|i| {
                    [
                        (x[i][0] - lr * dir[2 * i]).clamp(0.0, width as f64),
                        (x[i][1] - lr * dir[2 * i + 1]).clamp(0.0, height as f64),
                    ]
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
                x = proposal;
                break;
            }
            lr *= 0.5;
        }
        let last = step + 1 == cfg.steps;
        if last || (cfg.check_every > 0 && (step + 1) % cfg.check_every == 0) {
            let (wrong, folds) = hard_check(&x, &faces, mask, width, height)?;
            let q = quality(&x, &faces, 1.0, None);
            if wrong <= start_mismatch && folds <= start_folds && q < best.0 {
                best = (q, x.clone(), faces.clone());
                stats.kept_step = step + 1;
                stats.mismatch = wrong;
            }
        }
    }
    Ok((best.1, best.2, stats))
}
