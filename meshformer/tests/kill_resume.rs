//! A real training process killed with SIGKILL at several moments: the checkpoint on disk is
//! always a complete one, `--resume` continues from it, and the finished run has exactly the
//! parameters of an uninterrupted run with the same seed and thread count.

use meshformer::checkpoint;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const STEPS: &str = "400";

fn train(out: &Path, resume: bool) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_meshformer"));
    c.current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args([
            "train",
            "--preset",
            "tiny",
            "--steps",
            STEPS,
            "--batch",
            "4",
            "--threads",
            "1",
        ])
        .args([
            "--train-n",
            "500",
            "--eval-every",
            "0",
            "--checkpoint-every",
            "1",
            "--warmup",
            "10",
        ])
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    if resume {
        c.arg("--resume");
    }
    c
}

fn step_of(path: &Path) -> Option<u64> {
    let ck = checkpoint::load(path).expect("the checkpoint on disk is always complete");
    ck.meta.train.as_ref().and_then(|t| t["step"].as_u64())
}

#[test]
fn sigkill_at_random_moments_then_resume_matches_an_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let (killed, straight) = (dir.path().join("killed"), dir.path().join("straight"));
    let ck = killed.join("checkpoint.safetensors");
    let mut last_step = 0;
    // Kill moments in ms after start: fixed pseudo-random spread (data loading takes ~1 s).
    for (round, wait_ms) in [1400u64, 1900, 1650, 2300].into_iter().enumerate() {
        let mut child = train(&killed, round > 0 && ck.exists()).spawn().unwrap();
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_millis(wait_ms) {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        child.kill().ok(); // SIGKILL
        child.wait().unwrap();
        if ck.exists() {
            let s = step_of(&ck).unwrap();
            assert!(
                s >= last_step,
                "checkpoint went backwards: {s} < {last_step}"
            );
            last_step = s;
        }
    }
    assert!(
        last_step > 0,
        "no checkpoint was ever written before the kills"
    );
    assert!(train(&killed, true).status().unwrap().success());
    assert!(train(&straight, false).status().unwrap().success());
    let a = checkpoint::load(&ck).unwrap();
    let b = checkpoint::load(&straight.join("checkpoint.safetensors")).unwrap();
    assert_eq!(step_of(&ck), Some(STEPS.parse().unwrap()));
    assert_eq!(
        a.params, b.params,
        "resumed run differs from the uninterrupted one"
    );
    assert_eq!(a.moments, b.moments);
}
