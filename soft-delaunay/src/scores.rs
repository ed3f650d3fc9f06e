//! The whole per-point-set chain: triangulation → candidates → `s_triag`, `s_surf` → face
//! score `s`, with one backward pass into the points and the surface matrix.

use crate::error::DelaunayError;
use crate::inclusion::InclusionScores;
use crate::surface::{face_scores, face_scores_backward, surface_scores, surface_scores_backward};
use crate::triangulation::{CandidateSet, Triangulation, candidates, triangulate};
use crate::validate::check_len;
use crate::{Face, Point};

/// Options of [`FaceScores::compute`]. Start from [`ScoreOptions::DEFAULT`] and change
/// fields with the `with_*` setters; `compute` validates them.
///
/// ```
/// use soft_delaunay::{CandidateSet, ScoreOptions};
/// let o = ScoreOptions::DEFAULT.with_candidates(CandidateSet::Delaunay).with_k(6);
/// assert_eq!((o.candidates, o.k, o.tau), (CandidateSet::Delaunay, 6, 1e-2));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct ScoreOptions {
    /// Which triangles are scored.
    pub candidates: CandidateSet,
    /// Neighbourhood size K of the reduced Voronoi cells.
    pub k: usize,
    /// Temperature τ turning `s_triag` (a length) into a logit.
    pub tau: f64,
}

impl ScoreOptions {
    /// Delaunay + flipped diagonals, K = 8, τ = 1e-2.
    ///
    /// ```
    /// use soft_delaunay::{CandidateSet, ScoreOptions};
    /// assert_eq!(ScoreOptions::DEFAULT.candidates, CandidateSet::DelaunayAndFlips);
    /// assert_eq!((ScoreOptions::DEFAULT.k, ScoreOptions::DEFAULT.tau), (8, 1e-2));
    /// ```
    pub const DEFAULT: ScoreOptions = ScoreOptions {
        candidates: CandidateSet::DelaunayAndFlips,
        k: 8,
        tau: 1e-2,
    };

    /// With another candidate set.
    ///
    /// ```
    /// use soft_delaunay::{CandidateSet, ScoreOptions};
    /// let o = ScoreOptions::DEFAULT.with_candidates(CandidateSet::Delaunay);
    /// assert_eq!(o.candidates, CandidateSet::Delaunay);
    /// ```
    pub fn with_candidates(mut self, candidates: CandidateSet) -> Self {
        self.candidates = candidates;
        self
    }

    /// With another neighbourhood size K.
    ///
    /// ```
    /// use soft_delaunay::ScoreOptions;
    /// assert_eq!(ScoreOptions::DEFAULT.with_k(5).k, 5);
    /// ```
    pub fn with_k(mut self, k: usize) -> Self {
        self.k = k;
        self
    }

    /// With another temperature τ.
    ///
    /// ```
    /// use soft_delaunay::ScoreOptions;
    /// assert_eq!(ScoreOptions::DEFAULT.with_tau(0.1).tau, 0.1);
    /// ```
    pub fn with_tau(mut self, tau: f64) -> Self {
        self.tau = tau;
        self
    }
}

impl Default for ScoreOptions {
    fn default() -> Self {
        ScoreOptions::DEFAULT
    }
}

/// All scores of one point set; reuse a value across calls to keep its buffers.
///
/// ```
/// use soft_delaunay::{CandidateSet, FaceScores, ScoreOptions};
/// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]];
/// let mut fs = FaceScores::default();
/// fs.compute(&p, &[-1.0; 16], ScoreOptions::DEFAULT.with_candidates(CandidateSet::Delaunay))?;
/// // S votes "no surface" everywhere: every face score is s_surf = −3.
/// assert!(fs.s.iter().all(|&s| s == -3.0));
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
#[derive(Debug, Clone, Default)]
pub struct FaceScores {
    /// The Delaunay triangulation of the points.
    pub triangulation: Triangulation,
    /// The scored candidate triangles (CCW).
    pub triangles: Vec<Face>,
    /// `s_triag` per candidate.
    pub s_triag: Vec<f64>,
    /// `s_surf` per candidate.
    pub s_surf: Vec<f64>,
    /// Face score `s = min(s_triag/τ, s_surf)` per candidate.
    pub s: Vec<f64>,
    inclusion: InclusionScores,
    opts: Option<ScoreOptions>,
    d_triag: Vec<f64>,
    d_surf: Vec<f64>,
}

impl FaceScores {
    /// Scores the candidates of `points` with the row-major `n × n` surface matrix `surface`:
    /// [`FaceScores::compute_geometry`] then [`FaceScores::compute_surface`].
    ///
    /// ```
    /// use soft_delaunay::{DelaunayError, FaceScores, ScoreOptions};
    /// let mut fs = FaceScores::default();
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    /// assert!(matches!(fs.compute(&p, &[0.0; 4], ScoreOptions::DEFAULT), Err(DelaunayError::LengthMismatch { .. })));
    /// fs.compute(&p, &[0.0; 9], ScoreOptions::DEFAULT)?;
    /// assert_eq!(fs.triangles.len(), 1);
    /// # Ok::<(), DelaunayError>(())
    /// ```
    pub fn compute(
        &mut self,
        points: &[Point],
        surface: &[f64],
        opts: ScoreOptions,
    ) -> Result<(), DelaunayError> {
        let n = points.len();
        check_len("surface matrix", n * n, surface.len())?;
        self.compute_geometry(points, opts)?;
        self.compute_surface(surface, n)
    }

    /// The half of [`FaceScores::compute`] that needs only the points: triangulation,
    /// candidates and `s_triag`. Afterwards [`FaceScores::triangles`] says which entries of
    /// S the surface scores will read (the candidates' edges), so a caller can evaluate S
    /// only there before [`FaceScores::compute_surface`].
    ///
    /// ```
    /// use soft_delaunay::{FaceScores, ScoreOptions};
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]];
    /// let mut fs = FaceScores::default();
    /// fs.compute_geometry(&p, ScoreOptions::DEFAULT)?;
    /// // The candidates (and so the entries of S the surface scores read) are known now.
    /// assert_eq!(fs.triangles.len(), 4);
    /// assert_eq!(fs.s_triag.len(), 4);
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn compute_geometry(
        &mut self,
        points: &[Point],
        opts: ScoreOptions,
    ) -> Result<(), DelaunayError> {
        self.opts = None;
        self.s_surf.clear();
        self.s.clear();
        self.triangulation = triangulate(points)?;
        self.triangles = candidates(points, &self.triangulation, opts.candidates)?;
        self.inclusion.compute(points, &self.triangles, opts.k)?;
        self.s_triag.clear();
        self.s_triag.extend_from_slice(self.inclusion.scores());
        self.opts = Some(opts);
        Ok(())
    }

    /// The other half: `s_surf` and `s` of the candidates of the last
    /// [`FaceScores::compute_geometry`] from the `n × n` surface matrix (only the candidates'
    /// edges are read).
    ///
    /// ```
    /// use soft_delaunay::{FaceScores, ScoreOptions};
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    /// let mut fs = FaceScores::default();
    /// assert!(fs.compute_surface(&[0.0; 9], 3).is_err()); // geometry first
    /// fs.compute_geometry(&p, ScoreOptions::DEFAULT)?;
    /// fs.compute_surface(&[0.5; 9], 3)?;
    /// assert_eq!(fs.s_surf, vec![1.5]);
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn compute_surface(&mut self, surface: &[f64], n: usize) -> Result<(), DelaunayError> {
        let Some(opts) = self.opts else {
            return Err(DelaunayError::NoForward {
                method: "FaceScores::compute_surface",
                needs: "FaceScores::compute_geometry",
            });
        };
        check_len("surface matrix", n * n, surface.len())?;
        self.s_surf = surface_scores(surface, n, &self.triangles)?;
        self.s = face_scores(&self.s_triag, &self.s_surf, opts.tau)?;
        Ok(())
    }

    /// [`FaceScores::compute_surface`] with S given on the candidates' edges only, so that
    /// nothing of size `n²` is formed: `edges[3t + e]` is `S` on edge `e` of candidate `t`
    /// (`(t₀, t₁)`, `(t₁, t₂)`, `(t₂, t₀)`), and `s_surf[t]` their sum — for a symmetric S
    /// what `compute_surface` gives, bit for bit.
    ///
    /// ```
    /// use soft_delaunay::{FaceScores, ScoreOptions};
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    /// let mut fs = FaceScores::default();
    /// fs.compute_geometry(&p, ScoreOptions::DEFAULT)?;
    /// assert!(fs.compute_surface_edges(&[0.5; 2]).is_err()); // three per candidate
    /// fs.compute_surface_edges(&[0.25, 0.5, 1.0])?;
    /// assert_eq!(fs.s_surf, vec![1.75]);
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn compute_surface_edges(&mut self, edges: &[f64]) -> Result<(), DelaunayError> {
        let Some(opts) = self.opts else {
            return Err(DelaunayError::NoForward {
                method: "FaceScores::compute_surface_edges",
                needs: "FaceScores::compute_geometry",
            });
        };
        check_len("surface edges", 3 * self.triangles.len(), edges.len())?;
        self.s_surf.clear();
        self.s_surf
            .extend(edges.chunks_exact(3).map(|e| e[0] + e[1] + e[2]));
        self.s = face_scores(&self.s_triag, &self.s_surf, opts.tau)?;
        Ok(())
    }

    /// Backward of the last [`FaceScores::compute`] (same `points`): given `∂L/∂s`, writes
    /// `∂L/∂points` and `∂L/∂surface` (both overwritten; the latter symmetric).
    ///
    /// ```
    /// use soft_delaunay::{FaceScores, ScoreOptions};
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    /// let mut fs = FaceScores::default();
    /// fs.compute(&p, &[-1.0; 9], ScoreOptions::DEFAULT)?;
    /// let (mut dp, mut ds) = (vec![[0.0; 2]; 3], vec![0.0; 9]);
    /// fs.backward(&p, &[1.0], &mut dp, &mut ds)?;
    /// // s = s_surf here (S is very negative), so the points get no gradient and S gets 3 units.
    /// assert!(dp.iter().flatten().all(|&g| g == 0.0));
    /// assert_eq!(ds.iter().sum::<f64>(), 3.0);
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn backward(
        &mut self,
        points: &[Point],
        d_s: &[f64],
        d_points: &mut [Point],
        d_surface: &mut [f64],
    ) -> Result<(), DelaunayError> {
        let n = points.len();
        if self.opts.is_some() {
            check_len("d_surface", n * n, d_surface.len())?;
        }
        self.backward_edges(points, d_s, d_points)?;
        d_surface.fill(0.0);
        surface_scores_backward(n, &self.triangles, &self.d_surf, d_surface)
    }

    /// Backward with S on the edges ([`FaceScores::compute_surface_edges`]): given `∂L/∂s`,
    /// writes `∂L/∂points` (overwritten) and returns `∂L/∂s_surf` per candidate, which is
    /// also the gradient of each of its three edge values (`s_surf` is their sum).
    ///
    /// ```
    /// use soft_delaunay::{FaceScores, ScoreOptions};
    /// let p = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
    /// let mut fs = FaceScores::default();
    /// fs.compute_geometry(&p, ScoreOptions::DEFAULT)?;
    /// fs.compute_surface_edges(&[-1.0; 3])?;
    /// let mut dp = vec![[0.0; 2]; 3];
    /// // s = s_surf here, so each edge value gets the whole gradient and the points none.
    /// assert_eq!(fs.backward_edges(&p, &[2.0], &mut dp)?, &[2.0]);
    /// assert!(dp.iter().flatten().all(|&g| g == 0.0));
    /// # Ok::<(), soft_delaunay::DelaunayError>(())
    /// ```
    pub fn backward_edges(
        &mut self,
        points: &[Point],
        d_s: &[f64],
        d_points: &mut [Point],
    ) -> Result<&[f64], DelaunayError> {
        let Some(opts) = self.opts else {
            return Err(DelaunayError::NoForward {
                method: "FaceScores::backward",
                needs: "FaceScores::compute",
            });
        };
        let m = self.triangles.len();
        check_len("scores (backward before compute_surface)", m, self.s.len())?;
        check_len("d_s", m, d_s.len())?;
        self.d_triag.resize(m, 0.0);
        self.d_surf.resize(m, 0.0);
        face_scores_backward(
            &self.s_triag,
            &self.s_surf,
            opts.tau,
            d_s,
            &mut self.d_triag,
            &mut self.d_surf,
        )?;
        self.inclusion
            .backward(points, &self.triangles, &self.d_triag, d_points)?;
        Ok(&self.d_surf)
    }
}

/// [`FaceScores::compute`] over many point sets, one per rayon task. `out` is resized and
/// its buffers reused; `sets[i] = (points, surface matrix)`.
///
/// ```
/// use soft_delaunay::{ScoreOptions, score_batch};
/// let a = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
/// let b = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.1]];
/// let (sa, sb) = (vec![0.0; 9], vec![0.0; 16]);
/// let mut out = Vec::new();
/// score_batch(&[(&a[..], &sa[..]), (&b[..], &sb[..])], ScoreOptions::DEFAULT, &mut out)?;
/// assert_eq!((out[0].triangles.len(), out[1].triangles.len()), (1, 4));
/// # Ok::<(), soft_delaunay::DelaunayError>(())
/// ```
pub fn score_batch(
    sets: &[(&[Point], &[f64])],
    opts: ScoreOptions,
    out: &mut Vec<FaceScores>,
) -> Result<(), DelaunayError> {
    use rayon::prelude::*;
    out.resize_with(sets.len(), FaceScores::default);
    out.par_iter_mut()
        .zip(sets.par_iter())
        .try_for_each(|(fs, (p, s))| fs.compute(p, s, opts))
}
