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
//! use meshformer::data::NativeImage;
//! use meshformer::eval::evaluate_mesh;
//! use meshformer::predict::predict;
//! use meshformer::methods::{MeshSettings, Method, mesh_native};
//! use meshformer::model::{Model, ModelConfig};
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

pub mod checkpoint;
pub mod collective;
pub mod data;
pub mod error;
pub mod eval;
pub mod exact_sum;
pub mod export;
pub mod files;
pub mod geometry_head;
pub mod layers;
pub mod methods;
pub mod model;
#[cfg(feature = "mpi")]
mod mpi_world;
pub mod optim;
pub mod params;
pub mod pipeline;
pub mod predict;
pub mod real;
pub mod refine;
pub mod refined;
pub mod train;

pub use error::Error;
#[cfg(feature = "mpi")]
pub use mpi_world::MpiWorld;
