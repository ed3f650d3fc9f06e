//! The three ways `mesh` and `eval` turn an image into a mesh, at the image's own resolution.
//!
//! - [`Method::Model`]: the transformer reads the image's 28×28 view ([`NativeImage::view`]),
//!   the mesh is its Delaunay faces with `s_surf > 0`, mapped back onto the image (and, with
//!   a step count, refined against the view first: [`crate::mesh::fit`]).
//! - [`Method::Classical`]: contour-mesh on the image itself: threshold, contours with
//!   holes, pixel-exact simplification, constrained Delaunay with a 20° angle limit.
//! - [`Method::Refined`]: the classical mesh improved through the differentiable pipeline
//!   ([`crate::mesh::refined`]): same coverage, better triangles.
//!
//! Every mesh comes back in the image's NDC (x right, y down, the image covering
//! `[-1, 1]²`), with the vertex budget [`MeshSettings::max_vertices`].

use crate::error::Error;
use crate::io::data::{NativeImage, VIEW_SIDE, ViewTransform, pixel_to_ndc};
use crate::mesh::fit::{FitConfig, fit_mesh};
use crate::mesh::predict::PredictedMesh;
use crate::mesh::refined::{RefinedConfig, refine_mesh, refine_regions};
use crate::model::{Model, ModelConfig};
use contour_mesh::{DroppedRing, MeshOptions, Threshold, mesh_image};
use serde::{Deserialize, Serialize};

/// Which mesher.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The transformer's prediction (the paper's method).
    #[default]
    Model,
    /// The classical mesh made exact and well shaped by optimisation.
    Refined,
    /// Threshold, trace, simplify, constrained Delaunay with refinement.
    Classical,
}

crate::error::named!(Method, "method");

impl Method {
    /// Every method, in the order the command line lists them.
    pub const ALL: [Method; 3] = [Method::Model, Method::Refined, Method::Classical];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Model => "model",
            Method::Refined => "refined",
            Method::Classical => "classical",
        }
    }
}

/// Settings of every method; each reads its part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshSettings {
    /// Which method.
    pub method: Method,
    /// Test-time fitting of the `model` method's prediction (no steps by default).
    pub fit: FitConfig,
    /// Classical meshing options (the start of `refined`), including the vertex budget.
    pub classical: MeshOptions,
    /// The `refined` optimisation.
    pub refined: RefinedConfig,
    /// How the mesh route tells ink from paper in pictures; a level here is the classical
    /// mesher's threshold there (evaluation keeps `classical.threshold`, the paper's 0.5).
    pub ink: Threshold,
    /// Ink components of fewer pixels are dropped before meshing, each reported (0: none).
    pub min_component: usize,
    /// Mesh every distinct value of the image as a region ([`mesh_regions`]) instead of
    /// its ink; the threshold settings then do not apply.
    pub regions: bool,
    /// The `model` method's visible components and holes that cover fewer than this many
    /// pixel centres of its 28×28 view are removed and filled
    /// ([`PredictedMesh::without_small_features`]; 1: those no pixel shows, which leaves
    /// the view's raster as it is); 0 keeps the faces with a positive score as they are.
    /// Unset, the model's own ([`ModelConfig::min_feature`](crate::ModelConfig::min_feature)).
    pub min_feature: Option<usize>,
    /// Steps of boundary smoothing of the `model` method's meshes, after the small
    /// features ([`PredictedMesh::with_smoothed_boundary`]; 0: the vertices as predicted).
    /// Unset, the model's own
    /// ([`ModelConfig::smooth_boundary`](crate::ModelConfig::smooth_boundary)).
    pub smooth_boundary: Option<usize>,
}

impl MeshSettings {
    /// Defaults of `method`.
    pub fn new(method: Method) -> Self {
        MeshSettings {
            method,
            fit: FitConfig::DEFAULT,
            classical: MeshOptions::DEFAULT,
            refined: RefinedConfig::DEFAULT,
            ink: Threshold::DEFAULT,
            min_component: 0,
            regions: false,
            min_feature: None,
            smooth_boundary: None,
        }
    }

    /// The vertex budget of the classical and refined methods.
    pub fn max_vertices(&self) -> usize {
        self.classical.max_vertices
    }

    /// A minimum angle in degrees: the classical mesher's limit, and the angle the refined
    /// mesher starts from (it refines the classical mesh).
    pub fn with_min_angle(mut self, degrees: f64) -> Self {
        self.classical = self.classical.with_angle_limit(degrees);
        self.refined.start_angle_deg = degrees;
        self
    }
}

/// Meshes `image` with `classical` or `refined` (the methods that need no model); `mask`
/// is its ink at the classical threshold, computed once by the caller (read by `refined`
/// only). Also returns the
/// contours the budget dropped (only where the settings allow dropping).
pub(crate) fn mesh_geometric(
    image: &NativeImage,
    mask: &[bool],
    s: &MeshSettings,
) -> Result<(PredictedMesh, Vec<DroppedRing>), Error> {
    let (w, h) = (image.width, image.height);
    let px = &image.pixels;
    let (vertices, faces, dropped) = match s.method {
        Method::Refined => {
            let cfg = s.refined;
            let start = s
                .classical
                .with_angle_limit(cfg.start_angle_deg)
                .with_boundary_share(cfg.start_boundary_share);
            let m = mesh_image(px, w, h, &start)?;
            let (v, f, _) = refine_mesh(&m.vertices, &m.faces, mask, w, h, &cfg)?;
            (v, f, m.dropped)
        }
        _ => {
            let m = mesh_image(px, w, h, &s.classical)?;
            (m.vertices, m.faces, m.dropped)
        }
    };
    let vertices = vertices.iter().map(|&p| pixel_to_ndc(p, w, h)).collect();
    Ok((PredictedMesh::from_faces(vertices, faces), dropped))
}

/// Meshes every distinct value of `image` as a region, with shared boundaries
/// (contour-mesh's `mesh_labels` with the classical options): region `k` is the `k`-th
/// smallest value (`region_values[k − 1]`), faces listed by region. `classical`, or
/// `refined` (that mesh with its triangles improved region by region, no centre leaving
/// its region); `model` meshes one silhouette.
///
/// ```
/// use meshformer::{MeshSettings, Method, NativeImage, mesh_regions};
/// // Three grey levels in three bands.
/// let pixels = (0..60).map(|i| [0.0, 0.5, 1.0][(i % 10) / 4]).collect();
/// let image = NativeImage { width: 10, height: 6, pixels };
/// let m = mesh_regions(&image, &MeshSettings::new(Method::Classical))?;
/// assert_eq!(m.region_values, vec![0.0, 0.5, 1.0]);
/// assert!(m.regions.windows(2).all(|w| w[0] <= w[1]) && m.regions.contains(&3));
/// # Ok::<(), meshformer::Error>(())
/// ```
pub fn mesh_regions(image: &NativeImage, s: &MeshSettings) -> Result<PredictedMesh, Error> {
    let mut values = image.pixels.clone();
    values.sort_by(f32::total_cmp);
    values.dedup_by(|a, b| a.total_cmp(b).is_eq());
    let labels: Vec<u32> = image
        .pixels
        .iter()
        .map(|v| values.partition_point(|u| u.total_cmp(v).is_lt()) as u32)
        .collect();
    let mut mesh = mesh_label_grid(&labels, image.width, image.height, s)?;
    mesh.region_values = values;
    Ok(mesh)
}

/// [`mesh_regions`] on a colour label image: every distinct colour (`colours`, RGBA per
/// pixel, row-major, as [`crate::io::data::decode_picture_colours`] reads them) a region,
/// so that two colours of the same grey level stay apart. Regions are numbered by the
/// image's value (its ink) and then by colour (RGBA as one big-endian number);
/// `region_colours[k − 1]` is region `k`'s colour, `region_values[k − 1]` its value.
///
/// ```
/// use meshformer::{MeshSettings, Method, NativeImage, mesh_colour_regions};
/// // Red and a green of the same luma would be one grey level; as colours they are two.
/// let (red, green, white) = ([200, 0, 0, 255], [0, 59, 0, 255], [255, 255, 255, 255]);
/// let colours: Vec<[u8; 4]> = (0..60).map(|i| [white, red, green][(i % 10) / 4]).collect();
/// let pixels = colours.iter().map(|_| 0.0).collect();
/// let image = NativeImage { width: 10, height: 6, pixels };
/// let m = mesh_colour_regions(&image, &colours, &MeshSettings::new(Method::Classical))?;
/// assert_eq!(m.region_colours.len(), 3);
/// assert!(m.regions.contains(&3));
/// # Ok::<(), meshformer::Error>(())
/// ```
pub fn mesh_colour_regions(
    image: &NativeImage,
    colours: &[[u8; 4]],
    s: &MeshSettings,
) -> Result<PredictedMesh, Error> {
    if colours.len() != image.pixels.len() {
        return Err(Error::Length {
            what: "colours",
            got: colours.len(),
            expected: image.pixels.len(),
            of: "pixels of the image",
        });
    }
    let key = |k: usize| (image.pixels[k], u32::from_be_bytes(colours[k]));
    let order = |a: &(f32, u32), b: &(f32, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    let mut keys: Vec<(f32, u32)> = (0..colours.len()).map(key).collect();
    keys.sort_by(order);
    keys.dedup_by(|a, b| order(a, b).is_eq());
    let labels: Vec<u32> = (0..colours.len())
        .map(|k| keys.partition_point(|u| order(u, &key(k)).is_lt()) as u32)
        .collect();
    let mut mesh = mesh_label_grid(&labels, image.width, image.height, s)?;
    mesh.region_values = keys.iter().map(|k| k.0).collect();
    mesh.region_colours = keys.iter().map(|k| k.1.to_be_bytes()).collect();
    Ok(mesh)
}

/// The mesh of a grid of labels `0..k` (regions `1..=k`), faces listed by region.
fn mesh_label_grid(
    labels: &[u32],
    w: usize,
    h: usize,
    s: &MeshSettings,
) -> Result<PredictedMesh, Error> {
    if s.method == Method::Model {
        return Err(Error::RegionsMethod {
            method: s.method.name(),
        });
    }
    let (points, faces, face_labels) = if s.method == Method::Refined {
        let start = s.classical.with_angle_limit(s.refined.start_angle_deg);
        let m = contour_mesh::mesh_labels(labels, w, h, &start)?;
        let (v, f, _) = refine_regions(&m.vertices, &m.faces, &m.labels, labels, w, h, &s.refined)?;
        (v, f, m.labels)
    } else {
        let m = contour_mesh::mesh_labels(labels, w, h, &s.classical)?;
        (m.vertices, m.faces, m.labels)
    };
    let mut order: Vec<usize> = (0..faces.len()).collect();
    order.sort_by_key(|&k| face_labels[k]);
    let vertices = points.iter().map(|&p| pixel_to_ndc(p, w, h)).collect();
    let mut mesh = PredictedMesh::from_faces(vertices, order.iter().map(|&k| faces[k]).collect());
    mesh.regions = order.iter().map(|&k| face_labels[k] + 1).collect();
    Ok(mesh)
}

/// Maps a mesh predicted on the 28×28 view of a `width × height` image onto the image's own
/// NDC, `t` being the view's transform ([`NativeImage::view`]).
pub fn view_to_native(
    mesh: PredictedMesh,
    t: &ViewTransform,
    width: usize,
    height: usize,
) -> PredictedMesh {
    if *t == ViewTransform::IDENTITY && width == VIEW_SIDE && height == VIEW_SIDE {
        return mesh;
    }
    let side = VIEW_SIDE as f64;
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| {
            let view_px = [(p[0] + 1.0) * side / 2.0, (p[1] + 1.0) * side / 2.0];
            pixel_to_ndc(t.to_native(view_px), width, height)
        })
        .collect();
    PredictedMesh { vertices, ..mesh }
}

/// Test-time fitting ([`fit_mesh`]) of a prediction of `model` against the view it was
/// predicted from, with the training loss's geometry (none when `s.fit` has no steps), then
/// the removal of its features that cover fewer than `s.min_feature` pixel centres and
/// `s.smooth_boundary` steps of boundary smoothing (each unset, the model's own).
pub fn fit_prediction(
    mesh: PredictedMesh,
    view: &[f32],
    model: &ModelConfig,
    s: &MeshSettings,
) -> Result<PredictedMesh, Error> {
    let mesh = if s.fit.steps == 0 {
        mesh
    } else {
        fit_mesh(&mesh, view, &crate::loss::LossConfig::default(), s.fit)?
    };
    let min_feature = s.min_feature.unwrap_or(model.min_feature);
    let smooth = s.smooth_boundary.unwrap_or(model.smooth_boundary);
    mesh.without_small_features(min_feature, VIEW_SIDE, VIEW_SIDE)?
        .with_smoothed_boundary(smooth)
}

/// Meshes one image with any method (`model` needs the model and its parameters).
pub fn mesh_native(
    image: &NativeImage,
    model: Option<(&Model, &[f32])>,
    s: &MeshSettings,
) -> Result<PredictedMesh, Error> {
    if s.regions {
        return mesh_regions(image, s);
    }
    // Only `refined` reads the mask (its step test): `classical` thresholds inside
    // contour-mesh, and the model reads the view.
    let mask = match s.method {
        Method::Refined => image.ink_mask(s.classical.threshold),
        Method::Classical | Method::Model => Vec::new(),
    };
    Ok(mesh_masked(image, &mask, model, s)?.0)
}

/// [`mesh_native`] with the image's ink mask already computed, and the contours the budget
/// dropped.
pub(crate) fn mesh_masked(
    image: &NativeImage,
    mask: &[bool],
    model: Option<(&Model, &[f32])>,
    s: &MeshSettings,
) -> Result<(PredictedMesh, Vec<DroppedRing>), Error> {
    match s.method {
        Method::Classical | Method::Refined => mesh_geometric(image, mask, s),
        Method::Model => {
            let Some((model, params)) = model else {
                return Err(Error::NoModel);
            };
            let (view, t) = image.view();
            let mesh = crate::mesh::predict::predict(model, params, &view)?;
            let mesh = fit_prediction(mesh, &view, &model.config, s)?;
            Ok((
                view_to_native(mesh, &t, image.width, image.height),
                Vec::new(),
            ))
        }
    }
}
