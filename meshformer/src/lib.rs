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

// What users call is re-exported here; the modules themselves are private, except the
// namespaces whose items read best qualified (`checkpoint::load`, `export::to_svg`) and the
// building blocks of the differentiable path that gradient checks and new layers use.
pub mod checkpoint;
pub mod collective;
mod data;
mod error;
mod eval;
pub mod exact_sum;
pub mod export;
mod files;
pub mod geometry_head;
pub mod layers;
mod methods;
mod model;
#[cfg(feature = "mpi")]
mod mpi_world;
mod optim;
mod params;
pub mod pipeline;
mod predict;
mod real;
mod refine;
mod refined;
mod shard_sum;
mod train;

pub use data::{
    IDX_MAX_BYTES, Images, NativeImage, PICTURE_MAX_PIXELS, Split, VIEW_SIDE, ViewTransform,
    area_resize, decode_native, decode_picture, ink_image, load_idx_images, load_idx_labels,
    load_mnist, load_native, load_pair, load_picture, mnist_like, mnist_paths, mnist_view,
    ndc_to_pixel, parse_idx_images, parse_idx_labels, pixel_to_ndc, upsample,
};
pub use error::Error;
pub use eval::{
    EvalReport, ImageEval, evaluate, evaluate_each, evaluate_mesh, evaluate_method, evaluate_with,
};
pub use export::Format;
pub use files::write_atomic;
pub use methods::{
    MeshSettings, Method, mesh_geometric, mesh_native, refine_prediction, view_to_native,
};
pub use model::{ForwardCache, MeshOutput, Model, ModelConfig, Preset, Template};
#[cfg(feature = "mpi")]
pub use mpi_world::MpiWorld;
pub use optim::{AdamW, AdamWConfig, Schedule};
pub use params::{Init, Layout, ParamSpec};
pub use predict::{CHUNK, PredictedMesh, mesh_from, predict, predict_batch};
pub use real::Real;
pub use refine::{RefineConfig, refine};
pub use refined::{RefinedConfig, RefinedStats, refine_mesh};
pub use train::{RunDir, StepStats, TrainConfig, Trainer, append_jsonl};
