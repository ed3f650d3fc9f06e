//! # soft-delaunay
//!
//! Which triangles of a point set exist, and how close each is to being Delaunay, as a
//! continuous score with closed-form gradients ("Learning 2D Triangular Meshes from Images
//! with Transformers", §3.1, eq. 1–6; the inclusion score of Rakotosaona et al. 2021,
//! *Differentiable Surface Triangulation*).
//!
//! - [`triangulate`]: the Delaunay triangulation (via `spade`), faces as CCW triples of input
//!   indices, with a documented duplicate policy.
//! - [`candidates`]: the triangles to score ([`CandidateSet`]).
//! - [`InclusionScores`]: `s_triag`, the signed distance of each candidate's circumcentre
//!   to its corners' reduced Voronoi cells, and its backward.
//! - [`surface_scores`] / [`face_scores`]: `s_surf = S_jk + S_kl + S_lj` and
//!   `s = min(s_triag/τ, s_surf)`, with backward.
//! - [`FaceScores`]: the whole chain for one point set; [`score_batch`] for many in parallel.
//!   Its two halves can run apart ([`FaceScores::compute_geometry`], then
//!   [`FaceScores::compute_surface`]), so a caller whose S is expensive evaluates it only on
//!   the candidates' edges, the only entries the surface scores read; given as three values
//!   per candidate ([`FaceScores::compute_surface_edges`], [`FaceScores::backward_edges`]),
//!   nothing of size `n²` is formed.
//! - [`nearest_neighbours`]: the K nearest neighbours the inclusion score reads, by a grid
//!   search whose cost grows with `n·K`.
//!
//! It does not render, learn, or know about images. Coordinates are `f64`; "CCW" means a
//! positive `(b − a) × (c − a)` in the coordinates as given (with a y-down image convention
//! that is clockwise on screen).
//!
//! ## Deviation from the paper
//! The paper takes `s = min(s_triag, s_surf)`. Here `s_triag` is a length and `s_surf` a
//! logit, so the face score divides `s_triag` by a temperature τ (τ = 1e-2 in
//! the reference implementation).
//!
//! The triangulation uses spade's `bulk_load`, not `bulk_load_stable`: every vertex carries
//! its input index, so the insertion order spade picks does not matter, and the stable
//! loader is the slower of the two. Both are deterministic. Duplicates are found
//! only when spade reports fewer vertices than points (it merges equal positions); only then
//! is the explicit duplicate map built and the rest triangulated again.
//!
//! The inclusion score is evaluated as `f(v, l) = L/2 − (o − p_v)·n` with the bisector's
//! normal `n` and `L/2` computed once per neighbour pair (equal to the textbook form's
//! `(|o − p_l|² − |o − p_v|²)/(2L)`; no square root per triangle, and no cancellation of
//! large squares when a near-degenerate triangle's circumcentre is far away).
//!
//! ## Example
//! ```
//! use soft_delaunay::{FaceScores, ScoreOptions, CandidateSet};
//!
//! let points = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]];
//! let n = points.len();
//! let surface = vec![1.0; n * n]; // every edge votes "surface"
//! let mut fs = FaceScores::default();
//! let opts = ScoreOptions::DEFAULT.with_candidates(CandidateSet::DelaunayAndFlips).with_k(3);
//! fs.compute(&points, &surface, opts)?;
//! assert_eq!(fs.triangulation.faces().len(), 2);
//! // Delaunay faces score > 0, the flipped pair < 0.
//! assert_eq!(fs.s_triag.iter().filter(|&&s| s > 0.0).count(), 2);
//!
//! let d_s = vec![1.0; fs.triangles.len()];
//! let (mut dp, mut ds) = (vec![[0.0; 2]; n], vec![0.0; n * n]);
//! fs.backward(&points, &d_s, &mut dp, &mut ds)?;
//! assert!(dp.iter().all(|g| g[0].is_finite() && g[1].is_finite()));
//! # Ok::<(), soft_delaunay::DelaunayError>(())
//! ```
#![deny(missing_docs)]

mod error;
mod inclusion;
mod knn;
mod scores;
mod surface;
mod triangulation;
mod validate;

pub use error::DelaunayError;
pub use inclusion::{
    DEGENERATE_RELATIVE_AREA, DEGENERATE_SCORE, InclusionScores, circumcenter,
    circumcenter_backward, inclusion_scores,
};
pub use knn::nearest_neighbours;
pub use scores::{FaceScores, ScoreOptions, score_batch};
pub use surface::{face_scores, face_scores_backward, surface_scores, surface_scores_backward};
pub use triangulation::{CandidateSet, Triangulation, candidates, ccw, triangulate};
pub use validate::{MAX_COORDINATE, MIN_COORDINATE, validate_points};

/// A point, `[x, y]`.
///
/// ```
/// let p: soft_delaunay::Point = [0.25, 0.75];
/// assert_eq!(p[1], 0.75);
/// ```
pub type Point = [f64; 2];
/// A face: three point indices (a candidate triangle of the point set).
///
/// ```
/// let t: soft_delaunay::Face = [2, 0, 1];
/// assert_eq!(soft_delaunay::ccw(&[[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], t).len(), 3);
/// ```
pub type Face = [u32; 3];

/// The README's examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;
