//! Images to meshes: the model's prediction (`predict.rs`), test-time fitting of a predicted
//! mesh to its image (`fit.rs`), the `refined` mesher (`refined.rs`), the three methods
//! behind one entry point (`methods.rs`), and their evaluation (`eval.rs`).
//!
//! Imports: the model, the loss, `io` (images and their views), the optimiser and the error.

pub(crate) mod eval;
pub(crate) mod fit;
pub(crate) mod methods;
pub(crate) mod predict;
pub(crate) mod refined;
pub(crate) mod smooth;
