//! The backward pass over the forward's spans: prefix/suffix products per lane, the distance
//! gradient per lane, per-face partial sums.

use super::*;

impl SoftRaster {
    /// Backward pass of the last forward: given `∂L/∂I` (one value per pixel), writes
    /// `∂L/∂vertices` and `∂L/∂logits` (overwriting both).
    ///
    /// ```
    /// use soft_raster::{RasterError, SoftOptions, SoftRaster};
    /// let mut r = SoftRaster::new(SoftOptions::DEFAULT.with_size(8, 8).with_sigma(0.05))?;
    /// let (mut dv, mut dl) = (vec![[0.0; 2]; 3], vec![0.0]);
    /// assert_eq!(r.backward(&[0.0; 64], &mut dv, &mut dl), Err(RasterError::NoForward));
    /// // ∂(ΣI)/∂x of the right corner against a central difference.
    /// let v = [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]];
    /// r.forward(&v, &[[0, 1, 2]], &[2.0])?;
    /// r.backward(&[1.0; 64], &mut dv, &mut dl)?;
    /// let mut total = |x: f64| -> Result<f64, RasterError> {
    ///     let w = [v[0], [x, -0.5], v[2]];
    ///     Ok(r.forward(&w, &[[0, 1, 2]], &[2.0])?.iter().sum())
    /// };
    /// let e = 1e-6;
    /// let fd = (total(0.5 + e)? - total(0.5 - e)?) / (2.0 * e);
    /// assert!((fd - dv[1][0]).abs() < 1e-5 * (1.0 + fd.abs()));
    /// # Ok::<(), RasterError>(())
    /// ```
    pub fn backward(
        &mut self,
        d_image: &[f64],
        d_vertices: &mut [Point],
        d_logits: &mut [f64],
    ) -> Result<(), RasterError> {
        if !self.has_forward {
            return Err(RasterError::NoForward);
        }
        let npix = self.opts.width * self.opts.height;
        check_len("d_image", npix, d_image.len())?;
        check_len("d_vertices", self.vertices.len(), d_vertices.len())?;
        check_len("d_logits", self.logits.len(), d_logits.len())?;
        if let Some((index, &value)) = d_image.iter().enumerate().find(|(_, g)| !g.is_finite()) {
            return Err(RasterError::NonFiniteImageGradient { index, value });
        }
        d_vertices.fill([0.0; 2]);
        d_logits.fill(0.0);
        self.d_image.clear();
        self.d_image.extend_from_slice(d_image);
        self.d_image.resize(npix + LANES, 0.0);
        self.backward_spans(d_vertices, d_logits);
        Ok(())
    }

    dispatched! {
        /// [`SoftRaster::backward_lanes`] with the CPU's vector extension.
        fn backward_spans(&mut self, d_vertices: &mut [Point], d_logits: &mut [f64]) => backward_lanes on backward_isa
    }

    /// The backward's sweeps over the spans.
    #[inline(always)]
    fn backward_lanes(&mut self, d_vertices: &mut [Point], d_logits: &mut [f64]) {
        let (w, npix) = (self.opts.width, self.opts.width * self.opts.height);
        let inv_sigma = 1.0 / self.opts.sigma;
        let squared = self.opts.distance == DistanceMode::SignedSquared;
        // Π_k = ∏_{m≠k}(1 − α_m) = prefix_k · suffix_k over each pixel's pairs in span order:
        // prefixes in a forward sweep, suffixes in the reverse sweep, one running product per
        // pixel each (no division by 1 − α_k).
        self.run.clear();
        self.run.resize(npix + LANES, 1.0);
        let mut prefix = std::mem::take(&mut self.prefix);
        prefix.clear();
        self.transmittance(Some(&mut prefix));
        self.prefix = prefix;
        self.run.fill(1.0);
        // Per face (spans come face by face): ∂L/∂logit and ∂L/∂(its three vertices), one
        // partial sum per lane, added to the outputs when the face changes.
        let mut face = usize::MAX;
        let mut tri = Prepared::new([[0.0; 2]; 3]);
        let mut d_logit = [0.0; LANES];
        let mut d_tri = [[0.0; LANES]; 6];
        for (s, prefix) in self.spans.iter().zip(&self.prefix).rev() {
            let k = s.face as usize;
            if k != face {
                self.flush(face, &mut d_logit, &mut d_tri, d_vertices, d_logits);
                face = k;
                if let Some(f) = self.oriented[k] {
                    tri = Prepared::new(f.map(|i| self.vertices[i as usize]));
                }
            }
            let g = self.gates[k];
            let p = s.pixel(w);
            let suffix = *lanes(&self.run, p);
            *lanes_mut(&mut self.run, p) = mul_one_minus(suffix, g, &s.cover);
            let gi = *lanes(&self.d_image, p);
            let (cover, prefix, dist) = (s.cover, *prefix, s.d);
            let mut d_d = [0.0; LANES];
            for l in 0..LANES {
                let pk = cover[l];
                // ∂I/∂α_k = Π_k; ∂α/∂logit = g(1 − g)·p_k; ∂α/∂d = −g·p_k(1 − p_k)/σ.
                let d_alpha = gi[l] * prefix[l] * suffix[l];
                d_logit[l] += d_alpha * g * (1.0 - g) * pk;
                let dd = -d_alpha * g * pk * (1.0 - pk) * inv_sigma;
                // D = d·|d| ⇒ ∂D/∂d = 2|d|.
                d_d[l] = if squared {
                    dd * 2.0 * dist[l].abs()
                } else {
                    dd
                };
            }
            let x = lanes(&self.xs, s.col as usize);
            let near = DistanceLanes {
                d: s.d,
                edge: s.edge.map(f64::from),
            };
            let gv = tri.distance_grad_lanes(x, self.ys[s.row as usize], &near);
            for (acc, g) in d_tri.iter_mut().zip(&gv) {
                for l in 0..LANES {
                    acc[l] += d_d[l] * g[l];
                }
            }
        }
        self.flush(face, &mut d_logit, &mut d_tri, d_vertices, d_logits);
    }

    /// Adds one face's per-lane partial sums to the gradients and clears them.
    fn flush(
        &self,
        face: usize,
        d_logit: &mut [f64; LANES],
        d_tri: &mut [[f64; LANES]; 6],
        d_vertices: &mut [Point],
        d_logits: &mut [f64],
    ) {
        let Some(Some(f)) = self.oriented.get(face) else {
            return;
        };
        d_logits[face] += d_logit.iter().sum::<f64>();
        for (m, &vi) in f.iter().enumerate() {
            let dv = &mut d_vertices[vi as usize];
            dv[0] += d_tri[2 * m].iter().sum::<f64>();
            dv[1] += d_tri[2 * m + 1].iter().sum::<f64>();
        }
        *d_logit = [0.0; LANES];
        *d_tri = [[0.0; LANES]; 6];
    }
}
