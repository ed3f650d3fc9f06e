//! Training step (forward, triangulation, render, loss, backward, AdamW) at batch 32 and
//! inference at batch 256, for both presets. `meshformer bench --json` prints the same
//! figures as one JSON object.

use criterion::{Criterion, criterion_group, criterion_main};
use meshformer::predict;
use meshformer::{Model, ModelConfig};
use meshformer::{Split, load_mnist};
use meshformer::{TrainConfig, Trainer};
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/mnist");
    let (images, _) = load_mnist(&dir, Split::Test).unwrap();
    let mut g = c.benchmark_group("model");
    g.sample_size(10);
    for preset in ["small", "paper"] {
        let cfg = ModelConfig::preset(preset).unwrap();
        let mut tc = TrainConfig::recipe(cfg.clone());
        tc.batch = 32;
        tc.train_n = 0;
        let mut t = Trainer::new(tc).unwrap();
        g.bench_function(format!("train_step_b32_{preset}"), |b| {
            b.iter(|| black_box(t.step(&images).unwrap()))
        });
        let model = Model::new(cfg);
        let params = model.init::<f32>(0);
        g.bench_function(format!("infer_b256_{preset}"), |b| {
            b.iter(|| {
                use rayon::prelude::*;
                (0..256).into_par_iter().for_each(|i| {
                    let m = predict(&model, &params, images.image(i)).unwrap();
                    black_box(soft_raster::hard_mask(&m.vertices, &m.faces, None, 28, 28).unwrap());
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
