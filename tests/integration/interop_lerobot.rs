//! LeRobot datasets v3.0 with real outside code on the other side
//! (`tests/interop/lerobot_dataset.py`: Hugging Face `datasets`, pandas and
//! pyarrow, what LeRobot itself reads and writes with):
//! - a dataset written the way LeRobot writes one is imported by `kata
//!   import lerobot`, and every value arrives in kata's episodes;
//! - episodes recorded by `kata record` from the simulated arm, with a
//!   checkpoint trained on them, are exported by `kata export lerobot` and
//!   read back by LeRobot's loading path with the values, tasks, ids,
//!   labels and `p_k` kata holds;
//! - PR2 episodes with the camera exported with `--video` decode with PyAV
//!   the way LeRobot's `decode_video_frames_pyav` reads them, frame by
//!   frame at each episode's timestamps, to the frames kata recorded.

use crate::common::pr2_demos;
use crate::common::python;
use crate::common::sim_node;

use std::path::Path;
use std::process::Command;

use kata::episode::align::load_training_set;
use kata::model::checkpoint::Checkpoint;
use serde_json::Value;

const KATA: &str = env!("CARGO_BIN_EXE_kata");

fn kata(args: &[&str], logs: &Path) -> String {
    let out = Command::new(KATA)
        .args(args)
        .env("KATA_LOG_DIR", logs)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "kata {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Run the dataset script (`read`, `write` or `video`) on `dir` with `more`
/// arguments after it; its JSON.
fn dataset_script(py: &Path, mode: &str, dir: &Path, more: &[&str], cache: &Path) -> Value {
    let out = Command::new(py)
        .arg(python::script("lerobot_dataset.py"))
        .args([mode, dir.to_str().unwrap()])
        .args(more)
        .env("HF_DATASETS_CACHE", cache)
        .env("HF_HUB_OFFLINE", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "lerobot_dataset.py {mode} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn tendon() -> kata::profile::RobotProfile {
    kata::robots::profile("tendon-1dof").unwrap()
}

#[test]
fn a_dataset_written_as_lerobot_writes_it_imports_with_every_value() {
    let Some(py) = python::interpreter("interop_lerobot") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("hf-dataset");
    let written = dataset_script(&py, "write", &src, &[], &tmp.path().join("cache"));
    let episodes = tmp.path().join("episodes");
    let logs = tmp.path().join("logs");
    let said = kata(
        &[
            "import",
            "lerobot",
            src.to_str().unwrap(),
            "--profile",
            "tendon-1dof",
        ]
        .into_iter()
        .chain(["--out", episodes.to_str().unwrap()])
        .collect::<Vec<_>>(),
        &logs,
    );
    assert!(
        said.starts_with("imported 3 episodes (19 frames)"),
        "{said}"
    );
    let loaded = load_training_set(&episodes, &tendon()).unwrap();
    let lengths: Vec<usize> = loaded.iter().map(|l| l.episode.len()).collect();
    let want: Vec<usize> = written["lengths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(lengths, want);
    let (state, action) = (rows(&written["state"]), rows(&written["action"]));
    let mut at = 0;
    for (e, l) in loaded.iter().enumerate() {
        assert_eq!(
            l.episode.state,
            state[at..at + l.episode.len()],
            "episode {e}"
        );
        assert_eq!(
            l.episode.command,
            action[at..at + l.episode.len()],
            "episode {e}"
        );
        assert_eq!(
            l.episode.labels.get("task").map(String::as_str),
            written["tasks"][e].as_str()
        );
        at += l.episode.len();
    }
}

#[test]
fn recorded_episodes_export_for_lerobots_readers_with_their_p_k() {
    let Some(py) = python::interpreter("interop_lerobot") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let episodes = tmp.path().join("episodes");
    let node = sim_node::SimNode::start("arm-lerobot", 20.0, &[]);
    for (id, style) in [("slow", "f_style=100"), ("strong", "f_style=200")] {
        kata(
            &[
                "record",
                "--robot",
                "arm-lerobot",
                "--connect",
                &node.endpoint,
                "--ticks",
                "12",
                "--id",
                id,
                "--label",
                style,
                "--label",
                "task=reach",
                "--out",
                episodes.to_str().unwrap(),
            ],
            &logs,
        );
    }
    drop(node);
    let ckpt = tmp.path().join("model.safetensors");
    kata(
        &[
            "train",
            "--episodes",
            episodes.to_str().unwrap(),
            "--profile",
            "tendon-1dof",
            "--epochs",
            "5",
            "--out",
            ckpt.to_str().unwrap(),
        ],
        &logs,
    );
    let dataset = tmp.path().join("dataset");
    let said = kata(
        &[
            "export",
            "lerobot",
            "--episodes",
            episodes.to_str().unwrap(),
            "--profile",
            "tendon-1dof",
            "--robot",
            "arm-lerobot",
            "--checkpoint",
            ckpt.to_str().unwrap(),
            "--out",
            dataset.to_str().unwrap(),
        ],
        &logs,
    );
    assert!(said.contains("exported 2 episodes"), "{said}");
    assert!(said.contains("2 with p_k"), "{said}");

    let read = dataset_script(&py, "read", &dataset, &[], &tmp.path().join("cache"));
    assert_eq!(read["fps"], 5);
    assert_eq!(read["robot_type"], "arm-lerobot");
    assert_eq!(
        read["state_names"],
        serde_json::json!(["theta", "f0", "f1", "f2"])
    );
    assert_eq!(read["tasks"], serde_json::json!(["reach"]));
    assert_eq!(read["row_groups"], 2, "one row group per episode");
    let pbs = Checkpoint::load(&ckpt).unwrap().meta.pb;
    let ours = load_training_set(&episodes, &tendon()).unwrap();
    let theirs = read["episodes"].as_array().unwrap();
    assert_eq!(theirs.len(), ours.len());
    for (t, o) in theirs.iter().zip(&ours) {
        assert_eq!(t["id"], o.info.id.as_str());
        assert_eq!(t["labels"]["f_style"], o.episode.labels["f_style"].as_str());
        let f32s = |v: &[Vec<f64>]| -> Vec<Vec<f64>> {
            v.iter()
                .map(|r| r.iter().map(|x| *x as f32 as f64).collect())
                .collect()
        };
        assert_eq!(rows(&t["state"]), f32s(&o.episode.state), "{}", o.info.id);
        assert_eq!(
            rows(&t["action"]),
            f32s(&o.episode.command),
            "{}",
            o.info.id
        );
        let p = pbs.iter().find(|e| e.episode_id == o.info.id).unwrap();
        let got: Vec<f64> = t["p"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(
            got,
            p.p.iter().map(|v| *v as f32 as f64).collect::<Vec<_>>()
        );
    }
}

#[test]
fn camera_episodes_export_as_mp4_video_that_pyav_decodes_to_the_recorded_frames() {
    let Some(py) = python::interpreter("interop_lerobot") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let episodes = tmp.path().join("episodes");
    let profile = kata::robots::profile("pr2").unwrap();
    pr2_demos::record(&episodes, &profile, 3, 12);
    let dataset = tmp.path().join("dataset");
    let said = kata(
        &[
            "export",
            "lerobot",
            "--episodes",
            episodes.to_str().unwrap(),
            "--profile",
            "pr2",
            "--video",
            "--out",
            dataset.to_str().unwrap(),
        ],
        &logs,
    );
    assert!(said.contains("1 video file(s)"), "{said}");
    let raw = tmp.path().join("decoded.rgb");
    let said = dataset_script(
        &py,
        "video",
        &dataset,
        &[raw.to_str().unwrap()],
        &tmp.path().join("cache"),
    );
    // What the stream says of itself is what info.json says of it.
    let info = &said["info"];
    for stream in said["streams"].as_array().unwrap() {
        for key in [
            "video.height",
            "video.width",
            "video.codec",
            "video.pix_fmt",
            "video.fps",
        ] {
            assert_eq!(stream[key], info[key], "{key}");
        }
    }
    let ours = load_training_set(&episodes, &profile).unwrap();
    let lengths: Vec<u64> = ours.iter().map(|l| l.frames.len() as u64).collect();
    assert_eq!(said["lengths"], serde_json::json!(lengths));
    let decoded = std::fs::read(&raw).unwrap();
    let recorded: Vec<u8> = ours
        .iter()
        .flat_map(|l| l.frames.iter().flat_map(|f| f.rgb.iter().copied()))
        .collect();
    assert_eq!(decoded.len(), recorded.len());
    // Luma is lossless: the luma of the decoded pixels is the recorded
    // one but for rounding in the two colour conversions.
    let luma = |p: &[u8]| 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
    let luma_error = decoded
        .chunks(3)
        .zip(recorded.chunks(3))
        .map(|(a, b)| (luma(a) - luma(b)).abs())
        .sum::<f64>()
        / (decoded.len() / 3) as f64;
    // Colour loses what 4:2:0 loses: the simulator's per-pixel image noise
    // in red and blue, averaged over 2x2 blocks.
    let diffs: Vec<u32> = decoded
        .iter()
        .zip(&recorded)
        .map(|(a, b)| a.abs_diff(*b) as u32)
        .collect();
    let mean = diffs.iter().sum::<u32>() as f64 / diffs.len() as f64;
    eprintln!("decoded video: mean absolute difference {mean:.3} levels, luma {luma_error:.3}");
    assert!(luma_error < 1.2, "luma differs by {luma_error:.2} levels");
    assert!(mean < 2.5, "mean absolute difference {mean:.2} levels");
    // Frame by frame too, so that no frame comes from another time.
    let frame_bytes = recorded.len() / lengths.iter().sum::<u64>() as usize;
    for (k, d) in diffs.chunks(frame_bytes).enumerate() {
        let m = d.iter().sum::<u32>() as f64 / d.len() as f64;
        assert!(m < 3.5, "frame {k}: mean absolute difference {m:.2} levels");
    }
}
