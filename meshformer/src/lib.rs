//! # meshformer
//!
//! The transformer of "Learning 2D Triangular Meshes from Images with Transformers": a ViT
//! encoder reads a 28×28 image, a non-autoregressive decoder deforms a template of points,
//! and a geometry head emits the vertices and a symmetric surface matrix S. Training is
//! self-supervised through [`soft_raster`] and [`soft_delaunay`]; evaluation uses
//! [`mesh_metrics`]. No geometry lives here: this crate composes the three.
//!
//! ```no_run
//! use meshformer::{data, model::{Model, ModelConfig}};
//! let (images, _labels) = data::load_mnist(std::path::Path::new("data/mnist"), data::Split::Test)?;
//! let model = Model::new(ModelConfig::small());
//! let params = model.init::<f32>(0);
//! let (mesh, _cache) = model.forward(&params, images.image(0))?;
//! assert_eq!(mesh.vertices.nrows(), 81);
//! # Ok::<(), meshformer::Error>(())
//! ```
#![deny(missing_docs)]

pub mod checkpoint;
pub mod data;
pub mod error;
pub mod eval;
pub mod export;
pub mod geometry_head;
pub mod layers;
pub mod methods;
pub mod model;
pub mod optim;
pub mod params;
pub mod pipeline;
pub mod real;
pub mod refine;
pub mod refined;
pub mod train;

pub use error::Error;
