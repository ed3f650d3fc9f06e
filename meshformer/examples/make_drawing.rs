//! Writes `docs/drawing.png`, the 400 × 400 drawing the README meshes with each method: a
//! hand-drawn-looking "8" (two loops, so two holes) in black ink on white paper.
//!
//! `cargo run --release -p meshformer --example make_drawing`

use tiny_skia::{LineCap, Paint, PathBuilder, Pixmap, Stroke, Transform};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut pm = Pixmap::new(400, 400).ok_or("pixmap")?;
    pm.fill(tiny_skia::Color::WHITE);
    let mut pb = PathBuilder::new();
    // Upper loop, slightly tilted; lower loop, larger; they cross at the waist.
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
    println!("wrote docs/drawing.png");
    Ok(())
}
