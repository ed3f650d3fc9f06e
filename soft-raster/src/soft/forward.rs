//! The forward pass: visited spans, their coverage, the per-pixel face limit and the image.

use super::*;
use crate::logistic::{sigmoid, sigmoid_lanes};
use crate::validate_mesh;

impl SoftRaster {
    /// Renders `faces` of `vertices` with one gate logit per face. Returns the image.
    ///
    /// ```
    /// use soft_raster::{RasterError, SoftOptions, SoftRaster};
    /// let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(8, 8))?;
    /// let v = [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]];
    /// // A closed gate (very negative logit) shows nothing.
    /// assert!(r.forward(&v, &[[0, 1, 2]], &[-30.0])?.iter().all(|&p| p < 1e-9));
    /// assert!(matches!(r.forward(&v, &[[0, 1, 3]], &[0.0]), Err(RasterError::FaceIndexOutOfRange { .. })));
    /// # Ok::<(), RasterError>(())
    /// ```
    pub fn forward(
        &mut self,
        vertices: &[Point],
        faces: &[Face],
        logits: &[f64],
    ) -> Result<&[f64], RasterError> {
        validate_mesh(vertices, faces)?;
        if logits.len() != faces.len() {
            return Err(RasterError::LengthMismatch {
                what: "logits",
                expected: faces.len(),
                got: logits.len(),
            });
        }
        if let Some((index, &value)) = logits.iter().enumerate().find(|(_, l)| !l.is_finite()) {
            return Err(RasterError::NonFiniteLogit { index, value });
        }
        let npix = self.opts.width * self.opts.height;
        self.has_forward = false;
        self.vertices.clear();
        self.vertices.extend_from_slice(vertices);
        self.logits.clear();
        self.logits.extend_from_slice(logits);
        self.gates.clear();
        self.gates.extend(logits.iter().map(|&l| sigmoid(l)));
        self.oriented.clear();
        self.oriented
            .extend(faces.iter().map(|f| orient(vertices, *f)));
        self.spans.clear();
        self.visited = 0;
        self.run.clear();
        self.run.resize(npix + LANES, 1.0);
        // Transmittance ∏(1 − α) per pixel (in `run`), then I = 1 − transmittance. The spans
        // stay in face order: a product only needs each pixel's factors in a fixed order.
        // Without a face limit the rasterizer multiplies each span in as it goes; with one,
        // the limit first drops lanes, and the products follow.
        self.rasterize();
        if let Some(k) = self.opts.max_faces_per_pixel {
            self.keep_largest(k);
            self.transmittance(None);
        }
        self.image.clear();
        self.image.extend(self.run[..npix].iter().map(|t| 1.0 - t));
        self.has_forward = true;
        Ok(&self.image)
    }

    dispatched! {
        /// [`SoftRaster::rasterize_lanes`] with the CPU's vector extension.
        fn rasterize(&mut self) => rasterize_lanes on forward_isa
    }

    /// The visited spans of every face, with their coverage (the forward's inner loops).
    #[inline(always)]
    fn rasterize_lanes(&mut self) {
        let (w, h) = (self.opts.width, self.opts.height);
        let (eps, sigma, mode) = (self.opts.epsilon, self.opts.sigma, self.opts.distance);
        let inv_sigma = 1.0 / sigma;
        // Without a face limit every kept pair counts, so the transmittance is multiplied in
        // right here, while the span is in registers.
        let fused = self.opts.max_faces_per_pixel.is_none();
        for (k, face) in self.oriented.iter().enumerate() {
            let Some(f) = face else { continue };
            let g = self.gates[k];
            if eps > 0.0 && g < eps {
                continue;
            }
            let v = f.map(|i| self.vertices[i as usize]);
            let tri = Prepared::new(v);
            // α ≥ ε ⇔ sigmoid(−D/σ) ≥ ε/g ⇔ D ≤ σ·ln(g/ε − 1) = D_cut, with D the distance
            // in the mode's units; the growth of the bounding box is D_cut as a length.
            let dcut = if eps > 0.0 {
                sigma * (g / eps - 1.0).ln()
            } else {
                f64::INFINITY
            };
            let grow = match mode {
                DistanceMode::Euclidean => dcut.max(0.0),
                DistanceMode::SignedSquared => dcut.max(0.0).sqrt(),
            };
            // Widened a little, so that rounding in the spans below never drops a pixel that
            // the exact test on α would keep (the extra pixels are culled by that test).
            let grow = grow * (1.0 + 1e-12) + 1e-12;
            let (r0, r1) = pixel_range(
                v[0][1].min(v[1][1]).min(v[2][1]) - grow,
                v[0][1].max(v[1][1]).max(v[2][1]) + grow,
                h,
            );
            for r in r0..r1 {
                let y = self.ys[r];
                // Columns within `grow` of the triangle's part in the band y ± grow.
                let Some((x0, x1)) = tri.band_span(y - grow, y + grow) else {
                    continue;
                };
                let (c0, c1) = pixel_range(x0 - grow, x1 + grow, w);
                self.visited += c1 - c0;
                for col in (c0..c1).step_by(LANES) {
                    // `xs` is padded, so the lanes past `c1` read valid centres; they are
                    // dropped below like culled pairs.
                    let x: &[f64; LANES] = lanes(&self.xs, col);
                    let near = tri.distance_lanes(x, y);
                    let mut z = [0.0; LANES];
                    for (z, &d) in z.iter_mut().zip(&near.d) {
                        *z = -coverage_distance(mode, d) * inv_sigma;
                    }
                    let mut cover = sigmoid_lanes(&z);
                    let live = c1 - col;
                    for (l, c) in cover.iter_mut().enumerate() {
                        let alpha = g * *c;
                        let keep = l < live && alpha >= eps && alpha > 0.0;
                        *c = if keep { *c } else { 0.0 };
                    }
                    if cover.iter().any(|&c| c > 0.0) {
                        if fused {
                            let p = r * w + col;
                            *lanes_mut(&mut self.run, p) =
                                mul_one_minus(*lanes(&self.run, p), g, &cover);
                        }
                        self.spans.push(Span {
                            face: k as u32,
                            row: r as u16,
                            col: col as u16,
                            cover,
                            d: near.d,
                            edge: near.edge.map(|e| e as u8),
                        });
                    }
                }
            }
        }
    }

    /// Keeps, per pixel, the `k` pairs with the largest α (ties to the lower face index) by
    /// dropping the others' lanes.
    fn keep_largest(&mut self, k: usize) {
        let w = self.opts.width;
        self.ranked.clear();
        for (si, s) in self.spans.iter().enumerate() {
            let g = self.gates[s.face as usize];
            for (l, &c) in s.cover.iter().enumerate() {
                if c > 0.0 {
                    self.ranked.push(Ranked {
                        pixel: (s.pixel(w) + l) as u32,
                        face: s.face,
                        alpha: g * c,
                        span: si as u32,
                        lane: l as u8,
                    });
                }
            }
        }
        self.ranked.sort_unstable_by(|a, b| {
            a.pixel
                .cmp(&b.pixel)
                .then(b.alpha.total_cmp(&a.alpha))
                .then(a.face.cmp(&b.face))
        });
        let mut rank = 0;
        let mut pixel = u32::MAX;
        for e in &self.ranked {
            rank = if e.pixel == pixel { rank + 1 } else { 1 };
            pixel = e.pixel;
            if rank > k {
                self.spans[e.span as usize].cover[e.lane as usize] = 0.0;
            }
        }
    }
}
