//! Inference with S evaluated only on the Delaunay edges gives the same meshes as with the
//! whole surface matrix.

use meshformer::ForwardCache;
use meshformer::checkpoint;
use meshformer::predict_batch;
use meshformer::{Split, load_mnist};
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
    // A fit starts from the whole matrix: the lazy prediction has none, and says so.
    let fit = meshformer::FitConfig::DEFAULT.with_steps(2);
    let cfg = meshformer::loss::LossConfig::default();
    let err = meshformer::fit_mesh(&lazy[0], imgs[0], &cfg, fit).unwrap_err();
    assert!(
        matches!(
            err,
            meshformer::Error::Length {
                got: 0,
                expected: 6561,
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("whole matrix"), "{err}");
    let fitted = meshformer::fit_mesh(&full[0], imgs[0], &cfg, fit).unwrap();
    assert_eq!(fitted.vertices.len(), 81);
}

#[test]
fn wrong_image_sizes_and_empty_batches_are_typed_errors() {
    use meshformer::{Model, ModelConfig};
    let model = Model::new(ModelConfig::tiny());
    let params = model.init::<f32>(0);
    let good = vec![0.0f32; 28 * 28];
    let short = vec![0.0f32; 27 * 28];
    let mut cache = ForwardCache::default();
    let err = predict_batch(&model, &params, &[&good, &short], &mut cache, false).unwrap_err();
    assert!(
        matches!(
            err,
            meshformer::Error::ImageSize {
                index: 1,
                got: 756,
                expected: 784,
                side: 28
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("image 1 has 756 values"));
    assert!(predict_batch(&model, &params, &[], &mut cache, false).is_err());
    assert!(model.forward(&params[1..], &good).is_err());
    assert!(model.forward(&params, &good).is_ok());
}

#[test]
fn backward_with_wrong_shapes_is_a_typed_error() {
    use meshformer::geometry_head::SurfacePair;
    use meshformer::{Model, ModelConfig};
    use ndarray::Array2;
    let model = Model::new(ModelConfig::tiny());
    let params = model.init::<f32>(0);
    let mut grads = vec![0.0f32; params.len()];
    let mut cache = ForwardCache::default();
    let n = ModelConfig::tiny().vertices();
    // Before any forward pass.
    let dv = Array2::<f32>::zeros((n, 2));
    assert!(
        model
            .backward(&params, &mut grads, &mut cache, dv.view())
            .is_err()
    );
    let image = vec![0.1f32; 28 * 28];
    model.forward_into(&params, &[&image], &mut cache).unwrap();
    let pairs = [
        SurfacePair {
            sample: 0,
            i: 0,
            j: 1,
        },
        SurfacePair {
            sample: 0,
            i: 1,
            j: 2,
        },
    ];
    model.surface(&params, &mut cache, &pairs);
    // One S gradient for two pairs; a short gradient buffer; ∂L/∂vertices of the wrong shape.
    let err = model
        .surface_backward(&params, &mut grads, &mut cache, &[1.0])
        .unwrap_err();
    assert!(
        err.to_string()
            .contains("1 S gradients given for the 2 pairs"),
        "{err}"
    );
    assert!(
        model
            .surface_backward(&params, &mut grads[1..], &mut cache, &[1.0, 1.0])
            .is_err()
    );
    let wrong = Array2::<f32>::zeros((n + 1, 2));
    let err = model
        .backward(&params, &mut grads, &mut cache, wrong.view())
        .unwrap_err();
    assert!(err.to_string().contains("∂L/∂vertices"), "{err}");
    // The right shapes still work.
    model
        .surface_backward(&params, &mut grads, &mut cache, &[1.0, 1.0])
        .unwrap();
    model
        .backward(&params, &mut grads, &mut cache, dv.view())
        .unwrap();
    assert!(grads.iter().any(|&g| g != 0.0) && grads.iter().all(|g| g.is_finite()));
}

#[test]
fn init_follows_each_declaration_and_the_surface_head_settings() {
    use meshformer::{Init, Model, ModelConfig};
    let plain = {
        let mut c = ModelConfig::tiny();
        c.surf_w_scale = 1.0;
        c.surf_bias = 0.0;
        Model::new(c)
    };
    let mut c = ModelConfig::tiny();
    c.surf_w_scale = 0.5;
    c.surf_bias = 0.75;
    let model = Model::new(c);
    let (p, q) = (model.init::<f64>(3), plain.init::<f64>(3));
    let layout = model.layout();
    let w = layout
        .get("head.surf.fc2.weight")
        .expect("the S-MLP output weight");
    let b = layout
        .get("head.surf.fc2.bias")
        .expect("the S-MLP output bias");
    for s in layout.specs() {
        for i in s.offset..s.offset + s.len() {
            let want = if s.name == b.name {
                0.75
            } else if s.name == w.name {
                0.5 * q[i]
            } else {
                q[i]
            };
            assert_eq!(p[i], want, "{} [{}]", s.name, i - s.offset);
            if let Init::Constant(v) = s.init
                && s.name != b.name
            {
                assert_eq!(p[i], v, "{}", s.name);
            }
        }
    }
}

#[test]
fn with_a_silent_output_layer_the_vertices_are_the_scaled_template() {
    // v = tanh(out(y) + atanh(κ·t)): with `out` zeroed, every image gives κ·t.
    use meshformer::{Model, ModelConfig};
    let model = Model::new(ModelConfig::tiny());
    let mut p = model.init::<f64>(1);
    for name in ["head.out.weight", "head.out.bias"] {
        let s = model
            .layout()
            .get(name)
            .expect("the geometry head's output layer");
        p[s.offset..s.offset + s.len()].fill(0.0);
    }
    let kappa = model.config.vertex_kappa;
    let image: Vec<f32> = (0..28 * 28).map(|i| (i % 5) as f32 / 5.0).collect();
    let (out, _) = model.forward(&p, &image).unwrap();
    for (i, t) in model.config.template_points().iter().enumerate() {
        for c in 0..2 {
            let v = out.vertices[[i, c]];
            assert!(
                (v - kappa * t[c]).abs() < 1e-12,
                "vertex {i}: {v} vs {}",
                kappa * t[c]
            );
        }
    }
}

/// The shipped small model and the first test digit as a native image.
fn small_model_and_first_digit() -> (checkpoint::Checkpoint, meshformer::NativeImage) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let small = checkpoint::load(&root.join("models/meshformer-small.safetensors")).unwrap();
    let (images, _) = load_mnist(&root.join("data/mnist"), Split::Test).unwrap();
    let image = meshformer::NativeImage {
        width: 28,
        height: 28,
        pixels: images.image(0).to_vec(),
    };
    (small, image)
}

/// A model file's own `min_feature` is what its meshes drop unless the settings say
/// otherwise: saved and loaded with it, applied by `mesh_native` when the settings leave
/// it unset, overridden when they set it; a file written without it (every trained
/// checkpoint, the small model) drops nothing.
#[test]
fn a_model_files_min_feature_is_its_meshes_default() {
    use meshformer::{MeshSettings, Method, mesh_native};
    let (small, image) = small_model_and_first_digit();
    assert_eq!(small.model.config.min_feature, 0);
    let mut model = small.model.clone();
    // Larger than the view: every feature is dropped.
    model.config.min_feature = 28 * 28 + 1;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    checkpoint::save(&path, &model, &small.params, None, None).unwrap();
    let loaded = checkpoint::load(&path).unwrap();
    assert_eq!(loaded.model.config.min_feature, 28 * 28 + 1);
    let mut s = MeshSettings::new(Method::Model);
    let faces = |m: &meshformer::Model, s: &MeshSettings| {
        mesh_native(&image, Some((m, &small.params)), s)
            .unwrap()
            .faces
            .len()
    };
    let as_predicted = faces(&small.model, &s);
    assert!(as_predicted > 0);
    assert_eq!(faces(&loaded.model, &s), 0);
    s.min_feature = Some(0);
    assert_eq!(faces(&loaded.model, &s), as_predicted);
}

/// A model file's own `smooth_boundary` is its meshes' default, as `min_feature` is: saved
/// and loaded with it, applied when the settings leave it unset (the vertices move, the
/// faces stay), overridden when they set it.
#[test]
fn a_model_files_boundary_smoothing_is_its_meshes_default() {
    use meshformer::{MeshSettings, Method, mesh_native};
    let (small, image) = small_model_and_first_digit();
    assert_eq!(small.model.config.smooth_boundary, 0);
    let mut model = small.model.clone();
    model.config.smooth_boundary = 2;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    checkpoint::save(&path, &model, &small.params, None, None).unwrap();
    let loaded = checkpoint::load(&path).unwrap();
    assert_eq!(loaded.model.config.smooth_boundary, 2);
    let mut s = MeshSettings::new(Method::Model);
    let mesh = |m: &meshformer::Model, s: &MeshSettings| {
        mesh_native(&image, Some((m, &small.params)), s).unwrap()
    };
    let (as_predicted, smoothed) = (mesh(&small.model, &s), mesh(&loaded.model, &s));
    assert_eq!(smoothed.faces, as_predicted.faces);
    assert_ne!(smoothed.vertices, as_predicted.vertices);
    s.smooth_boundary = Some(0);
    assert_eq!(mesh(&loaded.model, &s), as_predicted);
}

#[test]
fn visible_faces_are_those_whose_surface_score_is_positive() {
    // A unit square split in two: S = 0 on every pair makes s_surf exactly 0 (not visible),
    // S = ±1 on the diagonal's triangles' edges shows the one whose edges are all positive.
    let v = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
    let none = meshformer::mesh_from(v.clone(), vec![0.0; 16]).unwrap();
    assert_eq!(none.all_faces.len(), 2);
    assert!(none.faces.is_empty() && none.s_surf.iter().all(|&s| s == 0.0));
    let all = meshformer::mesh_from(v.clone(), vec![1.0; 16]).unwrap();
    assert_eq!(all.faces, all.all_faces);
    let mut s = vec![-1.0; 16];
    let keep = all.all_faces[0];
    for (a, b) in [(keep[0], keep[1]), (keep[1], keep[2]), (keep[2], keep[0])] {
        s[a as usize * 4 + b as usize] = 1.0;
        s[b as usize * 4 + a as usize] = 1.0;
    }
    let one = meshformer::mesh_from(v, s).unwrap();
    assert_eq!(one.faces, vec![keep]);
}
