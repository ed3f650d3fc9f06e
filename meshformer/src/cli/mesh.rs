//! `meshformer mesh`.

use clap::Args;
use meshformer::Error;
use meshformer::checkpoint::write_atomic;
use meshformer::data::{load_idx_images, load_picture};
use meshformer::eval::predict;
use meshformer::export::{to_json, to_obj, to_png, to_svg};
use meshformer::pipeline::LossConfig;
use meshformer::refine::{RefineConfig, refine};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct MeshArgs {
    /// Images: PNG/JPEG files (brought into MNIST's 28×28 form) or IDX image files.
    #[arg(required = true)]
    images: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "meshes")]
    out: PathBuf,
    /// Comma-separated formats: svg, png, obj, json.
    #[arg(long, default_value = "svg,png,obj,json", value_delimiter = ',')]
    format: Vec<String>,
    /// Model file (default: the shipped model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Steps of per-image refinement of the predicted vertices and S (0: none).
    #[arg(long, default_value_t = 0)]
    refine: usize,
    /// At most this many images from each IDX file.
    #[arg(long, default_value_t = 16)]
    limit: usize,
    /// Picture pixels per image pixel in PNG output.
    #[arg(long, default_value_t = 12)]
    scale: u32,
}

fn is_idx(path: &Path) -> Result<bool, Error> {
    use std::io::Read;
    let mut head = [0u8; 4];
    let mut f = std::fs::File::open(path).map_err(|e| Error::Io {
        path: path.into(),
        source: e,
    })?;
    let n = f.read(&mut head).map_err(|e| Error::Io {
        path: path.into(),
        source: e,
    })?;
    // Gzip (an IDX .gz) or a raw IDX header (two zero bytes, type 0x08).
    Ok(n >= 2
        && ((head[0] == 0x1f && head[1] == 0x8b)
            || (n == 4 && head[0] == 0 && head[1] == 0 && head[2] == 8)))
}

pub fn run(a: MeshArgs) -> Result<(), Error> {
    for f in &a.format {
        if !["svg", "png", "obj", "json"].contains(&f.as_str()) {
            return Err(Error::Invalid(format!(
                "unknown format {f:?} (svg, png, obj, json)"
            )));
        }
    }
    let (model, params) = super::load_model(a.model.as_ref())?;
    let mut jobs: Vec<(String, Vec<f32>)> = Vec::new();
    for path in &a.images {
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("image")
            .trim_end_matches(".idx3-ubyte")
            .to_string();
        if is_idx(path)? {
            let im = load_idx_images(path)?;
            if im.rows != 28 || im.cols != 28 {
                return Err(Error::Invalid(format!(
                    "{}: images are {}x{}, expected 28x28",
                    path.display(),
                    im.rows,
                    im.cols
                )));
            }
            for i in 0..im.count.min(a.limit) {
                jobs.push((format!("{stem}_{i}"), im.image(i).to_vec()));
            }
        } else {
            jobs.push((stem, load_picture(path)?));
        }
    }
    std::fs::create_dir_all(&a.out).map_err(|e| Error::Io {
        path: a.out.clone(),
        source: e,
    })?;
    for (name, img) in &jobs {
        let mut mesh = predict(&model, &params, img)?;
        if a.refine > 0 {
            let cfg = RefineConfig {
                steps: a.refine,
                ..RefineConfig::default()
            };
            mesh = refine(&mesh, img, &LossConfig::default(), cfg)?;
        }
        for f in &a.format {
            let path = a.out.join(format!("{name}.{f}"));
            let bytes = match f.as_str() {
                "svg" => to_svg(&mesh, img).into_bytes(),
                "png" => to_png(&mesh, img, a.scale)?,
                "obj" => to_obj(&mesh).into_bytes(),
                _ => to_json(&mesh).into_bytes(),
            };
            write_atomic(&path, &bytes)?;
        }
        println!(
            "{name}: {} vertices, {} visible faces",
            mesh.vertices.len(),
            mesh.faces.len()
        );
    }
    println!("wrote {} meshes to {}", jobs.len(), a.out.display());
    Ok(())
}
