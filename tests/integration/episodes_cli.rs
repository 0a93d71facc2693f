//! `kata episodes` end to end: the built binary over episode directories
//! written by the library's recorder (and, for plots, by `kata record` from
//! the simulated arm).

use crate::common::sim_node;

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;
use std::process::{Command, Output, Stdio};

use kata::episode::meta::{EpisodeKind, EpisodeMeta, Outcome, Status};
use kata::episode::reading::EpisodeFile;
use kata::episode::recording::{RecordOptions, Recorder};
use kata::episode::store::EpisodeStore;

const KATA: &str = env!("CARGO_BIN_EXE_kata");

fn kata(args: &[&str], env: &[(&str, &Path)]) -> Output {
    let mut cmd = Command::new(KATA);
    cmd.arg("episodes").args(args).stdin(Stdio::null());
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

fn failed(out: &Output) -> String {
    assert!(!out.status.success(), "should have failed");
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn cdr_string(s: &str) -> Vec<u8> {
    let mut v = vec![0, 1, 0, 0];
    v.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
    v.extend_from_slice(s.as_bytes());
    v.push(0);
    v
}

/// Record `n` messages into `dir/id`; `finish` or leave a part behind.
fn record(dir: &Path, id: &str, n: u64, finish: bool) {
    let meta = EpisodeMeta {
        labels: BTreeMap::from([("f_style".into(), "100".into())]),
        operator: "ada".into(),
        robot: "tendon-1dof".into(),
        robot_profile: "tendon-1dof".into(),
        robot_profile_hash: "h1".into(),
        device: "keyboard".into(),
        kind: EpisodeKind::Demonstration,
    };
    let options = RecordOptions {
        chunk_size: 4_000,
        ..RecordOptions::default()
    };
    let mut rec = Recorder::create(dir, id, meta, options).unwrap();
    let ch = rec
        .add_channel("/chatter", "std_msgs/msg/String", "string data")
        .unwrap();
    let st = rec
        .add_channel("/state", "std_msgs/msg/String", "string data")
        .unwrap();
    for i in 0..n {
        let c = if i % 4 == 0 { st } else { ch };
        rec.write(c, 1_000_000_000 * (i + 1), 0, &cdr_string(&format!("m{i}")))
            .unwrap();
    }
    if finish {
        rec.finish(Outcome::Success, "good").unwrap();
    } else {
        rec.sync().unwrap();
        drop(rec);
    }
}

#[test]
fn list_show_and_label() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("eps");
    record(&dir, "a", 100, true);
    record(&dir, "b", 40, true);
    let d = dir.to_str().unwrap();

    let table = ok(&kata(&["list", "--dir", d], &[]));
    let lines: Vec<_> = table.lines().collect();
    assert_eq!(lines.len(), 3, "{table}");
    assert!(
        lines[0].starts_with("ID") && lines[0].contains("LABELS"),
        "{table}"
    );
    assert!(
        lines[1].starts_with("a ") && lines[1].contains("complete"),
        "{table}"
    );
    assert!(
        lines[1].contains("f_style=100") && lines[1].contains("1:39"),
        "{table}"
    );

    let json: serde_json::Value =
        serde_json::from_str(&ok(&kata(&["list", "--json", "--dir", d], &[]))).unwrap();
    assert_eq!(json["format_version"], 1);
    assert_eq!(json["episodes"][1]["id"], "b");
    assert_eq!(json["episodes"][1]["message_count"], 40);

    let show = ok(&kata(&["show", "b", "--dir", d], &[]));
    assert!(show.contains("operator  ada"), "{show}");
    assert!(show.contains("messages  40"), "{show}");
    assert!(
        show.contains("/chatter") && show.contains("30  std_msgs/msg/String"),
        "{show}"
    );
    assert!(
        show.contains("/state") && show.contains("10  std_msgs/msg/String"),
        "{show}"
    );
    let show: serde_json::Value =
        serde_json::from_str(&ok(&kata(&["show", "b", "--json", "--dir", d], &[]))).unwrap();
    assert_eq!(show["file"]["channels"][0]["messages"], 30);
    assert_eq!(show["file"]["profile"], "ros2");

    let out = ok(&kata(
        &[
            "label",
            "a",
            "task=reach",
            "beta=0.2",
            "--rm-label",
            "f_style",
            "--outcome",
            "failure",
            "--notes",
            "slipped",
            "--dir",
            d,
        ],
        &[],
    ));
    assert!(out.contains("beta=0.2,task=reach"), "{out}");
    let store = EpisodeStore::new(&dir);
    let info = store.get("a").unwrap();
    assert_eq!(info.outcome, Outcome::Failure);
    assert_eq!(info.notes, "slipped");
    let file = EpisodeFile::open(&store.file_path("a"))
        .unwrap()
        .info()
        .unwrap();
    assert_eq!(file.meta.labels, info.meta.labels);
    assert_eq!(file.outcome, Outcome::Failure);

    let e = failed(&kata(&["label", "a", "--dir", d], &[]));
    assert!(e.contains("nothing to change"), "{e}");
    let e = failed(&kata(&["label", "a", "bad key=1", "--dir", d], &[]));
    assert!(e.contains("bad label key"), "{e}");
    let e = failed(&kata(&["label", "a", "--outcome", "meh", "--dir", d], &[]));
    assert!(e.contains("meh"), "{e}");
    let e = failed(&kata(&["show", "zz", "--dir", d], &[]));
    assert!(e.contains("no episode `zz`"), "{e}");
}

#[test]
fn rm_asks_unless_yes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    record(dir, "a", 10, true);
    record(dir, "b", 10, true);
    let d = dir.to_str().unwrap();
    let e = failed(&kata(&["rm", "a", "--dir", d], &[]));
    assert!(e.contains("--yes") && e.contains("no terminal"), "{e}");
    assert!(dir.join("a.mcap").exists());
    let e = failed(&kata(&["rm", "a", "zz", "--yes", "--dir", d], &[]));
    assert!(e.contains("no episode `zz`"), "{e}");
    assert!(
        dir.join("a.mcap").exists(),
        "nothing removed when one id is unknown"
    );
    ok(&kata(&["rm", "a", "--yes", "--dir", d], &[]));
    assert!(!dir.join("a.mcap").exists());
    let ids: Vec<_> = EpisodeStore::new(dir)
        .list()
        .unwrap()
        .into_iter()
        .map(|e| e.id)
        .collect();
    assert_eq!(ids, ["b"]);
}

#[test]
fn verify_finds_damage() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    record(dir, "good", 200, true);
    record(dir, "bad", 200, true);
    let d = dir.to_str().unwrap();
    let out = ok(&kata(&["verify", "--dir", d], &[]));
    assert!(
        out.contains("good: ok, 200 messages (/chatter 150, /state 50)"),
        "{out}"
    );
    let path = dir.join("bad.mcap");
    let mut bytes = fs::read(&path).unwrap();
    let mid = bytes.len() / 3;
    bytes[mid] ^= 0xff;
    fs::write(&path, bytes).unwrap();
    let out = failed(&kata(&["verify", "--dir", d], &[]));
    assert!(
        out.contains("bad: FAILED") && out.contains("bad.mcap"),
        "{out}"
    );
    assert!(out.contains("good: ok"), "{out}");
    ok(&kata(&["verify", "good", "--dir", d], &[]));
}

#[test]
fn recover_salvages_parts_and_reports_empty_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    record(dir, "crashed", 120, false);
    let d = dir.to_str().unwrap();
    assert!(dir.join("crashed.mcap.part").exists());
    let out = ok(&kata(&["list", "--dir", d], &[]));
    assert!(out.contains("recording"), "{out}");
    let out = ok(&kata(&["recover", "--dir", d], &[]));
    assert!(out.contains("recovered crashed: 120 messages"), "{out}");
    assert!(!dir.join("crashed.mcap.part").exists());
    let info = EpisodeStore::new(dir).get("crashed").unwrap();
    assert_eq!((info.status, info.message_count), (Status::Recovered, 120));
    ok(&kata(&["verify", "--dir", d], &[]));
    let out = ok(&kata(&["recover", "--dir", d], &[]));
    assert!(out.contains("nothing to recover"), "{out}");

    fs::write(dir.join("junk.mcap.part"), b"\x89MCAP0\r\n").unwrap();
    let out = failed(&kata(&["recover", "--dir", d], &[]));
    assert!(out.contains("NOT recovered junk"), "{out}");
    assert!(dir.join("junk.mcap.part").exists());
}

#[test]
fn the_default_directory_is_under_the_data_dir_per_robot() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    record(
        &data.join("kata").join("arm-2").join("episodes"),
        "x",
        5,
        true,
    );
    let env = [("XDG_DATA_HOME", data), ("HOME", data)];
    let out = ok(&kata(&["list", "--robot", "arm-2"], &env));
    assert!(out.contains("\nx "), "{out}");
    let out = kata(&["list"], &env);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && err.contains("tendon-1dof/episodes"),
        "{err}"
    );
    let e = failed(&kata(&["list", "--robot", "../etc"], &env));
    assert!(e.contains("--robot"), "{e}");
}

#[test]
fn show_plots_the_signals_of_a_recorded_episode() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("eps");
    let node = sim_node::SimNode::start("arm-plot", 20.0, &[]);
    let out = Command::new(KATA)
        .args(["record", "--robot", "arm-plot", "--connect", &node.endpoint])
        .args([
            "--ticks",
            "15",
            "--id",
            "ep",
            "--out",
            dir.to_str().unwrap(),
        ])
        .env("KATA_LOG_DIR", tmp.path().join("logs"))
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    drop(node);
    let d = dir.to_str().unwrap();
    let png = tmp.path().join("ep-signals.png");
    let said = ok(&kata(
        &["--dir", d, "show", "ep", "--plot", png.to_str().unwrap()],
        &[],
    ));
    assert!(
        said.contains("ep-signals.png") && said.contains("ep-signals.svg"),
        "{said}"
    );
    let img = image::open(&png).unwrap();
    assert!(
        img.width() >= 800 && img.height() >= 400,
        "{}x{}",
        img.width(),
        img.height()
    );
    // Not one colour: the panels and lines are drawn.
    let rgb = img.to_rgb8();
    let first = *rgb.get_pixel(0, 0);
    assert!(rgb.pixels().filter(|p| **p != first).count() > 10_000);
    let svg = fs::read_to_string(tmp.path().join("ep-signals.svg")).unwrap();
    for name in ["theta [rad]", "f0 [N]", "lref2 [m]"] {
        assert!(svg.contains(name), "{name} missing from the plot");
    }
    // A profile that is not there is named, with the way out.
    let err = failed(&kata(
        &[
            "--dir",
            d,
            "show",
            "ep",
            "--plot",
            "x.png",
            "--profile",
            "no-such-robot",
        ],
        &[],
    ));
    assert!(
        err.contains("no-such-robot") && err.contains("--profile"),
        "{err}"
    );
}
