//! The command line never loses work silently and every flag means what it says: one test
//! per row of the README's "Nothing is lost" table, on the real binary in temporary
//! directories.

mod common;
use common::{bin, fails_with, meshformer};

use meshformer::checkpoint;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn tiny_run(out: &str, steps: &str) -> Vec<String> {
    [
        "train",
        "--preset",
        "tiny",
        "--steps",
        steps,
        "--eval-every",
        "0",
        "--batch",
        "2",
        "--out",
        out,
    ]
    .map(String::from)
    .to_vec()
}

fn run(args: &[String]) -> Output {
    bin().args(args).output().unwrap()
}

#[test]
fn a_second_train_into_a_run_is_refused_and_resume_applies_or_refuses_each_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run").to_string_lossy().into_owned();
    let o = run(&tiny_run(&out, "6"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("checkpoint written to"));
    let ck = format!("{out}/checkpoint.safetensors");
    let before = std::fs::read(&ck).unwrap();

    // The same command again: refused, nothing touched.
    fails_with(&run(&tiny_run(&out, "6")), "holds a run");
    assert_eq!(std::fs::read(&ck).unwrap(), before);

    // --resume with a flag that defines the run, at another value: refused by name.
    let mut a = tiny_run(&out, "6");
    a.extend(["--resume", "--lr", "0.01"].map(String::from));
    fails_with(&run(&a), "--lr 0.01 (the run has 0.001)");
    let a = ["train", "--resume", "--preset", "small", "--out", &out].map(String::from);
    fails_with(&run(&a), "--preset small (the run has tiny)");
    assert_eq!(std::fs::read(&ck).unwrap(), before);

    // --resume with a larger --steps extends the run (same flags otherwise are accepted).
    let mut a = tiny_run(&out, "9");
    a.push("--resume".into());
    let o = run(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("at step 6 of 9"));
    assert_eq!(checkpoint_step(&ck), 9);

    // --steps below the completed step is refused; a finished run says so.
    let mut a = tiny_run(&out, "3");
    a.push("--resume".into());
    fails_with(&run(&a), "below the run's completed step 9");
    let o = run(&["train", "--resume", "--out", &out].map(String::from));
    assert!(String::from_utf8_lossy(&o.stdout).contains("complete at step 9"));

    // --force starts over.
    let mut a = tiny_run(&out, "4");
    a.push("--force".into());
    assert!(run(&a).status.success());
    assert_eq!(checkpoint_step(&ck), 4);
}

fn checkpoint_step(path: &str) -> u64 {
    let ck = checkpoint::load(Path::new(path)).unwrap();
    ck.meta.train.unwrap()["step"].as_u64().unwrap()
}

#[test]
fn sigint_writes_a_checkpoint_at_the_next_step_and_exits_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run").to_string_lossy().into_owned();
    let child = bin()
        .args(tiny_run(&out, "1000000"))
        .args(["--checkpoint-every", "100000"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run is well under way (its log has lines), then interrupt it.
    let log = Path::new(&out).join("metrics.jsonl");
    let t0 = Instant::now();
    while std::fs::read_to_string(&log).map_or(0, |s| s.lines().count()) < 20 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "training never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("interrupted at step"), "{err}");
    assert!(err.contains("checkpoint written to"), "{err}");
    // The checkpoint holds the last logged step (none lost), far below the target.
    let ck = format!("{out}/checkpoint.safetensors");
    let step = checkpoint_step(&ck);
    let logged = std::fs::read_to_string(&log).unwrap().lines().count() as u64;
    assert!((20..1_000_000).contains(&step));
    assert_eq!(step, logged);
    // And it continues.
    let o = run(&[
        "train",
        "--resume",
        "--out",
        &out,
        "--stop-after",
        &(step + 2).to_string(),
    ]
    .map(String::from));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(checkpoint_step(&ck), step + 2);
}

#[test]
fn short_runs_scale_their_warm_up() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run").to_string_lossy().into_owned();
    let o = run(&tiny_run(&out, "50"));
    assert!(String::from_utf8_lossy(&o.stderr).contains("warm-up shortened from 500 to 10"));
    let ck = checkpoint::load(Path::new(&format!("{out}/checkpoint.safetensors"))).unwrap();
    assert_eq!(ck.meta.train.unwrap()["config"]["warmup"], 10);
    // Given explicitly, it is kept, with a warning when the run can never reach its peak.
    let mut a = tiny_run(&format!("{out}2"), "5");
    a.extend(["--warmup", "8"].map(String::from));
    assert!(String::from_utf8_lossy(&run(&a).stderr).contains("never reaches its peak"));
}

#[test]
fn numeric_flags_out_of_range_name_the_flag_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out").to_string_lossy().into_owned();
    let cases: &[(&[&str], &str)] = &[
        (&["train", "--steps", "0"], "'--steps <STEPS>'"),
        (&["train", "--lr", "-1"], "'--lr <LR>': -1 must be > 0"),
        (&["train", "--beta1", "1"], "'--beta1 <BETA1>'"),
        (&["train", "--beta2", "1.5"], "'--beta2 <BETA2>'"),
        (&["train", "--epochs", "0"], "'--epochs <EPOCHS>'"),
        (&["train", "--minutes", "-1"], "'--minutes <MINUTES>'"),
        (&["train", "--batch", "0"], "'--batch <BATCH>'"),
        (&["train", "--threads", "0"], "'--threads <THREADS>'"),
        (&["train", "--sigma", "0"], "'--sigma <SIGMA>'"),
        (&["train", "--preset", "huge"], "'--preset <PRESET>'"),
        (&["train", "--view", "42"], "'--view <VIEW>'"),
        (
            &["eval", "--min-feature", "0.5"],
            "'--min-feature <MIN_FEATURE>'",
        ),
        (
            &["mesh", "x.png", "--smooth-boundary", "1.5"],
            "'--smooth-boundary <SMOOTH_BOUNDARY>'",
        ),
        (&["eval", "--limit", "0"], "'--limit <LIMIT>'"),
        (
            &["mesh", "docs/drawing.png", "--scale", "0"],
            "'--scale <SCALE>'",
        ),
        (
            &["mesh", "docs/drawing.png", "--max-vertices", "2"],
            "'--max-vertices <MAX_VERTICES>'",
        ),
        (
            &["mesh", "docs/drawing.png", "--format", "bmp"],
            "'--format <FORMAT>'",
        ),
        (
            &["mesh", "docs/drawing.png", "--method", "magic"],
            "'--method <METHOD>'",
        ),
    ];
    for (args, needle) in cases {
        let mut a = args.to_vec();
        a.extend(["--out", &out]);
        if a[0] == "eval" {
            a.truncate(a.len() - 2);
        }
        fails_with(&meshformer(&a), needle);
        assert!(!Path::new(&out).exists(), "{args:?} wrote {out}");
    }
    // Enumerated values are case-insensitive.
    let o = meshformer(&[
        "mesh",
        "docs/drawing.png",
        "--method",
        "CLASSICAL",
        "--format",
        "PNG,Json",
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        Path::new(&out).join("drawing.png").exists()
            && Path::new(&out).join("drawing.json").exists()
    );
}

#[test]
fn export_names_its_sidecar_after_the_whole_file_name_and_never_overwrites() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run").to_string_lossy().into_owned();
    assert!(run(&tiny_run(&out, "2")).status.success());
    let ck = format!("{out}/checkpoint.safetensors");
    let target = dir.path().join("x.safetensors.bak");
    let unrelated = dir.path().join("x.safetensors.json");
    std::fs::write(&unrelated, b"keep me").unwrap();
    let t = target.to_string_lossy().into_owned();
    assert!(meshformer(&["export", &ck, &t]).status.success());
    assert!(dir.path().join("x.safetensors.bak.json").exists());
    assert_eq!(std::fs::read(&unrelated).unwrap(), b"keep me");
    fails_with(&meshformer(&["export", &ck, &t]), "exists; pass --force");
    assert!(meshformer(&["export", &ck, &t, "--force"]).status.success());
    // --min-feature is written into the model file and its description.
    let json = |p: &Path| std::fs::read_to_string(p).unwrap();
    let sidecar = dir.path().join("x.safetensors.bak.json");
    assert!(
        !json(&sidecar).contains("min_feature"),
        "{}",
        json(&sidecar)
    );
    let args = ["export", &ck, &t, "--force", "--min-feature", "2"];
    assert!(meshformer(&args).status.success());
    assert!(
        json(&sidecar).contains("\"min_feature\": 2"),
        "{}",
        json(&sidecar)
    );
    let m = checkpoint::load(&target).unwrap();
    assert_eq!(m.model.config.min_feature, 2);
    // So is --smooth-boundary, beside it.
    let args = [
        "export",
        &ck,
        &t,
        "--force",
        "--min-feature",
        "2",
        "--smooth-boundary",
        "1",
    ];
    assert!(meshformer(&args).status.success());
    assert!(
        json(&sidecar).contains("\"smooth_boundary\": 1"),
        "{}",
        json(&sidecar)
    );
    let m = checkpoint::load(&target).unwrap();
    assert_eq!(
        (m.model.config.min_feature, m.model.config.smooth_boundary),
        (2, 1)
    );
    // An output directory that cannot be created says why in words.
    let blocked = format!(
        "{}/x.safetensors.bak/sub/m.safetensors",
        dir.path().display()
    );
    fails_with(
        &meshformer(&["export", &ck, &blocked]),
        "cannot create the directory",
    );
}

#[test]
fn an_idx_file_with_a_bad_magic_is_reported_as_such_by_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.idx");
    std::fs::write(&f, [0u8, 0, 9, 3, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0]).unwrap();
    let out = dir.path().join("out").to_string_lossy().into_owned();
    fails_with(
        &meshformer(&[
            "mesh",
            &f.to_string_lossy(),
            "--method",
            "classical",
            "--out",
            &out,
        ]),
        "bad IDX magic",
    );
}

#[test]
fn pictures_are_never_overwritten_without_force() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("g.png");
    std::fs::write(&out, b"mine").unwrap();
    let o = out.to_string_lossy().into_owned();
    for args in [
        vec!["gallery", "--count", "1", "--out", &o],
        vec!["attention", "--out", &o],
        vec!["eval", "--limit", "1", "--histogram", &o],
    ] {
        fails_with(&meshformer(&args), "exists; pass --force");
        assert_eq!(std::fs::read(&out).unwrap(), b"mine");
    }
    assert!(
        meshformer(&["gallery", "--count", "1", "--out", &o, "--force"])
            .status
            .success()
    );
    assert_ne!(std::fs::read(&out).unwrap(), b"mine");
}
