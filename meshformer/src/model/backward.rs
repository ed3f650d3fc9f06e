//! The backward pass, in reverse order of [`Model::forward_into`].

use super::*;

impl Model {
    /// Backward of the last [`Model::surface`] from `∂L/∂S` at its pairs; the gradient
    /// reaches the rest of the model in [`Model::backward`].
    ///
    /// # Errors
    /// [`Error::Invalid`] if `d_pairs` does not hold one value per pair of that call, or
    /// `p` or `grads` is not one value per parameter.
    pub fn surface_backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut ForwardCache<T>,
        d_pairs: &[T],
    ) -> Result<(), Error> {
        self.check_parameters(p, grads)?;
        let pairs = c.head.pair_count();
        if d_pairs.len() != pairs {
            return Err(Error::Length {
                what: "S gradients",
                got: d_pairs.len(),
                expected: pairs,
                of: "pairs of the last Model::surface",
            });
        }
        self.head.surface_backward(p, grads, &mut c.head, d_pairs);
        Ok(())
    }

    /// [`Model::surface_full`] and its backward from a dense `∂L/∂S` (samples·n × n).
    pub fn surface_full_backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut ForwardCache<T>,
        dsurface: ArrayView2<T>,
    ) -> Result<(), Error> {
        self.check_parameters(p, grads)?;
        let want = (
            c.head.verts.nrows(),
            c.head.verts.nrows() / c.samples.max(1),
        );
        if dsurface.dim() != want {
            return Err(Error::Shape {
                what: "∂L/∂S",
                got: dsurface.dim(),
                expected: want,
                layout: "samples·n × n",
            });
        }
        self.head
            .surface_full_backward(p, grads, &mut c.head, dsurface);
        Ok(())
    }

    /// Backward of the last [`Model::forward_into`] from `∂L/∂vertices` (samples·n × 2, the
    /// per-sample gradients stacked in the order of the forward's images) and the S
    /// gradients given to [`Model::surface_backward`] since; adds into `grads`.
    ///
    /// # Errors
    /// [`Error::Invalid`] if `d_vertices` is not `samples·n × 2` for the last forward pass, or
    /// `p` or `grads` is not one value per parameter.
    pub fn backward<T: Real>(
        &self,
        p: &[T],
        grads: &mut [T],
        c: &mut ForwardCache<T>,
        d_vertices: ArrayView2<T>,
    ) -> Result<(), Error> {
        self.check_parameters(p, grads)?;
        if c.samples == 0 {
            return Err(Error::NoForward("Model::backward"));
        }
        if d_vertices.dim() != c.head.verts.dim() {
            return Err(Error::Shape {
                what: "∂L/∂vertices",
                got: d_vertices.dim(),
                expected: c.head.verts.dim(),
                layout: "samples·n × 2",
            });
        }
        let dyq = self.head.backward(p, grads, &mut c.head, d_vertices);
        self.dec_ln.backward(p, grads, &mut c.dec_ln, dyq);
        ensure(&mut c.dmem, c.enc_ln.y.nrows(), c.enc_ln.y.ncols());
        c.dmem.fill(T::zero());
        for i in (0..self.dec.len()).rev() {
            let (head, tail) = c.dec.split_at_mut(i + 1);
            let dy = tail.first().map_or(c.dec_ln.dx.view(), |nc| nc.dx.view());
            self.dec[i].backward(p, grads, &mut head[i], c.enc_ln.y.view(), dy, &mut c.dmem);
        }
        let dq = c.dec.first().map_or(c.dec_ln.dx.view(), |fc| fc.dx.view());
        // The tiled query embedding: its gradient is the sum over samples.
        let nv = c.q0.nrows();
        ensure(&mut c.dq0, nv, dq.ncols());
        c.dq0.fill(T::zero());
        for block in dq.exact_chunks((nv, dq.ncols())) {
            c.dq0 += &block;
        }
        self.query_embed
            .backward_params(grads, c.feats.view(), c.dq0.view());
        self.enc_ln.backward(p, grads, &mut c.enc_ln, c.dmem.view());
        for i in (0..self.enc.len()).rev() {
            let (head, tail) = c.enc.split_at_mut(i + 1);
            let dy = tail.first().map_or(c.enc_ln.dx.view(), |nc| nc.dx.view());
            self.enc[i].backward(p, grads, &mut head[i], dy);
        }
        let dx = c.enc.first().map_or(c.enc_ln.dx.view(), |fc| fc.dx.view());
        let tokens = dx.nrows() / c.samples;
        let d = dx.ncols();
        for block in dx.exact_chunks((tokens, d)) {
            for (gp, v) in grads[self.pos..self.pos + tokens * d]
                .iter_mut()
                .zip(block.iter())
            {
                *gp += *v;
            }
        }
        self.patch_embed
            .backward_params(grads, c.patches.view(), dx);
        Ok(())
    }
}
