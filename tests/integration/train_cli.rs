//! `kata train` end to end: episodes written by `kata sim tendon demo`,
//! checkpoints, resume after an interrupted and after a killed run, warm
//! retraining when episodes come and go.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use kata::model::checkpoint::{sidecar_path, Checkpoint};

const KATA: &str = env!("CARGO_BIN_EXE_kata");

/// Run kata; returns what it printed on stderr.
fn kata(args: &[&str]) -> String {
    let out = Command::new(KATA).args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "kata {args:?} failed: {err}");
    err
}

fn demos(dir: &Path) {
    for (i, f) in ["20", "100", "180"].iter().enumerate() {
        demo(dir, i, f);
    }
}

/// `demo{i}.csv` at force style `f_style`.
fn demo(dir: &Path, i: usize, f_style: &str) {
    let csv = dir.join(format!("demo{i}.csv"));
    kata(&[
        "sim",
        "tendon",
        "demo",
        "--f-style",
        f_style,
        "--steps",
        "20",
        "--seed",
        &i.to_string(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
}

#[test]
fn train_writes_a_checkpoint_and_resumes_where_it_stopped() {
    let dir = tempfile::tempdir().unwrap();
    demos(dir.path());
    let ckpt = dir.path().join("model.safetensors");
    let eps = dir.path().to_str().unwrap();
    let out = ckpt.to_str().unwrap();
    kata(&[
        "train",
        "--episodes",
        eps,
        "--epochs",
        "12",
        "--checkpoint-every",
        "5",
        "--out",
        out,
    ]);
    let first = Checkpoint::load(&ckpt).unwrap();
    assert_eq!(first.meta.epochs_done, 12);
    assert_eq!(first.meta.pb.len(), 3);
    assert!(first.meta.loss_history[11] < first.meta.loss_history[0]);
    kata(&[
        "train",
        "--episodes",
        eps,
        "--epochs",
        "20",
        "--resume",
        "--out",
        out,
    ]);
    let second = Checkpoint::load(&ckpt).unwrap();
    assert_eq!(second.meta.epochs_done, 20);
    // The first 12 epochs are kept as they were; training went on from there.
    assert_eq!(
        &second.meta.loss_history[..12],
        &first.meta.loss_history[..]
    );
    assert_eq!(second.adam.as_ref().unwrap().step, 20);
    // Bad episode directory: a clear error naming it.
    let missing = dir.path().join("nope");
    let out2 = Command::new(KATA)
        .args([
            "train",
            "--episodes",
            missing.to_str().unwrap(),
            "--out",
            out,
        ])
        .output()
        .unwrap();
    assert!(!out2.status.success());
    assert!(String::from_utf8_lossy(&out2.stderr).contains("nope"));
}

#[test]
fn a_killed_training_run_resumes_from_its_last_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    demos(dir.path());
    let ckpt = dir.path().join("model.safetensors");
    let eps = dir.path().to_str().unwrap();
    let out = ckpt.to_str().unwrap();
    // Kill it at several moments while it writes a checkpoint every epoch:
    // whatever moment, what is on disk loads.
    let mut saved = None;
    for delay_ms in [0u64, 23, 71, 130, 257, 409] {
        let mut child = Command::new(KATA)
            .args([
                "train",
                "--episodes",
                eps,
                "--epochs",
                "100000",
                "--checkpoint-every",
                "1",
                "--resume",
                "--out",
                out,
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(120);
        while !sidecar_path(&ckpt).exists() {
            assert!(Instant::now() < deadline, "no checkpoint written");
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(delay_ms));
        child.kill().unwrap();
        child.wait().unwrap();
        let c =
            Checkpoint::load(&ckpt).unwrap_or_else(|e| panic!("killed after {delay_ms} ms: {e}"));
        saved = Some(c);
    }
    let saved = saved.unwrap();
    let done = saved.meta.epochs_done;
    assert!(done >= 1, "saved at epoch {done}");
    let target = (done + 4).to_string();
    kata(&[
        "train",
        "--episodes",
        eps,
        "--epochs",
        &target,
        "--resume",
        "--out",
        out,
    ]);
    let resumed = Checkpoint::load(&ckpt).unwrap();
    assert_eq!(resumed.meta.epochs_done, done + 4);
    assert_eq!(
        &resumed.meta.loss_history[..done],
        &saved.meta.loss_history[..]
    );
}

#[test]
fn training_again_continues_the_checkpoint_as_episodes_come_and_go() {
    let dir = tempfile::tempdir().unwrap();
    demos(dir.path());
    let ckpt = dir.path().join("model.safetensors");
    let eps = dir.path().to_str().unwrap();
    let out = ckpt.to_str().unwrap();
    let train = |extra: &[&str]| {
        let mut args = vec!["train", "--episodes", eps, "--epochs", "40", "--out", out];
        args.extend(extra);
        kata(&args)
    };
    let first_err = train(&[]);
    assert!(!first_err.contains("warm"), "{first_err}");
    let first = Checkpoint::load(&ckpt).unwrap();
    let p_of = |c: &Checkpoint, id: &str| {
        c.meta
            .pb
            .iter()
            .find(|e| e.episode_id == id)
            .map(|e| e.p.clone())
    };

    demo(dir.path(), 3, "140");
    let err = train(&[]);
    assert!(err.contains("warm: 3 p_k kept, 1 new, 0 dropped"), "{err}");
    let second = Checkpoint::load(&ckpt).unwrap();
    assert_eq!(second.meta.pb.len(), 4);
    assert!(p_of(&second, "demo3").is_some());
    // The weights went on from the first run's, not from a fresh seed.
    assert_eq!(second.meta.normalizer, first.meta.normalizer);

    std::fs::remove_file(dir.path().join("demo0.csv")).unwrap();
    let err = train(&[]);
    assert!(err.contains("warm: 3 p_k kept, 0 new, 1 dropped"), "{err}");
    let third = Checkpoint::load(&ckpt).unwrap();
    assert_eq!(p_of(&third, "demo0"), None);
    assert_eq!(third.meta.pb.len(), 3);

    let err = train(&["--scratch"]);
    assert!(!err.contains("warm"), "{err}");
    let scratch = Checkpoint::load(&ckpt).unwrap();
    assert_eq!(scratch.meta.epochs_done, 40);
}

#[test]
fn the_input_noise_is_a_setting_recorded_in_the_checkpoint_and_kept_on_resume() {
    let dir = tempfile::tempdir().unwrap();
    demos(dir.path());
    let eps = dir.path().to_str().unwrap();
    let train = |name: &str, epochs: &str, extra: &[&str]| {
        let ckpt = dir.path().join(name);
        let out = ckpt.to_str().unwrap().to_string();
        let mut args = vec![
            "train",
            "--episodes",
            eps,
            "--epochs",
            epochs,
            "--out",
            &out,
        ];
        args.extend_from_slice(extra);
        kata(&args);
        Checkpoint::load(&ckpt).unwrap()
    };
    let noisy = train("noisy.safetensors", "6", &[]);
    assert_eq!(
        noisy.meta.input_noise_z,
        kata::model::train::DEFAULT_INPUT_NOISE_Z
    );
    let clean = train("clean.safetensors", "6", &["--input-noise", "0"]);
    assert_eq!(clean.meta.input_noise_z, 0.0);
    // The same seed and data: only the noise differs, and it shows.
    assert_eq!(noisy.meta.loss_history.len(), clean.meta.loss_history.len());
    assert_ne!(noisy.meta.loss_history, clean.meta.loss_history);
    // A resumed run trains on as it started.
    let resumed = train("clean.safetensors", "9", &["--resume"]);
    assert_eq!(resumed.meta.epochs_done, 9);
    assert_eq!(resumed.meta.input_noise_z, 0.0);

    let bad = Command::new(KATA)
        .args(["train", "--episodes", eps, "--input-noise=-1"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--input-noise -1"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
