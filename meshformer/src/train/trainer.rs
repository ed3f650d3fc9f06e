//! Training: batches drawn with replacement, data-parallel steps over threads and (with the
//! `mpi` feature) processes, AdamW with warm-up and cosine decay, periodic evaluation, JSONL
//! metrics and atomic checkpoints that resume exactly.
//!
//! **Determinism, whatever the layout.** The batch of step `t` is drawn from an RNG seeded by
//! `(seed, t)`, so the sampling state is the step number. The batch is cut into
//! [`TrainConfig::shards`] contiguous shards; a shard's gradient is always computed the same
//! way (from zero, in chunks of `CHUNK` samples), whichever thread of whichever process
//! takes it, and the shard gradients are added by [`crate::train::exact_sum`] (fixed point, so
//! exactly and in any order; `shard_sum.rs` does it, overlapped with the backward pass if
//! asked). So a fixed seed, batch and shard count give bit-identical parameters on
//! 1 process × 2 threads, 2 × 1 or 2 × 2, and a resumed run continues exactly. Every
//! process applies the same AdamW update to the same summed gradient; rank 0 alone writes
//! files.

use crate::error::Error;
use crate::io::checkpoint::{self, Checkpoint};
use crate::io::data::Images;
use crate::loss::LossConfig;
use crate::mesh::eval::{EvalReport, ImageEval, evaluate_each};
use crate::mesh::methods::{MeshSettings, Method};
use crate::model::{Model, ModelConfig};
use crate::optim::{AdamW, AdamWConfig, Schedule};
use crate::train::collective::{Collective, Solo, share};
use crate::train::shard_sum::{BLOCK, Job, SAMPLE_FIELDS, ShardSum};

use rand::{RngExt, SeedableRng, rngs::StdRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::Instant;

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
    /// Worker threads of each process (any count gives the same run).
    pub threads: usize,
    /// Shards of each batch: the unit of work of a thread, and what makes the run
    /// independent of the layout; at most this many threads (over all processes) are busy.
    /// 0 in a checkpoint written before shards existed: one per thread.
    #[serde(default)]
    pub shards: usize,
    /// Use the first this-many training images (0: all).
    pub train_n: usize,
    /// Rescale the gradient to at most this global norm (0: off).
    #[serde(default)]
    pub clip: f64,
    /// Where the training images came from, as the command line gave them (recorded so
    /// that `--resume` reads the same data); `None` for runs made through the library.
    #[serde(default)]
    pub data: Option<String>,
    /// The model file whose parameters started the run (`None`: a random initialisation
    /// from the seed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init_from: Option<String>,
}

impl TrainConfig {
    /// The PyTorch reference's recipe for a model: batch 16, 6,000 steps on the first 10,000
    /// training images, AdamW 1e-3 with a 100-step warm-up and cosine decay, no quality term.
    pub fn recipe(model: ModelConfig) -> Self {
        TrainConfig {
            // The render matches the encoder: 56 × 56 for the 28 view, 112 for the 56 one.
            loss: LossConfig {
                render: 2 * model.image,
                ..LossConfig::default()
            },
            model,
            batch: 16,
            steps: 6000,
            lr: 1e-3,
            warmup: 100,
            final_lr_frac: 0.0,
            adamw: AdamWConfig::default(),
            seed: 0,
            threads: 2,
            shards: 4,
            train_n: 10_000,
            clip: 0.0,
            data: None,
            init_from: None,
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

/// The encoder's positional embedding: the one tensor whose shape follows the view.
const POS_EMBEDDING: &str = "encoder.pos";

/// Token embeddings on a `from × from` patch grid (row-major tokens, `d` channels each)
/// resampled bilinearly to a `to × to` grid, each channel on its own.
fn regrid_tokens(
    src: &[f32],
    from: usize,
    to: usize,
    d: usize,
) -> Result<Vec<f32>, soft_raster::RasterError> {
    let mut out = vec![0f32; to * to * d];
    let mut channel = vec![0f64; from * from];
    for c in 0..d {
        for (k, v) in channel.iter_mut().enumerate() {
            *v = f64::from(src[k * d + c]);
        }
        let up = soft_raster::resample_bilinear(&channel, from, from, to, to)?;
        for (k, v) in up.iter().enumerate() {
            out[k * d + c] = *v as f32;
        }
    }
    Ok(out)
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
    /// Seconds this process spent in collective operations (waiting for the others
    /// included); 0 on one process.
    #[serde(default)]
    pub comm_seconds: f64,
    /// Bytes this process contributed to the collective operations.
    #[serde(default)]
    pub comm_bytes: usize,
    /// Tensors the overlapped sum added a second time, their exponent having changed since
    /// the previous step (0 without overlap).
    #[serde(default)]
    pub resummed: usize,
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
    sum: ShardSum,
    grads: Vec<f32>,
    comm: Rc<dyn Collective>,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("config", &self.config)
            .field("step", &self.opt.step)
            .field("rank", &self.comm.rank())
            .field("processes", &self.comm.size())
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

    /// A fresh run whose parameters start as those of `from` (read from `path`), for
    /// example a coarse model continued on a finer template: the architecture may differ
    /// from `from`'s only in the template, since no parameter depends on it, and in the
    /// encoder's view. A view of another side keeps the patch size, so only the positional
    /// embedding changes shape; it is resampled bilinearly on the patch grid, each channel
    /// on its own (the 28 view's 7 × 7 embedding becomes the 56 view's 14 × 14).
    pub fn warm_start(config: TrainConfig, from: &Checkpoint, path: &Path) -> Result<Self, Error> {
        let model = Model::new(config.model.clone());
        let bad = |detail: String| Error::Checkpoint {
            path: path.into(),
            detail,
        };
        let (a, b) = (&config.model, &from.model.config);
        if (a.heads, a.vertex_kappa, a.patch) != (b.heads, b.vertex_kappa, b.patch) {
            return Err(bad(format!(
                "its heads, κ or patch ({}, {}, {}) differ from this run's ({}, {}, {})",
                b.heads, b.vertex_kappa, b.patch, a.heads, a.vertex_kappa, a.patch
            )));
        }
        if a.dec_blocks < b.dec_blocks {
            return Err(bad(format!(
                "its {} decoder blocks are more than this run's {}",
                b.dec_blocks, a.dec_blocks
            )));
        }
        let (ours, theirs) = (model.layout().specs(), from.model.layout().specs());
        let added = |name: &str| added_decoder_block(name, b.dec_blocks);
        let kept = ours.iter().filter(|o| !added(&o.name)).count();
        if kept != theirs.len() {
            return Err(bad(format!(
                "it has {} tensors, this run's architecture {kept} besides the decoder blocks it adds",
                theirs.len(),
            )));
        }
        // Added blocks draw their inner tensors as a new run would.
        let fresh = model.init::<f32>(config.seed);
        let mut params = vec![0f32; model.layout().len()];
        let mut theirs = theirs.iter();
        for o in ours {
            let slot = &mut params[o.offset..o.offset + o.len()];
            if added(&o.name) {
                // A pre-norm residual block whose three output projections are zero adds
                // nothing: the warm-started model computes what the file's did, and
                // gradients reach those projections (and through them the rest) at once.
                if !IDENTITY_OUTPUTS.iter().any(|s| o.name.ends_with(s)) {
                    slot.copy_from_slice(&fresh[o.offset..o.offset + o.len()]);
                }
                continue;
            }
            let t = theirs.next().expect("counted above");
            let src = &from.params[t.offset..t.offset + t.len()];
            let regridded = o.name == POS_EMBEDDING && a.image != b.image;
            if o.name != t.name || (o.shape != t.shape && !regridded) {
                return Err(bad(format!(
                    "its tensor {} {:?} does not fit this run's {} {:?}",
                    t.name, t.shape, o.name, o.shape
                )));
            }
            if regridded {
                let (gb, ga) = (b.image / b.patch, a.image / a.patch);
                let grid = regrid_tokens(src, gb, ga, o.shape[1])
                    .map_err(|e| bad(format!("its {POS_EMBEDDING} cannot be resampled: {e}")))?;
                slot.copy_from_slice(&grid);
            } else {
                slot.copy_from_slice(src);
            }
        }
        if from.model.fourier_b != model.fourier_b {
            return Err(bad(
                "its Fourier matrix differs from this run's (fourier_seed, fourier_sigma)".into(),
            ));
        }
        let opt = AdamW::new(config.adamw, params.len());
        Self::assemble(config, model, params, opt)
    }

    fn assemble(
        mut config: TrainConfig,
        model: Model,
        params: Vec<f32>,
        opt: AdamW,
    ) -> Result<Self, Error> {
        if config.shards == 0 {
            config.shards = config.threads;
        }
        if config.batch == 0 || config.threads == 0 || config.shards == 0 {
            return Err(Error::Empty("batch, thread count or shard count"));
        }
        if config.shards > config.batch {
            return Err(Error::TooManyShards {
                shards: config.shards,
                batch: config.batch,
            });
        }
        let n = params.len();
        let sum = ShardSum::new(&model, &config.loss, config.threads)?;
        Ok(Trainer {
            config,
            model,
            params,
            opt,
            sum,
            grads: vec![0.0; n],
            comm: Rc::new(Solo),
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
        let mut t = Self::assemble(state.config, ck.model, ck.params, opt)?;
        if let Some(e) = &state.exponents
            && e.len() != t.model.layout().specs().len()
        {
            return Err(bad(&format!(
                "{} fixed-point exponents for {} tensors",
                e.len(),
                t.model.layout().specs().len()
            )));
        }
        t.sum.exps = state.exponents;
        Ok(t)
    }

    /// The same run on another number of worker threads (bit-identical results: the shards,
    /// not the threads, fix the arithmetic).
    pub fn with_threads(self, threads: usize) -> Result<Self, Error> {
        let mut config = self.config;
        config.threads = threads;
        let (comm, overlap, exps) = (self.comm, self.sum.overlap, self.sum.exps);
        let mut t = Self::assemble(config, self.model, self.params, self.opt)?;
        t.comm = comm;
        t.sum.overlap = overlap;
        t.sum.exps = exps;
        Ok(t)
    }

    /// Overlaps the gradient sum with the backward pass on several processes: each bucket
    /// of layers travels as soon as it is computed (see `shard_sum.rs`). The same bits
    /// either way; every process of a job must choose the same ([`Trainer::join`] checks).
    pub fn with_overlap(mut self, overlap: bool) -> Self {
        self.sum.overlap = overlap;
        self
    }

    /// Writes a checkpoint atomically.
    pub fn save(&self, path: &Path) -> Result<(), Error> {
        let state = TrainState {
            config: self.config.clone(),
            step: self.opt.step,
            schedule: self.config.schedule(),
            exponents: self.sum.exps.clone(),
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
    /// [`Error::NonFinite`] before updating if the loss or a gradient is not finite. Under
    /// several processes this is collective: every process calls it with the same data.
    pub fn step(&mut self, images: &Images) -> Result<StepStats, Error> {
        let step = self.opt.step + 1;
        let n = if self.config.train_n == 0 {
            images.count
        } else {
            self.config.train_n.min(images.count)
        };
        if n == 0 {
            return Err(Error::Empty("set of training images"));
        }
        let idx = self.batch_indices(step, n);
        let b = idx.len();
        let job = Job {
            model: &self.model,
            params: &self.params,
            images,
            batch: &idx,
            shards: self.config.shards,
        };
        let summed = self.sum.gradient(&job, &*self.comm, &mut self.grads)?;
        let samples = &summed.samples;
        let row = |k: usize| samples.chunks_exact(SAMPLE_FIELDS).map(move |r| r[k]);
        let loss = 1.0 - row(0).sum::<f64>() / b as f64;
        if !loss.is_finite() {
            return Err(Error::NonFinite { step, what: "loss" });
        }
        if !summed.finite {
            return Err(Error::NonFinite {
                step,
                what: "gradient",
            });
        }
        // Block sums in parallel, added in block order: the same bits on any thread count.
        let blocks: Vec<f64> = self.sum.pool().install(|| {
            self.grads
                .par_chunks(BLOCK)
                .map(|c| c.iter().map(|&g| (g as f64) * (g as f64)).sum::<f64>())
                .collect()
        });
        let grad_norm = blocks.iter().sum::<f64>().sqrt();
        if !grad_norm.is_finite() {
            // Finite shards whose sum overflows f32.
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
        let one = self.comm.size() == 1;
        Ok(StepStats {
            step,
            loss,
            visible: row(1).sum::<f64>() / b as f64,
            faces: row(2).sum::<f64>() / b as f64,
            lr,
            grad_norm,
            pairs: row(3).sum::<f64>() as usize,
            shape: row(4).sum::<f64>() / b as f64,
            comm_seconds: if one { 0.0 } else { summed.comm_seconds },
            comm_bytes: if one { 0 } else { summed.comm_bytes },
            resummed: summed.mispredicted,
        })
    }

    /// Evaluates the current parameters on `images`: inside this trainer's thread pool,
    /// each process taking its share of the images. Collective.
    pub fn evaluate(&self, images: &Images) -> Result<EvalReport, Error> {
        let t0 = Instant::now();
        let settings = MeshSettings::new(Method::Model);
        let model = Some((&self.model, self.params.as_slice()));
        if self.comm.size() == 1 {
            let all = self
                .sum
                .pool()
                .install(|| evaluate_each(model, images, &settings))?;
            return Ok(EvalReport::of(
                Method::Model,
                all,
                t0.elapsed().as_secs_f64(),
            ));
        }
        let mine = images.range(share(images.count, self.comm.rank(), self.comm.size()));
        let local = self
            .sum
            .pool()
            .install(|| evaluate_each(model, &mine, &settings))?;
        // Each image as its fields, its face count, then its shapes.
        let mut flat = Vec::new();
        for (e, shapes) in &local {
            flat.extend(e.to_f64s());
            flat.push(shapes.len() as f64);
            flat.extend(shapes);
        }
        let all = self.comm.gather_f64(&flat);
        let mut per = Vec::with_capacity(images.count);
        let mut rest = all.as_slice();
        const N: usize = ImageEval::FIELDS;
        while rest.len() > N {
            let mut fields = [0.0; N];
            fields.copy_from_slice(&rest[..N]);
            let k = rest[N] as usize;
            per.push((
                ImageEval::from_f64s(fields),
                rest[N + 1..N + 1 + k].to_vec(),
            ));
            rest = &rest[N + 1 + k..];
        }
        Ok(EvalReport::of(
            Method::Model,
            per,
            t0.elapsed().as_secs_f64(),
        ))
    }

    /// This process's rank and the job's process count.
    pub fn rank(&self) -> (usize, usize) {
        (self.comm.rank(), self.comm.size())
    }

    /// Joins the processes of `comm` for this run (a collective). Every process must hold
    /// the same run: the same configuration (threads and the data path may differ), step,
    /// parameters and optimiser state, and the same training images; otherwise every
    /// process returns [`Error::Disagree`] naming the processes that differ and how.
    pub fn join(&mut self, comm: Rc<dyn Collective>, images: &Images) -> Result<(), Error> {
        self.comm = comm;
        let n = if self.config.train_n == 0 {
            images.count
        } else {
            self.config.train_n.min(images.count)
        };
        let mut data = fnv();
        data = fnv_words(data, &[n as u64, images.rows as u64, images.cols as u64]);
        data = fnv_f32(data, &images.data[..n * images.rows * images.cols]);
        let mut config = self.config.clone();
        config.threads = 0;
        config.data = None;
        let config = fnv_bytes(fnv(), serde_json::to_string(&config)?.as_bytes());
        let overlap = u64::from(self.sum.overlap);
        let local = [config, self.opt.step, self.state_checksum(), data, overlap];
        let all = self.comm.gather_u64(&local);
        const WHAT: [&str; 5] = [
            "configuration (a flag, or the version of meshformer)",
            "step",
            "parameters or optimiser state",
            "training images",
            "overlap setting (--overlap)",
        ];
        let mut differ = Vec::new();
        for (r, theirs) in all.chunks_exact(local.len()).enumerate().skip(1) {
            for (k, what) in WHAT.iter().enumerate() {
                if theirs[k] != all[k] {
                    differ.push(if k == 1 {
                        format!("rank {r} is at step {} (rank 0 at {})", theirs[k], all[k])
                    } else {
                        format!("rank {r} has other {what} than rank 0")
                    });
                }
            }
        }
        if differ.is_empty() {
            Ok(())
        } else {
            Err(Error::Disagree(differ.join("; ")))
        }
    }

    /// Checks that every process holds the same parameters and optimiser state (a
    /// collective): a diverged process ends the run with [`Error::Disagree`] instead of
    /// training on silently.
    pub fn verify(&self) -> Result<(), Error> {
        let local = [self.opt.step, self.state_checksum()];
        let all = self.comm.gather_u64(&local);
        let differ: Vec<String> = all
            .chunks_exact(2)
            .enumerate()
            .filter(|(_, x)| *x != &all[..2])
            .map(|(r, _)| format!("rank {r}"))
            .collect();
        if differ.is_empty() {
            Ok(())
        } else {
            Err(Error::Disagree(format!(
                "{} diverged from rank 0 by step {}: parameters differ",
                differ.join(", "),
                self.opt.step
            )))
        }
    }

    /// Whether any process raised its flag (a collective): how every process takes the same
    /// decision to stop (a signal, a time limit) at the same step.
    pub fn any(&self, flag: bool) -> bool {
        let mut v = [f64::from(u8::from(flag))];
        self.comm.max_f64(&mut v);
        v[0] > 0.0
    }

    /// Ends every process of the job (see [`Collective::abort`]).
    pub fn abort(&self, code: i32) -> ! {
        self.comm.abort(code)
    }

    /// A checksum of the parameters, the optimiser moments and the fixed-point exponents.
    fn state_checksum(&self) -> u64 {
        let h = fnv_f32(fnv(), &self.params);
        let h = fnv_f32(h, &self.opt.m);
        let h = fnv_f32(h, &self.opt.v);
        let exps = self.sum.exps.iter().flatten();
        fnv_words(h, &exps.map(|&e| e as u32 as u64).collect::<Vec<_>>())
    }
}

/// FNV-1a, 64-bit: a fixed, portable hash (std's hashers may change between releases, and
/// every process of a job must compute the same value).
fn fnv() -> u64 {
    0xcbf2_9ce4_8422_2325
}

fn fnv_bytes(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn fnv_words(mut h: u64, words: &[u64]) -> u64 {
    for &w in words {
        // Word at a time: one multiply per value keeps a 47M-value data set at ~50 ms.
        h = (h ^ w).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn fnv_f32(h: u64, values: &[f32]) -> u64 {
    values
        .iter()
        .fold(h, |h, &v| fnv_words(h, &[v.to_bits() as u64]))
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct TrainState {
    config: TrainConfig,
    step: u64,
    schedule: Schedule,
    /// The gradient sum's fixed-point exponents after `step` (kept from step to step, so
    /// part of what makes a resumed run exact); absent in older checkpoints.
    #[serde(default)]
    exponents: Option<Vec<i32>>,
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

/// The tensors that carry a decoder block's three residual branches out (self-attention,
/// cross-attention, MLP): zero in a block a warm start adds.
const IDENTITY_OUTPUTS: [&str; 6] = [
    ".self_attn.o.weight",
    ".self_attn.o.bias",
    ".cross_attn.o.weight",
    ".cross_attn.o.bias",
    ".mlp.fc2.weight",
    ".mlp.fc2.bias",
];

/// Whether tensor `name` belongs to a decoder block numbered `had` or above.
fn added_decoder_block(name: &str, had: usize) -> bool {
    (name.strip_prefix("decoder.blocks."))
        .and_then(|rest| rest.split('.').next())
        .and_then(|i| i.parse::<usize>().ok())
        .is_some_and(|i| i >= had)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::exact_sum::SLACK;

    /// Rank 0 of a two-process job whose other process holds `tweak` of rank 0's words in
    /// every gather (a different configuration, step, state or data), without MPI.
    struct Pair {
        tweak: Option<usize>,
    }

    impl Collective for Pair {
        fn rank(&self) -> usize {
            0
        }
        fn size(&self) -> usize {
            2
        }
        fn sum_i64(&self, _: &mut [i64]) {}
        fn max_f64(&self, _: &mut [f64]) {}
        fn sum_f64(&self, _: &mut [f64]) {}
        fn gather_u64(&self, local: &[u64]) -> Vec<u64> {
            let mut other = local.to_vec();
            if let Some(k) = self.tweak {
                other[k % local.len()] ^= 1;
            }
            [local, &other].concat()
        }
        fn gather_f64(&self, local: &[f64]) -> Vec<f64> {
            [local, local].concat()
        }
        fn abort(&self, _: i32) -> ! {
            unreachable!("no test aborts")
        }
    }

    fn images() -> Images {
        Images {
            count: 4,
            rows: 28,
            cols: 28,
            data: (0..4 * 784).map(|i| (i % 7) as f32 / 7.0).collect(),
        }
    }

    fn trainer() -> Trainer {
        let mut c = TrainConfig::recipe(ModelConfig::tiny());
        c.batch = 4;
        Trainer::new(c).unwrap()
    }

    /// A warm start onto a deeper decoder computes the file's model exactly (the added
    /// blocks are identities), trains every added tensor, and a shallower one is refused.
    #[test]
    fn added_decoder_blocks_start_as_identities() {
        let from = trainer();
        // Parameters away from their initialisation, so that an identity is not a coincidence.
        let params: Vec<f32> = (from.params.iter().enumerate())
            .map(|(i, p)| p + 0.05 * ((i * 7919 % 13) as f32 - 6.0) / 6.0)
            .collect();
        let ck = checkpoint_of(&from.model, params);
        let mut c = TrainConfig::recipe(ModelConfig {
            dec_blocks: 3,
            ..ModelConfig::tiny()
        });
        c.batch = 4;
        let deep = Trainer::warm_start(c.clone(), &ck, Path::new("tiny")).unwrap();
        assert_eq!(deep.model.config.dec_blocks, 3);
        let image = &images().data[..784];
        let (a, _) = ck.model.forward(&ck.params, image).unwrap();
        let (b, _) = deep.model.forward(&deep.params, image).unwrap();
        assert_eq!(a.points(), b.points());
        assert_eq!(a.surface_f64(), b.surface_f64());
        // The added blocks' inner tensors are drawn as a new run's; their outputs are zero.
        let spec = |n: &str| deep.model.layout().get(n).unwrap().clone();
        let value = |n: &str| {
            let s = spec(n);
            deep.params[s.offset..s.offset + s.len()].to_vec()
        };
        assert!(
            value("decoder.blocks.2.mlp.fc2.weight")
                .iter()
                .all(|v| *v == 0.0)
        );
        assert!(
            value("decoder.blocks.1.self_attn.q.weight")
                .iter()
                .any(|v| *v != 0.0)
        );
        assert_eq!(
            value("decoder.blocks.2.ln1.weight"),
            vec![1.0; spec("decoder.blocks.2.ln1.weight").len()]
        );
        // One step moves every output projection of the added blocks off zero.
        let mut deep = deep;
        deep.join(Rc::new(Solo), &images()).unwrap();
        deep.step(&images()).unwrap();
        for name in IDENTITY_OUTPUTS {
            for block in [1, 2] {
                let n = format!("decoder.blocks.{block}{name}");
                assert!(value_of(&deep, &n).iter().any(|v| *v != 0.0), "{n}");
            }
        }
        let mut shallow = c;
        shallow.model.dec_blocks = 0;
        let deeper = Trainer::warm_start(
            shallow,
            &checkpoint_of(&deep.model, deep.params.clone()),
            Path::new("deep"),
        );
        match deeper {
            Err(e @ Error::Checkpoint { .. }) => {
                assert!(e.to_string().contains("3 decoder blocks"), "{e}")
            }
            other => panic!("{:?}", other.map(|_| ())),
        }
    }

    fn value_of(t: &Trainer, name: &str) -> Vec<f32> {
        let s = t.model.layout().get(name).unwrap();
        t.params[s.offset..s.offset + s.len()].to_vec()
    }

    fn checkpoint_of(model: &Model, params: Vec<f32>) -> Checkpoint {
        Checkpoint {
            meta: checkpoint::CheckpointMeta {
                model: model.config.clone(),
                train: None,
            },
            model: model.clone(),
            params,
            moments: None,
        }
    }

    #[test]
    fn join_names_what_the_other_process_holds_differently() {
        let mut t = trainer();
        t.join(Rc::new(Pair { tweak: None }), &images()).unwrap();
        t.verify().unwrap();
        for (k, what) in [
            (0, "rank 1 has other configuration"),
            (1, "rank 1 is at step 1 (rank 0 at 0)"),
            (2, "rank 1 has other parameters or optimiser state"),
            (3, "rank 1 has other training images"),
            (4, "rank 1 has other overlap setting"),
        ] {
            let mut t = trainer();
            match t.join(Rc::new(Pair { tweak: Some(k) }), &images()) {
                Err(Error::Disagree(m)) => assert!(m.contains(what), "{m}"),
                other => panic!("word {k}: {other:?}"),
            }
        }
    }

    #[test]
    fn verify_finds_a_diverged_process() {
        let mut t = trainer();
        t.comm = Rc::new(Pair { tweak: Some(1) });
        match t.verify() {
            Err(Error::Disagree(m)) => assert!(m.contains("rank 1 diverged"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_fingerprints_see_every_input_they_guard() {
        // The hashes behind join and verify change with one bit of their input.
        let h = fnv_f32(fnv(), &[1.0, 2.0]);
        assert_ne!(
            h,
            fnv_f32(fnv(), &[1.0, f32::from_bits(2f32.to_bits() ^ 1)])
        );
        assert_ne!(h, fnv_f32(fnv(), &[2.0, 1.0]));
        assert_ne!(fnv_bytes(fnv(), b"ab"), fnv_bytes(fnv(), b"ba"));
        let mut t = trainer();
        let before = t.state_checksum();
        t.opt.v[0] += 1.0;
        assert_ne!(before, t.state_checksum());
    }

    /// The bits of a trainer's parameters and moments.
    fn bits(t: &Trainer) -> Vec<u32> {
        (t.params.iter().chain(&t.opt.m).chain(&t.opt.v))
            .map(|x| x.to_bits())
            .collect()
    }

    #[test]
    fn overlap_sums_the_same_bits_whatever_the_exponents_do() {
        let imgs = images();
        let make = |overlap: bool| {
            let mut c = TrainConfig::recipe(ModelConfig::tiny());
            c.batch = 4;
            c.model.surf_bias = 1.0;
            let mut t = Trainer::new(c).unwrap().with_overlap(overlap);
            t.join(Rc::new(Pair { tweak: None }), &imgs).unwrap();
            t
        };
        let (mut plain, mut over) = (make(false), make(true));
        let tensors = plain.model.layout().specs().len();
        // Shifts of the previous exponents: kept (within the slack), renewed because the
        // scale would lose too many bits, renewed because the sum would overflow.
        let shift = [0, -3, -(SLACK + 4), 40];
        for step in 0..6 {
            if step >= 2 {
                for t in [&mut plain, &mut over] {
                    let e = t.sum.exps.as_mut().unwrap();
                    for (k, e) in e.iter_mut().enumerate() {
                        *e += shift[(k + step) % 4];
                    }
                }
            }
            let (a, b) = (plain.step(&imgs).unwrap(), over.step(&imgs).unwrap());
            assert_eq!(bits(&plain), bits(&over), "step {}", a.step);
            assert_eq!(plain.sum.exps, over.sum.exps);
            assert_eq!(a.resummed, 0);
            if step == 0 {
                // No exponents yet: a plain step.
                assert_eq!(b.resummed, 0);
            } else if step >= 2 {
                let renewed = (0..tensors).filter(|k| (k + step) % 4 >= 2).count();
                assert!(b.resummed >= renewed, "{} < {renewed}", b.resummed);
            }
        }
        // Exponents are state: saved, and resumed from.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ck.safetensors");
        over.save(&path).unwrap();
        let back = Trainer::resume(&path).unwrap();
        assert_eq!(back.sum.exps, over.sum.exps);
        assert_eq!(back.state_checksum(), over.state_checksum());
    }

    /// The positional embedding's regridding keeps a constant channel constant, is the
    /// identity on its own grid, keeps each channel apart, and puts a ramp's values between
    /// its neighbours' (bilinear, not nearest).
    #[test]
    fn regrid_tokens_resamples_each_channel_on_the_patch_grid() {
        let (from, d) = (3, 2);
        // Channel 0 constant 0.5, channel 1 the column index.
        let src: Vec<f32> = (0..from * from)
            .flat_map(|k| [0.5, (k % from) as f32])
            .collect();
        assert_eq!(regrid_tokens(&src, from, from, d).unwrap(), src);
        let up = regrid_tokens(&src, from, 2 * from, d).unwrap();
        assert_eq!(up.len(), 4 * from * from * d);
        for (k, pair) in up.chunks(d).enumerate() {
            assert_eq!(pair[0], 0.5, "token {k}");
            let col = k % (2 * from);
            let expect = ((col as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, (from - 1) as f32);
            assert!(
                (pair[1] - expect).abs() < 1e-6,
                "token {k}: {} vs {expect}",
                pair[1]
            );
        }
        assert!(regrid_tokens(&src, from, 0, d).is_err());
    }

    #[test]
    fn shards_must_fit_the_batch() {
        let mut c = TrainConfig::recipe(ModelConfig::tiny());
        c.batch = 2;
        c.shards = 3;
        assert!(
            matches!(Trainer::new(c), Err(e @ Error::TooManyShards { .. }) if e.to_string().contains("3 shards of a batch of 2"))
        );
    }
}
