//! Soft rasterizer forward + backward (with the soft IoU loss) of 32 meshes of 140 faces at
//! 56×56: the same set-up as the PyTorch reference benchmark's raster case (docs/performance.md).

use criterion::{Criterion, criterion_group, criterion_main};
use meshformer_benches::raster_meshes;
use soft_raster::{
    MeshGrad, SoftMesh, SoftOptions, SoftRaster, backward_batch, forward_batch, soft_iou_backward,
};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let meshes = raster_meshes(32, 140);
    let target: Vec<f64> = (0..56 * 56)
        .map(|i| if (i / 56 + i % 56) % 7 < 3 { 1.0 } else { 0.0 })
        .collect();
    for (name, eps) in [("culled_eps1e-4", 1e-4), ("dense_eps0", 0.0)] {
        let opts = SoftOptions::DEFAULT.with_epsilon(eps);
        let mut rasters: Vec<SoftRaster> =
            (0..32).map(|_| SoftRaster::new(opts).unwrap()).collect();
        let views: Vec<SoftMesh> = meshes
            .iter()
            .map(|(v, f, l)| SoftMesh {
                vertices: v,
                faces: f,
                logits: l,
            })
            .collect();
        let mut grads: Vec<MeshGrad> = Vec::new();
        let mut d_images = vec![vec![0.0; 56 * 56]; 32];
        forward_batch(&mut rasters, &views).unwrap();
        let pairs: usize = rasters.iter().map(|r| r.pair_count()).sum();
        let visited: usize = rasters.iter().map(|r| r.visited_count()).sum();
        eprintln!(
            "{name}: {pairs} face-pixel pairs kept, {visited} evaluated, of {} (32 x 140 x 3136)",
            32 * 140 * 3136
        );
        c.bench_function(&format!("raster_fwd_bwd_32x140_56_{name}"), |b| {
            b.iter(|| {
                forward_batch(&mut rasters, &views).unwrap();
                for (r, d) in rasters.iter().zip(d_images.iter_mut()) {
                    soft_iou_backward(r.image(), &target, -1.0 / 32.0, d).unwrap();
                }
                let refs: Vec<&[f64]> = d_images.iter().map(|d| d.as_slice()).collect();
                backward_batch(&mut rasters, &refs, &mut grads).unwrap();
                black_box(&grads);
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
