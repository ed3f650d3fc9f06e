//! # contour-mesh
//!
//! Triangle meshes of the ink of grey images, the classical way: threshold, trace the
//! silhouette with its holes (marching squares), simplify the contours to a vertex budget
//! without moving any pixel centre across them, and triangulate the rings with a
//! constrained Delaunay triangulation refined to a minimum angle (spade's `refine`), faces
//! outside the ink and inside holes removed. Plain data in (a row-major `&[f64]` image),
//! plain data out (`[f64; 2]` vertices, `[u32; 3]` faces). No rendering, no learning.
//!
//! **Frame.** The pixel frame: x right, y down, pixel `(r, c)` centred at
//! `(c + 0.5, r + 0.5)`, the image covering `[0, width] × [0, height]`. Faces have
//! positive signed area `(b − a) × (c − a)` in that frame.
//!
//! **Topology.** Ink is 8-connected and background 4-connected: two ink pixels touching at a
//! corner are one shape, joined by a bridge of positive width, so the mesh is manifold
//! (no vertex where two parts meet at a point, no edge with more than two faces) and its
//! components and holes are those of the thresholded image.
//!
//! **Exactness.** While the budget allows, every pixel centre is on the same side of the
//! contours as of the threshold, with a clearance of [`MeshOptions::margin`]; when it does
//! not, [`ImageMesh::mismatched_centres`] says how many centres moved.
//!
//! - [`mesh_image`]: the whole pipeline; [`contours`]: its first half.
//! - [`ink_mask`] with a [`Threshold`] (a level, Otsu's, or local for uneven lighting) and
//!   [`drop_specks`]: telling ink from paper in pictures as they come.
//! - [`flip_for_quality`]: edge flips that raise the worse shape of two triangles, and
//!   [`clearance_penalty`]: a differentiable penalty (with its gradient) that holds a
//!   boundary away from pixel centres, and [`CentreCoverage`]: which centres a moving mesh
//!   covers, updated from its boundary's motion — the pieces for callers that move vertices
//!   to improve a mesh without giving up a pixel.
//!
//! ## Example
//! ```
//! use contour_mesh::{MeshOptions, mesh_image};
//! // A disc of radius 6 in a 16 × 16 image.
//! let px: Vec<f64> = (0..256)
//!     .map(|i| {
//!         let (y, x) = ((i / 16) as f64 + 0.5 - 8.0, (i % 16) as f64 + 0.5 - 8.0);
//!         if x * x + y * y <= 36.0 { 1.0 } else { 0.0 }
//!     })
//!     .collect();
//! let m = mesh_image(&px, 16, 16, &MeshOptions::DEFAULT.with_max_vertices(30))?;
//! assert!(m.vertices.len() <= 30);
//! assert_eq!(m.mismatched_centres, 0);
//! assert_eq!(m.rings.len(), 1);
//! # Ok::<(), contour_mesh::ContourError>(())
//! ```
#![deny(missing_docs)]

mod clearance;
mod coverage;
mod error;
mod flips;
mod ink;
mod mesh;
mod options;
mod pixel;
mod regions;
mod simplify;
mod trace;

pub use clearance::{Clearance, boundary_edges, clearance_penalty, interface_edges};
pub use coverage::CentreCoverage;
pub use error::{ContourError, MAX_PIXELS, MAX_SIDE};
pub use flips::{flip_for_quality, flip_within_regions, shape_signed};
pub use ink::{Threshold, drop_specks, ink_mask, otsu_level};
pub use mesh::{DroppedRing, ImageMesh, contours, mesh_image};
pub use options::MeshOptions;
pub use pixel::Pixel;
pub use regions::{LabelMesh, RegionTopology, label_topology, mesh_labels};

/// A point `[x, y]` in the pixel frame.
///
/// ```
/// let p: contour_mesh::Point = [0.5, 0.5]; // the centre of pixel (0, 0)
/// assert_eq!(p, [0.5, 0.5]);
/// ```
pub type Point = [f64; 2];
/// A triangle as three vertex indices.
///
/// ```
/// let f: contour_mesh::Face = [0, 1, 2];
/// assert_eq!(f[2], 2);
/// ```
pub type Face = [u32; 3];

/// The README's examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
