//! The README's "mesh your own image" figure: writes `docs/drawing.png`, a 400 × 400
//! hand-drawn-looking "8" (two loops, so two holes) in black ink on white paper, and
//! `docs/methods.png`, that drawing meshed by each method (model, classical, refined).
//!
//! `cargo run --release -p meshformer --example readme_figures`

use meshformer::checkpoint::load;
use meshformer::export::picture;
use meshformer::load_native;
use meshformer::{MeshSettings, Method, mesh_native};
use std::path::Path;
use tiny_skia::{LineCap, Paint, PathBuilder, Pixmap, Stroke, Transform};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut pm = Pixmap::new(400, 400).ok_or("pixmap")?;
    pm.fill(tiny_skia::Color::WHITE);
    let mut pb = PathBuilder::new();
    // Upper loop, lower loop (larger), and a tail; they cross at the waist.
    pb.push_oval(tiny_skia::Rect::from_xywh(138.0, 52.0, 128.0, 120.0).ok_or("rect")?);
    pb.push_oval(tiny_skia::Rect::from_xywh(112.0, 160.0, 170.0, 180.0).ok_or("rect")?);
    pb.move_to(150.0, 320.0);
    pb.cubic_to(190.0, 370.0, 260.0, 360.0, 300.0, 345.0);
    let path = pb.finish().ok_or("path")?;
    let mut paint = Paint::default();
    paint.set_color_rgba8(20, 20, 20, 255);
    paint.anti_alias = true;
    let stroke = Stroke {
        width: 30.0,
        line_cap: LineCap::Round,
        ..Stroke::default()
    };
    let t = Transform::from_rotate_at(-8.0, 200.0, 200.0);
    pm.stroke_path(&path, &paint, &stroke, t, None);
    std::fs::create_dir_all("docs")?;
    pm.save_png("docs/drawing.png")?;

    let image = load_native(Path::new("docs/drawing.png"))?;
    let ck = load(Path::new("models/meshformer-small.safetensors"))?;
    let (w, h) = (image.width, image.height);
    let mut out = Pixmap::new(3 * w as u32 + 20, h as u32).ok_or("pixmap")?;
    out.fill(tiny_skia::Color::WHITE);
    for (k, method) in [Method::Model, Method::Classical, Method::Refined]
        .into_iter()
        .enumerate()
    {
        let mesh = mesh_native(
            &image,
            Some((&ck.model, &ck.params)),
            &MeshSettings::new(method),
        )?;
        let pic = picture(&mesh, &image.pixels, w, h, 1)?;
        let panel = Pixmap::from_vec(
            pic.data.clone(),
            tiny_skia::IntSize::from_wh(pic.width, pic.height).ok_or("size")?,
        )
        .ok_or("panel")?;
        out.draw_pixmap(
            (k * (w + 10)) as i32,
            0,
            panel.as_ref(),
            &tiny_skia::PixmapPaint::default(),
            Transform::identity(),
            None,
        );
        println!(
            "{}: {} vertices, {} faces",
            method.name(),
            mesh.vertices.len(),
            mesh.faces.len()
        );
    }
    out.save_png("docs/methods.png")?;
    println!("wrote docs/drawing.png and docs/methods.png");
    Ok(())
}
