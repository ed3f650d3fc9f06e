//! [`MeshOptions`]: the settings of [`mesh_image`](crate::mesh_image).

use crate::error::ContourError;
use spade::{AngleLimit, RefinementParameters};

/// Settings of [`mesh_image`](crate::mesh_image). Start from [`MeshOptions::DEFAULT`] and
/// change fields with the `with_*` setters; [`mesh_image`](crate::mesh_image) validates them.
///
/// ```
/// use contour_mesh::MeshOptions;
/// let o = MeshOptions::DEFAULT.with_max_vertices(120).with_angle_limit(25.0);
/// assert_eq!((o.max_vertices, o.angle_limit_deg, o.threshold), (120, 25.0, 0.5));
/// assert_eq!(MeshOptions::default(), MeshOptions::DEFAULT);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct MeshOptions {
    /// Pixels with a value `>=` this are ink. Any finite value.
    pub threshold: f64,
    /// Most vertices of the mesh, contour and refinement vertices together (≥ 3;
    /// [`MeshOptions::NO_BUDGET`] for none).
    pub max_vertices: usize,
    /// Refinement inserts vertices until every inner angle is at least this (degrees, in
    /// [0, 34]; 0 disables angle refinement). Above about 30° refinement may not terminate
    /// and stops only at the vertex budget.
    pub angle_limit_deg: f64,
    /// Least distance, in pixels, kept between a simplified contour and any pixel centre
    /// (in [0, 0.07]; the traced contour itself keeps at least 0.07).
    pub margin: f64,
    /// Under a vertex budget, triangles smaller than this (in square pixels, ≥ 0) are not
    /// refined further, so the budget is not spent on slivers between nearly touching
    /// contours. Without a budget every triangle is refined to the angle limit.
    pub min_refine_area: f64,
    /// Share of `max_vertices` the contours may keep, in (0, 1]: when the pixel-exact
    /// contours need more, the budget pass reduces them to this share, leaving the rest for
    /// refinement (fewer, longer contour segments and better triangles, for a few centres
    /// moved across).
    pub boundary_share: f64,
    /// When the budget cannot hold every contour, drop the smallest (each reported in
    /// [`ImageMesh::dropped`](crate::ImageMesh::dropped)) instead of failing with
    /// [`ContourError::BudgetTooSmall`].
    pub drop_smallest: bool,
    /// Largest triangle area, in square pixels (at least 1), or `None`: refinement splits
    /// larger triangles while the budget allows, as Triangle's `a` switch does.
    pub max_area: Option<f64>,
    /// How far, in pixels, a simplified contour may stray from the traced one (Hausdorff
    /// distance, finite, ≥ 0). 0 keeps every pixel centre on its side; more trades centres
    /// near the contour ([`ImageMesh::mismatched_centres`](crate::ImageMesh) counts them)
    /// for fewer vertices. No contour is removed or made to touch another, whatever the
    /// tolerance: a ring keeps at least three vertices and its orientation. Label images
    /// (`mesh_labels`) simplify their shared boundaries the same way, junctions kept.
    pub tolerance: f64,
}

impl MeshOptions {
    /// Threshold 0.5, 81 vertices (the 9 × 9 template's count), a 20° angle limit, a margin
    /// of 0.05 pixels, no refinement of triangles under 0.5 square pixels.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// let d = MeshOptions::DEFAULT;
    /// assert_eq!((d.threshold, d.max_vertices, d.angle_limit_deg), (0.5, 81, 20.0));
    /// ```
    pub const DEFAULT: MeshOptions = MeshOptions {
        threshold: 0.5,
        max_vertices: 81,
        angle_limit_deg: 20.0,
        margin: 0.05,
        min_refine_area: 0.5,
        boundary_share: 0.8,
        drop_smallest: false,
        max_area: None,
        tolerance: 0.0,
    };

    /// The `max_vertices` that sets no budget: every contour is kept pixel-exact and
    /// refinement runs until the angle limit holds.
    ///
    /// ```
    /// use contour_mesh::{MeshOptions, mesh_image};
    /// let px: Vec<f64> = (0..64).map(|i| ((i / 8 + i % 8) % 3 == 0) as u8 as f64).collect();
    /// let m = mesh_image(&px, 8, 8, &MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET))?;
    /// assert_eq!((m.mismatched_centres, m.dropped.len()), (0, 0));
    /// # Ok::<(), contour_mesh::ContourError>(())
    /// ```
    pub const NO_BUDGET: usize = usize::MAX;

    /// With another ink threshold.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// assert_eq!(MeshOptions::DEFAULT.with_threshold(0.3).threshold, 0.3);
    /// ```
    pub fn with_threshold(mut self, threshold: f64) -> Self {
        self.threshold = threshold;
        self
    }

    /// With another vertex budget.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// assert_eq!(MeshOptions::DEFAULT.with_max_vertices(200).max_vertices, 200);
    /// ```
    pub fn with_max_vertices(mut self, max_vertices: usize) -> Self {
        self.max_vertices = max_vertices;
        self
    }

    /// With another minimum angle for refinement, in degrees.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// assert_eq!(MeshOptions::DEFAULT.with_angle_limit(28.0).angle_limit_deg, 28.0);
    /// ```
    pub fn with_angle_limit(mut self, degrees: f64) -> Self {
        self.angle_limit_deg = degrees;
        self
    }

    /// With another clearance between contour and pixel centres, in pixels.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// assert_eq!(MeshOptions::DEFAULT.with_margin(0.02).margin, 0.02);
    /// ```
    pub fn with_margin(mut self, margin: f64) -> Self {
        self.margin = margin;
        self
    }

    /// With another smallest refined triangle area, in square pixels.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// assert_eq!(MeshOptions::DEFAULT.with_min_refine_area(0.0).min_refine_area, 0.0);
    /// ```
    pub fn with_min_refine_area(mut self, area: f64) -> Self {
        self.min_refine_area = area;
        self
    }

    /// With a largest triangle area, in square pixels.
    ///
    /// ```
    /// use contour_mesh::{MeshOptions, mesh_image};
    /// let px = vec![1.0; 20 * 20];
    /// let opts = MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET).with_max_area(10.0);
    /// let m = mesh_image(&px, 20, 20, &opts)?;
    /// let area = |f: &[u32; 3]| {
    ///     let [a, b, c] = f.map(|i| m.vertices[i as usize]);
    ///     ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])) / 2.0
    /// };
    /// assert!(m.faces.iter().all(|f| area(f) <= 10.0));
    /// assert!(m.refinement_complete);
    /// # Ok::<(), contour_mesh::ContourError>(())
    /// ```
    pub fn with_max_area(mut self, area: f64) -> Self {
        self.max_area = Some(area);
        self
    }

    /// With a boundary tolerance, in pixels.
    ///
    /// ```
    /// use contour_mesh::{MeshOptions, mesh_image};
    /// // A disc of radius 20: a 1.5-pixel tolerance needs fewer contour vertices.
    /// let px: Vec<f64> = (0..48 * 48)
    ///     .map(|i| ((i / 48) as f64 - 23.5).hypot((i % 48) as f64 - 23.5))
    ///     .map(|r| if r <= 20.0 { 1.0 } else { 0.0 })
    ///     .collect();
    /// let o = MeshOptions::DEFAULT.with_max_vertices(MeshOptions::NO_BUDGET);
    /// let exact = mesh_image(&px, 48, 48, &o)?;
    /// let loose = mesh_image(&px, 48, 48, &o.with_tolerance(1.5))?;
    /// assert_eq!(exact.mismatched_centres, 0);
    /// assert!(loose.rings[0].len() < exact.rings[0].len());
    /// # Ok::<(), contour_mesh::ContourError>(())
    /// ```
    pub fn with_tolerance(mut self, pixels: f64) -> Self {
        self.tolerance = pixels;
        self
    }

    /// Dropping the smallest contours when the budget cannot hold them all, or not.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// assert!(MeshOptions::DEFAULT.with_drop_smallest(true).drop_smallest);
    /// ```
    pub fn with_drop_smallest(mut self, drop: bool) -> Self {
        self.drop_smallest = drop;
        self
    }

    /// With another share of the budget for the contours.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// assert_eq!(MeshOptions::DEFAULT.with_boundary_share(0.5).boundary_share, 0.5);
    /// ```
    pub fn with_boundary_share(mut self, share: f64) -> Self {
        self.boundary_share = share;
        self
    }

    /// Vertices the contours may keep: `boundary_share × max_vertices`, at least 3.
    ///
    /// ```
    /// use contour_mesh::MeshOptions;
    /// // 80% of 81 vertices, rounded down.
    /// assert_eq!(MeshOptions::DEFAULT.boundary_budget(), 64);
    /// assert_eq!(MeshOptions::DEFAULT.with_max_vertices(3).with_boundary_share(0.1).boundary_budget(), 3);
    /// ```
    pub fn boundary_budget(&self) -> usize {
        ((self.boundary_share * self.max_vertices as f64).floor() as usize).max(3)
    }

    /// spade's refinement for a triangulation of `boundary` contour vertices over `pixels`
    /// pixels: the angle limit, the maximum area, and what is left of the budget. Without
    /// a budget, no area floor, and at most 16 added vertices per pixel, far more than any
    /// angle limit up to 34° needs, so that refinement always ends (it reports whether it
    /// completed).
    pub(crate) fn refinement(&self, boundary: usize, pixels: usize) -> RefinementParameters<f64> {
        let (floor, room) = if self.max_vertices == Self::NO_BUDGET {
            (0.0, 16 * pixels.max(1))
        } else {
            (
                self.min_refine_area,
                self.max_vertices.saturating_sub(boundary),
            )
        };
        let params = RefinementParameters::<f64>::new()
            .with_angle_limit(AngleLimit::from_deg(self.angle_limit_deg))
            .with_min_required_area(floor)
            .with_max_additional_vertices(room);
        match self.max_area {
            Some(a) => params.with_max_allowed_area(a),
            None => params,
        }
    }

    pub(crate) fn validate(&self) -> Result<(), ContourError> {
        let bad = |name, value, expected| {
            Err(ContourError::InvalidOption {
                name,
                value,
                expected,
            })
        };
        if !self.threshold.is_finite() {
            return bad("threshold", self.threshold, "a finite number");
        }
        if self.max_vertices < 3 {
            return bad("max_vertices", self.max_vertices as f64, "at least 3");
        }
        if !(0.0..=34.0).contains(&self.angle_limit_deg) {
            return bad("angle_limit_deg", self.angle_limit_deg, "0 to 34 degrees");
        }
        if !(0.0..=0.07).contains(&self.margin) {
            return bad("margin", self.margin, "0 to 0.07 pixels");
        }
        if !(self.min_refine_area >= 0.0 && self.min_refine_area.is_finite()) {
            return bad(
                "min_refine_area",
                self.min_refine_area,
                "a finite number >= 0",
            );
        }
        if !(self.boundary_share > 0.0 && self.boundary_share <= 1.0) {
            return bad("boundary_share", self.boundary_share, "in (0, 1]");
        }
        if !(self.tolerance >= 0.0 && self.tolerance.is_finite()) {
            return bad("tolerance", self.tolerance, "a finite distance >= 0 pixels");
        }
        if let Some(a) = self.max_area
            && !(a >= 1.0 && a.is_finite())
        {
            // Below a pixel the mesh would be refined past the image's own resolution.
            return bad("max_area", a, "a finite area of at least 1 square pixel");
        }
        Ok(())
    }
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions::DEFAULT
    }
}
