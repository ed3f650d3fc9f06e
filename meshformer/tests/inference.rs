//! Inference with S evaluated only on the Delaunay edges gives the same meshes as with the
//! whole surface matrix.

use meshformer::checkpoint;
use meshformer::data::{Split, load_mnist};
use meshformer::eval::predict_batch;
use meshformer::model::ForwardCache;
use std::path::Path;

#[test]
fn delaunay_edges_only_equals_the_full_surface_matrix() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let ck = checkpoint::load(&root.join("models/meshformer-small.safetensors")).unwrap();
    let (images, _) = load_mnist(&root.join("data/mnist"), Split::Test).unwrap();
    let imgs: Vec<&[f32]> = (0..12).map(|i| images.image(i)).collect();
    let mut cache = ForwardCache::default();
    let lazy = predict_batch(&ck.model, &ck.params, &imgs, &mut cache, false).unwrap();
    let full = predict_batch(&ck.model, &ck.params, &imgs, &mut cache, true).unwrap();
    let mut visible = 0;
    for (a, b) in lazy.iter().zip(&full) {
        assert_eq!(a.vertices, b.vertices);
        assert_eq!(a.all_faces, b.all_faces);
        assert_eq!(a.faces, b.faces);
        for (x, y) in a.s_surf.iter().zip(&b.s_surf) {
            assert!((x - y).abs() <= 1e-5 * (1.0 + y.abs()), "{x} vs {y}");
        }
        visible += a.faces.len();
        assert!(a.faces.len() < a.all_faces.len());
    }
    assert!(visible > 0, "the check needs visible faces");
}
