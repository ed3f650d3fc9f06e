//! `meshformer bench --json` reports a training step per template side, with global
//! attention and with each window that fits, at both encoder sides (no timing is asserted, only the figures'
//! presence and consistency).

mod common;
use common::meshformer;

#[test]
fn bench_json_has_a_step_per_template_side_attention_and_view() {
    let out = meshformer(&[
        "bench",
        "--presets",
        "tiny",
        "--sides",
        "3,5",
        "--windows",
        "3,5",
        "--views",
        "28,56",
        "--reps",
        "1",
        "--train-batch",
        "4",
        "--infer-batch",
        "2",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let sizes = &v["templates"]["sizes"];
    assert_eq!(v["templates"]["preset"], "tiny");
    for (attention, sides) in [
        ("global", &[3, 5][..]),
        ("window_3", &[3, 5]),
        ("window_5", &[5]),
        ("global_view56", &[3, 5]),
        ("window_3_view56", &[3, 5]),
        ("window_5_view56", &[5]),
    ] {
        let entries = sizes[attention].as_object().unwrap();
        assert_eq!(entries.len(), sides.len(), "{attention}: {entries:?}");
        for side in sides {
            let e = &entries[&side.to_string()];
            assert_eq!(e["vertices"], side * side);
            let step = e["train_step_s"].as_f64().unwrap();
            let per = e["step_s_per_vertex"].as_f64().unwrap();
            assert!(
                step > 0.0 && (per * (side * side) as f64 - step).abs() < 1e-12 * step.max(1.0)
            );
            assert!(e["peak_rss_bytes"].as_u64().unwrap() > 0);
        }
        assert_eq!(entries[&sides[0].to_string()]["per_vertex_ratio"], 1.0);
    }
    assert_eq!(sizes.as_object().unwrap().len(), 6);
}
