//! The whole model on the tiny preset, through the real triangulation and rasterizer: the
//! analytic gradient of the loss with respect to every parameter tensor against central
//! finite differences in f64.

use meshformer::model::{Model, ModelConfig};
use meshformer::pipeline::{LossConfig, Workspace, loss_forward, sample_step, target_of};

fn digit_like_image() -> Vec<f32> {
    // A ring, so the target has structure at several scales.
    (0..28 * 28)
        .map(|i| {
            let (r, c) = ((i / 28) as f32 - 13.5, (i % 28) as f32 - 13.5);
            let d = (r * r + c * c).sqrt();
            ((4.0 - (d - 8.0).abs()) / 2.0).clamp(0.0, 1.0)
        })
        .collect()
}

fn loss(
    model: &Model,
    p: &[f64],
    image: &[f32],
    target: &[f64],
    cfg: &LossConfig,
    ws: &mut Workspace,
) -> f64 {
    let (out, _) = model.forward(p, image);
    let s = loss_forward(&out, target, cfg, ws).unwrap();
    1.0 - s.iou + cfg.quality * (1.0 - s.shape)
}

#[test]
fn every_parameter_tensor_matches_finite_differences() {
    let mut config = ModelConfig::tiny();
    // Start with faces visible so every path carries gradient.
    config.surf_bias = 1.0;
    let model = Model::new(config);
    let mut params = model.init::<f64>(3);
    // Larger random weights make the check more searching than a near-identity net.
    for (i, p) in params.iter_mut().enumerate() {
        *p *= 1.0 + 0.3 * ((i * 7919 % 13) as f64 / 13.0);
    }
    let image = digit_like_image();
    // Flipped candidates and the quality term on, so every gradient path is exercised.
    let cfg = LossConfig {
        epsilon: 0.0,
        flips: true,
        quality: 0.3,
        ..LossConfig::default()
    };
    let target = target_of(&image, 28, cfg.render).unwrap();
    let mut ws = Workspace::new(&cfg).unwrap();
    let mut grads = vec![0.0; params.len()];
    sample_step(
        &model, &params, &mut grads, &image, &target, -1.0, &cfg, &mut ws,
    )
    .unwrap();
    let mut worst: (f64, String) = (0.0, String::new());
    for spec in model.layout().specs() {
        // A few entries of every tensor.
        let picks = [0, spec.len() / 2, spec.len() - 1];
        for &j in &picks {
            let i = spec.offset + j;
            let h = 1e-6;
            let orig = params[i];
            params[i] = orig + h;
            let lp = loss(&model, &params, &image, &target, &cfg, &mut ws);
            params[i] = orig - h;
            let lm = loss(&model, &params, &image, &target, &cfg, &mut ws);
            params[i] = orig;
            let fd = (lp - lm) / (2.0 * h);
            let err = (fd - grads[i]).abs() / (fd.abs().max(grads[i].abs()) + 1e-6);
            if err > worst.0 {
                worst = (
                    err,
                    format!("{}[{j}]: analytic {} fd {}", spec.name, grads[i], fd),
                );
            }
            assert!(
                err < 1e-3,
                "{}[{j}]: analytic {} vs finite difference {}",
                spec.name,
                grads[i],
                fd
            );
        }
    }
    eprintln!("worst relative error {:.2e} at {}", worst.0, worst.1);
}
