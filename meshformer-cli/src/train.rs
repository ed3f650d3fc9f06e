//! `meshformer train`.
//!
//! Defaults come from [`TrainConfig::shipped`] (one source). A run directory holding a run
//! is refused unless `--resume` (continue it; step limits, evaluation cadence, logging and
//! threads may change, and a larger `--steps`/`--epochs` extends the cosine schedule) or
//! `--force` (start over). On `--resume`, a flag that defines the run (preset, data, rates,
//! loss settings) is accepted only with the run's own value and refused otherwise, by name.
//! Ctrl-C or SIGTERM writes a checkpoint at the end of the current step and exits non-zero;
//! a second Ctrl-C aborts at once.

use crate::common::ranges::{non_negative, positive, unit, unit_open};
use crate::error::{CliError, Result};
use clap::builder::TypedValueParser;
use clap::parser::ValueSource;
use clap::{ArgMatches, Args};
use indicatif::{ProgressBar, ProgressStyle};
use meshformer::collective::Collective;
use meshformer::loss::LossTarget;
use meshformer::{Cadence, LogLine, Notice, Progress, Run, RunEnd, RunHooks, RunRequest};
use meshformer::{Preset, Template};
use meshformer::{RunDefinition, RunLength, StartMode, TrainConfig};
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The defaults: the shipped recipe on the small preset.
fn shipped() -> TrainConfig {
    TrainConfig::shipped(Preset::Small.config())
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Architecture preset.
    #[arg(long, value_parser = crate::common::choice(&Preset::ALL, Preset::name), ignore_case = true, default_value_t = Preset::Small)]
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
    /// What the soft render is compared with: the input upsampled (`grey`, the paper's),
    /// that thresholded at 0.5 (`binary`), each input pixel's ink (value ≥ 0.5, what
    /// evaluation counts) over its own square of the render (`pixels`), or `binary` with
    /// the render pixels within a quarter pixel of each input centre set to its ink
    /// (`centred`: the smooth boundary with every centre on its side; with `--render 112`).
    #[arg(long, value_parser = crate::common::choice(&LossTarget::ALL, LossTarget::name), ignore_case = true, default_value_t = shipped().loss.target)]
    target: LossTarget,
    /// Extra weight of the paper inside the digits' holes (not 4-connected to the frame):
    /// each such render pixel counts 1 + W times in the soft IoU, so closing a hole costs
    /// more than spilling onto other paper (0: the plain soft IoU).
    #[arg(long, default_value_t = shipped().loss.hole_weight, value_parser = non_negative, allow_negative_numbers = true)]
    hole_weight: f64,
    /// Weight of the centre term: at each pixel centre of the view, the cross-entropy of
    /// the opacity of the Delaunay face it lies in against the pixel's ink, the decision
    /// evaluation makes there; it sees faces switched off inside a stroke that are too
    /// small for the soft render (0: off).
    #[arg(long, default_value_t = shipped().loss.centre_weight, value_parser = non_negative, allow_negative_numbers = true)]
    centre_weight: f64,
    /// Clip the gradient's global norm (0: off).
    #[arg(long, default_value_t = shipped().clip, value_parser = non_negative, allow_negative_numbers = true)]
    clip: f64,
    /// Initial bias of the S-MLP output (faces start at opacity sigmoid(3·bias)).
    #[arg(long, default_value_t = shipped().model.surf_bias, allow_negative_numbers = true)]
    surf_bias: f64,
    /// Template of the query points.
    #[arg(long, value_parser = crate::common::choice(&Template::ALL, Template::name), ignore_case = true, default_value_t = Template::Hex)]
    template: Template,
    /// Template side n: n × n query points and vertices (the preset's unless given: 9 for
    /// small, 17 for fine).
    #[arg(long, value_parser = clap::value_parser!(u32).range(3..=64).map(|v| v as usize))]
    side: Option<usize>,
    /// The side the encoder reads the 28 × 28 view at: 28, or 56 (upsampled, four times the
    /// patches) (the preset's unless given: 28).
    #[arg(long, value_parser = crate::common::encoder_side)]
    view: Option<usize>,
    /// The side the loss renders at (twice the view unless given; `--target centred` needs
    /// four times the 28 × 28 view, 112, to show each pixel's middle).
    #[arg(long, value_parser = clap::value_parser!(u32).range(8..=512).map(|v| v as usize))]
    render: Option<usize>,
    /// The decoder's attention window: w × w template neighbours per vertex (odd, 3 to the
    /// side), or `global` (the preset's unless given).
    #[arg(long, value_parser = crate::common::window)]
    window: Option<crate::common::Window>,
    /// Decoder blocks (the preset's unless given). With --init-from, blocks beyond the
    /// model file's start as identities (their output projections zero).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64).map(|v| v as usize))]
    dec_blocks: Option<usize>,
    /// Start from this model file's parameters instead of a random initialisation (an
    /// architecture that differs only in the template, the view or added decoder blocks,
    /// e.g. the small model continued on the fine preset's 17 × 17 template).
    #[arg(long)]
    init_from: Option<PathBuf>,
}

/// Signals received: the first asks for a checkpoint at the next step boundary (through
/// [`STOP`]), the second exits at once.
static SIGNALS: AtomicUsize = AtomicUsize::new(0);
/// The run's stop flag.
static STOP: AtomicBool = AtomicBool::new(false);

fn install_signal_handler() {
    // Installing twice (a second `run` in one process) fails harmlessly: the first handler
    // stays and reads the same counter.
    let _ = ctrlc::set_handler(|| {
        if SIGNALS.fetch_add(1, Ordering::SeqCst) == 0 {
            STOP.store(true, Ordering::SeqCst);
            eprintln!(
                "\ninterrupted: writing a checkpoint at the end of this step (again to abort now)"
            );
        } else {
            eprintln!("\naborted; the last checkpoint on disk is intact");
            std::process::exit(130);
        }
    });
}

/// The library's request for these arguments: a field given on the command line is
/// `Some`, so that a resumed run refuses it unless it is the run's own value.
fn request(a: &TrainArgs, m: &ArgMatches) -> RunRequest {
    let given = |id: &str| m.value_source(id) == Some(ValueSource::CommandLine);
    fn when<T>(given: bool, v: T) -> Option<T> {
        given.then_some(v)
    }
    let mut definition = RunDefinition::default();
    definition.preset = when(given("preset"), a.preset);
    definition.template = when(given("template"), a.template);
    definition.surf_bias = when(given("surf_bias"), a.surf_bias);
    definition.side = a.side;
    definition.view = a.view;
    definition.render = a.render;
    definition.window = a.window.map(|w| w.0);
    definition.dec_blocks = a.dec_blocks;
    definition.init_from = a.init_from.clone();
    definition.batch = when(given("batch"), a.batch);
    definition.lr = when(given("lr"), a.lr);
    definition.warmup = when(given("warmup"), a.warmup);
    definition.final_lr_frac = when(given("final_lr_frac"), a.final_lr_frac);
    definition.beta1 = when(given("beta1"), a.beta1);
    definition.beta2 = when(given("beta2"), a.beta2);
    definition.weight_decay = when(given("weight_decay"), a.weight_decay);
    definition.seed = when(given("seed"), a.seed);
    definition.shards = when(given("shards"), a.shards);
    definition.train_n = when(given("train_n"), a.train_n);
    definition.tau = when(given("tau"), a.tau);
    definition.sigma = when(given("sigma"), a.sigma);
    definition.k = when(given("k"), a.k);
    definition.flips = when(given("flips"), a.flips);
    definition.quality = when(given("quality"), a.quality);
    definition.hole_weight = when(given("hole_weight"), a.hole_weight);
    definition.centre_weight = when(given("centre_weight"), a.centre_weight);
    definition.target = when(given("target"), a.target);
    definition.clip = when(given("clip"), a.clip);
    let mut length = RunLength::default();
    length.steps = when(given("steps"), a.steps);
    length.epochs = a.epochs;
    length.minutes = a.minutes;
    length.stop_after = a.stop_after;
    let mut cadence = Cadence::DEFAULT;
    cadence.eval_n = a.eval_n;
    cadence.eval_every = a.eval_every;
    cadence.checkpoint_every = a.checkpoint_every;
    let mut req = RunRequest::new(&a.out)
        .with_mode(if a.resume {
            StartMode::Resume
        } else if a.force {
            StartMode::Restart
        } else {
            StartMode::New
        })
        .with_definition(definition)
        .with_length(length)
        .with_cadence(cadence);
    req.mnist = when(given("data"), a.data.clone());
    req.train_pair = a.train_images.clone().zip(a.train_labels.clone());
    req.threads = when(given("threads"), a.threads);
    req.overlap = a.overlap;
    req
}

/// A training run: alone, or as one process of an MPI job. In a job every process checks
/// its arguments and loads its data; rank 0 reports the first failure for all (a process
/// that fails alone is named), the processes agree on the run, and then train in lockstep;
/// a process that fails alone later ends the job rather than leave the others waiting.
pub fn run(a: TrainArgs, m: &ArgMatches) -> Result<()> {
    let comm = crate::common::world()?;
    let req = request(&a, m);
    if comm.size() == 1 {
        let prepared = Run::prepare(&req, true)?;
        return fit(&a, prepared, comm);
    }
    let (rank, size) = (comm.rank(), comm.size());
    let prepared = Run::prepare(&req, rank == 0);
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
    match fit(&a, prepared?, comm.clone()) {
        Err(e) if e.is_collective() => {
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

/// The terminal's view of a run: a progress bar, or log lines every `--log-every` steps
/// when not on a terminal, and each evaluation.
struct Display {
    pb: ProgressBar,
    tty: bool,
    log_every: u64,
}

impl RunHooks for Display {
    fn started(&mut self, step: u64, total: u64) {
        self.pb.set_length(total);
        self.pb.set_position(step);
    }

    fn notice(&mut self, notice: &Notice) {
        eprintln!("{notice}");
    }

    fn progress(&mut self, p: &Progress) {
        let s = &p.stats;
        let msg = format!(
            "loss {:.4} iou {:.3} vis {:.1} shape {:.2} {:.0} samples/s",
            s.loss, p.running_iou, s.visible, s.shape, p.samples_per_s
        );
        self.pb.set_position(s.step);
        self.pb.set_message(msg.clone());
        if !self.tty && (s.step.is_multiple_of(self.log_every) || s.step == 1) {
            eprintln!("step {}/{} {msg} {:.0}s", s.step, p.total, p.seconds);
        }
    }

    fn log_line(&mut self, line: &LogLine) {
        let LogLine::Eval(r) = line else { return };
        let line = format!(
            "step {} eval on {}: pixel acc {:.4} iou {:.4} triangles {:.1} f_shape {:.3} genus {:.3}",
            r.step,
            r.eval_images,
            r.eval_pixel_accuracy,
            r.eval_iou,
            r.eval_triangles,
            r.eval_f_shape_median,
            r.eval_genus_match
        );
        if self.tty {
            self.pb.println(line);
        } else {
            eprintln!("{line}");
        }
    }
}

/// Fits the prepared run, showing it on the lead process, and reports how it ended.
fn fit(a: &TrainArgs, run: Run, comm: Rc<dyn Collective>) -> Result<()> {
    let lead = comm.rank() == 0;
    let dir = run.dir.0.clone();
    let pb = if lead && !run.is_complete() {
        ProgressBar::new(run.trainer.config.steps)
    } else {
        ProgressBar::hidden()
    };
    pb.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed_precise} eta {eta}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let tty = !pb.is_hidden();
    let mut display = Display {
        pb,
        tty,
        log_every: a.log_every,
    };
    if !run.is_complete() {
        install_signal_handler();
    }
    let end = run.fit(comm, &mut display, &STOP);
    let pb = display.pb;
    match end {
        Err(e) => {
            pb.abandon();
            Err(e.into())
        }
        Ok(RunEnd::AlreadyComplete { step }) => {
            if lead {
                println!(
                    "the run in {} is complete at step {step}; pass a larger --steps to extend it",
                    dir.display()
                );
            }
            Ok(())
        }
        Ok(RunEnd::Interrupted { step, checkpoint }) => {
            pb.abandon();
            Err(CliError::Interrupted {
                step,
                path: checkpoint,
            })
        }
        Ok(RunEnd::Stopped { step, checkpoint }) => {
            pb.abandon_with_message(format!("stopped at step {step}"));
            let total = pb.length().unwrap_or(step);
            println!(
                "stopped at step {step} of {total}: checkpoint written to {}; --resume continues",
                checkpoint.display()
            );
            Ok(())
        }
        Ok(RunEnd::Finished { step, checkpoint }) => {
            pb.finish();
            println!(
                "finished step {step}: checkpoint written to {}",
                checkpoint.display()
            );
            Ok(())
        }
        Ok(_) => Ok(()),
    }
}
