//! The whole model on the tiny preset, through the real triangulation and rasterizer: the
//! analytic gradient of the loss with respect to every parameter tensor against central
//! finite differences in f64.

use meshformer::loss::{
    Against, LossConfig, LossTarget, StepBuffers, Workspace, batch_step, centres_of, loss_forward,
    sample_step, target_of, weight_of,
};
use meshformer::{Model, ModelConfig};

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
    let weight = weight_of(image, 28, cfg).unwrap();
    let centres = centres_of(image, 28, cfg).unwrap();
    let with = Against {
        target,
        weight: &weight,
        centres: &centres,
    };
    let s = loss_forward(out.vertices.view(), out.surface.view(), with, cfg, ws).unwrap();
    1.0 - s.iou + cfg.quality * (1.0 - s.shape) + cfg.centre_weight * s.centre
}

#[test]
fn every_parameter_tensor_matches_finite_differences() {
    every_tensor_matches(ModelConfig::tiny());
}

/// The same check against the ink (`LossTarget::Binary`) with a sharper render, as the
/// binary-target runs train: the step thresholds its own target, as the check's does.
#[test]
fn every_parameter_tensor_matches_finite_differences_against_the_ink_target() {
    every_tensor_matches_in(ModelConfig::tiny(), LossTarget::Binary, 5e-3, 56, 0.0, 0.0);
}

/// The same check against the pixels target with the ring's hole weighted (the soft IoU
/// counting each hole pixel four times), at the sharper render, as such runs train.
#[test]
fn every_parameter_tensor_matches_finite_differences_with_the_hole_weighted_pixels_target() {
    let image = digit_like_image();
    let cfg = LossConfig {
        hole_weight: 3.0,
        ..LossConfig::default()
    };
    let w = weight_of(&image, 28, &cfg).unwrap();
    assert!(w.contains(&4.0) && w.contains(&1.0), "the ring has a hole");
    every_tensor_matches_in(ModelConfig::tiny(), LossTarget::Pixels, 5e-3, 56, 3.0, 0.0);
}

/// The same check against the pixels target with the centre term (each view centre's face
/// against its pixel), as such runs train; the term is large enough to dominate some
/// gradients, and the ring's centres lie in faces of both signs, on and off ink.
#[test]
fn every_parameter_tensor_matches_finite_differences_with_the_centre_term() {
    every_tensor_matches_in(ModelConfig::tiny(), LossTarget::Pixels, 5e-3, 56, 0.0, 2.0);
}

/// The same check against the centred target rendered at 112 × 112 from the 28 view (four
/// times the view, where each pixel's middle is its own ink), as the centred runs train.
#[test]
fn every_parameter_tensor_matches_finite_differences_against_the_centred_target_at_112() {
    every_tensor_matches_in(
        ModelConfig::tiny(),
        LossTarget::Centred,
        1e-2,
        112,
        0.0,
        0.0,
    );
}

/// The same check on a 17 × 17 template (289 vertices) with a 5 × 5 attention window in
/// the decoder and the geometry head.
#[test]
fn every_parameter_tensor_matches_finite_differences_at_side_17_with_local_attention() {
    let mut config = ModelConfig::tiny();
    config.grid = 17;
    config.window = Some(5);
    every_tensor_matches(config);
}

/// The same check with the encoder reading the view upsampled to 56 × 56 (196 patches) and
/// the loss rendering at 112 × 112, as such a model trains.
#[test]
fn every_parameter_tensor_matches_finite_differences_with_the_56_view() {
    let mut config = ModelConfig::tiny();
    config.image = 56;
    every_tensor_matches(config);
}

fn every_tensor_matches(config: ModelConfig) {
    let render = 2 * config.image;
    every_tensor_matches_in(
        config,
        LossTarget::Grey,
        LossConfig::default().sigma,
        render,
        0.0,
        0.0,
    );
}

fn every_tensor_matches_in(
    mut config: ModelConfig,
    target: LossTarget,
    sigma: f64,
    render: usize,
    hole_weight: f64,
    centre_weight: f64,
) {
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
        render,
        target,
        sigma,
        hole_weight,
        centre_weight,
        ..LossConfig::default()
    };
    let target = target_of(&image, 28, &cfg).unwrap();
    let mut ws = Workspace::new(&cfg).unwrap();
    let mut grads = vec![0.0; params.len()];
    sample_step(
        &model,
        &params,
        &mut grads,
        &image,
        -1.0,
        &mut StepBuffers::new(&cfg).unwrap(),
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
    let mut bufs = StepBuffers::new(&cfg).unwrap();
    // Twice through the same buffers: the second step must not see the first's state.
    for _ in 0..2 {
        batched.fill(0.0);
        bufs.stats.clear();
        batch_step(&model, &params, &mut batched, &views, -1.0, &mut bufs).unwrap();
    }
    let stats = bufs.stats.clone();
    // S evaluated only at the candidates' edges gives the loss of the full matrix.
    for ((img, out), st) in views.iter().zip(&outs).zip(&stats) {
        let target = target_of(img, 28, &cfg).unwrap();
        let with = Against {
            target: &target,
            weight: &[],
            centres: &[],
        };
        let full =
            loss_forward(out.vertices.view(), out.surface.view(), with, &cfg, &mut ws).unwrap();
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
        let one = sample_step(
            &model,
            &params,
            &mut summed,
            img,
            -1.0,
            &mut StepBuffers::new(&cfg).unwrap(),
        )
        .unwrap();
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
/// same step's gradient of the small preset, at the training loss settings, within 1e-4
/// relative per tensor and over the whole gradient (measured: 2.8e-5 worst tensor, 5.9e-6
/// whole).
#[test]
fn f32_gradient_agrees_with_f64() {
    let model = Model::new(ModelConfig::small());
    let p64 = model.init::<f64>(0);
    let p32: Vec<f32> = p64.iter().map(|&v| v as f32).collect();
    let cfg = LossConfig::default();
    let image = digit_like_image();
    let mut g64 = vec![0.0f64; p64.len()];
    sample_step(
        &model,
        &p64,
        &mut g64,
        &image,
        -1.0,
        &mut StepBuffers::new(&cfg).unwrap(),
    )
    .unwrap();
    let mut g32 = vec![0.0f32; p32.len()];
    sample_step(
        &model,
        &p32,
        &mut g32,
        &image,
        -1.0,
        &mut StepBuffers::new(&cfg).unwrap(),
    )
    .unwrap();
    let (mut worst, mut total_diff, mut total_norm) = (0.0f64, 0.0f64, 0.0f64);
    for spec in model.layout().specs() {
        let r = spec.offset..spec.offset + spec.len();
        let norm = g64[r.clone()].iter().map(|g| g * g).sum::<f64>().sqrt();
        let diff = g64[r.clone()]
            .iter()
            .zip(&g32[r])
            .map(|(a, &b)| (a - b as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        if norm > 1e-6 {
            worst = worst.max(diff / norm);
        }
        total_diff += diff * diff;
        total_norm += norm * norm;
        // 1e-4 relative per tensor, over an absolute floor for tensors whose f64 gradient
        // is (near) zero — the attention key biases, exactly zero in f64, get f32 rounding
        // noise of about eps_f32 times the gradients they are computed from (≈ 1e-7).
        assert!(
            diff <= 1e-4 * norm + 1e-7,
            "{}: |g32 − g64| = {diff:.3e}, |g64| = {norm:.3e}",
            spec.name
        );
    }
    let whole = (total_diff / total_norm).sqrt();
    eprintln!("f32 vs f64: worst tensor {worst:.2e}, whole gradient {whole:.2e}");
    assert!(whole <= 1e-4, "whole gradient: relative error {whole:.2e}");
}

/// The training configuration — culling on (ε = 1e-4), flipped candidates, the quality term
/// at the shipped λ = 0.2 — on the tiny preset for three seeds and two images: for every
/// tensor its first and last entries and 32 more drawn at random (seeded; all of a tensor
/// with fewer), each against a central difference in f64 wherever the loss is smooth within
/// the step (culling, the min of the face score and the nearest edge switch at isolated
/// points; a coordinate whose one-sided differences disagree is skipped, and at least 90% of
/// them must be checked). Error at most 1e-4·max(|fd|, |analytic|) + 1e-8, and every
/// tensor but the attention key biases (whose gradient the softmax makes exactly zero) must
/// carry a non-zero gradient somewhere in the run.
#[test]
fn sampled_entries_of_every_tensor_with_the_training_configuration() {
    let cfg = LossConfig {
        flips: true,
        quality: 0.2,
        ..LossConfig::default()
    };
    assert!(cfg.epsilon > 0.0, "the training default culls");
    let images = [digit_like_image(), ring(6.5)];
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move |n: usize| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng % n as u64) as usize
    };
    let (mut checked, mut tried) = (0usize, 0usize);
    let mut config = ModelConfig::tiny();
    config.surf_bias = 1.0;
    let model = Model::new(config);
    let mut alive = vec![false; model.layout().specs().len()];
    for seed in [1u64, 2, 3] {
        let mut params = model.init::<f64>(seed);
        for (i, p) in params.iter_mut().enumerate() {
            *p *= 1.0 + 0.3 * ((i * 7919 % 13) as f64 / 13.0);
        }
        for image in &images {
            let target = target_of(image, 28, &cfg).unwrap();
            let mut ws = Workspace::new(&cfg).unwrap();
            let mut grads = vec![0.0; params.len()];
            sample_step(
                &model,
                &params,
                &mut grads,
                image,
                -1.0,
                &mut StepBuffers::new(&cfg).unwrap(),
            )
            .unwrap();
            for (si, spec) in model.layout().specs().iter().enumerate() {
                let mut picks: Vec<usize> = if spec.len() <= 34 {
                    (0..spec.len()).collect()
                } else {
                    let mut p = vec![0, spec.len() - 1];
                    p.extend((0..32).map(|_| next(spec.len())));
                    p
                };
                picks.dedup();
                for j in picks {
                    let i = spec.offset + j;
                    tried += 1;
                    if grads[i].abs() > 1e-9 {
                        alive[si] = true;
                    }
                    let h = 1e-6;
                    let orig = params[i];
                    let mut at = |d: f64| {
                        params[i] = orig + d;
                        let l = loss(&model, &params, image, &target, &cfg, &mut ws);
                        params[i] = orig;
                        l
                    };
                    let (lp, l0, lm) = (at(h), at(0.0), at(-h));
                    let (fwd, bwd) = ((lp - l0) / h, (l0 - lm) / h);
                    let fd = (lp - lm) / (2.0 * h);
                    if (fwd - bwd).abs() > 1e-5 * (1.0 + fd.abs()) {
                        continue;
                    }
                    checked += 1;
                    // Relative 1e-4, over an absolute floor of 1e-8: the central difference
                    // with h = 1e-6 on a loss of order 1 carries rounding noise of about
                    // eps_mach·|L|/h ≈ 1e-10 (truncation, h² times the third derivative, is
                    // far below).
                    let tol = 1e-4 * fd.abs().max(grads[i].abs()) + 1e-8;
                    assert!(
                        (fd - grads[i]).abs() <= tol,
                        "seed {seed} {}[{j}]: analytic {} vs finite difference {fd}",
                        spec.name,
                        grads[i]
                    );
                }
            }
        }
    }
    eprintln!("{checked} of {tried} sampled entries checked");
    assert!(
        10 * checked >= 9 * tried,
        "only {checked} of {tried} entries were smooth"
    );
    // Attention key biases add q·b to every key of a query alike, which the softmax cancels:
    // their gradient is exactly zero (and was checked so above). Every other tensor must
    // carry gradient.
    let dead: Vec<&str> = model
        .layout()
        .specs()
        .iter()
        .zip(&alive)
        .filter(|(s, a)| !**a && !s.name.ends_with(".k.bias"))
        .map(|(s, _)| s.name.as_str())
        .collect();
    assert!(dead.is_empty(), "tensors without any gradient: {dead:?}");
}
