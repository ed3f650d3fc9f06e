//! # meshformer
//!
//! The transformer of "Learning 2D Triangular Meshes from Images with Transformers" and
//! three meshers built on the workspace's primitive crates. The transformer: a ViT
//! encoder reads a 28×28 image, a non-autoregressive decoder deforms a template of points,
//! and a geometry head emits the vertices and a symmetric surface matrix S. Training is
//! self-supervised through [`soft_raster`] and [`soft_delaunay`]; evaluation uses
//! [`mesh_metrics`]; the classical and refined meshers use [`contour_mesh`]. No geometry
//! lives here: this crate composes the four.
//!
//! ```
//! use meshformer::{
//!     MeshSettings, Method, Model, ModelConfig, NativeImage, evaluate_mesh, mesh_native, predict,
//! };
//!
//! // A synthetic 28×28 image: a bar of ink.
//! let image: Vec<f32> = (0..28 * 28)
//!     .map(|i| if (8..20).contains(&(i % 28)) && (10..18).contains(&(i / 28)) { 1.0 } else { 0.0 })
//!     .collect();
//!
//! // The transformer (the tiny preset, untrained): one mesh over its template's vertices.
//! let model = Model::new(ModelConfig::tiny());
//! let params = model.init::<f32>(0);
//! let predicted = predict(&model, &params, &image)?;
//! assert_eq!(predicted.vertices.len(), model.config.vertices());
//!
//! // The refined mesher needs no model: exact coverage, the bar's topology.
//! let native = NativeImage { width: 28, height: 28, pixels: image.clone() };
//! let mesh = mesh_native(&native, None, &MeshSettings::new(Method::Refined))?;
//! let mut shapes = Vec::new();
//! let e = evaluate_mesh(&mesh, &image, 28, 28, &mut shapes)?;
//! assert_eq!((e.accuracy, e.iou), (1.0, 1.0));
//! assert!(e.genus_match);
//! # Ok::<(), meshformer::Error>(())
//! ```
#![deny(missing_docs)]

// The crate is layered by folder, bottom to top: `model/` (the transformer), `loss/` (the
// differentiable loss), `io/` (files, pictures, checkpoints), `mesh/` (predictions and the
// meshers), `export/` (mesh files), `train/` (the optimiser step and the run). A folder
// imports only the folders below it, the error and the optimiser; `tests/layering.rs`
// checks it. What users call is re-exported here; the namespaces whose items read best
// qualified (`checkpoint::load`, `export::to_svg`, `data::parse_idx_images`) and the building blocks that gradient
// checks and new layers use (`layers`, `geometry_head`, `loss`) are public modules.
mod error;
pub mod export;
mod io;
pub mod loss;
mod mesh;
mod model;
mod optim;
mod train;

pub use io::{checkpoint, data, files, plot};
pub use model::{geometry_head, layers};
pub use train::collective;

pub use contour_mesh::{MeshOptions, Threshold};
pub use error::Error;

pub use export::Format;
pub use io::data::{Images, NativeImage, Split, VIEW_SIDE, load_mnist, load_native, locate_data};
pub use mesh::eval::{EvalReport, ImageEval, evaluate, evaluate_mesh, evaluate_method};
pub use mesh::fit::{FitConfig, fit_mesh};
pub use mesh::methods::{MeshSettings, Method, mesh_colour_regions, mesh_native, mesh_regions};
pub use mesh::predict::{PredictedMesh, mesh_from, predict, predict_batch, predict_images};
pub use mesh::refined::{RefinedConfig, RefinedStats, refine_mesh, refine_regions};
pub use model::params::{Init, Layout, ParamSpec};
pub use model::real::Real;
pub use model::{ENCODER_SIDES, ForwardCache, MeshOutput, Model, ModelConfig, Preset, Template};
pub use optim::{AdamW, AdamWConfig, Schedule};
#[cfg(feature = "mpi")]
pub use train::mpi_world::MpiWorld;
pub use train::run::{
    Cadence, EvalLine, LogLine, Notice, Progress, Run, RunDefinition, RunEnd, RunHooks, RunLength,
    RunRequest, Silent, StartMode, StepLine, train,
};
pub use train::trainer::{RunDir, StepStats, TrainConfig, Trainer};
