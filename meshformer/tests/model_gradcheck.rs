//! The whole model on the tiny preset, through the real triangulation and rasterizer: the
//! analytic gradient of the loss with respect to every parameter tensor against central
//! finite differences in f64.

use meshformer::model::{Model, ModelConfig};
use meshformer::pipeline::{
    LossConfig, StepBuffers, Workspace, batch_step, loss_forward, sample_step, target_of,
};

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
    let (out, _) = model.forward(p, image).unwrap();
    let s = loss_forward(out.vertices.view(), out.surface.view(), target, cfg, ws).unwrap();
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
    sample_step(&model, &params, &mut grads, &image, 28, -1.0, &cfg, &mut ws).unwrap();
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

/// Rings of different radii, so the samples of a batch differ.
fn ring(radius: f32) -> Vec<f32> {
    (0..28 * 28)
        .map(|i| {
            let (r, c) = ((i / 28) as f32 - 13.5, (i % 28) as f32 - 12.0);
            let d = (r * r + c * c).sqrt();
            ((3.0 - (d - radius).abs()) / 2.0).clamp(0.0, 1.0)
        })
        .collect()
}

#[test]
fn a_batch_equals_its_samples_one_by_one() {
    let mut config = ModelConfig::tiny();
    config.surf_bias = 1.0;
    let model = Model::new(config);
    let params = model.init::<f64>(5);
    let images: Vec<Vec<f32>> = [5.0, 7.5, 10.0].iter().map(|&r| ring(r)).collect();
    let views: Vec<&[f32]> = images.iter().map(|v| v.as_slice()).collect();
    let (outs, _) = model.forward_batch(&params, &views).unwrap();
    for (img, out) in views.iter().zip(&outs) {
        let (one, _) = model.forward(&params, img).unwrap();
        let dv = (&one.vertices - &out.vertices).mapv(f64::abs).sum();
        let ds = (&one.surface - &out.surface).mapv(f64::abs).sum();
        assert!(
            dv < 1e-12 && ds < 1e-12,
            "vertices differ by {dv}, S by {ds}"
        );
    }
    // Gradients: the batched backward equals the sum of the per-sample ones.
    let cfg = LossConfig {
        epsilon: 0.0,
        ..LossConfig::default()
    };
    let mut ws = Workspace::new(&cfg).unwrap();
    let mut batched = vec![0.0; params.len()];
    let mut bufs = StepBuffers::default();
    let mut stats = Vec::new();
    // Twice through the same buffers: the second step must not see the first's state.
    for _ in 0..2 {
        batched.fill(0.0);
        stats.clear();
        batch_step(
            &model,
            &params,
            &mut batched,
            &views,
            28,
            -1.0,
            &cfg,
            &mut ws,
            &mut bufs,
            &mut stats,
        )
        .unwrap();
    }
    // S evaluated only at the candidates' edges gives the loss of the full matrix.
    for ((img, out), st) in views.iter().zip(&outs).zip(&stats) {
        let target = target_of(img, 28, cfg.render).unwrap();
        let full = loss_forward(
            out.vertices.view(),
            out.surface.view(),
            &target,
            &cfg,
            &mut ws,
        )
        .unwrap();
        assert!(
            (full.iou - st.iou).abs() < 1e-12,
            "{} vs {}",
            full.iou,
            st.iou
        );
        assert_eq!(full.visible, st.visible);
    }
    let mut summed = vec![0.0; params.len()];
    for (img, st) in views.iter().zip(&stats) {
        let one = sample_step(&model, &params, &mut summed, img, 28, -1.0, &cfg, &mut ws).unwrap();
        assert!((one.iou - st.iou).abs() < 1e-12);
    }
    let norm = summed.iter().map(|g| g * g).sum::<f64>().sqrt();
    assert!(norm > 1e-6, "the check needs a non-zero gradient");
    let diff = batched
        .iter()
        .zip(&summed)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    assert!(
        diff < 1e-10 * norm,
        "batched vs per-sample gradient: {diff} (norm {norm})"
    );
}

/// The f32 training path (fast exp/erf, f32 GEMM kernels) against the f64 reference: the
/// same step's gradient of the small preset, at the training loss settings.
#[test]
fn f32_gradient_agrees_with_f64() {
    let model = Model::new(ModelConfig::small());
    let p64 = model.init::<f64>(0);
    let p32: Vec<f32> = p64.iter().map(|&v| v as f32).collect();
    let cfg = LossConfig::default();
    let image = digit_like_image();
    let mut ws = Workspace::new(&cfg).unwrap();
    let mut g64 = vec![0.0f64; p64.len()];
    sample_step(&model, &p64, &mut g64, &image, 28, -1.0, &cfg, &mut ws).unwrap();
    let mut g32 = vec![0.0f32; p32.len()];
    sample_step(&model, &p32, &mut g32, &image, 28, -1.0, &cfg, &mut ws).unwrap();
    for spec in model.layout().specs() {
        let r = spec.offset..spec.offset + spec.len();
        let norm = g64[r.clone()].iter().map(|g| g * g).sum::<f64>().sqrt();
        let diff = g64[r.clone()]
            .iter()
            .zip(&g32[r])
            .map(|(a, &b)| (a - b as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            diff <= 1e-2 * norm + 1e-7,
            "{}: |g32 − g64| = {diff:.3e}, |g64| = {norm:.3e}",
            spec.name
        );
    }
}
