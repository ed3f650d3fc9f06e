//! `meshformer train`.
//!
//! Defaults come from [`TrainConfig::shipped`] (one source). A run directory holding a run
//! is refused unless `--resume` (continue it; step limits, evaluation cadence, logging and
//! threads may change, and a larger `--steps`/`--epochs` extends the cosine schedule) or
//! `--force` (start over). On `--resume`, a flag that defines the run (preset, data, rates,
//! loss settings) is accepted only with the run's own value and refused otherwise, by name.
//! Ctrl-C or SIGTERM writes a checkpoint at the end of the current step and exits non-zero;
//! a second Ctrl-C aborts at once.

use super::ranges::{non_negative, positive, unit, unit_open};
use clap::builder::TypedValueParser;
use clap::parser::ValueSource;
use clap::{ArgMatches, Args};
use indicatif::{ProgressBar, ProgressStyle};
use meshformer::Error;
use meshformer::collective::Collective;
use meshformer::{Images, Split, load_mnist, load_pair};
use meshformer::{Preset, Template};
use meshformer::{RunDir, TrainConfig, Trainer, append_jsonl};
use serde_json::json;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// The defaults: the shipped recipe on the small preset.
fn shipped() -> TrainConfig {
    TrainConfig::shipped(Preset::Small.config())
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Architecture preset.
    #[arg(long, value_enum, ignore_case = true, default_value_t = Preset::Small)]
    preset: Preset,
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
    #[arg(long, default_value_t = shipped().batch, value_parser = clap::value_parser!(u32).range(1..).map(|v| v as usize))]
    batch: usize,
    /// Total steps (the cosine schedule ends here).
    #[arg(long, default_value_t = shipped().steps, value_parser = clap::value_parser!(u64).range(1..))]
    steps: u64,
    /// Epochs over the training subset instead of --steps.
    #[arg(long, conflicts_with = "steps", value_parser = positive, allow_negative_numbers = true)]
    epochs: Option<f64>,
    /// Stop after this many minutes (a checkpoint is written; --resume continues).
    #[arg(long, value_parser = positive, allow_negative_numbers = true)]
    minutes: Option<f64>,
    /// Stop (with a checkpoint) after this step, keeping the schedule of --steps.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    stop_after: Option<u64>,
    /// Peak learning rate.
    #[arg(long, default_value_t = shipped().lr, value_parser = positive, allow_negative_numbers = true)]
    lr: f64,
    /// Warm-up steps, at most a fifth of the run unless given (docs/screening.md: with the
    /// reference's 100, 2 of 4 seeds switch every face on early and never recover).
    #[arg(long, default_value_t = shipped().warmup)]
    warmup: u64,
    /// Final learning rate as a fraction of the peak.
    #[arg(long, default_value_t = shipped().final_lr_frac, value_parser = unit, allow_negative_numbers = true)]
    final_lr_frac: f64,
    /// AdamW β₁.
    #[arg(long, default_value_t = shipped().adamw.beta1, value_parser = unit_open, allow_negative_numbers = true)]
    beta1: f64,
    /// AdamW β₂.
    #[arg(long, default_value_t = shipped().adamw.beta2, value_parser = unit_open, allow_negative_numbers = true)]
    beta2: f64,
    /// AdamW decoupled weight decay.
    #[arg(long, default_value_t = shipped().adamw.weight_decay, value_parser = non_negative, allow_negative_numbers = true)]
    weight_decay: f64,
    /// Seed (initialisation and batches).
    #[arg(long, default_value_t = shipped().seed)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = shipped().threads, value_parser = clap::value_parser!(u32).range(1..=256).map(|v| v as usize))]
    threads: usize,
    /// Shards of each batch: what fixes the arithmetic, so that any layout of processes and
    /// threads gives the same run; at most this many threads (over all processes) work.
    #[arg(long, default_value_t = shipped().shards, value_parser = clap::value_parser!(u32).range(1..=4096).map(|v| v as usize))]
    shards: usize,
    /// Under MPI, send each bucket of layers' gradients while the backward pass computes
    /// the earlier layers' (the same bits either way; every process must say the same).
    #[arg(long)]
    overlap: bool,
    /// Train on the first N images (0: all).
    #[arg(long, default_value_t = shipped().train_n)]
    train_n: usize,
    /// Evaluate on the first N test images every --eval-every steps.
    #[arg(long, default_value_t = 250, value_parser = clap::value_parser!(u32).range(1..).map(|v| v as usize))]
    eval_n: usize,
    /// Steps between evaluations (0: never).
    #[arg(long, default_value_t = 500)]
    eval_every: u64,
    /// Steps between checkpoints.
    #[arg(long, default_value_t = 250, value_parser = clap::value_parser!(u64).range(1..))]
    checkpoint_every: u64,
    /// Steps between log lines when not on a terminal.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u64).range(1..))]
    log_every: u64,
    /// Run directory (checkpoint.safetensors, metrics.jsonl, curve.png).
    #[arg(long, default_value = "runs/train")]
    out: PathBuf,
    /// Continue the run in --out from its checkpoint.
    #[arg(long, conflicts_with = "force")]
    resume: bool,
    /// Start over in an --out that holds a run, replacing it.
    #[arg(long)]
    force: bool,
    /// Temperature τ of s_triag.
    #[arg(long, default_value_t = shipped().loss.tau, value_parser = positive, allow_negative_numbers = true)]
    tau: f64,
    /// Rasterizer distance temperature γ_d.
    #[arg(long, default_value_t = shipped().loss.sigma, value_parser = positive, allow_negative_numbers = true)]
    sigma: f64,
    /// Neighbourhood size K of the inclusion score.
    #[arg(long, default_value_t = shipped().loss.k, value_parser = clap::value_parser!(u32).range(1..=64).map(|v| v as usize))]
    k: usize,
    /// Also render the flipped-diagonal candidates.
    #[arg(long)]
    flips: bool,
    /// Weight of the mesh-quality term λ·mean(1 − f_shape) over the Delaunay faces (the
    /// shipped model's 0.2 keeps faces small; 0 is the reference recipe).
    #[arg(long, default_value_t = shipped().loss.quality, value_parser = non_negative, allow_negative_numbers = true)]
    quality: f64,
    /// Clip the gradient's global norm (0: off).
    #[arg(long, default_value_t = shipped().clip, value_parser = non_negative, allow_negative_numbers = true)]
    clip: f64,
    /// Initial bias of the S-MLP output (faces start at opacity sigmoid(3·bias)).
    #[arg(long, default_value_t = shipped().model.surf_bias, allow_negative_numbers = true)]
    surf_bias: f64,
    /// Template of the query points.
    #[arg(long, value_enum, ignore_case = true, default_value_t = Template::Hex)]
    template: Template,
}

/// Signals received: the first asks for a checkpoint at the next step boundary, the second
/// exits at once.
static SIGNALS: AtomicUsize = AtomicUsize::new(0);

fn install_signal_handler() {
    // Installing twice (a second `run` in one process) fails harmlessly: the first handler
    // stays and reads the same counter.
    let _ = ctrlc::set_handler(|| {
        if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
            eprintln!(
                "\ninterrupted: writing a checkpoint at the end of this step (again to abort now)"
            );
        } else {
            eprintln!("\naborted; the last checkpoint on disk is intact");
            std::process::exit(130);
        }
    });
}

/// The data source as recorded in the run: the training IDX pair, or the MNIST directory.
fn data_source(a: &TrainArgs) -> String {
    match (&a.train_images, &a.train_labels) {
        (Some(i), Some(l)) => format!("idx:{}|{}", i.display(), l.display()),
        _ => format!("mnist:{}", a.data.display()),
    }
}

/// The flags that define a run, with their value in this invocation and in the run.
fn defining_flags(a: &TrainArgs, c: &TrainConfig) -> Vec<(&'static str, String, String)> {
    vec![
        ("preset", a.preset.name().into(), c.model.name.clone()),
        ("batch", a.batch.to_string(), c.batch.to_string()),
        ("lr", a.lr.to_string(), c.lr.to_string()),
        ("warmup", a.warmup.to_string(), c.warmup.to_string()),
        (
            "final_lr_frac",
            a.final_lr_frac.to_string(),
            c.final_lr_frac.to_string(),
        ),
        ("beta1", a.beta1.to_string(), c.adamw.beta1.to_string()),
        ("beta2", a.beta2.to_string(), c.adamw.beta2.to_string()),
        (
            "weight_decay",
            a.weight_decay.to_string(),
            c.adamw.weight_decay.to_string(),
        ),
        ("seed", a.seed.to_string(), c.seed.to_string()),
        ("shards", a.shards.to_string(), c.shards.to_string()),
        ("train_n", a.train_n.to_string(), c.train_n.to_string()),
        ("tau", a.tau.to_string(), c.loss.tau.to_string()),
        ("sigma", a.sigma.to_string(), c.loss.sigma.to_string()),
        ("k", a.k.to_string(), c.loss.k.to_string()),
        ("flips", a.flips.to_string(), c.loss.flips.to_string()),
        ("quality", a.quality.to_string(), c.loss.quality.to_string()),
        ("clip", a.clip.to_string(), c.clip.to_string()),
        (
            "surf_bias",
            a.surf_bias.to_string(),
            c.model.surf_bias.to_string(),
        ),
        (
            "template",
            format!("{:?}", a.template).to_lowercase(),
            format!("{:?}", c.model.template).to_lowercase(),
        ),
    ]
}

fn steps_for_epochs(epochs: f64, train_n: usize, count: usize, batch: usize) -> u64 {
    let n = if train_n == 0 {
        count
    } else {
        train_n.min(count)
    };
    ((epochs * n as f64) / batch as f64).ceil().max(1.0) as u64
}

/// Errors every process of a job returns together (so rank 0 reports them for all).
fn collective(e: &Error) -> bool {
    matches!(
        e,
        Error::Disagree(_) | Error::NonFinite { .. } | Error::Interrupted { .. }
    )
}

/// A training run: alone, or as one process of an MPI job. In a job every process checks
/// its arguments and loads its data; rank 0 reports the first failure for all (a process
/// that fails alone is named), the processes agree on the run, and then train in lockstep;
/// a process that fails alone later ends the job rather than leave the others waiting.
pub fn run(a: TrainArgs, m: &ArgMatches) -> Result<(), Error> {
    let comm = super::world()?;
    if comm.size() == 1 {
        return match prepare(&a, m, true)? {
            Some(p) => fit(&a, p, comm),
            None => Ok(()),
        };
    }
    let (rank, size) = (comm.rank(), comm.size());
    let prepared = prepare(&a, m, rank == 0);
    let failed = comm.gather_u64(&[u64::from(prepared.is_err())]);
    if failed.iter().any(|&f| f != 0) {
        let first = failed.iter().position(|&f| f != 0).unwrap_or(0);
        if let (Err(e), true) = (&prepared, rank == first) {
            let others = failed.iter().filter(|&&f| f != 0).count() - 1;
            let also = if others > 0 {
                format!(" (and {others} other of the {size} processes)")
            } else {
                String::new()
            };
            eprintln!("error on rank {rank}{also}: {e}");
        }
        end_together(comm);
    }
    let prepared = prepared?;
    let r = match prepared {
        Some(p) => fit(&a, p, comm.clone()),
        None => Ok(()),
    };
    match r {
        Err(e) if collective(&e) => {
            if rank == 0 {
                eprintln!("error: {e}");
            }
            end_together(comm);
        }
        Err(e) => {
            eprintln!("error on rank {rank} of {size}; ending the job: {e}");
            comm.abort(1)
        }
        Ok(()) => Ok(()),
    }
}

/// Ends every process of the job with status 1, once rank 0 has reported: each waits for
/// the others at a last collective, then finalises MPI (by dropping `comm`).
fn end_together(comm: Rc<dyn Collective>) -> ! {
    comm.gather_u64(&[0]);
    drop(comm);
    std::process::exit(1)
}

/// What a run needs once its arguments are checked and its data loaded.
struct Prepared {
    trainer: Trainer,
    train: Images,
    eval_set: Images,
    dir: RunDir,
}

/// Checks the arguments against the run directory, loads the data and builds (or resumes)
/// the trainer; `None` when the run is already complete. Only the `lead` process writes.
fn prepare(a: &TrainArgs, m: &ArgMatches, lead: bool) -> Result<Option<Prepared>, Error> {
    let given = |id: &str| m.value_source(id) == Some(ValueSource::CommandLine);
    let dir = RunDir(a.out.clone());
    let holds_run = dir.checkpoint().exists() || dir.log().exists();
    if holds_run && !a.resume && !a.force {
        return Err(Error::Invalid(format!(
            "{} holds a run ({}); pass --resume to continue it or --force to start over",
            dir.0.display(),
            if dir.checkpoint().exists() {
                "checkpoint.safetensors"
            } else {
                "metrics.jsonl"
            }
        )));
    }
    if a.resume && !dir.checkpoint().exists() {
        return Err(Error::Invalid(format!(
            "--resume: {} has no checkpoint to continue",
            dir.0.display()
        )));
    }
    // Everything is checked before the run directory is touched.
    let resumed = if a.resume {
        let t = Trainer::resume(&dir.checkpoint())?;
        let mut refused: Vec<String> = defining_flags(a, &t.config)
            .into_iter()
            .filter(|(id, now, run)| given(id) && now != run)
            .map(|(id, now, run)| format!("--{} {now} (the run has {run})", id.replace('_', "-")))
            .collect();
        if let Some(recorded) = &t.config.data {
            let source = data_source(a);
            if (given("data") || given("train_images")) && &source != recorded {
                refused.push(format!(
                    "the training data {source} (the run has {recorded})"
                ));
            }
        }
        if !refused.is_empty() {
            return Err(Error::Invalid(format!(
                "--resume continues the run as it was defined; refused: {}. Start a new run in another --out (or --force) to change them",
                refused.join(", ")
            )));
        }
        Some(t)
    } else {
        None
    };
    let source = resumed
        .as_ref()
        .and_then(|t| t.config.data.clone())
        .unwrap_or_else(|| data_source(a));
    let (train, _) = match source.strip_prefix("idx:").and_then(|s| s.split_once('|')) {
        Some((i, l)) => load_pair(i.as_ref(), l.as_ref())?,
        None => load_mnist(
            &super::vendored(
                source
                    .strip_prefix("mnist:")
                    .unwrap_or("data/mnist")
                    .as_ref(),
            )?,
            Split::Train,
        )?,
    };
    let (test, _) = load_mnist(&super::vendored(&a.data)?, Split::Test)?;
    let eval_set = test.take(a.eval_n);
    let trainer = match resumed {
        Some(mut t) => {
            let run_steps = t.config.steps;
            let wanted = match a.epochs {
                Some(e) => Some(steps_for_epochs(
                    e,
                    t.config.train_n,
                    train.count,
                    t.config.batch,
                )),
                None => given("steps").then_some(a.steps),
            };
            if let Some(n) = wanted {
                if n < t.opt.step {
                    return Err(Error::Invalid(format!(
                        "--steps {n} is below the run's completed step {}",
                        t.opt.step
                    )));
                }
                t.config.steps = n;
            }
            if given("threads") && a.threads != t.config.threads {
                t = t.with_threads(a.threads)?;
            }
            if lead {
                eprintln!(
                    "resumed {} at step {} of {}{}",
                    dir.checkpoint().display(),
                    t.opt.step,
                    t.config.steps,
                    if t.config.steps != run_steps {
                        format!(" (was {run_steps}; the cosine schedule now ends there)")
                    } else {
                        String::new()
                    }
                );
            }
            t
        }
        None => {
            let mut model = a.preset.config();
            model.template = a.template;
            model.surf_bias = a.surf_bias;
            let mut cfg = TrainConfig::shipped(model);
            cfg.clip = a.clip;
            cfg.batch = a.batch;
            cfg.train_n = a.train_n;
            cfg.steps = match a.epochs {
                Some(e) => steps_for_epochs(e, a.train_n, train.count, a.batch),
                None => a.steps,
            };
            cfg.lr = a.lr;
            cfg.warmup = if given("warmup") {
                if lead && a.warmup >= cfg.steps {
                    eprintln!(
                        "warning: --warmup {} is not below --steps {}: the rate never reaches its peak",
                        a.warmup, cfg.steps
                    );
                }
                a.warmup
            } else {
                let w = TrainConfig::effective_warmup(a.warmup, cfg.steps);
                if lead && w < a.warmup {
                    eprintln!(
                        "note: warm-up shortened from {} to {w} steps (a fifth of the run) so the rate reaches its peak",
                        a.warmup
                    );
                }
                w
            };
            cfg.final_lr_frac = a.final_lr_frac;
            cfg.adamw.beta1 = a.beta1;
            cfg.adamw.beta2 = a.beta2;
            cfg.adamw.weight_decay = a.weight_decay;
            cfg.seed = a.seed;
            cfg.threads = a.threads;
            // A batch smaller than the default shard count is simply cut finer.
            cfg.shards = if given("shards") {
                a.shards
            } else {
                a.shards.min(a.batch)
            };
            cfg.loss.tau = a.tau;
            cfg.loss.sigma = a.sigma;
            cfg.loss.k = a.k;
            cfg.loss.flips = a.flips;
            cfg.loss.quality = a.quality;
            cfg.data = Some(source.clone());
            let t = Trainer::new(cfg)?;
            if lead {
                std::fs::create_dir_all(&dir.0).map_err(|e| Error::Io {
                    path: dir.0.clone(),
                    source: e,
                })?;
                // --force (or an empty directory): the old log goes with the old run.
                let _ = std::fs::remove_file(dir.log());
            }
            t
        }
    };
    let total = trainer.config.steps;
    if trainer.opt.step >= total {
        if lead {
            println!(
                "the run in {} is complete at step {total}; pass a larger --steps to extend it",
                dir.0.display()
            );
        }
        return Ok(None);
    }
    Ok(Some(Prepared {
        trainer,
        train,
        eval_set,
        dir,
    }))
}

/// The training loop. Every decision to evaluate, checkpoint or stop is taken at the same
/// step by every process (a signal or a time limit on one process is shared first).
fn fit(a: &TrainArgs, p: Prepared, comm: Rc<dyn Collective>) -> Result<(), Error> {
    let Prepared {
        mut trainer,
        train,
        eval_set,
        dir,
    } = p;
    let lead = comm.rank() == 0;
    let (size, threads) = (comm.size(), trainer.config.threads);
    trainer = trainer.with_overlap(a.overlap);
    trainer.join(comm, &train)?;
    if lead && size * threads > trainer.config.shards {
        eprintln!(
            "note: {size} process(es) × {threads} thread(s) but {} shards: {} thread(s) idle (--shards sets the count)",
            trainer.config.shards,
            size * threads - trainer.config.shards
        );
    }
    let total = trainer.config.steps;
    install_signal_handler();
    let pb = if lead {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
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
        if lead {
            append_jsonl(
                &dir.log(),
                &json!({"step": s.step, "loss": s.loss, "visible": s.visible, "faces": s.faces, "lr": s.lr,
                        "grad_norm": s.grad_norm, "pairs": s.pairs, "shape": s.shape, "seconds": secs,
                        "comm_seconds": s.comm_seconds, "comm_bytes": s.comm_bytes}),
            )?;
        }
        let msg = format!(
            "loss {:.4} iou {:.3} vis {:.1} shape {:.2} {:.0} samples/s",
            s.loss, r, s.visible, s.shape, rate
        );
        pb.set_position(s.step);
        pb.set_message(msg.clone());
        if lead && !tty && (s.step % a.log_every == 0 || s.step == 1) {
            eprintln!("step {}/{} {msg} {:.0}s", s.step, total, secs);
        }
        let interrupted = trainer.any(SIGNALS.load(Ordering::SeqCst) > 0);
        let stop = trainer.any(a.minutes.is_some_and(|m| secs >= m * 60.0))
            || a.stop_after.is_some_and(|n| s.step >= n);
        if a.eval_every > 0 && !interrupted && (s.step % a.eval_every == 0 || s.step == total) {
            let r = trainer.evaluate(&eval_set)?;
            if lead {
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
        }
        if s.step % a.checkpoint_every == 0 || s.step == total || stop || interrupted {
            // A diverged process is found before its parameters could be saved as the run's.
            trainer.verify()?;
            if lead {
                trainer.save(&dir.checkpoint())?;
                super::plot::curve_png(&dir.log(), &dir.curve())?;
            }
        }
        if interrupted {
            pb.abandon();
            return Err(Error::Interrupted {
                step: s.step,
                path: dir.checkpoint(),
            });
        }
        if stop {
            pb.abandon_with_message(format!("stopped at step {}", s.step));
            println!(
                "stopped at step {} of {total}: checkpoint written to {}; --resume continues",
                s.step,
                dir.checkpoint().display()
            );
            return Ok(());
        }
    }
    pb.finish();
    println!(
        "finished step {total}: checkpoint written to {}",
        dir.checkpoint().display()
    );
    Ok(())
}
