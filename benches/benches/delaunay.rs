//! Triangulation plus all scores and their backward for 32 sets of 81 points (a jittered
//! 9×9 grid): the PyTorch reference's "Delaunay + kNN" step, and more.

use criterion::{Criterion, criterion_group, criterion_main};
use meshformer_benches::{SplitMix, jittered_grid};
use soft_delaunay::{FaceScores, ScoreOptions, score_batch};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut rng = SplitMix(1);
    let sets: Vec<Vec<[f64; 2]>> = (0..32).map(|_| jittered_grid(&mut rng)).collect();
    let s: Vec<f64> = (0..81 * 81)
        .map(|i| ((i * 7) % 11) as f64 / 11.0 - 0.5)
        .collect();
    let inputs: Vec<(&[[f64; 2]], &[f64])> =
        sets.iter().map(|p| (p.as_slice(), s.as_slice())).collect();
    let mut out: Vec<FaceScores> = Vec::new();
    let mut dp = vec![vec![[0.0; 2]; 81]; 32];
    let mut ds = vec![vec![0.0; 81 * 81]; 32];
    // Like for like with the PyTorch reference's "Delaunay + kNN" step: triangulation and the K + 2
    // nearest neighbours of every vertex, nothing else.
    c.bench_function("delaunay_knn_only_32x81", |b| {
        use rayon::prelude::*;
        b.iter(|| {
            sets.par_iter().for_each(|p| {
                black_box(soft_delaunay::triangulate(p).unwrap());
                black_box(soft_delaunay::nearest_neighbours(p, 10));
            })
        })
    });
    // The two halves of that step, single-threaded, to see where the time goes.
    c.bench_function("triangulate_only_32x81_1thread", |b| {
        b.iter(|| {
            for p in &sets {
                black_box(soft_delaunay::triangulate(p).unwrap());
            }
        })
    });
    c.bench_function("knn10_only_32x81_1thread", |b| {
        b.iter(|| {
            for p in &sets {
                black_box(soft_delaunay::nearest_neighbours(p, 10));
            }
        })
    });
    c.bench_function("delaunay_scores_fwd_bwd_32x81", |b| {
        b.iter(|| {
            use rayon::prelude::*;
            score_batch(&inputs, ScoreOptions::default(), &mut out).unwrap();
            out.par_iter_mut()
                .zip(sets.par_iter())
                .zip(dp.par_iter_mut().zip(ds.par_iter_mut()))
                .for_each(|((fs, p), (a, b2))| {
                    let d = vec![1.0; fs.triangles.len()];
                    fs.backward(p, &d, a, b2).unwrap();
                });
            black_box(&dp);
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
