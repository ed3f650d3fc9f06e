//! What the subcommands share: default paths, the shipped model, overwrite refusal, numeric flag parsers, the process world.

use crate::error::{CliError, Result};
use meshformer::Error;
use meshformer::Model;
use meshformer::{MeshSettings, Method};
use std::path::PathBuf;

/// An output that exists is an error unless `force`.
pub fn refuse_overwrite(path: &std::path::Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        return Err(Error::Exists { path: path.into() }.into());
    }
    Ok(())
}

/// Loads a model file; without `--model`, the shipped model built into the library.
pub fn load_model(path: Option<&PathBuf>) -> Result<(Model, Vec<f32>)> {
    let ck = match path {
        Some(p) => meshformer::checkpoint::named_or_file(p)?,
        None => meshformer::checkpoint::shipped()?,
    };
    Ok((ck.model, ck.params))
}

/// A data path: the vendored `data/mnist` found from the working directory or
/// `$MESHFORMER_DATA` ([`meshformer::locate_data`]); any other path as given.
pub fn vendored(p: &std::path::Path) -> Result<PathBuf> {
    Ok(meshformer::locate_data(p)?)
}

/// `meshformer export`: a training checkpoint → a model file (parameters and architecture,
/// no optimiser state), with its training description kept in the metadata.
pub fn export(
    checkpoint: &std::path::Path,
    out: &std::path::Path,
    force: bool,
    min_feature: Option<usize>,
    smooth_boundary: Option<usize>,
) -> Result<()> {
    let sidecar = meshformer::checkpoint::sidecar(out);
    refuse_overwrite(out, force)?;
    refuse_overwrite(&sidecar, force)?;
    let mut ck = meshformer::checkpoint::load(checkpoint)?;
    if let Some(n) = min_feature {
        ck.model.config.min_feature = n;
    }
    if let Some(n) = smooth_boundary {
        ck.model.config.smooth_boundary = n;
    }
    meshformer::checkpoint::save(out, &ck.model, &ck.params, None, ck.meta.train)?;
    println!(
        "wrote {} and {} ({} parameters)",
        out.display(),
        sidecar.display(),
        ck.params.len()
    );
    Ok(())
}

pub fn params() -> Result<()> {
    for p in meshformer::Preset::ALL {
        let c = p.config();
        let m = Model::new(c.clone());
        println!("{:<6} {:>10} parameters", c.name, m.parameter_count());
    }
    Ok(())
}

/// A vertex budget: a whole number of at least 3, or `none`.
pub fn budget(s: &str) -> std::result::Result<usize, String> {
    if s.eq_ignore_ascii_case("none") {
        return Ok(meshformer::MeshOptions::NO_BUDGET);
    }
    match s.parse::<usize>() {
        Ok(n) if n >= 3 => Ok(n),
        Ok(n) => Err(format!(
            "{n} is below 3 (a triangle's vertices); `none` sets no budget"
        )),
        Err(_) => Err(format!("{s:?} is neither a whole number nor `none`")),
    }
}

/// An attention window as given: a side, or global attention.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window(pub Option<usize>);

/// An encoder side (`train --view`, `bench --views`): one of the library's `ENCODER_SIDES`.
pub fn encoder_side(s: &str) -> std::result::Result<usize, String> {
    let sides = meshformer::ENCODER_SIDES;
    s.parse::<usize>()
        .ok()
        .filter(|v| sides.contains(v))
        .ok_or_else(|| format!("{s} is not an encoder side; one of {sides:?}"))
}

/// An attention window: an odd whole number of at least 3, or `global`. (Whether it fits
/// the template side is the library's check.)
pub fn window(s: &str) -> std::result::Result<Window, String> {
    if s.eq_ignore_ascii_case("global") {
        return Ok(Window(None));
    }
    match s.parse::<usize>() {
        Ok(w) if w >= 3 && w % 2 == 1 => Ok(Window(Some(w))),
        Ok(w) => Err(format!(
            "{w} is not an odd window side of at least 3; `global` attends to every vertex"
        )),
        Err(_) => Err(format!("{s:?} is neither a whole number nor `global`")),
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
pub fn world() -> Result<std::rc::Rc<dyn meshformer::collective::Collective>> {
    #[cfg(feature = "mpi")]
    if meshformer::collective::launched_size().is_some() {
        return match meshformer::MpiWorld::init() {
            Some(w) => Ok(std::rc::Rc::new(w)),
            None => Err(CliError::MpiTwice),
        };
    }
    match meshformer::collective::launched_size() {
        Some(n) if n > 1 => Err(CliError::NoMpi(n)),
        _ => Ok(std::rc::Rc::new(meshformer::collective::Solo)),
    }
}

/// A clap value parser over one of the library's named choices (`ALL` and `name()`: a
/// preset, template, method or format), so that the flag's possible values are the
/// library's list.
pub fn choice<T: Copy + Send + Sync + 'static>(
    all: &'static [T],
    name: fn(T) -> &'static str,
) -> impl clap::builder::TypedValueParser<Value = T> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(all.iter().map(|&v| name(v))).map(move |s| {
        // The parser above admits only these names (ignoring case where the flag says so).
        *all.iter()
            .find(|&&v| name(v).eq_ignore_ascii_case(&s))
            .unwrap_or(&all[0])
    })
}

/// The mesher of `eval` and `mesh` and its controls: the method, its optimisation steps
/// (test-time fitting of the model's prediction, the `refined` mesher's steps; `--refine`,
/// which counted either, is a hidden alias), the vertex budget, and the classical mesh's
/// quality controls.
#[derive(clap::Args, Debug)]
pub struct MesherArgs {
    /// Which mesher: the transformer, the classical pipeline, or the classical mesh
    /// optimised through the differentiable pipeline.
    #[arg(long, value_parser = choice(&Method::ALL, Method::name), ignore_case = true, default_value_t = Method::Model)]
    pub method: Method,
    /// Steps of test-time fitting of the `model` method's prediction to the image.
    #[arg(long, default_value_t = 0)]
    fit_steps: usize,
    /// The `model` method's components and holes that cover fewer than this many pixel
    /// centres of its 28×28 view are removed and filled (1: those no pixel shows, which
    /// leaves its raster as it is; 0: every face with a positive score, as predicted).
    /// Default: the model file's own (0 for small and fine, 2 for fine33 and fine33-2h).
    #[arg(long)]
    min_feature: Option<usize>,
    /// Steps of boundary smoothing of the `model` method's meshes, after the small
    /// features: each vertex on two boundary edges moves half-way to the midpoint of its
    /// boundary neighbours, where no face turns over (0: the vertices as predicted).
    /// Default: the model file's own (0 for small and fine, 1 for fine33 and fine33-2h).
    #[arg(long)]
    smooth_boundary: Option<usize>,
    /// Sweeps of the `refined` mesher's optimisation over the vertices (default: its tuned
    /// count; 0: the classical mesh it starts from).
    #[arg(long)]
    refined_sweeps: Option<usize>,
    /// Replaced by --fit-steps (for `model`) and --refined-sweeps (for `refined`).
    #[arg(long, hide = true, conflicts_with_all = ["fit_steps", "refined_sweeps"])]
    refine: Option<usize>,
    /// Vertex budget of `classical` and `refined`: a number (at least 3) or `none`.
    #[arg(long, default_value = "81", value_parser = budget)]
    max_vertices: usize,
    /// When the budget cannot hold every contour, drop the smallest (each named) instead of
    /// failing.
    #[arg(long)]
    drop_smallest: bool,
    /// Smallest angle of `classical`'s triangles, in degrees (0 to 34; default 20), met
    /// wherever the budget allows (Triangle's `q`); `refined` starts from such a mesh.
    #[arg(long, value_parser = ranges::non_negative, allow_negative_numbers = true)]
    min_angle: Option<f64>,
    /// Largest triangle area, in square pixels (at least 1), met wherever the budget allows
    /// (Triangle's `a`).
    #[arg(long, value_parser = ranges::positive, allow_negative_numbers = true)]
    max_area: Option<f64>,
    /// How far, in pixels, `classical`'s contours may stray from the traced ones (Hausdorff)
    /// for fewer vertices; 0 (the default) keeps every pixel centre on its side. No
    /// component or hole is lost whatever the tolerance. `refined` starts from such a mesh.
    /// Label images (`--regions`) simplify their shared boundaries the same way.
    #[arg(long, default_value_t = 0.0, value_parser = ranges::non_negative, allow_negative_numbers = true)]
    tolerance: f64,
}

impl MesherArgs {
    /// The library's settings for these flags; `--refine` says what replaced it.
    pub fn settings(&self) -> MeshSettings {
        let mut s = MeshSettings::new(self.method);
        let (fit, refined) = match self.refine {
            Some(n) => {
                let new = if self.method == Method::Model {
                    "--fit-steps"
                } else {
                    "--refined-sweeps"
                };
                eprintln!(
                    "note: --refine is replaced by --fit-steps (model) and --refined-sweeps (refined); read as {new} {n}"
                );
                (n, Some(n))
            }
            None => (self.fit_steps, self.refined_sweeps),
        };
        s.fit = s.fit.with_steps(fit);
        s.min_feature = self.min_feature;
        s.smooth_boundary = self.smooth_boundary;
        if let Some(n) = refined {
            s.refined = s.refined.with_sweeps(n);
        }
        s.classical = s
            .classical
            .with_max_vertices(self.max_vertices)
            .with_drop_smallest(self.drop_smallest);
        if let Some(deg) = self.min_angle {
            s = s.with_min_angle(deg);
        }
        s.classical = s.classical.with_tolerance(self.tolerance);
        if let Some(area) = self.max_area {
            s.classical = s.classical.with_max_area(area);
        }
        s
    }
}
