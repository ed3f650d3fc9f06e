//! The forward pass: patches → encoder → decoder over the template → geometry head.

use super::*;

impl Model {
    /// Splits the view (`VIEW_SIDE²` values, row-major), upsampled bilinearly to the
    /// encoder's side `image` when that is larger, into (tokens × patch²) rows of `out`.
    fn patches_into<T: Real>(&self, view: &[f32], mut out: ndarray::ArrayViewMut2<T>) {
        let (side, ps) = (self.config.image, self.config.patch);
        let per = side / ps;
        let mut fill = |pixel: &dyn Fn(usize) -> f64| {
            for ((t, k), v) in out.indexed_iter_mut() {
                let (pr, pc) = (t / per, t % per);
                let (i, j) = (k / ps, k % ps);
                *v = T::of(pixel((pr * ps + i) * side + pc * ps + j));
            }
        };
        if side == VIEW_SIDE {
            fill(&|i| view[i] as f64);
        } else {
            let src: Vec<f64> = view.iter().map(|&v| v as f64).collect();
            // Both sides were validated with the configuration, so this cannot fail.
            let up = soft_raster::resample_bilinear(&src, VIEW_SIDE, VIEW_SIDE, side, side)
                .unwrap_or_else(|_| vec![0.0; side * side]);
            fill(&|i| up[i]);
        }
    }

    /// Forward pass of one image (its view: `VIEW_SIDE²` values in [0, 1]): a batch of one, with its full
    /// surface matrix.
    pub fn forward<T: Real>(
        &self,
        p: &[T],
        image: &[f32],
    ) -> Result<(MeshOutput<T>, ForwardCache<T>), Error> {
        let (mut outs, cache) = self.forward_batch(p, &[image])?;
        Ok((outs.remove(0), cache))
    }

    /// Forward pass of several images with their full surface matrices, each output owned.
    pub fn forward_batch<T: Real>(
        &self,
        p: &[T],
        images: &[&[f32]],
    ) -> Result<(Vec<MeshOutput<T>>, ForwardCache<T>), Error> {
        let mut cache = ForwardCache::default();
        self.forward_into(p, images, &mut cache)?;
        self.surface_full(p, &mut cache);
        let outs = (0..images.len()).map(|s| cache.output(s)).collect();
        Ok((outs, cache))
    }

    /// Checks a batch: at least one image, each a view of `VIEW_SIDE²` values.
    pub fn check_images(&self, images: &[&[f32]]) -> Result<(), Error> {
        if images.is_empty() {
            return Err(Error::Empty("batch of images"));
        }
        let side = VIEW_SIDE;
        let expected = side * side;
        match images.iter().position(|im| im.len() != expected) {
            Some(index) => Err(Error::ImageSize {
                index,
                got: images[index].len(),
                expected,
                side,
            }),
            None => Ok(()),
        }
    }

    /// The full surface matrix of every sample of the last [`Model::forward_into`], readable
    /// with [`ForwardCache::surface`].
    pub fn surface_full<T: Real>(&self, p: &[T], c: &mut ForwardCache<T>) {
        self.head.surface_full(p, &mut c.head);
    }

    /// S at the given pairs of the last [`Model::forward_into`] (see
    /// [`GeometryHead::surface`]); follow with [`Model::surface_backward`] before the next call.
    pub fn surface<'c, T: Real>(
        &self,
        p: &[T],
        c: &'c mut ForwardCache<T>,
        pairs: &[SurfacePair],
    ) -> &'c [T] {
        self.head.surface(p, &mut c.head, pairs)
    }

    /// Forward pass of several images at once into a reused cache: the vertices (read them
    /// with [`ForwardCache::vertices`]); S follows on demand ([`Model::surface`],
    /// [`Model::surface_full`]). The images' tokens are
    /// stacked row-wise so every linear layer runs as one GEMM over the whole batch (the
    /// attention itself stays per sample); the result equals running [`Model::forward`] on
    /// each image.
    pub fn forward_into<T: Real>(
        &self,
        p: &[T],
        images: &[&[f32]],
        c: &mut ForwardCache<T>,
    ) -> Result<(), Error> {
        self.check_images(images)?;
        self.check_len("parameters", p.len())?;
        let samples = images.len();
        let d = self.config.hidden;
        let tokens = (self.config.image / self.config.patch).pow(2);
        let ps2 = self.config.patch * self.config.patch;
        c.samples = samples;
        ensure(&mut c.patches, samples * tokens, ps2);
        for (img, block) in images.iter().zip(c.patches.exact_chunks_mut((tokens, ps2))) {
            self.patches_into(img, block);
        }
        self.patch_embed.forward(p, c.patches.view(), &mut c.x0);
        let pos = mat(p, self.pos, tokens, d);
        for mut block in c.x0.exact_chunks_mut((tokens, d)) {
            block += &pos;
        }
        c.enc.resize_with(self.enc.len(), Default::default);
        for (i, b) in self.enc.iter().enumerate() {
            let (prev, rest) = c.enc.split_at_mut(i);
            let x = prev.last().map_or(c.x0.view(), |pc| pc.out.view());
            b.forward(p, x, samples, &mut rest[0]);
        }
        let x = c.enc.last().map_or(c.x0.view(), |pc| pc.out.view());
        self.enc_ln.forward(p, x, &mut c.enc_ln);
        // The queries do not depend on the image: embed them once, then tile.
        // In T every pass: a cache may come from another model of the same shape.
        convert_into(&self.features, &mut c.feats);
        convert_into(&self.vert_bias, &mut c.vert_bias);
        self.query_embed.forward(p, c.feats.view(), &mut c.q0);
        let nv = c.q0.nrows();
        ensure(&mut c.q, samples * nv, d);
        for mut block in c.q.exact_chunks_mut((nv, d)) {
            block.assign(&c.q0);
        }
        c.dec.resize_with(self.dec.len(), Default::default);
        for (i, b) in self.dec.iter().enumerate() {
            let (prev, rest) = c.dec.split_at_mut(i);
            let x = prev.last().map_or(c.q.view(), |pc| pc.out.view());
            b.forward(p, x, c.enc_ln.y.view(), samples, &mut rest[0]);
        }
        let x = c.dec.last().map_or(c.q.view(), |pc| pc.out.view());
        self.dec_ln.forward(p, x, &mut c.dec_ln);
        self.head.forward(
            p,
            c.dec_ln.y.view(),
            c.vert_bias.view(),
            samples,
            &mut c.head,
        );
        Ok(())
    }
}

/// `dst = src` converted to `T`, reusing `dst`.
fn convert_into<T: Real>(src: &Array2<f64>, dst: &mut Array2<T>) {
    ensure(dst, src.nrows(), src.ncols());
    ndarray::Zip::from(dst)
        .and(src)
        .for_each(|d, &s| *d = T::of(s));
}
