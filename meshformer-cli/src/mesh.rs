//! `meshformer mesh`: the library's route (`export::read_inputs`, `export::write_meshes`)
//! with its arguments and its printing.

use crate::error::Result;
use clap::Args;
use meshformer::export::{Format, WriteOptions};
use meshformer::{Method, Threshold};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct MeshArgs {
    /// Images: PNG/JPEG files or IDX image files (raw or gzipped), meshed at their own
    /// resolution.
    #[arg(required = true)]
    images: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "meshes")]
    out: PathBuf,
    /// Comma-separated formats (default: svg, png, obj, json; msh, vtu, ply and off on request).
    #[arg(long, value_parser = crate::common::choice(&Format::ALL, Format::name), ignore_case = true, value_delimiter = ',', default_values_t = Format::DEFAULT)]
    format: Vec<Format>,
    #[command(flatten)]
    mesher: crate::common::MesherArgs,
    /// Model for `--method model`: `small`, `fine`, `fine33` or `fine33-2h` (built in) or a
    /// model file's path (default: small).
    #[arg(long)]
    model: Option<PathBuf>,
    /// How ink is told from paper: a level (values at or above it are ink, after dark ink
    /// on light paper is brought ink-bright), `otsu` (the level that best splits the
    /// picture's values), or `local` (for uneven lighting: at least --local-offset above
    /// the mean of the --local-window around it).
    #[arg(long, default_value = "0.5", value_parser = parse_threshold)]
    threshold: ThresholdArg,
    /// Side of the neighbourhood of `--threshold local`, in pixels (odd, at least 3).
    #[arg(long, default_value_t = 31, value_parser = odd_window)]
    local_window: usize,
    /// How far above its neighbourhood's mean ink must be with `--threshold local`.
    #[arg(long, default_value_t = 0.1, value_parser = crate::common::ranges::non_negative, allow_negative_numbers = true)]
    local_offset: f64,
    /// Drop components of ink of fewer pixels before meshing (each named); 0 keeps all.
    #[arg(long, default_value_t = 0)]
    min_component_area: usize,
    /// Mesh a label image: every distinct grey level a region, in one conforming mesh with
    /// shared boundaries, each face tagged with its region (in JSON, MSH and VTU). With
    /// `--method classical` or `refined`; the ink options do not apply.
    #[arg(long, conflicts_with_all = ["threshold", "min_component_area", "drop_smallest"])]
    regions: bool,
    /// At most this many images from each IDX file.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u64).range(1..))]
    limit: u64,
    /// Picture pixels per image pixel in PNG output (default: about 336 pixels on the
    /// long side).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    scale: Option<u32>,
    /// Overwrite output files that already exist.
    #[arg(long)]
    force: bool,
}

/// `--threshold` as given: its kind, before the local window and offset are known.
#[derive(Debug, Clone, Copy)]
enum ThresholdArg {
    Level(f64),
    Otsu,
    Local,
}

fn odd_window(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 3 && n % 2 == 1 => Ok(n),
        _ => Err(format!(
            "{s:?} is not an odd number of pixels of at least 3"
        )),
    }
}

fn parse_threshold(s: &str) -> std::result::Result<ThresholdArg, String> {
    match s.to_ascii_lowercase().as_str() {
        "otsu" => Ok(ThresholdArg::Otsu),
        "local" => Ok(ThresholdArg::Local),
        _ => match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(ThresholdArg::Level(v)),
            _ => Err(format!("{s:?} is neither a number nor `otsu` or `local`")),
        },
    }
}

pub fn run(a: MeshArgs) -> Result<()> {
    let jobs = meshformer::export::read_inputs(&a.images, a.limit as usize)?;
    let loaded = if a.mesher.method == Method::Model {
        Some(crate::common::load_model(a.model.as_ref())?)
    } else {
        None
    };
    let model = loaded.as_ref().map(|(m, p)| (m, p.as_slice()));
    let mut settings = a.mesher.settings();
    settings.ink = match a.threshold {
        ThresholdArg::Level(l) => Threshold::Level(l),
        ThresholdArg::Otsu => Threshold::Otsu,
        ThresholdArg::Local => Threshold::Local {
            window: a.local_window,
            offset: a.local_offset,
        },
    };
    settings.min_component = a.min_component_area;
    settings.regions = a.regions;
    let mut opts = WriteOptions::new(&a.out);
    opts.formats = a.format.clone();
    opts.force = a.force;
    opts.scale = a.scale;
    meshformer::export::write_meshes(&jobs, model, &settings, &opts, &mut |job, w| {
        for s in &w.specks {
            eprintln!(
                "warning: {}: dropped a speck under --min-component-area: {s}",
                job.source.display()
            );
        }
        for d in &w.dropped {
            eprintln!(
                "warning: {}: the vertex budget dropped {d}",
                job.source.display()
            );
        }
        if w.blank {
            let threshold = match settings.ink {
                Threshold::Level(l) => l.to_string(),
                Threshold::Otsu => "(Otsu's)".into(),
                _ => "(local)".into(),
            };
            eprintln!(
                "warning: {}: no pixel reaches the ink threshold {threshold}: writing an empty mesh",
                job.source.display(),
            );
        }
        let regions = match w.mesh.region_values.len() {
            0 => String::new(),
            k => format!(", {k} regions"),
        };
        println!(
            "{}: {}x{} image, {} vertices, {} faces{regions} ({})",
            w.name,
            job.image.width,
            job.image.height,
            w.mesh.vertices.len(),
            w.mesh.faces.len(),
            a.mesher.method.name()
        );
    })?;
    let n = jobs.len();
    println!(
        "wrote {n} mesh{} to {}",
        if n == 1 { "" } else { "es" },
        a.out.display()
    );
    Ok(())
}
