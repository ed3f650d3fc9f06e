//! Subcommands. Each is a thin consumer of the library API.

pub mod bench;
pub mod demo;
pub mod eval;
pub mod gallery;
pub mod mesh;
pub mod plot;
pub mod train;

use meshformer::Error;
use meshformer::Model;
use std::path::PathBuf;

/// The shipped model, used when `--model` is not given.
pub const DEFAULT_MODEL: &str = "models/meshformer-small.safetensors";

/// A relative default path (`data/mnist`, the shipped model) as given if it exists from the
/// current directory, else relative to the workspace this binary was built from, so that
/// `cargo run` works from any directory of a clone.
pub fn resolve(p: &std::path::Path) -> PathBuf {
    if p.is_relative() && !p.exists() {
        let alt = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(p);
        if alt.exists() {
            return alt;
        }
    }
    p.to_path_buf()
}

/// An output that exists is an error unless `force`.
pub fn refuse_overwrite(path: &std::path::Path, force: bool) -> Result<(), Error> {
    if path.exists() && !force {
        return Err(Error::Exists { path: path.into() });
    }
    Ok(())
}

/// The shipped model, built into the binary so that an installed `meshformer` works from
/// any directory (it is under 1 MB).
const SHIPPED_MODEL: &[u8] = include_bytes!("../../../models/meshformer-small.safetensors");

/// Loads a model file; without `--model`, the shipped model (from the clone when run there,
/// else the copy built into the binary).
pub fn load_model(path: Option<&PathBuf>) -> Result<(Model, Vec<f32>), Error> {
    let ck = match path {
        Some(p) => meshformer::checkpoint::load(p)?,
        None => {
            let p = resolve(std::path::Path::new(DEFAULT_MODEL));
            if p.exists() {
                meshformer::checkpoint::load(&p)?
            } else {
                meshformer::checkpoint::parse(std::path::Path::new(DEFAULT_MODEL), SHIPPED_MODEL)?
            }
        }
    };
    Ok((ck.model, ck.params))
}

/// A data path resolved as [`resolve`] does; when it is the vendored `data/mnist/...` and
/// absent (an installed binary away from its clone), a message saying where the data lives.
pub fn vendored(p: &std::path::Path) -> Result<PathBuf, Error> {
    let r = resolve(p);
    if r.exists() || !p.starts_with("data/mnist") {
        // A path of the user's own: the loader's error names it if it is missing.
        return Ok(r);
    }
    Err(Error::Invalid(format!(
        "{} not found: the MNIST files are vendored in the source repository's data/mnist; run from a clone, or pass the files' paths (--images/--data)",
        p.display()
    )))
}

/// `meshformer export`: a training checkpoint → a model file (parameters and architecture,
/// no optimiser state), with its training description kept in the metadata.
pub fn export(
    checkpoint: &std::path::Path,
    out: &std::path::Path,
    force: bool,
) -> Result<(), Error> {
    let sidecar = meshformer::checkpoint::sidecar(out);
    refuse_overwrite(out, force)?;
    refuse_overwrite(&sidecar, force)?;
    let ck = meshformer::checkpoint::load(checkpoint)?;
    meshformer::checkpoint::save(out, &ck.model, &ck.params, None, ck.meta.train)?;
    println!(
        "wrote {} and {} ({} parameters)",
        out.display(),
        sidecar.display(),
        ck.params.len()
    );
    Ok(())
}

pub fn params() -> Result<(), Error> {
    for p in meshformer::Preset::ALL {
        let c = p.config();
        let m = Model::new(c.clone());
        println!("{:<6} {:>10} parameters", c.name, m.parameter_count());
    }
    Ok(())
}

/// A tiny-skia pixmap as a plain (straight-alpha) RGBA picture.
pub fn rgba_of(pm: &tiny_skia::Pixmap) -> soft_raster::Rgba {
    let data = pm
        .pixels()
        .iter()
        .flat_map(|p| {
            let c = p.demultiply();
            [c.red(), c.green(), c.blue(), c.alpha()]
        })
        .collect();
    soft_raster::Rgba {
        width: pm.width(),
        height: pm.height(),
        data,
    }
}

/// Clap value parsers for numeric flags: each names its range, and clap names the flag.
pub mod ranges {
    fn number(s: &str) -> Result<f64, String> {
        let v: f64 = s.parse().map_err(|_| format!("{s:?} is not a number"))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("{s} is not finite"))
        }
    }
    /// A finite number > 0.
    pub fn positive(s: &str) -> Result<f64, String> {
        let v = number(s)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(format!("{v} must be > 0"))
        }
    }
    /// A finite number ≥ 0.
    pub fn non_negative(s: &str) -> Result<f64, String> {
        let v = number(s)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(format!("{v} must be >= 0"))
        }
    }
    /// A number in [0, 1).
    pub fn unit_open(s: &str) -> Result<f64, String> {
        let v = number(s)?;
        if (0.0..1.0).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{v} must be in [0, 1)"))
        }
    }
    /// A number in [0, 1].
    pub fn unit(s: &str) -> Result<f64, String> {
        let v = number(s)?;
        if (0.0..=1.0).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{v} must be in [0, 1]"))
        }
    }
}

/// The processes of this job: MPI's when an MPI launcher started this one.
pub fn world() -> Result<std::rc::Rc<dyn meshformer::collective::Collective>, Error> {
    #[cfg(feature = "mpi")]
    if meshformer::collective::launched_size().is_some() {
        return match meshformer::MpiWorld::init() {
            Some(w) => Ok(std::rc::Rc::new(w)),
            None => Err(Error::Invalid("MPI was initialised twice".into())),
        };
    }
    match meshformer::collective::launched_size() {
        Some(n) if n > 1 => Err(Error::Invalid(format!(
            "started as one of {n} MPI processes, but this meshformer was built without the \
             `mpi` feature (every process would train alone and write the same files): \
             build with `cargo build --release --features mpi`"
        ))),
        _ => Ok(std::rc::Rc::new(meshformer::collective::Solo)),
    }
}
