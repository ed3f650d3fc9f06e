//! `meshformer demo`: the shipped model end to end on the vendored test set — evaluation
//! numbers, a few meshes and a gallery — offline, on a fresh clone.

use crate::error::Result;
use clap::Args;
use clap::builder::TypedValueParser;
use meshformer::Error;
use meshformer::evaluate;
use meshformer::export::{to_json, to_png, to_svg};
use meshformer::files::write_atomic;
use meshformer::predict;
use meshformer::{Split, VIEW_SIDE, load_mnist};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Evaluate on the first N test images.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(1..).map(|v| v as usize))]
    images: usize,
    /// Output directory.
    #[arg(long, default_value = "demo")]
    out: PathBuf,
    /// Model: `small`, `fine`, `fine33` or `fine33-2h` (built in) or a model file's path
    /// (default: small).
    #[arg(long)]
    model: Option<PathBuf>,
}

pub fn run(a: DemoArgs) -> Result<()> {
    let (model, params) = crate::common::load_model(a.model.as_ref())?;
    let (test, _) = load_mnist(
        &crate::common::vendored(std::path::Path::new("data/mnist"))?,
        Split::Test,
    )?;
    let subset = test.take(a.images);
    let r = evaluate(&model, &params, &subset)?;
    println!(
        "{} test images: pixel accuracy {:.4} (all-background would score {:.4}), IoU {:.4}, median f_shape {:.3}, {:.1} faces per mesh, genus match {:.3} ({:.1} s)",
        r.images,
        r.pixel_accuracy,
        background_accuracy(&subset.data),
        r.iou,
        r.f_shape_median,
        r.triangles_mean,
        r.genus_match,
        r.seconds
    );
    std::fs::create_dir_all(&a.out).map_err(|e| Error::Io {
        path: a.out.clone(),
        source: e,
    })?;
    for i in 0..8.min(subset.count) {
        let img = subset.image(i);
        // The model's mesh as every other command writes it: its own small features dropped
        // and its own boundary smoothing.
        let mesh = predict(&model, &params, img)?
            .without_small_features(model.config.min_feature, VIEW_SIDE, VIEW_SIDE)?
            .with_smoothed_boundary(model.config.smooth_boundary)?;
        write_atomic(
            &a.out.join(format!("digit_{i}.svg")),
            to_svg(&mesh, img, VIEW_SIDE, VIEW_SIDE).as_bytes(),
        )?;
        write_atomic(
            &a.out.join(format!("digit_{i}.png")),
            &to_png(&mesh, img, VIEW_SIDE, VIEW_SIDE, 12)?,
        )?;
        write_atomic(
            &a.out.join(format!("digit_{i}.json")),
            to_json(&mesh, VIEW_SIDE, VIEW_SIDE).as_bytes(),
        )?;
    }
    crate::gallery::gallery(&model, &params, &subset, 0, 6, &a.out.join("gallery.png"))?;
    println!(
        "wrote {}/digit_{{0..7}}.{{svg,png,json}} and {}/gallery.png",
        a.out.display(),
        a.out.display()
    );
    Ok(())
}

fn background_accuracy(pixels: &[f32]) -> f64 {
    pixels.iter().filter(|&&v| v < 0.5).count() as f64 / pixels.len().max(1) as f64
}
