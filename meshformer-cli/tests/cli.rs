//! The command line on bad input: a clear message on stderr and a non-zero exit, never a
//! panic; and the happy paths of `mesh` and `eval` on a freshly trained tiny model.

mod common;
use common::{fails_with, meshformer};

#[test]
fn bad_input_is_a_message_and_a_non_zero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let d = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    std::fs::write(
        d("corrupt.safetensors"),
        b"\x10\x00\x00\x00\x00\x00\x00\x00{not json at all}",
    )
    .unwrap();
    std::fs::write(d("notes.txt"), b"hello").unwrap();
    std::fs::write(d("labels.idx"), [0, 0, 8, 1, 0, 0, 0, 3, 1, 2, 3]).unwrap();
    let test_images = "data/mnist/t10k-images-idx3-ubyte.gz";

    fails_with(
        &meshformer(&["eval", "--model", &d("missing.safetensors"), "--limit", "1"]),
        "missing.safetensors",
    );
    fails_with(
        &meshformer(&["eval", "--model", &d("corrupt.safetensors"), "--limit", "1"]),
        "bad checkpoint",
    );
    fails_with(
        &meshformer(&[
            "eval",
            "--images",
            &d("notes.txt"),
            "--model",
            &d("corrupt.safetensors"),
        ]),
        "bad IDX magic",
    );
    fails_with(
        &meshformer(&[
            "eval",
            "--images",
            test_images,
            "--labels",
            &d("labels.idx"),
        ]),
        "3 labels",
    );
    // Inputs are read before the model, so the unreadable image is what is reported.
    fails_with(
        &meshformer(&[
            "mesh",
            &d("notes.txt"),
            "--model",
            &d("corrupt.safetensors"),
        ]),
        "notes.txt: cannot read image",
    );
    fails_with(
        &meshformer(&[
            "train",
            "--train-images",
            test_images,
            "--train-labels",
            &d("labels.idx"),
            "--out",
            &d("run"),
        ]),
        "3 labels",
    );
    fails_with(
        &meshformer(&["train", "--preset", "huge", "--out", &d("run2")]),
        "invalid value 'huge' for '--preset <PRESET>'",
    );
    // A run directory that cannot be created (its parent is a file).
    fails_with(
        &meshformer(&[
            "train",
            "--preset",
            "tiny",
            "--steps",
            "1",
            "--out",
            &d("notes.txt/run"),
        ]),
        "notes.txt",
    );
}

#[test]
fn train_then_mesh_and_eval_a_tiny_model() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let out = meshformer(&[
        "train",
        "--preset",
        "tiny",
        "--steps",
        "3",
        "--eval-every",
        "3",
        "--eval-n",
        "5",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let model = run.join("checkpoint.safetensors");
    assert!(run.join("metrics.jsonl").exists() && run.join("curve.png").exists());
    let m = model.to_str().unwrap();
    let out = meshformer(&["eval", "--model", m, "--limit", "20", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in [
        "images",
        "pixel_accuracy",
        "iou",
        "f_shape_median",
        "triangles_mean",
        "genus_match",
        "seconds",
    ] {
        assert!(v.get(k).is_some(), "missing key {k}");
    }
    assert_eq!(v["images"], 20);
    let meshes = dir.path().join("meshes");
    let out = meshformer(&[
        "mesh",
        "data/mnist/t10k-images-idx3-ubyte.gz",
        "--limit",
        "2",
        "--model",
        m,
        "--refine",
        "2",
        "--out",
        meshes.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(meshes.join("t10k-images-idx3-ubyte_0.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(json["vertices"].as_array().unwrap().len(), 9);
    for ext in ["svg", "png", "obj"] {
        assert!(
            meshes
                .join(format!("t10k-images-idx3-ubyte_1.{ext}"))
                .exists()
        );
    }
    let out = meshformer(&[
        "mesh",
        "data/mnist/t10k-images-idx3-ubyte.gz",
        "--format",
        "bmp",
        "--model",
        m,
    ]);
    fails_with(&out, "invalid value 'bmp'");
}

/// The built-in models are selected by name; their meshes have their templates' vertex
/// counts; a name that is neither a built-in model nor a file says so.
#[test]
fn built_in_models_are_selected_by_name() {
    let dir = tempfile::tempdir().unwrap();
    for (name, vertices) in [
        ("small", 81),
        ("fine", 289),
        ("fine33", 1089),
        ("fine33-2h", 1089),
    ] {
        let out_dir = dir.path().join(name);
        let out = meshformer(&[
            "mesh",
            "data/mnist/t10k-images-idx3-ubyte.gz",
            "--limit",
            "1",
            "--model",
            name,
            "--format",
            "json",
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let json = std::fs::read_dir(&out_dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|e| e == "json"))
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(json).unwrap()).unwrap();
        let used = v["vertices"].as_array().unwrap().len();
        assert!(used > 3 && used <= vertices, "{name}: {used} vertices");
    }
    fails_with(
        &meshformer(&["eval", "--model", "medium", "--limit", "1"]),
        "medium",
    );
}
