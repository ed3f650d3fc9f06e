//! Inputs shared by the criterion benches: the set-ups of the PyTorch reference benchmark that
//! docs/performance.md compares against.

/// A small deterministic generator (SplitMix64), so benches need no RNG dependency.
#[derive(Debug, Clone)]
pub struct SplitMix(pub u64);

impl SplitMix {
    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z ^ (z >> 31)) as f64 / (1u64 << 63) as f64 / 2.0
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.next_f64().max(1e-300);
        let v = self.next_f64();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// `n` uniform points in `[-0.9, 0.9]²`.
pub fn uniform_points(rng: &mut SplitMix, n: usize) -> Vec<[f64; 2]> {
    (0..n)
        .map(|_| [rng.next_f64() * 1.8 - 0.9, rng.next_f64() * 1.8 - 0.9])
        .collect()
}

/// A 9×9 grid over [-1, 1]² jittered by ±0.3 of its spacing.
pub fn jittered_grid(rng: &mut SplitMix) -> Vec<[f64; 2]> {
    let s = 0.25;
    let mut v = Vec::with_capacity(81);
    for r in 0..9 {
        for c in 0..9 {
            v.push([
                -1.0 + c as f64 * s + (rng.next_f64() - 0.5) * 0.6 * s,
                -1.0 + r as f64 * s + (rng.next_f64() - 0.5) * 0.6 * s,
            ]);
        }
    }
    v
}

/// One mesh: vertices, faces, gate logits.
pub type Mesh = (Vec<[f64; 2]>, Vec<[u32; 3]>, Vec<f64>);

/// The PyTorch reference's rasterizer set-up: Delaunay of 81 uniform points, the first `faces` faces,
/// logits N(0, 1). Returns (vertices, faces, logits) per mesh.
pub fn raster_meshes(batch: usize, faces: usize) -> Vec<Mesh> {
    let mut rng = SplitMix(0);
    (0..batch)
        .map(|_| {
            loop {
                let v = uniform_points(&mut rng, 81);
                let t = soft_delaunay::triangulate(&v).expect("finite points");
                if t.faces().len() >= faces {
                    let f = t.faces()[..faces].to_vec();
                    let l = (0..faces).map(|_| rng.normal()).collect();
                    break (v, f, l);
                }
            }
        })
        .collect()
}
