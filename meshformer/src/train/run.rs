//! A training run: what the command line's `train`, the example and a binding all call.
//!
//! A run lives in a directory ([`RunDir`]: `checkpoint.safetensors`, `metrics.jsonl`,
//! `curve.png`). [`Run::prepare`] checks a [`RunRequest`] against the directory before
//! touching it, loads the data and builds (or resumes) the [`Trainer`]; [`Run::fit`] steps
//! until the run's last step, a step or time limit, or a stop flag the caller sets, writing
//! the metrics log ([`LogLine`]), evaluations and checkpoints at their cadence, and telling
//! the caller through [`RunHooks`].
//!
//! **Resume.** A directory holding a run is refused unless [`StartMode::Resume`] (continue
//! it) or [`StartMode::Restart`] (start over). Resuming, a field that defines the run
//! (preset, data, rates, loss settings) is accepted only with the run's own value and
//! refused otherwise, by name; step limits, evaluation cadence and threads may change, and
//! more steps extend the cosine schedule.
//!
//! **Processes.** Every decision to evaluate, checkpoint or stop is taken at the same step
//! by every process (a stop flag or a time limit on one process is shared first); only the
//! lead process writes files and calls the hooks.

use crate::error::Error;
use crate::io::checkpoint;
use crate::io::data::{Images, Split, load_mnist, load_pair, locate_data};
use crate::io::files::append_jsonl;
use crate::loss::LossTarget;
use crate::mesh::eval::EvalReport;
use crate::model::{Preset, Template};
use crate::train::collective::{Collective, Solo};
use crate::train::trainer::{RunDir, StepStats, TrainConfig, Trainer};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What to do with a run directory that already holds a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StartMode {
    /// Refuse it (a new run needs an empty or absent directory).
    #[default]
    New,
    /// Continue it from its checkpoint.
    Resume,
    /// Replace it with a new run.
    Restart,
}

/// Fields that define a run: `None` is the shipped recipe's value for a new run, and the
/// run's own value on resume (where any other value is refused).
#[derive(Debug, Clone, Default, PartialEq)]
#[non_exhaustive]
pub struct RunDefinition {
    /// Architecture preset.
    pub preset: Option<Preset>,
    /// Template of the query points.
    pub template: Option<Template>,
    /// Template side n (n² vertices); unset, the preset's.
    pub side: Option<usize>,
    /// The side the encoder reads the view at (28 or 56); unset, the preset's.
    pub view: Option<usize>,
    /// The side the loss renders at (8 to 512); unset, twice the view.
    pub render: Option<usize>,
    /// The decoder's attention window over the template (`Some(None)`: global); unset,
    /// the preset's.
    pub window: Option<Option<usize>>,
    /// Decoder blocks; unset, the preset's. Blocks beyond a warm start's own start as
    /// identities.
    pub dec_blocks: Option<usize>,
    /// A model file whose parameters start the run instead of a random initialisation
    /// (its layout must match the run's architecture; the template side, the view and the
    /// number of decoder blocks may differ, added blocks starting as identities).
    pub init_from: Option<PathBuf>,
    /// Initial bias of the S-MLP output.
    pub surf_bias: Option<f64>,
    /// Samples per step.
    pub batch: Option<usize>,
    /// Peak learning rate.
    pub lr: Option<f64>,
    /// Warm-up steps; unset, the recipe's, shortened to a fifth of a short run.
    pub warmup: Option<u64>,
    /// Final learning rate as a fraction of the peak.
    pub final_lr_frac: Option<f64>,
    /// AdamW β₁.
    pub beta1: Option<f64>,
    /// AdamW β₂.
    pub beta2: Option<f64>,
    /// AdamW decoupled weight decay.
    pub weight_decay: Option<f64>,
    /// Seed of the initialisation and the batches.
    pub seed: Option<u64>,
    /// Shards of each batch; unset, the recipe's, at most the batch.
    pub shards: Option<usize>,
    /// Train on the first N images (0: all).
    pub train_n: Option<usize>,
    /// Temperature τ of s_triag.
    pub tau: Option<f64>,
    /// Rasterizer distance temperature.
    pub sigma: Option<f64>,
    /// Neighbourhood size K of the inclusion score.
    pub k: Option<usize>,
    /// Also render the flipped-diagonal candidates.
    pub flips: Option<bool>,
    /// Weight of the mesh-quality term.
    pub quality: Option<f64>,
    /// What the render is compared with.
    pub target: Option<LossTarget>,
    /// Extra weight of the paper inside the digits' holes in the soft IoU.
    pub hole_weight: Option<f64>,
    /// Weight of the centre term (each input centre's face against its pixel).
    pub centre_weight: Option<f64>,
    /// Clip of the gradient's global norm (0: off).
    pub clip: Option<f64>,
}

/// How long a run goes: its last step (`steps` or `epochs`, which extend a resumed run's
/// schedule) and where this invocation stops early.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[non_exhaustive]
pub struct RunLength {
    /// Total steps (the cosine schedule ends here); unset, the recipe's or the run's.
    pub steps: Option<u64>,
    /// Epochs over the training subset, instead of `steps`.
    pub epochs: Option<f64>,
    /// Stop (with a checkpoint) after this many minutes.
    pub minutes: Option<f64>,
    /// Stop (with a checkpoint) after this step, keeping the schedule.
    pub stop_after: Option<u64>,
}

/// How often the run evaluates and checkpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub struct Cadence {
    /// Evaluate on the first this-many test images …
    pub eval_n: usize,
    /// … every this-many steps and at the last (0: never).
    pub eval_every: u64,
    /// Steps between checkpoints (and at every stop).
    pub checkpoint_every: u64,
}

impl Cadence {
    /// 250 test images every 500 steps, a checkpoint every 250 steps.
    pub const DEFAULT: Cadence = Cadence {
        eval_n: 250,
        eval_every: 500,
        checkpoint_every: 250,
    };
}

impl Default for Cadence {
    fn default() -> Self {
        Cadence::DEFAULT
    }
}

/// Everything a run is asked to be.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct RunRequest {
    /// The run directory.
    pub dir: PathBuf,
    /// What to do with a directory that holds a run.
    pub mode: StartMode,
    /// The MNIST directory (test images, and training images unless `train_pair`);
    /// unset, the vendored `data/mnist` ([`locate_data`]).
    pub mnist: Option<PathBuf>,
    /// Training images and labels (IDX) instead of the MNIST directory's.
    pub train_pair: Option<(PathBuf, PathBuf)>,
    /// The fields that define the run.
    pub definition: RunDefinition,
    /// Its length and early stops.
    pub length: RunLength,
    /// Evaluation and checkpoint cadence.
    pub cadence: Cadence,
    /// Worker threads of this process (any count gives the same run); unset, the recipe's
    /// or the run's.
    pub threads: Option<usize>,
    /// Under MPI, overlap the gradient sum with the backward pass (the same bits).
    pub overlap: bool,
}

/// The vendored MNIST directory, relative to the working directory.
const MNIST: &str = "data/mnist";

impl RunRequest {
    /// A new run of the shipped recipe in `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        RunRequest {
            dir: dir.into(),
            mode: StartMode::New,
            mnist: None,
            train_pair: None,
            definition: RunDefinition::default(),
            length: RunLength::default(),
            cadence: Cadence::DEFAULT,
            threads: None,
            overlap: false,
        }
    }

    /// With another start mode.
    pub fn with_mode(mut self, mode: StartMode) -> Self {
        self.mode = mode;
        self
    }

    /// With another definition.
    pub fn with_definition(mut self, definition: RunDefinition) -> Self {
        self.definition = definition;
        self
    }

    /// With another length.
    pub fn with_length(mut self, length: RunLength) -> Self {
        self.length = length;
        self
    }

    /// With another cadence.
    pub fn with_cadence(mut self, cadence: Cadence) -> Self {
        self.cadence = cadence;
        self
    }

    /// The training data as recorded in the run: the IDX pair, or the MNIST directory.
    fn data_source(&self) -> String {
        match &self.train_pair {
            Some((i, l)) => format!("idx:{}|{}", i.display(), l.display()),
            None => format!(
                "mnist:{}",
                self.mnist.as_deref().unwrap_or(Path::new(MNIST)).display()
            ),
        }
    }

    /// The defining fields given, with their value here and in the run `c`.
    fn differing(&self, c: &TrainConfig) -> Vec<String> {
        fn field<T: ToString>(
            name: &str,
            now: Option<T>,
            run: T,
        ) -> Option<(String, String, String)> {
            now.map(|v| (name.to_string(), v.to_string(), run.to_string()))
        }
        let d = &self.definition;
        [
            field("preset", d.preset.map(|p| p.name()), c.model.name.as_str()),
            field("batch", d.batch, c.batch),
            field("lr", d.lr, c.lr),
            field("warmup", d.warmup, c.warmup),
            field("final_lr_frac", d.final_lr_frac, c.final_lr_frac),
            field("beta1", d.beta1, c.adamw.beta1),
            field("beta2", d.beta2, c.adamw.beta2),
            field("weight_decay", d.weight_decay, c.adamw.weight_decay),
            field("seed", d.seed, c.seed),
            field("shards", d.shards, c.shards),
            field("train_n", d.train_n, c.train_n),
            field("tau", d.tau, c.loss.tau),
            field("sigma", d.sigma, c.loss.sigma),
            field("k", d.k, c.loss.k),
            field("flips", d.flips, c.loss.flips),
            field("quality", d.quality, c.loss.quality),
            field("target", d.target.map(|t| t.name()), c.loss.target.name()),
            field("hole_weight", d.hole_weight, c.loss.hole_weight),
            field("centre_weight", d.centre_weight, c.loss.centre_weight),
            field("clip", d.clip, c.clip),
            field("surf_bias", d.surf_bias, c.model.surf_bias),
            field(
                "template",
                d.template.map(|t| t.name()),
                c.model.template.name(),
            ),
            field("side", d.side, c.model.grid),
            field("view", d.view, c.model.image),
            field("render", d.render, c.loss.render),
            field("dec_blocks", d.dec_blocks, c.model.dec_blocks),
            field(
                "window",
                d.window.map(window_name),
                window_name(c.model.window),
            ),
            field(
                "init_from",
                d.init_from.as_ref().map(|p| p.display().to_string()),
                c.init_from.clone().unwrap_or_else(|| "none".into()),
            ),
        ]
        .into_iter()
        .flatten()
        .filter(|(_, now, run)| now != run)
        .map(|(id, now, run)| format!("--{} {now} (the run has {run})", id.replace('_', "-")))
        .collect()
    }

    /// A new run's configuration: the shipped recipe with the given fields.
    fn config(&self, train_count: usize, notes: &mut Vec<Notice>) -> TrainConfig {
        let d = &self.definition;
        let mut model = d.preset.unwrap_or(Preset::Small).config();
        model.template = d.template.unwrap_or(Template::Hex);
        if let Some(n) = d.side {
            model.grid = n;
        }
        if let Some(v) = d.view {
            model.image = v;
        }
        if let Some(w) = d.window {
            model.window = w;
        }
        if let Some(n) = d.dec_blocks {
            model.dec_blocks = n;
        }
        if let Some(b) = d.surf_bias {
            model.surf_bias = b;
        }
        let mut cfg = TrainConfig::shipped(model);
        let shipped = cfg.clone();
        cfg.clip = d.clip.unwrap_or(shipped.clip);
        cfg.batch = d.batch.unwrap_or(shipped.batch);
        cfg.train_n = d.train_n.unwrap_or(shipped.train_n);
        cfg.steps = match self.length.epochs {
            Some(e) => steps_for_epochs(e, cfg.train_n, train_count, cfg.batch),
            None => self.length.steps.unwrap_or(shipped.steps),
        };
        cfg.lr = d.lr.unwrap_or(shipped.lr);
        cfg.warmup = match d.warmup {
            Some(w) => {
                if w >= cfg.steps {
                    notes.push(Notice::WarmupNeverPeaks {
                        warmup: w,
                        steps: cfg.steps,
                    });
                }
                w
            }
            None => {
                let w = TrainConfig::effective_warmup(shipped.warmup, cfg.steps);
                if w < shipped.warmup {
                    notes.push(Notice::WarmupShortened {
                        from: shipped.warmup,
                        to: w,
                    });
                }
                w
            }
        };
        cfg.final_lr_frac = d.final_lr_frac.unwrap_or(shipped.final_lr_frac);
        cfg.adamw.beta1 = d.beta1.unwrap_or(shipped.adamw.beta1);
        cfg.adamw.beta2 = d.beta2.unwrap_or(shipped.adamw.beta2);
        cfg.adamw.weight_decay = d.weight_decay.unwrap_or(shipped.adamw.weight_decay);
        cfg.seed = d.seed.unwrap_or(shipped.seed);
        cfg.threads = self.threads.unwrap_or(shipped.threads);
        // A batch smaller than the default shard count is simply cut finer.
        cfg.shards = d.shards.unwrap_or(shipped.shards.min(cfg.batch));
        cfg.loss.tau = d.tau.unwrap_or(shipped.loss.tau);
        cfg.loss.sigma = d.sigma.unwrap_or(shipped.loss.sigma);
        cfg.loss.k = d.k.unwrap_or(shipped.loss.k);
        cfg.loss.flips = d.flips.unwrap_or(shipped.loss.flips);
        cfg.loss.quality = d.quality.unwrap_or(shipped.loss.quality);
        cfg.loss.target = d.target.unwrap_or(shipped.loss.target);
        cfg.loss.hole_weight = d.hole_weight.unwrap_or(shipped.loss.hole_weight);
        cfg.loss.centre_weight = d.centre_weight.unwrap_or(shipped.loss.centre_weight);
        cfg.loss.render = d.render.unwrap_or(shipped.loss.render);
        cfg.data = Some(self.data_source());
        cfg.init_from = d.init_from.as_ref().map(|p| p.display().to_string());
        cfg
    }
}

/// A window as the command line writes it.
fn window_name(w: Option<usize>) -> String {
    w.map_or_else(|| "global".into(), |w| w.to_string())
}

fn steps_for_epochs(epochs: f64, train_n: usize, count: usize, batch: usize) -> u64 {
    let n = if train_n == 0 {
        count
    } else {
        train_n.min(count)
    };
    ((epochs * n as f64) / batch as f64).ceil().max(1.0) as u64
}

/// What a run has to tell its user before it trains.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Notice {
    /// A run was resumed from its checkpoint.
    Resumed {
        /// The checkpoint.
        path: PathBuf,
        /// The step it holds.
        step: u64,
        /// The run's last step now.
        total: u64,
        /// The last step it had, where that changed.
        was: Option<u64>,
    },
    /// The warm-up given is not below the run's steps.
    WarmupNeverPeaks {
        /// Warm-up steps.
        warmup: u64,
        /// The run's steps.
        steps: u64,
    },
    /// The recipe's warm-up was shortened to a fifth of a short run.
    WarmupShortened {
        /// The recipe's warm-up.
        from: u64,
        /// The run's.
        to: u64,
    },
    /// More threads than shards: some are idle.
    IdleThreads {
        /// Processes of the job.
        processes: usize,
        /// Threads of each.
        threads: usize,
        /// Shards of a batch.
        shards: usize,
    },
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Notice::Resumed {
                path,
                step,
                total,
                was,
            } => {
                write!(f, "resumed {} at step {step} of {total}", path.display())?;
                match was {
                    Some(w) => write!(f, " (was {w}; the cosine schedule now ends there)"),
                    None => Ok(()),
                }
            }
            Notice::WarmupNeverPeaks { warmup, steps } => write!(
                f,
                "warning: --warmup {warmup} is not below --steps {steps}: the rate never reaches its peak"
            ),
            Notice::WarmupShortened { from, to } => write!(
                f,
                "note: warm-up shortened from {from} to {to} steps (a fifth of the run) so the rate reaches its peak"
            ),
            Notice::IdleThreads {
                processes,
                threads,
                shards,
            } => write!(
                f,
                "note: {processes} process(es) × {threads} thread(s) but {shards} shards: {} thread(s) idle (--shards sets the count)",
                processes * threads - shards
            ),
        }
    }
}

/// One line of `metrics.jsonl` after a step. Fields are in the order the file has always
/// had them (by name), so that old and new lines read alike.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepLine {
    /// Bytes this process sent in the step's collectives.
    pub comm_bytes: usize,
    /// Seconds in the step's collectives.
    pub comm_seconds: f64,
    /// Mean Delaunay faces per sample.
    pub faces: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f64,
    /// Mean loss, 1 − soft IoU (plus the quality term).
    pub loss: f64,
    /// Learning rate of the step.
    pub lr: f64,
    /// Candidate pairs of the step.
    pub pairs: usize,
    /// Seconds since this invocation started.
    pub seconds: f64,
    /// Mean f_shape of the faces.
    pub shape: f64,
    /// The step's number.
    pub step: u64,
    /// Mean visible faces per sample.
    pub visible: f64,
}

/// One line of `metrics.jsonl` after an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalLine {
    /// Median f_shape of the visible faces.
    pub eval_f_shape_median: f64,
    /// Share of images whose mesh has the image's topology.
    pub eval_genus_match: f64,
    /// Test images evaluated.
    pub eval_images: usize,
    /// IoU of the hard masks.
    pub eval_iou: f64,
    /// Pixel accuracy of the hard masks.
    pub eval_pixel_accuracy: f64,
    /// Mean visible triangles per mesh.
    pub eval_triangles: f64,
    /// The step evaluated.
    pub step: u64,
}

/// A line of `metrics.jsonl`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum LogLine {
    /// After a step.
    Step(StepLine),
    /// After an evaluation.
    Eval(EvalLine),
}

impl StepLine {
    fn of(s: &StepStats, seconds: f64) -> Self {
        StepLine {
            comm_bytes: s.comm_bytes,
            comm_seconds: s.comm_seconds,
            faces: s.faces,
            grad_norm: s.grad_norm,
            loss: s.loss,
            lr: s.lr,
            pairs: s.pairs,
            seconds,
            shape: s.shape,
            step: s.step,
            visible: s.visible,
        }
    }
}

impl EvalLine {
    fn of(step: u64, r: &EvalReport) -> Self {
        EvalLine {
            eval_f_shape_median: r.f_shape_median,
            eval_genus_match: r.genus_match,
            eval_images: r.images,
            eval_iou: r.iou,
            eval_pixel_accuracy: r.pixel_accuracy,
            eval_triangles: r.triangles_mean,
            step,
        }
    }
}

/// Where a run is after a step, for progress displays.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct Progress {
    /// The step's statistics.
    pub stats: StepStats,
    /// The run's last step.
    pub total: u64,
    /// A running mean of the soft IoU (1 − loss), 0.98 of it kept each step.
    pub running_iou: f64,
    /// Samples per second since this invocation started.
    pub samples_per_s: f64,
    /// Seconds since this invocation started.
    pub seconds: f64,
}

/// What the caller of [`Run::fit`] hears, on the lead process only. Every method does
/// nothing by default.
pub trait RunHooks {
    /// Before the first step: the step the run is at and its last.
    fn started(&mut self, _step: u64, _total: u64) {}
    /// A notice ([`Notice`]) from preparing or joining the run.
    fn notice(&mut self, _notice: &Notice) {}
    /// After every step.
    fn progress(&mut self, _progress: &Progress) {}
    /// A line appended to the metrics log.
    fn log_line(&mut self, _line: &LogLine) {}
    /// A checkpoint written (and the curve drawn beside it).
    fn checkpoint_written(&mut self, _path: &Path, _step: u64) {}
}

/// Hooks that hear nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl RunHooks for Silent {}

/// How a call of [`Run::fit`] ended.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum RunEnd {
    /// The run reached its last step; the checkpoint holds it.
    Finished {
        /// The last step.
        step: u64,
        /// The checkpoint.
        checkpoint: PathBuf,
    },
    /// A step or time limit of this invocation; resuming continues.
    Stopped {
        /// The last completed step.
        step: u64,
        /// The checkpoint.
        checkpoint: PathBuf,
    },
    /// The stop flag was set; a checkpoint was written at the end of the step.
    Interrupted {
        /// The last completed step.
        step: u64,
        /// The checkpoint.
        checkpoint: PathBuf,
    },
    /// The run was already at its last step; nothing was done.
    AlreadyComplete {
        /// Its last step.
        step: u64,
    },
}

/// A prepared run: arguments checked, data loaded, trainer built or resumed.
#[derive(Debug)]
pub struct Run {
    /// The trainer.
    pub trainer: Trainer,
    /// The run's files.
    pub dir: RunDir,
    train: Images,
    eval_set: Images,
    length: RunLength,
    cadence: Cadence,
    overlap: bool,
    notices: Vec<Notice>,
}

impl Run {
    /// Checks `req` against its directory, loads the data and builds (or resumes) the
    /// trainer. Nothing is written before every check has passed; only the `lead` process
    /// (rank 0 of a job, or a process alone) creates the directory.
    pub fn prepare(req: &RunRequest, lead: bool) -> Result<Run, Error> {
        let dir = RunDir(req.dir.clone());
        let holds = if dir.checkpoint().exists() {
            Some("checkpoint.safetensors")
        } else if dir.log().exists() {
            Some("metrics.jsonl")
        } else {
            None
        };
        if let (Some(file), StartMode::New) = (holds, req.mode) {
            return Err(Error::RunExists {
                dir: dir.0.clone(),
                file,
            });
        }
        if req.mode == StartMode::Resume && !dir.checkpoint().exists() {
            return Err(Error::NothingToResume { dir: dir.0.clone() });
        }
        let resumed = if req.mode == StartMode::Resume {
            let t = Trainer::resume(&dir.checkpoint())?;
            let mut refused = req.differing(&t.config);
            if let Some(recorded) = &t.config.data {
                let source = req.data_source();
                let given = req.mnist.is_some() || req.train_pair.is_some();
                if given && &source != recorded {
                    refused.push(format!(
                        "the training data {source} (the run has {recorded})"
                    ));
                }
            }
            if !refused.is_empty() {
                return Err(Error::ResumeRefused { refused });
            }
            Some(t)
        } else {
            None
        };
        let source = resumed
            .as_ref()
            .and_then(|t| t.config.data.clone())
            .unwrap_or_else(|| req.data_source());
        let (train, _) = match source.strip_prefix("idx:").and_then(|s| s.split_once('|')) {
            Some((i, l)) => load_pair(i.as_ref(), l.as_ref())?,
            None => load_mnist(
                &locate_data(source.strip_prefix("mnist:").unwrap_or(MNIST).as_ref())?,
                Split::Train,
            )?,
        };
        let mnist = req.mnist.as_deref().unwrap_or(Path::new(MNIST));
        let (test, _) = load_mnist(&locate_data(mnist)?, Split::Test)?;
        let eval_set = test.take(req.cadence.eval_n);
        let mut notices = Vec::new();
        let trainer = match resumed {
            Some(mut t) => {
                let run_steps = t.config.steps;
                let wanted = match req.length.epochs {
                    Some(e) => Some(steps_for_epochs(
                        e,
                        t.config.train_n,
                        train.count,
                        t.config.batch,
                    )),
                    None => req.length.steps,
                };
                if let Some(n) = wanted {
                    if n < t.opt.step {
                        return Err(Error::StepsBelowRun {
                            steps: n,
                            done: t.opt.step,
                        });
                    }
                    t.config.steps = n;
                }
                if let Some(threads) = req.threads.filter(|&n| n != t.config.threads) {
                    t = t.with_threads(threads)?;
                }
                notices.push(Notice::Resumed {
                    path: dir.checkpoint(),
                    step: t.opt.step,
                    total: t.config.steps,
                    was: (t.config.steps != run_steps).then_some(run_steps),
                });
                t
            }
            None => {
                let cfg = req.config(train.count, &mut notices);
                checkpoint::validate_config(&cfg.model).map_err(Error::Architecture)?;
                cfg.loss.validate()?;
                let t = match &req.definition.init_from {
                    None => Trainer::new(cfg)?,
                    Some(path) => Trainer::warm_start(cfg, &checkpoint::load(path)?, path)?,
                };
                if lead {
                    std::fs::create_dir_all(&dir.0).map_err(|e| Error::io(&dir.0, e))?;
                    // A restart (or an empty directory): the old log goes with the old run.
                    let _ = std::fs::remove_file(dir.log());
                }
                t
            }
        };
        Ok(Run {
            trainer,
            dir,
            train,
            eval_set,
            length: req.length,
            cadence: req.cadence,
            overlap: req.overlap,
            notices,
        })
    }

    /// Whether the run is already at its last step.
    pub fn is_complete(&self) -> bool {
        self.trainer.opt.step >= self.trainer.config.steps
    }

    /// Trains on `comm`'s processes until the run ends, a limit of its request is reached,
    /// or `stop` is set (checked at each step's end; a checkpoint is written then).
    pub fn fit(
        self,
        comm: Rc<dyn Collective>,
        hooks: &mut dyn RunHooks,
        stop: &AtomicBool,
    ) -> Result<RunEnd, Error> {
        let Run {
            mut trainer,
            dir,
            train,
            eval_set,
            length,
            cadence,
            overlap,
            notices,
        } = self;
        let lead = comm.rank() == 0;
        if lead {
            for n in &notices {
                hooks.notice(n);
            }
        }
        let total = trainer.config.steps;
        if trainer.opt.step >= total {
            return Ok(RunEnd::AlreadyComplete { step: total });
        }
        let (size, threads) = (comm.size(), trainer.config.threads);
        trainer = trainer.with_overlap(overlap);
        trainer.join(comm, &train)?;
        let shards = trainer.config.shards;
        if lead && size * threads > shards {
            hooks.notice(&Notice::IdleThreads {
                processes: size,
                threads,
                shards,
            });
        }
        let log = |hooks: &mut dyn RunHooks, line: LogLine| -> Result<(), Error> {
            if lead {
                append_jsonl(&dir.log(), &line)?;
                hooks.log_line(&line);
            }
            Ok(())
        };
        if lead {
            hooks.started(trainer.opt.step, total);
        }
        let t0 = Instant::now();
        let start_step = trainer.opt.step;
        let mut running_iou = None::<f64>;
        while trainer.opt.step < total {
            let s = trainer.step(&train)?;
            let iou = 1.0 - s.loss;
            let r = running_iou.map_or(iou, |r| 0.98 * r + 0.02 * iou);
            running_iou = Some(r);
            let secs = t0.elapsed().as_secs_f64();
            log(hooks, LogLine::Step(StepLine::of(&s, secs)))?;
            if lead {
                hooks.progress(&Progress {
                    stats: s,
                    total,
                    running_iou: r,
                    samples_per_s: (s.step - start_step) as f64 * trainer.config.batch as f64
                        / secs.max(1e-9),
                    seconds: secs,
                });
            }
            let interrupted = trainer.any(stop.load(Ordering::SeqCst));
            let limited = trainer.any(length.minutes.is_some_and(|m| secs >= m * 60.0))
                || length.stop_after.is_some_and(|n| s.step >= n);
            let every = |n: u64| n > 0 && s.step % n == 0;
            if !interrupted
                && cadence.eval_every > 0
                && (every(cadence.eval_every) || s.step == total)
            {
                let r = trainer.evaluate(&eval_set)?;
                log(hooks, LogLine::Eval(EvalLine::of(s.step, &r)))?;
            }
            if every(cadence.checkpoint_every) || s.step == total || limited || interrupted {
                // A diverged process is found before its parameters could be saved as the run's.
                trainer.verify()?;
                if lead {
                    trainer.save(&dir.checkpoint())?;
                    crate::io::plot::curve_png(&dir.log(), &dir.curve())?;
                    hooks.checkpoint_written(&dir.checkpoint(), s.step);
                }
            }
            let (step, checkpoint) = (s.step, dir.checkpoint());
            if interrupted {
                return Ok(RunEnd::Interrupted { step, checkpoint });
            }
            if limited {
                return Ok(RunEnd::Stopped { step, checkpoint });
            }
        }
        Ok(RunEnd::Finished {
            step: total,
            checkpoint: dir.checkpoint(),
        })
    }
}

/// Prepares and fits a run in this process alone: [`Run::prepare`] then [`Run::fit`].
///
/// ```
/// use meshformer::{Preset, RunDefinition, RunEnd, RunLength, RunRequest, Silent, StartMode, train};
/// use std::sync::atomic::AtomicBool;
///
/// let dir = tempfile::tempdir().unwrap();
/// let mut d = RunDefinition::default();
/// d.preset = Some(Preset::Tiny);
/// d.batch = Some(4);
/// let mut length = RunLength::default();
/// length.steps = Some(4);
/// length.stop_after = Some(2);
/// let req = RunRequest::new(dir.path()).with_definition(d).with_length(length);
/// let stop = AtomicBool::new(false);
/// // Stopped after step 2 with a checkpoint; resuming continues to step 4.
/// assert!(matches!(train(&req, &mut Silent, &stop)?, RunEnd::Stopped { step: 2, .. }));
/// let mut rest = req.clone().with_mode(StartMode::Resume);
/// rest.length.stop_after = None;
/// assert!(matches!(train(&rest, &mut Silent, &stop)?, RunEnd::Finished { step: 4, .. }));
/// // A new run there is refused: the directory holds one.
/// assert!(matches!(train(&req, &mut Silent, &stop), Err(meshformer::Error::RunExists { .. })));
/// # Ok::<(), meshformer::Error>(())
/// ```
pub fn train(
    req: &RunRequest,
    hooks: &mut dyn RunHooks,
    stop: &AtomicBool,
) -> Result<RunEnd, Error> {
    Run::prepare(req, true)?.fit(Rc::new(Solo), hooks, stop)
}
