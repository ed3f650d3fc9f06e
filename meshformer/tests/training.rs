//! Training behaviour: overfitting one batch, determinism, exact resume, checkpoints.

use meshformer::Images;
use meshformer::ModelConfig;
use meshformer::checkpoint;
use meshformer::{TrainConfig, Trainer};

/// Four blob-like 28×28 images.
fn images() -> Images {
    let mut data = Vec::new();
    for k in 0..4 {
        let (cx, cy, r) = (10.0 + 2.0 * k as f32, 14.0 - k as f32, 5.0 + k as f32);
        for i in 0..784 {
            let (y, x) = ((i / 28) as f32, (i % 28) as f32);
            let d = ((x - cx).powi(2) + (y - cy).powi(2)).sqrt();
            data.push((r - d).clamp(0.0, 1.0));
        }
    }
    Images {
        count: 4,
        rows: 28,
        cols: 28,
        data,
    }
}

fn config(threads: usize) -> TrainConfig {
    let mut model = ModelConfig::tiny();
    model.grid = 5;
    let mut c = TrainConfig::recipe(model);
    c.batch = 4;
    c.steps = 200;
    c.warmup = 0;
    c.lr = 1e-2;
    c.threads = threads;
    c.train_n = 0;
    c
}

#[test]
fn one_batch_overfits() {
    let imgs = images();
    let mut t = Trainer::new(config(2)).unwrap();
    let first = t.step(&imgs).unwrap().loss;
    let mut last = first;
    for _ in 0..80 {
        last = t.step(&imgs).unwrap().loss;
    }
    // Faces start invisible (loss ≈ 0.96); the model must learn to switch them on.
    assert!(first > 0.9, "{first}");
    assert!(last < first - 0.25, "loss {first} -> {last}");
}

#[test]
fn same_seed_and_threads_give_bit_identical_losses() {
    let imgs = images();
    let run = || {
        let mut t = Trainer::new(config(2)).unwrap();
        (0..5)
            .map(|_| t.step(&imgs).unwrap().loss.to_bits())
            .collect::<Vec<_>>()
    };
    assert_eq!(run(), run());
}

#[test]
fn any_thread_count_trains_the_same_bits_and_shards_are_what_fixes_them() {
    let imgs = images();
    let run = |threads: usize, shards: usize| {
        let mut c = config(threads);
        c.shards = shards;
        let mut t = Trainer::new(c).unwrap();
        let losses: Vec<u64> = (0..5)
            .map(|_| t.step(&imgs).unwrap().loss.to_bits())
            .collect();
        (losses, t.params, t.opt.m, t.opt.v)
    };
    let reference = run(1, 4);
    for threads in [2, 3, 4, 8] {
        assert!(
            run(threads, 4) == reference,
            "{threads} threads differ from 1"
        );
    }
    // Another shard count groups the samples differently: a (slightly) different run.
    assert!(
        run(2, 2).1 != reference.1,
        "shards do not change the arithmetic"
    );
}

#[test]
fn resume_continues_exactly() {
    let imgs = images();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ck.safetensors");
    let mut straight = Trainer::new(config(2)).unwrap();
    for _ in 0..6 {
        straight.step(&imgs).unwrap();
    }
    let mut first = Trainer::new(config(2)).unwrap();
    for _ in 0..3 {
        first.step(&imgs).unwrap();
    }
    first.save(&path).unwrap();
    drop(first);
    let mut resumed = Trainer::resume(&path).unwrap();
    assert_eq!(resumed.opt.step, 3);
    for _ in 0..3 {
        resumed.step(&imgs).unwrap();
    }
    assert_eq!(straight.params, resumed.params);
    assert_eq!(straight.opt.m, resumed.opt.m);
}

#[test]
fn corrupt_checkpoints_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ck.safetensors");
    let t = Trainer::new(config(1)).unwrap();
    t.save(&path).unwrap();
    let good = std::fs::read(&path).unwrap();
    let loaded = checkpoint::parse(&path, &good).unwrap();
    assert_eq!(loaded.params, t.params);
    assert!(path.with_extension("json").exists());
    for (name, bytes) in [
        ("truncated", good[..good.len() / 2].to_vec()),
        ("empty", Vec::new()),
        ("garbage", b"hello world, this is not a checkpoint".to_vec()),
        ("header flipped", {
            let mut b = good.clone();
            b[12] ^= 0x55;
            b
        }),
    ] {
        let e = checkpoint::parse(&path, &bytes);
        assert!(e.is_err(), "{name} loaded");
        assert!(
            e.unwrap_err().to_string().contains("bad checkpoint"),
            "{name}"
        );
    }
    assert!(checkpoint::load(&dir.path().join("none.safetensors")).is_err());
}
