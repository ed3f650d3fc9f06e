//! `meshformer bench --json`: training-step time at batch 32 and inference throughput at
//! batch 256 for each preset, plus peak resident memory. Under `mpirun` (feature `mpi`) the
//! processes train together and rank 0 reports the step time, the share of it spent in
//! collectives and the bytes each process sends per step; inference is not timed there.

use crate::error::Result;
use clap::Args;
use clap::builder::TypedValueParser;
use meshformer::Error;
use meshformer::Model;
use meshformer::Preset;
use meshformer::predict_images;
use meshformer::{Split, load_mnist};
use meshformer::{TrainConfig, Trainer};
use rayon::prelude::*;
use serde_json::json;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Presets to time.
    #[arg(long, value_parser = crate::common::choice(&Preset::ALL, Preset::name), ignore_case = true, value_delimiter = ',', default_values_t = [Preset::Small, Preset::Paper])]
    presets: Vec<Preset>,
    /// Timed repetitions (the median is reported).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..).map(|v| v as usize))]
    reps: usize,
    /// Worker threads.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..).map(|v| v as usize))]
    threads: usize,
    /// Shards of each training batch (see `train --shards`).
    #[arg(long, default_value_t = TrainConfig::recipe(Preset::Small.config()).shards, value_parser = clap::value_parser!(u32).range(1..).map(|v| v as usize))]
    shards: usize,
    /// Overlap the gradient sum with the backward pass (see `train --overlap`).
    #[arg(long)]
    overlap: bool,
    /// Training batch.
    #[arg(long, default_value_t = 32, value_parser = clap::value_parser!(u32).range(1..).map(|v| v as usize))]
    train_batch: usize,
    /// Inference batch.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..).map(|v| v as usize))]
    infer_batch: usize,
    /// Print one JSON object (otherwise a table).
    #[arg(long)]
    json: bool,
    /// MNIST directory.
    #[arg(long, default_value = "data/mnist")]
    data: std::path::PathBuf,
    /// Template sides to time a training step at (the first preset's width), each with
    /// global attention and with every --windows side that fits (none: skip).
    #[arg(long, value_delimiter = ',', default_values_t = [9usize, 17, 33], value_parser = clap::value_parser!(u32).range(3..=64).map(|v| v as usize))]
    sides: Vec<usize>,
    /// Attention windows timed beside global attention at each side.
    #[arg(long, value_delimiter = ',', default_values_t = [5usize], value_parser = clap::value_parser!(u32).range(3..=63).map(|v| v as usize))]
    windows: Vec<usize>,
    /// Encoder sides the template timings run at (28, and 56 for the upsampled view whose
    /// loss renders at 112; entries of a 56 view end in `_view56`).
    #[arg(long, value_delimiter = ',', default_values_t = [28usize], value_parser = crate::common::encoder_side)]
    views: Vec<usize>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Resets the peak resident set size to the current one (Linux `clear_refs` 5), so that
/// the next [`peak_rss`] is the peak since now.
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Peak resident set size of this process (Linux `VmHWM`), in bytes.
fn peak_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

pub fn run(a: BenchArgs) -> Result<()> {
    let comm = crate::common::world()?;
    let (lead, processes) = (comm.rank() == 0, comm.size());
    let (images, _) = load_mnist(&crate::common::vendored(&a.data)?, Split::Test)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()?;
    let mut out = serde_json::Map::new();
    for preset in &a.presets {
        let (cfg, name) = (preset.config(), preset.name());
        let tc = bench_config(&a, cfg.clone());
        let t = time_steps(
            Trainer::new(tc)?.with_overlap(a.overlap),
            a.reps,
            &comm,
            &images,
        )?;
        let (train_step_s, train_comm_s, comm_bytes, resummed) =
            (t.step_s, t.comm_s, t.comm_bytes, t.resummed);
        let model = Model::new(cfg);
        let mut entry = json!({"train_step_s": train_step_s, "train_batch": a.train_batch,
            "shards": a.shards, "train_comm_s": train_comm_s,
            "train_comm_share": train_comm_s / train_step_s, "comm_bytes_per_step": comm_bytes,
            "overlap": a.overlap, "resummed_tensors": resummed,
            "parameters": model.parameter_count()});
        if processes > 1 {
            if lead {
                eprintln!(
                    "{name:<6} train step (batch {}, {processes} processes) {train_step_s:.4} s, {:.1}% in collectives, {comm_bytes} bytes sent per process",
                    a.train_batch,
                    100.0 * train_comm_s / train_step_s
                );
            }
            out.insert(name.to_string(), entry);
            continue;
        }
        let params = model.init::<f32>(0);
        let batch = images.take(a.infer_batch);
        let infer = |_: ()| -> Result<f64> {
            let t0 = Instant::now();
            pool.install(|| {
                predict_images(&model, &params, &batch)?
                    .par_iter()
                    .try_for_each(|m| {
                        soft_raster::hard_mask(
                            &m.vertices,
                            &m.faces,
                            None,
                            meshformer::VIEW_SIDE,
                            meshformer::VIEW_SIDE,
                        )?;
                        Ok::<(), Error>(())
                    })
            })?;
            Ok(t0.elapsed().as_secs_f64())
        };
        infer(())?;
        let mut it = Vec::new();
        for _ in 0..a.reps.max(1) {
            it.push(infer(())?);
        }
        let infer_s = median(it);
        entry["infer_samples_per_s"] = json!(batch.count as f64 / infer_s);
        entry["infer_batch"] = json!(batch.count);
        out.insert(name.to_string(), entry);
        if !a.json {
            eprintln!(
                "{name:<6} train step (batch {}) {:.4} s   inference (batch {}) {:.0} samples/s",
                a.train_batch,
                train_step_s,
                batch.count,
                batch.count as f64 / infer_s
            );
        }
    }
    if let Some(first) = a.presets.first().filter(|_| !a.sides.is_empty()) {
        let templates = time_templates(&a, *first, &comm, &images)?;
        out.insert("templates".into(), templates);
    }
    out.insert("peak_rss_bytes".into(), json!(peak_rss()));
    out.insert("threads".into(), json!(a.threads));
    out.insert("processes".into(), json!(processes));
    if !lead {
        return Ok(());
    }
    if a.json {
        println!("{}", serde_json::Value::Object(out));
    } else {
        eprintln!("peak RSS {:.1} MB", peak_rss().unwrap_or(0) as f64 / 1e6);
    }
    Ok(())
}

/// The recipe of `cfg` at the bench's batch, threads and shards, on all training images.
fn bench_config(a: &BenchArgs, cfg: meshformer::ModelConfig) -> TrainConfig {
    let mut tc = TrainConfig::recipe(cfg);
    tc.batch = a.train_batch;
    tc.threads = a.threads;
    tc.shards = a.shards;
    tc.train_n = 0;
    tc
}

/// Median timings of a trainer's steps (after one untimed step).
struct StepTimes {
    step_s: f64,
    comm_s: f64,
    comm_bytes: usize,
    resummed: usize,
}

fn time_steps(
    mut trainer: Trainer,
    reps: usize,
    comm: &std::rc::Rc<dyn meshformer::collective::Collective>,
    images: &meshformer::Images,
) -> Result<StepTimes> {
    trainer.join(comm.clone(), images)?;
    trainer.step(images)?; // warm-up
    let (mut times, mut comm_s) = (Vec::new(), Vec::new());
    let (mut comm_bytes, mut resummed) = (0, 0);
    for _ in 0..reps.max(1) {
        let t0 = Instant::now();
        let s = trainer.step(images)?;
        times.push(t0.elapsed().as_secs_f64());
        comm_s.push(s.comm_seconds);
        comm_bytes = s.comm_bytes;
        resummed += s.resummed;
    }
    Ok(StepTimes {
        step_s: median(times),
        comm_s: median(comm_s),
        comm_bytes,
        resummed,
    })
}

/// A training step of `preset`'s width at each template side, with global attention and
/// with each window that fits, at each encoder side: `{"global": {"9": {...}}, "window_5":
/// {...}, "window_5_view56": {...}}`, each entry
/// with the step time, the time per vertex, its ratio to the smallest side's and the peak
/// resident memory of that configuration's steps.
fn time_templates(
    a: &BenchArgs,
    preset: Preset,
    comm: &std::rc::Rc<dyn meshformer::collective::Collective>,
    images: &meshformer::Images,
) -> Result<serde_json::Value> {
    let mut attentions: Vec<Option<usize>> = vec![None];
    attentions.extend(a.windows.iter().map(|&w| Some(w)));
    let mut out = serde_json::Map::new();
    for (view, window) in (a.views.iter()).flat_map(|&v| attentions.iter().map(move |&w| (v, w))) {
        let mut key = window.map_or_else(|| "global".to_string(), |w| format!("window_{w}"));
        if view != meshformer::VIEW_SIDE {
            key.push_str(&format!("_view{view}"));
        }
        let mut sizes = serde_json::Map::new();
        let mut base: Option<f64> = None;
        for &side in &a.sides {
            if window.is_some_and(|w| w > side) {
                continue;
            }
            let mut cfg = preset.config();
            cfg.grid = side;
            cfg.window = window;
            cfg.image = view;
            reset_peak_rss();
            let t = time_steps(Trainer::new(bench_config(a, cfg))?, a.reps, comm, images)?;
            let per_vertex = t.step_s / (side * side) as f64;
            let ratio = per_vertex / *base.get_or_insert(per_vertex);
            if !a.json && comm.rank() == 0 {
                eprintln!(
                    "{key:<9} side {side:>2} ({:>4} vertices) train step {:.4} s, {:.3} ms per vertex ({ratio:.2}× the smallest side's)",
                    side * side,
                    t.step_s,
                    1e3 * per_vertex
                );
            }
            sizes.insert(
                side.to_string(),
                json!({"vertices": side * side, "train_step_s": t.step_s,
                    "step_s_per_vertex": per_vertex, "per_vertex_ratio": ratio,
                    "peak_rss_bytes": peak_rss()}),
            );
        }
        out.insert(key, serde_json::Value::Object(sizes));
    }
    Ok(json!({"preset": preset.name(), "train_batch": a.train_batch, "sizes": out}))
}
