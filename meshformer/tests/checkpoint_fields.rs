//! Checkpoints whose description cannot be built are errors that name the field.

/// A checkpoint whose architecture cannot be built is an error naming the field: a window
/// wider than the template, an even window, a template side out of range, another view.
#[test]
fn a_mismatched_architecture_in_a_checkpoint_names_its_field() {
    use meshformer::{Model, ModelConfig};
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, fn(&mut ModelConfig)); 4] = [
        ("window", |c| c.window = Some(5)),
        ("window", |c| c.window = Some(2)),
        ("grid", |c| c.grid = 1),
        ("image", |c| c.image = 56),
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
