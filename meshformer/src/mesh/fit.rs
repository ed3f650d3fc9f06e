//! Test-time fitting: a few Adam steps on one image's predicted vertices and surface
//! matrix through the same differentiable loss, starting from the model's answer.
//!
//! Parametrisation (as in the reference): vertices `v = tanh(o)` with `o` initialised to
//! `atanh(v₀)`, so they stay inside the image; `S = (P + Pᵀ)/2` with `P` initialised to `S₀`.
//! Backward: `∂L/∂o = ∂L/∂v ⊙ (1 − v²)`, `∂L/∂P = (∂L/∂S + ∂L/∂Sᵀ)/2`.

use crate::error::Error;
use crate::loss::{
    Against, LossConfig, Workspace, centres_of, loss_backward, loss_forward, target_of, weight_of,
};
use crate::mesh::predict::{PredictedMesh, mesh_from};
use crate::optim::Adam;
use ndarray::Array2;

/// Test-time fitting settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConfig {
    /// Adam steps.
    pub steps: usize,
    /// Learning rate of the vertex pre-activations.
    pub lr_vertices: f64,
    /// Learning rate of S.
    pub lr_surface: f64,
}

impl FitConfig {
    /// No steps (the prediction as it is), lr 1e-2 (vertices) and 5e-2 (S); the reference's
    /// best setting is these rates with 50 steps.
    pub const DEFAULT: FitConfig = FitConfig {
        steps: 0,
        lr_vertices: 1e-2,
        lr_surface: 5e-2,
    };

    /// With another number of steps.
    pub fn with_steps(mut self, steps: usize) -> Self {
        self.steps = steps;
        self
    }
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig::DEFAULT
    }
}

/// Fits a predicted mesh to its input image (`28 × 28`, values in [0, 1]); with no steps,
/// the prediction unchanged.
pub fn fit_mesh(
    mesh: &PredictedMesh,
    image: &[f32],
    loss: &LossConfig,
    cfg: FitConfig,
) -> Result<PredictedMesh, Error> {
    if cfg.steps == 0 {
        return Ok(mesh.clone());
    }
    let n = mesh.vertices.len();
    if mesh.surface.len() != n * n {
        return Err(Error::Length {
            what: "surface matrix entries",
            got: mesh.surface.len(),
            expected: n * n,
            of: "the fit's start (predict the mesh with its whole matrix: predict, or predict_batch with full_surface)",
        });
    }
    let target = target_of(image, crate::io::data::VIEW_SIDE, loss)?;
    let weight = weight_of(image, crate::io::data::VIEW_SIDE, loss)?;
    let centres = centres_of(image, crate::io::data::VIEW_SIDE, loss)?;
    let with = Against {
        target: &target,
        weight: &weight,
        centres: &centres,
    };
    let mut ws = Workspace::new(loss)?;
    let limit = 1.0 - 1e-6;
    let mut o: Vec<f64> = mesh
        .vertices
        .iter()
        .flat_map(|p| p.map(|x| x.clamp(-limit, limit).atanh()))
        .collect();
    let mut p = mesh.surface.clone();
    let (mut adam_o, mut adam_p) = (Adam::new(2 * n), Adam::new(n * n));
    let (mut go, mut gp) = (vec![0.0; 2 * n], vec![0.0; n * n]);
    for _ in 0..cfg.steps {
        let v = Array2::from_shape_fn((n, 2), |(i, c)| o[2 * i + c].tanh());
        let s = Array2::from_shape_fn((n, n), |(i, j)| 0.5 * (p[i * n + j] + p[j * n + i]));
        loss_forward(v.view(), s.view(), with, loss, &mut ws)?;
        let (dv, ds) = loss_backward::<f64>(with, -1.0, loss, &mut ws)?;
        for i in 0..n {
            for c in 0..2 {
                go[2 * i + c] = dv[[i, c]] * (1.0 - v[[i, c]] * v[[i, c]]);
            }
            for j in 0..n {
                gp[i * n + j] = 0.5 * (ds[[i, j]] + ds[[j, i]]);
            }
        }
        adam_o.step(&mut o, &go, cfg.lr_vertices);
        adam_p.step(&mut p, &gp, cfg.lr_surface);
    }
    let vertices = (0..n)
        .map(|i| [o[2 * i].tanh(), o[2 * i + 1].tanh()])
        .collect();
    let surface = (0..n * n)
        .map(|k| 0.5 * (p[k] + p[(k % n) * n + k / n]))
        .collect();
    mesh_from(vertices, surface)
}
