//! Quality metrics and topology for 10,000 meshes of ~150 triangles.

use criterion::{Criterion, criterion_group, criterion_main};
use mesh_metrics::MeshReport;
use meshformer_benches::{SplitMix, jittered_grid};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut rng = SplitMix(2);
    type Mesh = (Vec<[f64; 2]>, Vec<[u32; 3]>);
    let meshes: Vec<Mesh> = (0..10_000)
        .map(|_| {
            let v = jittered_grid(&mut rng);
            let f = soft_delaunay::triangulate(&v).unwrap().faces().to_vec();
            (v, f)
        })
        .collect();
    let tris: usize = meshes.iter().map(|m| m.1.len()).sum();
    eprintln!(
        "{} meshes, {:.1} triangles each",
        meshes.len(),
        tris as f64 / meshes.len() as f64
    );
    let mut g = c.benchmark_group("metrics");
    g.sample_size(10);
    g.bench_function("mesh_report_10000_meshes", |b| {
        b.iter(|| {
            for (v, f) in &meshes {
                black_box(MeshReport::new(v, f).unwrap());
            }
        })
    });
    g.bench_function("mesh_report_10000_meshes_rayon", |b| {
        use rayon::prelude::*;
        b.iter(|| {
            meshes.par_iter().for_each(|(v, f)| {
                black_box(MeshReport::new(v, f).unwrap());
            })
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
