//! Checkpoints whose description cannot be built are errors that name the field.

/// A checkpoint whose architecture cannot be built is an error naming the field: a window
/// wider than the template, an even window, a template side out of range, an encoder side other than 28 or 56.
#[test]
fn a_mismatched_architecture_in_a_checkpoint_names_its_field() {
    use meshformer::{Model, ModelConfig};
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, fn(&mut ModelConfig)); 4] = [
        ("window", |c| c.window = Some(5)),
        ("window", |c| c.window = Some(2)),
        ("grid", |c| c.grid = 1),
        ("image", |c| c.image = 42),
    ];
    for (k, (field, edit)) in cases.into_iter().enumerate() {
        let model = Model::new(ModelConfig::tiny());
        let params = model.init::<f32>(0);
        let mut bad = model.clone();
        edit(&mut bad.config);
        let path = dir.path().join(format!("bad{k}.safetensors"));
        meshformer::checkpoint::save(&path, &bad, &params, None, None).unwrap();
        let err = meshformer::checkpoint::load(&path).unwrap_err().to_string();
        assert!(err.contains(&format!("{field} must be")), "{field}: {err}");
    }
}

/// A model whose encoder reads the 56 view saves and loads, predicts from the 28 × 28 view
/// as a 28-view model does, and its parameters do not load into a 28-view run (the patch
/// grid differs): an error naming the tensor.
#[test]
fn a_56_view_model_round_trips_and_does_not_pass_for_a_28_one() {
    use meshformer::{Model, ModelConfig, predict};
    let dir = tempfile::tempdir().unwrap();
    let mut config = ModelConfig::tiny();
    config.image = 56;
    let model = Model::new(config);
    let params = model.init::<f32>(0);
    let path = dir.path().join("view56.safetensors");
    meshformer::checkpoint::save(&path, &model, &params, None, None).unwrap();
    let loaded = meshformer::checkpoint::load(&path).unwrap();
    assert_eq!(loaded.model.config.image, 56);
    let view: Vec<f32> = (0..28 * 28)
        .map(|i| ((i % 28 + i / 28) % 7) as f32 / 7.0)
        .collect();
    let a = predict(&model, &params, &view).unwrap();
    let b = predict(&loaded.model, &loaded.params, &view).unwrap();
    assert_eq!(a, b);
    let err = predict(&model, &params, &view[..56])
        .unwrap_err()
        .to_string();
    assert!(err.contains("784"), "{err}");
    // The same parameters under a 28-view description: the position table is 49 rows, not 196.
    let mut small = model.clone();
    small.config.image = 28;
    let bad = dir.path().join("bad.safetensors");
    meshformer::checkpoint::save(&bad, &small, &params, None, None).unwrap();
    let err = meshformer::checkpoint::load(&bad).unwrap_err().to_string();
    assert!(err.contains("pos"), "{err}");
}
