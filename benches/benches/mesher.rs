//! The `classical` and `refined` meshers on docs/drawing.png resized to 1,024 × 1,024
//! (bilinear, ink = 1 − grey), with a 2,000-vertex budget, one thread: the workload of
//! `benches/triangle_compare.py --picture docs/drawing.png --side 1024 --max-vertices 2000`,
//! without the process start, the file reading and the evaluation around it.

use criterion::{Criterion, criterion_group, criterion_main};
use meshformer::{MeshSettings, Method, NativeImage, mesh_native};
use std::hint::black_box;

fn drawing(side: u32) -> NativeImage {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/drawing.png");
    let grey = image::open(path).expect("docs/drawing.png").to_luma8();
    let grey = image::imageops::resize(&grey, side, side, image::imageops::FilterType::Triangle);
    NativeImage {
        width: side as usize,
        height: side as usize,
        pixels: grey.pixels().map(|p| 1.0 - p.0[0] as f32 / 255.0).collect(),
    }
}

fn bench(c: &mut Criterion) {
    let image = drawing(1024);
    for method in [Method::Classical, Method::Refined] {
        let mut s = MeshSettings::new(method);
        s.classical = s.classical.with_max_vertices(2000);
        let m = mesh_native(&image, None, &s).expect("the drawing meshes");
        eprintln!(
            "{}: {} vertices, {} faces",
            method.name(),
            m.vertices.len(),
            m.faces.len()
        );
        c.bench_function(&format!("{}_drawing_1024_2000v", method.name()), |b| {
            b.iter(|| black_box(mesh_native(black_box(&image), None, &s).unwrap()))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
