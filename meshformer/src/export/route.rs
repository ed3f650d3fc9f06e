//! The route of `meshformer mesh`, for any caller: image files in, mesh files out. Each
//! input is read once (a PNG/JPEG, or each image of an IDX file), its ink mask computed once,
//! meshed once, and every format encoded from that one mesh and written atomically. Every
//! output path is checked before anything is written.

use crate::error::Error;
use crate::export::Format;
use crate::io::data::{NativeImage, decode_picture_colours, load_idx_images, read_file};
use crate::io::files::write_atomic;
use crate::mesh::methods::{MeshSettings, mesh_masked};
use crate::mesh::predict::PredictedMesh;
use crate::model::Model;
use contour_mesh::Threshold;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// One image to mesh: the name its files take, the file it came from, and its pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshJob {
    /// Output name, without extension (`digit`, or `t10k-images_3` for an IDX image).
    pub name: String,
    /// The input file.
    pub source: PathBuf,
    /// The image at its own resolution.
    pub image: NativeImage,
    /// A colour picture's colours (RGBA per pixel, row-major), which tell its regions apart
    /// under `regions` (as the library's `mesh_colour_regions` does); `None` for grey
    /// pictures and IDX images, whose values do.
    pub colours: Option<Vec<[u8; 4]>>,
}

/// Where and how the files are written.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct WriteOptions {
    /// The output directory.
    pub out: PathBuf,
    /// The formats, each written once.
    pub formats: Vec<Format>,
    /// Overwrite files that exist.
    pub force: bool,
    /// Picture pixels per image pixel in PNG output; `None`: about 336 on the long side.
    pub scale: Option<u32>,
}

impl WriteOptions {
    /// The default formats ([`Format::DEFAULT`]) into `out`, nothing overwritten.
    pub fn new(out: impl Into<PathBuf>) -> Self {
        WriteOptions {
            out: out.into(),
            formats: Format::DEFAULT.to_vec(),
            force: false,
            scale: None,
        }
    }
}

/// What was written for one job.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct Written {
    /// The job's name.
    pub name: String,
    /// Its mesh.
    pub mesh: PredictedMesh,
    /// No pixel reached the ink threshold: the mesh is empty.
    pub blank: bool,
    /// The contours the vertex budget dropped (only when the settings allow dropping).
    pub dropped: Vec<contour_mesh::DroppedRing>,
    /// The ink components under the settings' minimum size, dropped before meshing.
    pub specks: Vec<contour_mesh::DroppedRing>,
    /// The files written.
    pub files: Vec<PathBuf>,
}

fn is_idx(path: &Path) -> Result<bool, Error> {
    use std::io::Read;
    let mut head = [0u8; 4];
    let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let n = f.read(&mut head).map_err(|e| Error::io(path, e))?;
    // Gzip (an IDX .gz) or an IDX header (two zero bytes, then the type byte).
    Ok(n >= 2 && ((head[0] == 0x1f && head[1] == 0x8b) || (head[0] == 0 && head[1] == 0)))
}

/// Reads `paths` as jobs: a picture is one job, an IDX file its first `limit` images. Two
/// jobs that would write the same files are an error.
pub fn read_inputs(paths: &[PathBuf], limit: usize) -> Result<Vec<MeshJob>, Error> {
    let mut jobs = Vec::new();
    for path in paths {
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("image")
            .trim_end_matches(".idx3-ubyte")
            .to_string();
        if is_idx(path)? {
            let im = load_idx_images(path)?;
            for i in 0..im.count.min(limit) {
                let image = NativeImage {
                    width: im.cols,
                    height: im.rows,
                    pixels: im.image(i).to_vec(),
                };
                jobs.push(MeshJob {
                    name: format!("{stem}_{i}"),
                    source: path.clone(),
                    image,
                    colours: None,
                });
            }
        } else {
            let (image, colours) = decode_picture_colours(path, &read_file(path)?)?;
            jobs.push(MeshJob {
                name: stem,
                source: path.clone(),
                image,
                colours,
            });
        }
    }
    let mut seen: HashMap<&str, &Path> = HashMap::new();
    for j in &jobs {
        if let Some(first) = seen.insert(&j.name, &j.source) {
            return Err(Error::SameOutput {
                first: first.into(),
                second: j.source.clone(),
                name: j.name.clone(),
            });
        }
    }
    Ok(jobs)
}

/// Meshes every job with `settings` (`model` for the model method) and writes its files,
/// after checking that none exists unless `opts.force`. `each` hears every job as it is
/// written.
///
/// ```
/// use meshformer::export::{MeshJob, WriteOptions, write_meshes};
/// use meshformer::{MeshSettings, Method, NativeImage};
///
/// let bar = NativeImage {
///     width: 12,
///     height: 8,
///     pixels: (0..96).map(|i| if (3..9).contains(&(i % 12)) && (2..6).contains(&(i / 12)) { 1.0 } else { 0.0 }).collect(),
/// };
/// let job = MeshJob { name: "bar".into(), source: "bar.png".into(), image: bar, colours: None };
/// let dir = tempfile::tempdir().unwrap();
/// let opts = WriteOptions::new(dir.path());
/// let mut faces = 0;
/// write_meshes(&[job.clone()], None, &MeshSettings::new(Method::Classical), &opts, &mut |_, w| {
///     faces = w.mesh.faces.len();
///     assert_eq!(w.files.len(), 4);
/// })?;
/// assert!(faces >= 2 && dir.path().join("bar.obj").exists());
/// // Written once, never overwritten unless asked.
/// let again = write_meshes(&[job], None, &MeshSettings::new(Method::Classical), &opts, &mut |_, _| {});
/// assert!(matches!(again, Err(meshformer::Error::Exists { .. })));
/// # Ok::<(), meshformer::Error>(())
/// ```
pub fn write_meshes(
    jobs: &[MeshJob],
    model: Option<(&Model, &[f32])>,
    settings: &MeshSettings,
    opts: &WriteOptions,
    each: &mut dyn FnMut(&MeshJob, &Written),
) -> Result<(), Error> {
    let mut formats = opts.formats.clone();
    formats.dedup();
    let path = |name: &str, f: &Format| opts.out.join(format!("{name}.{}", f.extension()));
    if !opts.force {
        for j in jobs {
            for f in &formats {
                let p = path(&j.name, f);
                if p.exists() {
                    return Err(Error::Exists { path: p });
                }
            }
        }
    }
    for j in jobs {
        let image = &j.image;
        let in_file = |e: Error| Error::InFile {
            path: j.source.clone(),
            source: Box::new(e),
        };
        let (w, h) = (image.width, image.height);
        if settings.regions {
            let mesh = match &j.colours {
                Some(c) => crate::mesh::methods::mesh_colour_regions(image, c, settings),
                None => crate::mesh::methods::mesh_regions(image, settings),
            }
            .map_err(in_file)?;
            let files = write_formats(&mesh, image, &formats, &path(&j.name, &Format::Json), opts)?;
            let written = Written {
                name: j.name.clone(),
                mesh,
                blank: false,
                dropped: Vec::new(),
                specks: Vec::new(),
                files,
            };
            each(j, &written);
            continue;
        }
        let px: Vec<f64> = image.pixels.iter().map(|&v| v as f64).collect();
        let mut mask =
            contour_mesh::ink_mask(&px, w, h, &settings.ink).map_err(|e| in_file(e.into()))?;
        let specks = match settings.min_component {
            0 => Vec::new(),
            n => contour_mesh::drop_specks(&mut mask, w, h, n),
        };
        let blank = !mask.iter().any(|&b| b);
        // The meshers read the picture itself at a fixed level, and the ink as a 0/1
        // picture where Otsu's or a local threshold, or dropped specks, decided it.
        let binary;
        let (meshed, meshing) =
            if let (Threshold::Level(l), true) = (settings.ink, specks.is_empty()) {
                let mut s = *settings;
                s.classical = s.classical.with_threshold(l);
                (image, s)
            } else {
                binary = NativeImage {
                    width: w,
                    height: h,
                    pixels: mask.iter().map(|&b| b as u8 as f32).collect(),
                };
                let mut s = *settings;
                s.classical = s.classical.with_threshold(0.5);
                (&binary, s)
            };
        let (mesh, dropped) = if blank {
            (
                PredictedMesh::from_faces(Vec::new(), Vec::new()),
                Vec::new(),
            )
        } else {
            mesh_masked(meshed, &mask, model, &meshing).map_err(in_file)?
        };
        let files = write_formats(&mesh, image, &formats, &path(&j.name, &Format::Json), opts)?;
        let written = Written {
            name: j.name.clone(),
            mesh,
            blank,
            dropped,
            specks,
            files,
        };
        each(j, &written);
    }
    Ok(())
}

/// Encodes `mesh` of `image` in every format and writes each atomically beside `stem`
/// (its extension replaced); returns the paths written.
fn write_formats(
    mesh: &PredictedMesh,
    image: &NativeImage,
    formats: &[Format],
    stem: &Path,
    opts: &WriteOptions,
) -> Result<Vec<PathBuf>, Error> {
    let scale = opts
        .scale
        .unwrap_or_else(|| (336 / image.width.max(image.height).max(1)).clamp(1, 64) as u32);
    let mut files = Vec::new();
    for f in formats {
        let p = stem.with_extension(f.extension());
        let bytes = f.encode(mesh, &image.pixels, image.width, image.height, scale)?;
        write_atomic(&p, &bytes)?;
        files.push(p);
    }
    Ok(files)
}
