//! `meshformer eval`.

use crate::error::Result;
use clap::Args;
use meshformer::Method;
use meshformer::data::{load_idx_images, load_pair};
use meshformer::evaluate_method;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// IDX image file (raw or gzipped).
    #[arg(long, default_value = "data/mnist/t10k-images-idx3-ubyte.gz")]
    images: PathBuf,
    /// IDX label file; its count must match the images'.
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Model: `small`, `fine`, `fine33` or `fine33-2h` (built in) or a model file's path
    /// (default: small).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Only the first N images.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    limit: Option<u64>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    mesher: crate::common::MesherArgs,
    /// Upsample every image bilinearly by this factor first (metrics at the new size): how
    /// the methods do on larger images with the same vertex budget.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    upsample: u32,
    /// Write the f_shape histogram (paper Figure 8) to this PNG.
    #[arg(long)]
    histogram: Option<PathBuf>,
    /// Overwrite the histogram if it exists.
    #[arg(long)]
    force: bool,
}

pub fn run(a: EvalArgs) -> Result<()> {
    if let Some(h) = &a.histogram {
        crate::common::refuse_overwrite(h, a.force)?;
    }
    let images = match &a.labels {
        Some(l) => load_pair(&crate::common::vendored(&a.images)?, l)?.0,
        None => load_idx_images(&crate::common::vendored(&a.images)?)?,
    };
    let images = match a.limit {
        Some(n) => images.take(n as usize),
        None => images,
    };
    let images = if a.upsample > 1 {
        meshformer::data::upsample(&images, a.upsample as usize)?
    } else {
        images
    };
    let settings = a.mesher.settings();
    let r = if a.mesher.method == Method::Model {
        let (model, params) = crate::common::load_model(a.model.as_ref())?;
        evaluate_method(Some((&model, &params)), &images, &settings)?
    } else {
        evaluate_method(None, &images, &settings)?
    };
    if let Some(h) = &a.histogram {
        meshformer::plot::histogram_png(&r.shapes, h)?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "method {}\nimages {}\npixel accuracy {:.4} (at twice the resolution: {:.4})\nIoU {:.4} (mean per image {:.4})\nf_shape median {:.3} (5th percentile {:.3}, mean {:.3})\ntriangles per mesh {:.1}\nvertices per mesh {:.1}\ngenus match {:.3}\nseconds {:.1} ({:.2} ms per image)",
            r.method,
            r.images,
            r.pixel_accuracy,
            r.pixel_accuracy_56,
            r.iou,
            r.iou_mean,
            r.f_shape_median,
            r.f_shape_p05,
            r.f_shape_mean,
            r.triangles_mean,
            r.vertices_mean,
            r.genus_match,
            r.seconds,
            r.ms_per_image
        );
    }
    Ok(())
}
