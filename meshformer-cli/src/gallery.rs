//! `meshformer gallery` (paper Figure 6) and `meshformer attention` (Figure 5).

use crate::error::{CliError, Result};
use clap::Args;
use clap::builder::TypedValueParser;
use meshformer::VIEW_SIDE;
use meshformer::data::load_idx_images;
use meshformer::export::picture;
use meshformer::files::write_atomic;
use meshformer::mesh_from;
use soft_raster::Rgba;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct GalleryArgs {
    /// IDX image file.
    #[arg(long, default_value = "data/mnist/t10k-images-idx3-ubyte.gz")]
    images: PathBuf,
    /// How many images (one row each).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=256).map(|v| v as usize))]
    count: usize,
    /// First image index.
    #[arg(long, default_value_t = 0)]
    start: usize,
    /// Model: `small`, `fine`, `fine33` or `fine33-2h` (built in) or a model file's path
    /// (default: small).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Output PNG.
    #[arg(long, default_value = "gallery.png")]
    out: PathBuf,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
}

#[derive(Args, Debug)]
pub struct AttentionArgs {
    /// IDX image file.
    #[arg(long, default_value = "data/mnist/t10k-images-idx3-ubyte.gz")]
    images: PathBuf,
    /// Image index.
    #[arg(long, default_value_t = 0)]
    index: usize,
    /// The vertex whose attention is drawn (0..81).
    #[arg(long, default_value_t = 40)]
    vertex: usize,
    /// Model: `small`, `fine`, `fine33` or `fine33-2h` (built in) or a model file's path
    /// (default: small).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Output PNG.
    #[arg(long, default_value = "attention.png")]
    out: PathBuf,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
}

const SCALE: u32 = 8;

/// Pastes pictures side by side in rows (all of the first picture's size).
fn grid(rows: &[Vec<Rgba>]) -> Rgba {
    let (w, h) = (rows[0][0].width, rows[0][0].height);
    let cols = rows.iter().map(|r| r.len()).max().unwrap_or(1) as u32;
    let (tw, th) = (cols * w, rows.len() as u32 * h);
    let mut data = vec![255u8; (tw * th * 4) as usize];
    for (ri, row) in rows.iter().enumerate() {
        for (ci, pic) in row.iter().enumerate() {
            for y in 0..pic.height.min(h) {
                for x in 0..pic.width.min(w) {
                    let src = ((y * pic.width + x) * 4) as usize;
                    let (dx, dy) = (ci as u32 * w + x, ri as u32 * h + y);
                    let dst = ((dy * tw + dx) * 4) as usize;
                    data[dst..dst + 4].copy_from_slice(&pic.data[src..src + 4]);
                }
            }
        }
    }
    Rgba {
        width: tw,
        height: th,
        data,
    }
}

/// A blue–white–red heat map of a row-major matrix, stretched to `side` pixels.
fn heat(m: &[f64], n: usize, side: u32, symmetric: bool) -> Rgba {
    let lim = m.iter().fold(0.0f64, |a, &b| a.max(b.abs())).max(1e-12);
    let max = m.iter().cloned().fold(f64::MIN, f64::max);
    let min = m.iter().cloned().fold(f64::MAX, f64::min);
    let mut data = Vec::with_capacity((side * side * 4) as usize);
    for y in 0..side {
        for x in 0..side {
            let v = m[(y as usize * n / side as usize) * n + x as usize * n / side as usize];
            let c = if symmetric {
                let t = (v / lim).clamp(-1.0, 1.0);
                if t >= 0.0 {
                    [255, (255.0 * (1.0 - t)) as u8, (255.0 * (1.0 - t)) as u8]
                } else {
                    [(255.0 * (1.0 + t)) as u8, (255.0 * (1.0 + t)) as u8, 255]
                }
            } else {
                let t = ((v - min) / (max - min).max(1e-12)).clamp(0.0, 1.0);
                [
                    (255.0 * t) as u8,
                    (200.0 * t * (1.0 - t) * 4.0) as u8,
                    (255.0 * (1.0 - t)) as u8,
                ]
            };
            data.extend_from_slice(&[c[0], c[1], c[2], 255]);
        }
    }
    Rgba {
        width: side,
        height: side,
        data,
    }
}

pub fn run(a: GalleryArgs) -> Result<()> {
    crate::common::refuse_overwrite(&a.out, a.force)?;
    let (model, params) = crate::common::load_model(a.model.as_ref())?;
    let images = load_idx_images(&crate::common::vendored(&a.images)?)?;
    gallery(&model, &params, &images, a.start, a.count, &a.out)?;
    println!(
        "wrote {} (rows: input | surface matrix S | mesh)",
        a.out.display()
    );
    Ok(())
}

/// Rows of input | surface matrix | mesh for images `start..start + count`.
pub fn gallery(
    model: &meshformer::Model,
    params: &[f32],
    images: &meshformer::Images,
    start: usize,
    count: usize,
    out: &std::path::Path,
) -> Result<()> {
    let side = VIEW_SIDE as u32 * SCALE;
    let mut rows = Vec::new();
    for i in start..(start + count).min(images.count) {
        let img = images.image(i);
        let (res, _) = model.forward(params, img)?;
        let n = res.vertices.nrows();
        let s = res.surface_f64();
        let mesh = mesh_from(res.points(), s.clone())?;
        let input = Rgba::from_grey(
            &img.iter().map(|&v| v as f64).collect::<Vec<_>>(),
            VIEW_SIDE,
            VIEW_SIDE,
            SCALE,
        );
        rows.push(vec![
            input,
            heat(&s, n, side, true),
            picture(&mesh, img, VIEW_SIDE, VIEW_SIDE, SCALE)?,
        ]);
    }
    if rows.is_empty() {
        return Err(CliError::Nothing("no images selected"));
    }
    Ok(write_atomic(out, &grid(&rows).to_png()?)?)
}

pub fn run_attention(a: AttentionArgs) -> Result<()> {
    crate::common::refuse_overwrite(&a.out, a.force)?;
    let (model, params) = crate::common::load_model(a.model.as_ref())?;
    let images = load_idx_images(&crate::common::vendored(&a.images)?)?;
    if a.index >= images.count {
        return Err(CliError::OutOfRange {
            what: "image",
            index: a.index,
            count: images.count,
        });
    }
    let img = images.image(a.index);
    let (out, cache) = model.forward(&params, img)?;
    let n = out.vertices.nrows();
    if a.vertex >= n {
        return Err(CliError::OutOfRange {
            what: "vertex",
            index: a.vertex,
            count: n,
        });
    }
    let last = cache
        .decoder()
        .last()
        .ok_or(CliError::Nothing("model has no decoder blocks"))?;
    // Cross-attention of the vertex's query over the patches (7 × 7 at the 28 view, 14 × 14
    // at the 56), mean over heads.
    let probs = &last.cross_attn.probs;
    let tokens = probs[0].ncols();
    let per = (tokens as f64).sqrt().round() as usize;
    let mut cross = vec![0.0f64; tokens];
    for p in probs {
        for t in 0..tokens {
            cross[t] += p[[a.vertex, t]] as f64 / probs.len() as f64;
        }
    }
    let mx = cross.iter().cloned().fold(1e-12, f64::max);
    let mut overlay = Rgba::from_grey(
        &img.iter().map(|&v| v as f64 * 0.5).collect::<Vec<_>>(),
        VIEW_SIDE,
        VIEW_SIDE,
        SCALE,
    );
    let side = overlay.width;
    for y in 0..side {
        for x in 0..side {
            let t = (y as usize * per / side as usize) * per + x as usize * per / side as usize;
            let w = cross[t] / mx;
            let i = ((y * side + x) * 4) as usize;
            overlay.data[i] = (overlay.data[i] as f64 * (1.0 - w) + 255.0 * w) as u8;
            overlay.data[i + 1] = (overlay.data[i + 1] as f64 * (1.0 - 0.5 * w)) as u8;
        }
    }
    // Self-attention of the geometry head (softmax of A, mean over heads) as dot sizes.
    let selfw = model.head_attention(&cache, 0, a.vertex);
    let verts = out.points();
    let mesh = mesh_from(verts.clone(), out.surface_f64())?;
    let base = picture(&mesh, img, VIEW_SIDE, VIEW_SIDE, SCALE)?;
    let dots = draw_dots(&base, &verts, &selfw, a.vertex)?;
    write_atomic(&a.out, &grid(&[vec![overlay, dots]]).to_png()?)?;
    println!(
        "wrote {} (left: cross-attention over the image; right: self-attention over the mesh)",
        a.out.display()
    );
    Ok(())
}

fn draw_dots(base: &Rgba, verts: &[[f64; 2]], w: &[f64], chosen: usize) -> Result<Rgba> {
    use tiny_skia::{FillRule, Paint, PathBuilder, Pixmap, Transform};
    let mut pm = Pixmap::from_vec(
        base.data.clone(),
        tiny_skia::IntSize::from_wh(base.width, base.height)
            .ok_or(CliError::Nothing("empty picture"))?,
    )
    .ok_or(CliError::Nothing("picture size out of range"))?;
    let mx = w.iter().cloned().fold(1e-12, f64::max);
    let half = base.width as f32 / 2.0;
    for (i, v) in verts.iter().enumerate() {
        let r = 1.5 + 6.0 * (w[i] / mx) as f32;
        let mut pb = PathBuilder::new();
        pb.push_circle((v[0] as f32 + 1.0) * half, (v[1] as f32 + 1.0) * half, r);
        let mut paint = Paint::default();
        if i == chosen {
            paint.set_color_rgba8(40, 255, 40, 255);
        } else {
            paint.set_color_rgba8(80, 200, 255, 220);
        }
        if let Some(p) = pb.finish() {
            pm.fill_path(&p, &paint, FillRule::Winding, Transform::identity(), None);
        }
    }
    Ok(meshformer::plot::rgba_of(&pm))
}
