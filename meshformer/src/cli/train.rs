//! `meshformer train`.

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use meshformer::Error;
use meshformer::data::{Split, load_mnist, load_pair};
use meshformer::model::ModelConfig;
use meshformer::train::{RunDir, TrainConfig, Trainer, append_jsonl};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Architecture preset: small or paper.
    #[arg(long, default_value = "small")]
    preset: String,
    /// MNIST directory (IDX gz files).
    #[arg(long, default_value = "data/mnist")]
    data: PathBuf,
    /// Training images (IDX), instead of the MNIST directory's.
    #[arg(long, requires = "train_labels")]
    train_images: Option<PathBuf>,
    /// Training labels (IDX), checked against the images' count.
    #[arg(long)]
    train_labels: Option<PathBuf>,
    /// Samples per step.
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Total steps (the cosine schedule ends here).
    #[arg(long, default_value_t = 6000)]
    steps: u64,
    /// Epochs over the training subset instead of --steps.
    #[arg(long, conflicts_with = "steps")]
    epochs: Option<f64>,
    /// Stop after this many minutes (a checkpoint is written; --resume continues).
    #[arg(long)]
    minutes: Option<f64>,
    /// Stop (with a checkpoint) after this step, keeping the schedule of --steps.
    #[arg(long)]
    stop_after: Option<u64>,
    /// Peak learning rate.
    #[arg(long, default_value_t = 1e-3)]
    lr: f64,
    /// Warm-up steps (the shipped model's 500: with the reference's 100, 2 of 4 seeds switch
    /// every face on early and never recover; docs/screening.md).
    #[arg(long, default_value_t = 500)]
    warmup: u64,
    /// Final learning rate as a fraction of the peak.
    #[arg(long, default_value_t = 0.0)]
    final_lr_frac: f64,
    /// AdamW β₁.
    #[arg(long, default_value_t = 0.9)]
    beta1: f64,
    /// AdamW β₂.
    #[arg(long, default_value_t = 0.98)]
    beta2: f64,
    /// AdamW decoupled weight decay.
    #[arg(long, default_value_t = 0.01)]
    weight_decay: f64,
    /// Seed (initialisation and batches).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// Train on the first N images (0: all).
    #[arg(long, default_value_t = 10_000)]
    train_n: usize,
    /// Evaluate on the first N test images every --eval-every steps.
    #[arg(long, default_value_t = 250)]
    eval_n: usize,
    /// Steps between evaluations (0: never).
    #[arg(long, default_value_t = 500)]
    eval_every: u64,
    /// Steps between checkpoints.
    #[arg(long, default_value_t = 250)]
    checkpoint_every: u64,
    /// Steps between log lines when not on a terminal.
    #[arg(long, default_value_t = 50)]
    log_every: u64,
    /// Run directory (checkpoint.safetensors, metrics.jsonl, curve.png).
    #[arg(long, default_value = "runs/train")]
    out: PathBuf,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    resume: bool,
    /// Temperature τ of s_triag.
    #[arg(long, default_value_t = 1e-2)]
    tau: f64,
    /// Rasterizer distance temperature γ_d.
    #[arg(long, default_value_t = 1e-2)]
    sigma: f64,
    /// Neighbourhood size K of the inclusion score.
    #[arg(long, default_value_t = 8)]
    k: usize,
    /// Also render the flipped-diagonal candidates.
    #[arg(long)]
    flips: bool,
    /// Weight of the mesh-quality term λ·mean(1 − f_shape) over the Delaunay faces (the
    /// shipped model's 0.2 keeps faces small; 0 is the reference recipe).
    #[arg(long, default_value_t = 0.2)]
    quality: f64,
    /// Clip the gradient's global norm (0: off).
    #[arg(long, default_value_t = 0.0)]
    clip: f64,
    /// Initial bias of the S-MLP output (faces start at opacity sigmoid(3·bias)).
    #[arg(long, default_value_t = -1.0)]
    surf_bias: f64,
    /// Template: hex or grid.
    #[arg(long, default_value = "hex")]
    template: String,
}

pub fn run(a: TrainArgs) -> Result<(), Error> {
    let dir = RunDir(a.out.clone());
    std::fs::create_dir_all(&dir.0).map_err(|e| Error::Io {
        path: dir.0.clone(),
        source: e,
    })?;
    let (train, _) = match (&a.train_images, &a.train_labels) {
        (Some(i), Some(l)) => load_pair(i, l)?,
        _ => load_mnist(&super::resolve(&a.data), Split::Train)?,
    };
    let (test, _) = load_mnist(&super::resolve(&a.data), Split::Test)?;
    let eval_set = test.take(a.eval_n);
    let mut trainer = if a.resume {
        let t = Trainer::resume(&dir.checkpoint())?;
        eprintln!(
            "resumed {} at step {}",
            dir.checkpoint().display(),
            t.opt.step
        );
        t
    } else {
        let mut model = ModelConfig::preset(&a.preset).ok_or_else(|| {
            Error::Invalid(format!("unknown preset {:?} (small, paper)", a.preset))
        })?;
        model.template = match a.template.as_str() {
            "hex" => meshformer::model::Template::Hex,
            "grid" => meshformer::model::Template::Grid,
            t => {
                return Err(Error::Invalid(format!(
                    "unknown template {t:?} (hex, grid)"
                )));
            }
        };
        model.surf_bias = a.surf_bias;
        let mut cfg = TrainConfig::recipe(model);
        cfg.clip = a.clip;
        cfg.batch = a.batch;
        cfg.train_n = a.train_n;
        let n = if a.train_n == 0 {
            train.count
        } else {
            a.train_n.min(train.count)
        };
        cfg.steps = match a.epochs {
            Some(e) => ((e * n as f64) / a.batch as f64).ceil().max(1.0) as u64,
            None => a.steps,
        };
        cfg.lr = a.lr;
        cfg.warmup = a.warmup;
        cfg.final_lr_frac = a.final_lr_frac;
        cfg.adamw.beta1 = a.beta1;
        cfg.adamw.beta2 = a.beta2;
        cfg.adamw.weight_decay = a.weight_decay;
        cfg.seed = a.seed;
        cfg.threads = a.threads;
        cfg.loss.tau = a.tau;
        cfg.loss.sigma = a.sigma;
        cfg.loss.k = a.k;
        cfg.loss.flips = a.flips;
        cfg.loss.quality = a.quality;
        let _ = std::fs::remove_file(dir.log());
        Trainer::new(cfg)?
    };
    let total = trainer.config.steps;
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed_precise} eta {eta}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_position(trainer.opt.step);
    let tty = !pb.is_hidden();
    let t0 = Instant::now();
    let start_step = trainer.opt.step;
    let mut running_iou = None::<f64>;
    while trainer.opt.step < total {
        let s = match trainer.step(&train) {
            Ok(s) => s,
            Err(e) => {
                pb.abandon();
                return Err(e);
            }
        };
        let iou = 1.0 - s.loss;
        let r = running_iou.map_or(iou, |r| 0.98 * r + 0.02 * iou);
        running_iou = Some(r);
        let secs = t0.elapsed().as_secs_f64();
        let rate = (s.step - start_step) as f64 * trainer.config.batch as f64 / secs.max(1e-9);
        append_jsonl(
            &dir.log(),
            &json!({"step": s.step, "loss": s.loss, "visible": s.visible, "faces": s.faces, "lr": s.lr,
                    "grad_norm": s.grad_norm, "pairs": s.pairs, "shape": s.shape, "seconds": secs}),
        )?;
        let msg = format!(
            "loss {:.4} iou {:.3} vis {:.1} shape {:.2} {:.0} samples/s",
            s.loss, r, s.visible, s.shape, rate
        );
        pb.set_position(s.step);
        pb.set_message(msg.clone());
        if !tty && (s.step % a.log_every == 0 || s.step == 1) {
            eprintln!("step {}/{} {msg} {:.0}s", s.step, total, secs);
        }
        let stop = a.minutes.is_some_and(|m| secs >= m * 60.0)
            || a.stop_after.is_some_and(|n| s.step >= n);
        if a.eval_every > 0 && (s.step % a.eval_every == 0 || s.step == total) {
            let r = trainer.evaluate(&eval_set)?;
            append_jsonl(
                &dir.log(),
                &json!({"step": s.step, "eval_images": r.images, "eval_pixel_accuracy": r.pixel_accuracy,
                        "eval_iou": r.iou, "eval_triangles": r.triangles_mean, "eval_f_shape_median": r.f_shape_median,
                        "eval_genus_match": r.genus_match}),
            )?;
            let line = format!(
                "step {} eval on {}: pixel acc {:.4} iou {:.4} triangles {:.1} f_shape {:.3} genus {:.3}",
                s.step,
                r.images,
                r.pixel_accuracy,
                r.iou,
                r.triangles_mean,
                r.f_shape_median,
                r.genus_match
            );
            if tty {
                pb.println(line);
            } else {
                eprintln!("{line}");
            }
        }
        if s.step % a.checkpoint_every == 0 || s.step == total || stop {
            trainer.save(&dir.checkpoint())?;
            super::eval::curve_png(&dir.log(), &dir.curve())?;
        }
        if stop {
            pb.abandon_with_message(format!(
                "stopped after {} minutes at step {}",
                a.minutes.unwrap_or(0.0),
                s.step
            ));
            return Ok(());
        }
    }
    pb.finish();
    Ok(())
}
