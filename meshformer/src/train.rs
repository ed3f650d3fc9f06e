//! Training: batches drawn with replacement, data-parallel steps over a fixed number of
//! workers, AdamW with warm-up and cosine decay, periodic evaluation, JSONL metrics and
//! atomic checkpoints that resume exactly.
//!
//! **Determinism.** The batch of step `t` is drawn from an RNG seeded by `(seed, t)`, so the
//! sampling state is the step number. Each of the `threads` workers handles a fixed,
//! contiguous slice of the batch and the worker gradients are summed in worker order, so the
//! same seed and thread count give bit-identical runs, and a resumed run continues exactly.
//! A different thread count changes the summation order (and so the low bits).

use crate::checkpoint;
use crate::data::Images;
use crate::error::Error;
use crate::eval::{EvalReport, evaluate};
use crate::model::{Model, ModelConfig};
use crate::optim::{AdamW, AdamWConfig, Schedule};
use crate::pipeline::{LossConfig, SampleStats, StepBuffers, Workspace, batch_step};

use crate::predict::CHUNK;
use rand::{RngExt, SeedableRng, rngs::StdRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Everything that defines a training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Architecture.
    pub model: ModelConfig,
    /// Loss geometry.
    pub loss: LossConfig,
    /// Samples per step.
    pub batch: usize,
    /// Total steps (the cosine schedule ends here).
    pub steps: u64,
    /// Peak learning rate.
    pub lr: f64,
    /// Warm-up steps.
    pub warmup: u64,
    /// Final learning rate as a fraction of the peak.
    pub final_lr_frac: f64,
    /// AdamW settings.
    pub adamw: AdamWConfig,
    /// Seed of the initialisation and of the batch draws.
    pub seed: u64,
    /// Workers (data-parallel slices of each batch).
    pub threads: usize,
    /// Use the first this-many training images (0: all).
    pub train_n: usize,
    /// Rescale the gradient to at most this global norm (0: off).
    #[serde(default)]
    pub clip: f64,
    /// Where the training images came from, as the command line gave them (recorded so
    /// that `--resume` reads the same data); `None` for runs made through the library.
    #[serde(default)]
    pub data: Option<String>,
}

impl TrainConfig {
    /// The PyTorch reference's recipe for a model: batch 16, 6,000 steps on the first 10,000
    /// training images, AdamW 1e-3 with a 100-step warm-up and cosine decay, no quality term.
    pub fn recipe(model: ModelConfig) -> Self {
        TrainConfig {
            model,
            loss: LossConfig::default(),
            batch: 16,
            steps: 6000,
            lr: 1e-3,
            warmup: 100,
            final_lr_frac: 0.0,
            adamw: AdamWConfig::default(),
            seed: 0,
            threads: 2,
            train_n: 10_000,
            clip: 0.0,
            data: None,
        }
    }

    /// The shipped model's recipe, `meshformer train`'s defaults: the reference recipe with
    /// a 500-step warm-up and the mesh-quality term at λ = 0.2 (docs/screening.md: with the
    /// reference's 100 and 0, seeds fall into the few-huge-faces basin).
    pub fn shipped(model: ModelConfig) -> Self {
        let mut c = Self::recipe(model);
        c.warmup = 500;
        c.loss.quality = 0.2;
        c
    }

    /// The warm-up actually used for `steps` steps: at most a fifth of the run, so a short
    /// run still reaches its peak rate (a 500-step warm-up in a 300-step run would end at
    /// a tenth of the rate, with no visible faces).
    pub fn effective_warmup(warmup: u64, steps: u64) -> u64 {
        warmup.min(steps / 5)
    }

    /// The learning-rate schedule.
    pub fn schedule(&self) -> Schedule {
        Schedule {
            peak: self.lr,
            warmup: self.warmup,
            total: self.steps,
            final_frac: self.final_lr_frac,
        }
    }
}

/// Statistics of one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    /// Step number (1-based).
    pub step: u64,
    /// Loss `1 − mean soft IoU`.
    pub loss: f64,
    /// Mean visible Delaunay faces (s > 0) per sample.
    pub visible: f64,
    /// Mean Delaunay faces per sample.
    pub faces: f64,
    /// Learning rate used.
    pub lr: f64,
    /// Global gradient norm.
    pub grad_norm: f64,
    /// Face–pixel pairs rasterized.
    pub pairs: usize,
    /// Mean Knupp shape of the Delaunay faces.
    pub shape: f64,
}

struct Worker {
    ws: Workspace,
    bufs: StepBuffers<f32>,
    grads: Vec<f32>,
}

/// A model being trained: parameters, optimiser state and reusable workers.
pub struct Trainer {
    /// The run's configuration.
    pub config: TrainConfig,
    /// The model structure.
    pub model: Model,
    /// Parameters.
    pub params: Vec<f32>,
    /// Optimiser state (its `step` is the number of completed steps).
    pub opt: AdamW,
    workers: Vec<Worker>,
    grads: Vec<f32>,
    pool: rayon::ThreadPool,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("config", &self.config)
            .field("step", &self.opt.step)
            .finish_non_exhaustive()
    }
}

impl Trainer {
    /// A fresh run.
    pub fn new(config: TrainConfig) -> Result<Self, Error> {
        let model = Model::new(config.model.clone());
        let params = model.init::<f32>(config.seed);
        let opt = AdamW::new(config.adamw, params.len());
        Self::assemble(config, model, params, opt)
    }

    fn assemble(
        config: TrainConfig,
        model: Model,
        params: Vec<f32>,
        opt: AdamW,
    ) -> Result<Self, Error> {
        if config.batch == 0 || config.threads == 0 {
            return Err(Error::Invalid(
                "batch and threads must be at least 1".into(),
            ));
        }
        let n = params.len();
        let workers = (0..config.threads)
            .map(|_| {
                Ok(Worker {
                    ws: Workspace::new(&config.loss)?,
                    bufs: StepBuffers::default(),
                    grads: vec![0.0; n],
                })
            })
            .collect::<Result<_, Error>>()?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(config.threads)
            .build()?;
        Ok(Trainer {
            config,
            model,
            params,
            opt,
            workers,
            grads: vec![0.0; n],
            pool,
        })
    }

    /// Resumes from a checkpoint written by [`Trainer::save`].
    pub fn resume(path: &Path) -> Result<Self, Error> {
        let ck = checkpoint::load(path)?;
        let bad = |d: &str| Error::Checkpoint {
            path: path.into(),
            detail: d.into(),
        };
        let train = ck
            .meta
            .train
            .ok_or_else(|| bad("not a training checkpoint (no train state)"))?;
        let state: TrainState = serde_json::from_value(train).map_err(|e| bad(&e.to_string()))?;
        let (m, v) = ck.moments.ok_or_else(|| bad("no optimiser moments"))?;
        let opt = AdamW {
            config: state.config.adamw,
            m,
            v,
            step: state.step,
        };
        Self::assemble(state.config, ck.model, ck.params, opt)
    }

    /// The same run on another number of worker threads (the batch is split differently,
    /// so results match the old count's up to float rounding).
    pub fn with_threads(self, threads: usize) -> Result<Self, Error> {
        let mut config = self.config;
        config.threads = threads;
        Self::assemble(config, self.model, self.params, self.opt)
    }

    /// Writes a checkpoint atomically.
    pub fn save(&self, path: &Path) -> Result<(), Error> {
        let state = TrainState {
            config: self.config.clone(),
            step: self.opt.step,
            schedule: self.config.schedule(),
        };
        let json = serde_json::to_value(&state)?;
        checkpoint::save(
            path,
            &self.model,
            &self.params,
            Some((&self.opt.m, &self.opt.v)),
            Some(json),
        )
    }

    /// The batch of step `step`: indices into the training set, drawn with replacement.
    pub fn batch_indices(&self, step: u64, n: usize) -> Vec<usize> {
        let mut rng =
            StdRng::seed_from_u64(self.config.seed ^ step.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        (0..self.config.batch)
            .map(|_| rng.random_range(0..n))
            .collect()
    }

    /// One optimisation step on `images` (the training set). Stops with
    /// [`Error::NonFinite`] before updating if the loss or a gradient is not finite.
    pub fn step(&mut self, images: &Images) -> Result<StepStats, Error> {
        let step = self.opt.step + 1;
        let n = if self.config.train_n == 0 {
            images.count
        } else {
            self.config.train_n.min(images.count)
        };
        if n == 0 {
            return Err(Error::Invalid("no training images".into()));
        }
        let idx = self.batch_indices(step, n);
        let b = idx.len();
        let per = b.div_ceil(self.workers.len());
        let scale = -1.0 / b as f64;
        let (model, params, cfg) = (&self.model, &self.params, &self.config);
        let workers = &mut self.workers;
        let results: Vec<Result<Vec<SampleStats>, Error>> = self.pool.install(|| {
            workers
                .par_iter_mut()
                .enumerate()
                .map(|(w, worker)| {
                    worker.grads.fill(0.0);
                    let lo = (w * per).min(b);
                    let hi = ((w + 1) * per).min(b);
                    let imgs: Vec<&[f32]> = idx[lo..hi].iter().map(|&i| images.image(i)).collect();
                    let mut stats = Vec::with_capacity(imgs.len());
                    // Chunks bound the activations a worker holds at once.
                    for chunk in imgs.chunks(CHUNK) {
                        batch_step(
                            model,
                            params,
                            &mut worker.grads,
                            chunk,
                            images.rows,
                            scale,
                            &cfg.loss,
                            &mut worker.ws,
                            &mut worker.bufs,
                            &mut stats,
                        )?;
                    }
                    Ok(stats)
                })
                .collect()
        });
        let mut stats = Vec::with_capacity(b);
        for r in results {
            stats.extend(r?);
        }
        self.grads.fill(0.0);
        for w in &self.workers {
            for (g, x) in self.grads.iter_mut().zip(&w.grads) {
                *g += *x;
            }
        }
        let loss = 1.0 - stats.iter().map(|s| s.iou).sum::<f64>() / b as f64;
        if !loss.is_finite() {
            return Err(Error::NonFinite { step, what: "loss" });
        }
        let grad_norm = self
            .grads
            .iter()
            .map(|&g| (g as f64) * (g as f64))
            .sum::<f64>()
            .sqrt();
        if !grad_norm.is_finite() {
            return Err(Error::NonFinite {
                step,
                what: "gradient",
            });
        }
        if self.config.clip > 0.0 && grad_norm > self.config.clip {
            let f = (self.config.clip / grad_norm) as f32;
            self.grads.iter_mut().for_each(|g| *g *= f);
        }
        let lr = self.config.schedule().lr(step);
        self.opt.update(&mut self.params, &self.grads, lr);
        Ok(StepStats {
            step,
            loss,
            visible: stats.iter().map(|s| s.visible as f64).sum::<f64>() / b as f64,
            faces: stats.iter().map(|s| s.faces as f64).sum::<f64>() / b as f64,
            lr,
            grad_norm,
            pairs: stats.iter().map(|s| s.pairs).sum(),
            shape: stats.iter().map(|s| s.shape).sum::<f64>() / b as f64,
        })
    }

    /// Evaluates the current parameters on `images` inside this trainer's thread pool.
    pub fn evaluate(&self, images: &Images) -> Result<EvalReport, Error> {
        self.pool
            .install(|| evaluate(&self.model, &self.params, images))
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct TrainState {
    config: TrainConfig,
    step: u64,
    schedule: Schedule,
}

/// Appends one JSON line to a log file.
pub fn append_jsonl(path: &Path, value: &serde_json::Value) -> Result<(), Error> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    writeln!(f, "{value}").map_err(|e| Error::io(path, e))
}

/// Where a run keeps its files.
#[derive(Debug, Clone)]
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// The checkpoint.
    pub fn checkpoint(&self) -> PathBuf {
        self.0.join("checkpoint.safetensors")
    }
    /// The metrics log.
    pub fn log(&self) -> PathBuf {
        self.0.join("metrics.jsonl")
    }
    /// The curve picture.
    pub fn curve(&self) -> PathBuf {
        self.0.join("curve.png")
    }
}
