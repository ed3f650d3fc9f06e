//! End-to-end with the library API: load the vendored MNIST, build the small model with the
//! project's recipe, train for a few minutes, evaluate the way the paper does, write meshes.
//!
//! ```text
//! cargo run --release -p meshformer --example train_mnist -- [minutes, default 3]
//! ```

use meshformer::ModelConfig;
use meshformer::export::{to_png, to_svg};
use meshformer::predict;
use meshformer::{Split, VIEW_SIDE, load_mnist};
use meshformer::{TrainConfig, Trainer};
use std::path::Path;
use std::time::Instant;

fn main() -> Result<(), meshformer::Error> {
    let minutes: f64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(3.0);
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/mnist");
    let (train, _) = load_mnist(&data, Split::Train)?;
    let (test, _) = load_mnist(&data, Split::Test)?;

    // The recipe: faces start invisible, AdamW 1e-3 with warm-up and cosine decay, and a
    // small mesh-quality term that keeps the faces small and well shaped.
    let mut config = TrainConfig::shipped(ModelConfig::small());
    config.steps = (minutes * 60.0 * 250.0 / config.batch as f64) as u64; // ~250 samples/s
    let mut trainer = Trainer::new(config)?;

    let t0 = Instant::now();
    while trainer.opt.step < trainer.config.steps && t0.elapsed().as_secs_f64() < minutes * 60.0 {
        let s = trainer.step(&train)?;
        if s.step % 200 == 0 {
            println!(
                "step {:>6}  loss {:.4}  visible faces {:.1}",
                s.step, s.loss, s.visible
            );
        }
    }

    let report = trainer.evaluate(&test.take(1000))?;
    println!(
        "1000 test images: pixel accuracy {:.4}, IoU {:.4}, median f_shape {:.3}, {:.1} faces per mesh",
        report.pixel_accuracy, report.iou, report.f_shape_median, report.triangles_mean
    );

    let out = Path::new("meshes");
    std::fs::create_dir_all(out).map_err(|e| meshformer::Error::Io {
        path: out.into(),
        source: e,
    })?;
    for i in 0..4 {
        let mesh = predict(&trainer.model, &trainer.params, test.image(i))?;
        let write = |name: String, bytes: Vec<u8>| {
            std::fs::write(out.join(&name), bytes).map_err(|e| meshformer::Error::Io {
                path: out.join(name),
                source: e,
            })
        };
        write(
            format!("example_{i}.svg"),
            to_svg(&mesh, test.image(i), VIEW_SIDE, VIEW_SIDE).into_bytes(),
        )?;
        write(
            format!("example_{i}.png"),
            to_png(&mesh, test.image(i), VIEW_SIDE, VIEW_SIDE, 12)?,
        )?;
    }
    println!("wrote meshes/example_{{0..3}}.{{svg,png}}");
    Ok(())
}
