//! # mesh-metrics
//!
//! Quality, image agreement and topology of 2D triangle meshes ("Learning 2D Triangular
//! Meshes from Images with Transformers", §4.3: pixel accuracy and Knupp's f_shape, plus what
//! an engineer checking a mesh asks next). Plain data in (`[f64; 2]` points, `[u32; 3]`
//! faces, `bool` masks), plain numbers out; no rendering, no triangulation. `serde` support
//! is behind the `serde` feature.
//!
//! - [`quality`]: Knupp's shape metric and the Verdict triangle family.
//! - [`Summary`]: count, mean, quantiles, fraction below a threshold, histograms.
//! - [`image_agreement`]: pixel accuracy, IoU, precision, recall, F1 of binary masks.
//! - [`mesh_topology`] / [`binary_image_topology`]: components, holes, boundary loops,
//!   non-manifold edges and vertices, Euler characteristic.
//! - [`MeshReport`]: all of it for one mesh.
//!
//! ## Example
//! ```
//! use mesh_metrics::{knupp_shape, mesh_topology, Summary};
//!
//! let h = 3f64.sqrt() / 2.0;
//! assert!((knupp_shape([[0.0, 0.0], [1.0, 0.0], [0.5, h]]) - 1.0).abs() < 1e-12);
//!
//! // A square as two triangles: one component, no holes, χ = 1.
//! let t = mesh_topology(4, &[[0, 1, 2], [0, 2, 3]])?;
//! assert_eq!((t.components, t.holes, t.euler_characteristic), (1, 0, 1));
//!
//! let s = Summary::of(&[0.2, 0.9, 0.5]).unwrap();
//! assert_eq!(s.median, 0.5);
//! # Ok::<(), mesh_metrics::MetricsError>(())
//! ```
#![deny(missing_docs)]

mod agreement;
pub mod quality;
mod report;
mod summary;
mod topology;

pub use agreement::{Agreement, image_agreement, threshold};
pub use quality::{knupp_shape, knupp_shape_grad, knupp_shape_signed};
pub use report::MeshReport;
pub use summary::Summary;
pub use topology::{
    ImageTopology, MeshTopology, binary_image_topology, mesh_topology, remove_small_features,
};

/// A point `[x, y]`.
///
/// ```
/// let p: mesh_metrics::Point = [0.5, -1.0];
/// assert_eq!(p[0], 0.5);
/// ```
pub type Point = [f64; 2];
/// A triangle's three corners.
///
/// ```
/// let t: mesh_metrics::Tri = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
/// assert_eq!(mesh_metrics::quality::area(t), 0.5);
/// ```
pub type Tri = [Point; 3];
/// A face: three vertex indices.
///
/// ```
/// let f: mesh_metrics::Face = [0, 1, 2];
/// assert_eq!(mesh_metrics::mesh_topology(3, &[f])?.faces, 1);
/// # Ok::<(), mesh_metrics::MetricsError>(())
/// ```
pub type Face = [u32; 3];

/// What was wrong with the input.
///
/// ```
/// use mesh_metrics::{MetricsError, mesh_topology};
/// let e = mesh_topology(2, &[[0, 1, 2]]).unwrap_err();
/// assert_eq!(e, MetricsError::FaceIndexOutOfRange { face: 0, vertex: 2, vertices: 2 });
/// assert_eq!(e.to_string(), "face 0 refers to vertex 2, but there are 2 vertices");
/// ```
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum MetricsError {
    /// Two inputs that must have the same length do not.
    #[error("{what}: length {got}, expected {expected}")]
    LengthMismatch {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {vertex}, but there are {vertices} vertices")]
    FaceIndexOutOfRange {
        /// Face index.
        face: usize,
        /// Vertex index held.
        vertex: u32,
        /// Number of vertices.
        vertices: usize,
    },
}

/// The README's examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
