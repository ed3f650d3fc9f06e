//! The training run of the library: the metrics log's schema, resume refusals, stop flag and
//! hooks, on the vendored MNIST (found from the crate's directory by its parents).

use meshformer::loss::LossTarget;
use meshformer::{
    Cadence, Error, LogLine, Preset, Progress, RunDefinition, RunEnd, RunHooks, RunLength,
    RunRequest, Silent, StartMode, train,
};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

fn tiny(dir: &Path, steps: u64) -> RunRequest {
    let mut d = RunDefinition::default();
    d.preset = Some(Preset::Tiny);
    d.batch = Some(4);
    d.train_n = Some(64);
    let mut length = RunLength::default();
    length.steps = Some(steps);
    let mut cadence = Cadence::DEFAULT;
    cadence.eval_n = 8;
    cadence.eval_every = 2;
    cadence.checkpoint_every = 2;
    RunRequest::new(dir)
        .with_definition(d)
        .with_length(length)
        .with_cadence(cadence)
}

/// The keys of each kind of line, as `metrics.jsonl` has always had them.
const STEP_KEYS: [&str; 11] = [
    "comm_bytes",
    "comm_seconds",
    "faces",
    "grad_norm",
    "loss",
    "lr",
    "pairs",
    "seconds",
    "shape",
    "step",
    "visible",
];
const EVAL_KEYS: [&str; 7] = [
    "eval_f_shape_median",
    "eval_genus_match",
    "eval_images",
    "eval_iou",
    "eval_pixel_accuracy",
    "eval_triangles",
    "step",
];

#[derive(Default)]
struct Heard {
    started: Option<(u64, u64)>,
    steps: Vec<u64>,
    lines: Vec<LogLine>,
    checkpoints: Vec<u64>,
}

impl RunHooks for Heard {
    fn started(&mut self, step: u64, total: u64) {
        self.started = Some((step, total));
    }
    fn progress(&mut self, p: &Progress) {
        self.steps.push(p.stats.step);
    }
    fn log_line(&mut self, line: &LogLine) {
        self.lines.push(*line);
    }
    fn checkpoint_written(&mut self, path: &Path, step: u64) {
        assert!(path.exists());
        self.checkpoints.push(step);
    }
}

#[test]
fn a_run_logs_its_schema_and_tells_its_hooks() {
    let dir = tempfile::tempdir().unwrap();
    let mut heard = Heard::default();
    let end = train(&tiny(dir.path(), 3), &mut heard, &AtomicBool::new(false)).unwrap();
    let ck = dir.path().join("checkpoint.safetensors");
    assert_eq!(
        end,
        RunEnd::Finished {
            step: 3,
            checkpoint: ck.clone()
        }
    );
    assert_eq!(heard.started, Some((0, 3)));
    assert_eq!(heard.steps, [1, 2, 3]);
    assert_eq!(heard.checkpoints, [2, 3]);
    let text = std::fs::read_to_string(dir.path().join("metrics.jsonl")).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // Steps 1, 2, eval at 2, 3, eval at 3 (the last step).
    assert_eq!(lines.len(), 5);
    assert_eq!(heard.lines.len(), 5);
    for (l, h) in lines.iter().zip(&heard.lines) {
        let keys: Vec<&str> = l.as_object().unwrap().keys().map(|k| k.as_str()).collect();
        match h {
            LogLine::Step(s) => {
                assert_eq!(keys, STEP_KEYS);
                assert_eq!(l["step"].as_u64(), Some(s.step));
                assert!(l["loss"].is_f64() && l["pairs"].is_u64());
            }
            LogLine::Eval(e) => {
                assert_eq!(keys, EVAL_KEYS);
                assert_eq!(l["eval_images"].as_u64(), Some(8));
                assert_eq!(l["eval_iou"].as_f64(), Some(e.eval_iou));
            }
        }
        // Each line reads back as the type it was written from.
        let back: LogLine = serde_json::from_value(l.clone()).unwrap();
        assert_eq!(std::mem::discriminant(&back), std::mem::discriminant(h));
    }
    assert!(dir.path().join("curve.png").exists());
}

#[test]
fn a_run_refuses_what_would_change_it_and_resumes_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let stop = AtomicBool::new(false);
    let mut req = tiny(dir.path(), 4);
    req.length.stop_after = Some(2);
    let end = train(&req, &mut Silent, &stop).unwrap();
    assert!(matches!(end, RunEnd::Stopped { step: 2, .. }), "{end:?}");
    // A new run in a directory holding one is refused.
    let again = train(&tiny(dir.path(), 4), &mut Silent, &stop);
    assert!(matches!(again, Err(Error::RunExists { .. })), "{again:?}");
    // A defining field with another value is refused by name.
    let mut other = tiny(dir.path(), 4).with_mode(StartMode::Resume);
    other.definition.lr = Some(0.5);
    match train(&other, &mut Silent, &stop) {
        Err(e @ Error::ResumeRefused { .. }) => {
            assert!(e.to_string().contains("--lr 0.5 (the run has"), "{e}")
        }
        r => panic!("{r:?}"),
    }
    // The stop flag, set before the step ends, stops after it with a checkpoint.
    stop.store(true, Ordering::SeqCst);
    let resumed = tiny(dir.path(), 4).with_mode(StartMode::Resume);
    let end = train(&resumed, &mut Silent, &stop).unwrap();
    assert!(
        matches!(end, RunEnd::Interrupted { step: 3, .. }),
        "{end:?}"
    );
    stop.store(false, Ordering::SeqCst);
    let end = train(&resumed, &mut Silent, &stop).unwrap();
    assert!(matches!(end, RunEnd::Finished { step: 4, .. }), "{end:?}");
    let end = train(&resumed, &mut Silent, &stop).unwrap();
    assert_eq!(end, RunEnd::AlreadyComplete { step: 4 });
    // Resumed in pieces, the parameters are those of the run done in one go.
    let whole = tempfile::tempdir().unwrap();
    train(&tiny(whole.path(), 4), &mut Silent, &stop).unwrap();
    let load = |d: &Path| meshformer::checkpoint::load(&d.join("checkpoint.safetensors")).unwrap();
    assert_eq!(load(dir.path()).params, load(whole.path()).params);
    // Nothing to resume.
    let empty = tempfile::tempdir().unwrap();
    let r = train(
        &tiny(empty.path(), 4).with_mode(StartMode::Resume),
        &mut Silent,
        &stop,
    );
    assert!(matches!(r, Err(Error::NothingToResume { .. })), "{r:?}");
}

#[test]
fn missing_vendored_data_says_where_it_looked() {
    let dir = tempfile::tempdir().unwrap();
    let mut req = tiny(&dir.path().join("run"), 2);
    // A relative vendored path that exists nowhere: named, with the places looked in.
    req.mnist = Some("data/mnist/nowhere".into());
    match train(&req, &mut Silent, &AtomicBool::new(false)) {
        Err(e @ Error::DataNotFound { .. }) => {
            let m = e.to_string();
            assert!(
                m.contains("data/mnist/nowhere not found (looked in "),
                "{m}"
            );
            assert!(m.contains("MESHFORMER_DATA"), "{m}");
        }
        r => panic!("{r:?}"),
    }
    assert!(!dir.path().join("run").exists());
}

/// A run on another template side with a local attention window: the side and window are
/// the run's, a resume that changes either is refused by name, an impossible window is an
/// error naming the field, and a warm start takes another side's parameters as they are.
#[test]
fn template_side_window_and_warm_start_are_part_of_the_run() {
    let stop = AtomicBool::new(false);
    let coarse = tempfile::tempdir().unwrap();
    train(&tiny(coarse.path(), 2), &mut Silent, &stop).unwrap();
    let coarse_ck = coarse.path().join("checkpoint.safetensors");

    let dir = tempfile::tempdir().unwrap();
    let mut req = tiny(dir.path(), 2);
    req.definition.side = Some(5);
    req.definition.window = Some(Some(3));
    req.definition.init_from = Some(coarse_ck.clone());
    req.length.stop_after = Some(1);
    train(&req, &mut Silent, &stop).unwrap();
    let ck = meshformer::checkpoint::load(&dir.path().join("checkpoint.safetensors")).unwrap();
    assert_eq!((ck.model.config.grid, ck.model.config.window), (5, Some(3)));
    // The warm start began at the coarse run's parameters: one step moved them only a little.
    let start = meshformer::checkpoint::load(&coarse_ck).unwrap().params;
    let moved = ck.params.iter().zip(&start).filter(|(a, b)| a != b).count();
    let far = ck
        .params
        .iter()
        .zip(&start)
        .filter(|(a, b)| (*a - *b).abs() > 0.01)
        .count();
    assert!(
        moved > 0 && far < start.len() / 100,
        "{moved} moved, {far} far"
    );

    for (field, change) in [("--side 9", 0), ("--window global", 1)] {
        let mut other = tiny(dir.path(), 2).with_mode(StartMode::Resume);
        match change {
            0 => other.definition.side = Some(9),
            _ => other.definition.window = Some(None),
        }
        match train(&other, &mut Silent, &stop) {
            Err(e @ Error::ResumeRefused { .. }) => {
                assert!(e.to_string().contains(field), "{e}")
            }
            r => panic!("{r:?}"),
        }
    }
    let mut same = tiny(dir.path(), 2).with_mode(StartMode::Resume);
    same.definition.side = Some(5);
    same.definition.window = Some(Some(3));
    let end = train(&same, &mut Silent, &stop).unwrap();
    assert!(matches!(end, RunEnd::Finished { step: 2, .. }), "{end:?}");

    let wide = tempfile::tempdir().unwrap();
    let mut req = tiny(wide.path(), 2);
    req.definition.window = Some(Some(5));
    match train(&req, &mut Silent, &stop) {
        Err(e @ Error::Architecture(_)) => {
            assert!(e.to_string().contains("window must be"), "{e}")
        }
        r => panic!("{r:?}"),
    }
    assert!(!wide.path().join("checkpoint.safetensors").exists());

    // A model of other heads is refused, naming them; one of other depth, its tensors.
    let small = tempfile::tempdir().unwrap();
    let mut req = tiny(small.path(), 1);
    req.definition.preset = Some(Preset::Small);
    req.definition.init_from = Some(coarse_ck);
    match train(&req, &mut Silent, &stop) {
        Err(e @ Error::Checkpoint { .. }) => {
            assert!(
                e.to_string().contains("heads, κ or patch (2, 0.95, 4)"),
                "{e}"
            )
        }
        r => panic!("{r:?}"),
    }
    assert!(!small.path().join("checkpoint.safetensors").exists());
    req.definition.init_from = None;
    train(&req, &mut Silent, &stop).unwrap();
    let paper = tempfile::tempdir().unwrap();
    let mut req = tiny(paper.path(), 1);
    req.definition.preset = Some(Preset::Paper);
    req.definition.init_from = Some(small.path().join("checkpoint.safetensors"));
    match train(&req, &mut Silent, &stop) {
        Err(e @ Error::Checkpoint { .. }) => {
            assert!(
                e.to_string().contains("tensors, this run's architecture"),
                "{e}"
            )
        }
        r => panic!("{r:?}"),
    }
}

/// A run whose encoder reads the 56 view: the view is the run's (its loss renders at
/// 112), a resume on the 28 view is refused by name, and another encoder side is an error
/// naming the field.
#[test]
fn the_encoder_view_is_part_of_the_run() {
    let stop = AtomicBool::new(false);
    let dir = tempfile::tempdir().unwrap();
    let mut req = tiny(dir.path(), 2);
    req.definition.view = Some(56);
    req.length.stop_after = Some(1);
    train(&req, &mut Silent, &stop).unwrap();
    let ck = meshformer::checkpoint::load(&dir.path().join("checkpoint.safetensors")).unwrap();
    assert_eq!(ck.model.config.image, 56);
    assert_eq!(ck.meta.train.unwrap()["config"]["loss"]["render"], 112);
    let mut other = tiny(dir.path(), 2).with_mode(StartMode::Resume);
    other.definition.view = Some(28);
    match train(&other, &mut Silent, &stop) {
        Err(e @ Error::ResumeRefused { .. }) => assert!(e.to_string().contains("--view 28"), "{e}"),
        r => panic!("{r:?}"),
    }
    let mut same = tiny(dir.path(), 2).with_mode(StartMode::Resume);
    same.definition.view = Some(56);
    let end = train(&same, &mut Silent, &stop).unwrap();
    assert!(matches!(end, RunEnd::Finished { step: 2, .. }), "{end:?}");

    // A 28-view model warm-starts a 56-view run: every tensor but the positional embedding
    // is taken as it is, and the embedding keeps each channel's mean on its finer grid.
    let coarse = tempfile::tempdir().unwrap();
    train(&tiny(coarse.path(), 2), &mut Silent, &stop).unwrap();
    let coarse_ck = coarse.path().join("checkpoint.safetensors");
    let warm = tempfile::tempdir().unwrap();
    let mut req = tiny(warm.path(), 2);
    req.definition.view = Some(56);
    req.definition.init_from = Some(coarse_ck.clone());
    req.definition.lr = Some(1e-9);
    req.length.stop_after = Some(1);
    train(&req, &mut Silent, &stop).unwrap();
    let (from, to) = (
        meshformer::checkpoint::load(&coarse_ck).unwrap(),
        meshformer::checkpoint::load(&warm.path().join("checkpoint.safetensors")).unwrap(),
    );
    let (a, b) = (from.model.layout().specs(), to.model.layout().specs());
    for (sa, sb) in a.iter().zip(b) {
        let (x, y) = (
            &from.params[sa.offset..sa.offset + sa.len()],
            &to.params[sb.offset..sb.offset + sb.len()],
        );
        if sa.name != "encoder.pos" {
            assert_eq!(sa.shape, sb.shape, "{}", sa.name);
            let off = x
                .iter()
                .zip(y)
                .map(|(p, q)| (p - q).abs())
                .fold(0f32, f32::max);
            assert!(off < 1e-4, "{} moved {off}", sa.name);
            continue;
        }
        assert_eq!((sb.shape[0], sb.shape[1]), (4 * sa.shape[0], sa.shape[1]));
        let d = sa.shape[1];
        for c in 0..d {
            let mean = |v: &[f32]| v.iter().skip(c).step_by(d).sum::<f32>() / (v.len() / d) as f32;
            let (mx, my) = (mean(x), mean(y));
            assert!((mx - my).abs() < 2e-3, "channel {c}: {mx} vs {my}");
        }
    }

    let odd = tempfile::tempdir().unwrap();
    let mut req = tiny(odd.path(), 2);
    req.definition.view = Some(42);
    match train(&req, &mut Silent, &stop) {
        Err(e @ Error::Architecture(_)) => assert!(e.to_string().contains("image must be"), "{e}"),
        r => panic!("{r:?}"),
    }
}

/// The loss target is part of the run: it changes what is learnt, a resume that names
/// another is refused by name, and one that names none keeps the run's.
#[test]
fn the_loss_target_is_part_of_the_run() {
    let stop = AtomicBool::new(false);
    let load = |d: &Path| meshformer::checkpoint::load(&d.join("checkpoint.safetensors")).unwrap();
    let grey = tempfile::tempdir().unwrap();
    train(&tiny(grey.path(), 2), &mut Silent, &stop).unwrap();
    let binary = tempfile::tempdir().unwrap();
    let mut req = tiny(binary.path(), 4);
    req.definition.target = Some(LossTarget::Binary);
    req.length.stop_after = Some(2);
    train(&req, &mut Silent, &stop).unwrap();
    // MNIST's strokes have grey edges, so the two targets give other gradients.
    assert_ne!(load(grey.path()).params, load(binary.path()).params);
    let mut other = tiny(binary.path(), 4).with_mode(StartMode::Resume);
    other.definition.target = Some(LossTarget::Grey);
    match train(&other, &mut Silent, &stop) {
        Err(e @ Error::ResumeRefused { .. }) => {
            assert!(
                e.to_string().contains("--target grey (the run has binary"),
                "{e}"
            )
        }
        r => panic!("{r:?}"),
    }
    let resumed = tiny(binary.path(), 4).with_mode(StartMode::Resume);
    let end = train(&resumed, &mut Silent, &stop).unwrap();
    assert!(matches!(end, RunEnd::Finished { step: 4, .. }), "{end:?}");
    // In pieces, the binary run is the one done in one go.
    let whole = tempfile::tempdir().unwrap();
    let mut req = tiny(whole.path(), 4);
    req.definition.target = Some(LossTarget::Binary);
    train(&req, &mut Silent, &stop).unwrap();
    assert_eq!(load(binary.path()).params, load(whole.path()).params);
}

/// The render size is part of the run: the checkpoint records it, a resume that names
/// another is refused by name, and a size the rasterizer cannot take is an error naming it.
#[test]
fn the_render_size_is_part_of_the_run() {
    let stop = AtomicBool::new(false);
    let dir = tempfile::tempdir().unwrap();
    let mut req = tiny(dir.path(), 2);
    req.definition.target = Some(LossTarget::Centred);
    req.definition.render = Some(112);
    train(&req, &mut Silent, &stop).unwrap();
    let ck = meshformer::checkpoint::load(&dir.path().join("checkpoint.safetensors")).unwrap();
    let loss = &ck
        .meta
        .train
        .expect("a run's checkpoint records its definition")["config"]["loss"];
    assert_eq!(
        (&loss["render"], &loss["target"]),
        (&112.into(), &"centred".into())
    );
    let mut other = tiny(dir.path(), 4).with_mode(StartMode::Resume);
    other.definition.render = Some(56);
    match train(&other, &mut Silent, &stop) {
        Err(e @ Error::ResumeRefused { .. }) => {
            assert!(
                e.to_string().contains("--render 56 (the run has 112)"),
                "{e}"
            )
        }
        r => panic!("{r:?}"),
    }
    let zero = tempfile::tempdir().unwrap();
    let mut req = tiny(zero.path(), 2);
    req.definition.render = Some(0);
    let e = train(&req, &mut Silent, &stop).unwrap_err();
    assert!(matches!(e, Error::Raster(_)), "{e:?}");
}
