//! The lab-wide episode store with real processes: `kata router` as its own
//! process, a store (`kata episodes serve`) and stations (`kata episodes
//! push|pull`) that meet only through it. Pushed and pulled files are byte
//! for byte the originals, labels select, an episode with other content
//! under the same id is never overwritten, and a pull resumes a partial
//! copy left by a broken connection (and throws away a corrupt one). The
//! station's Episodes tab lists the store and pulls what it lacks.

use crate::common::process;
use crate::common::sim_node;
use crate::common::station;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output, Stdio};

use kata::episode::meta::{EpisodeKind, EpisodeMeta, Outcome};
use kata::episode::recording::{RecordOptions, Recorder};
use kata::episode::store::EpisodeStore;
use process::{start, Running};

const KATA: &str = env!("CARGO_BIN_EXE_kata");

/// `kata episodes serve` of `dir` as store `lab`, through the router at `endpoint`.
fn serve_lab(dir: &Path, endpoint: &str, logs: &Path) -> Running {
    let dir = dir.to_str().unwrap();
    start(
        &[
            "episodes",
            "--dir",
            dir,
            "serve",
            "--name",
            "lab",
            "--connect",
            endpoint,
        ],
        logs,
        "as store `lab`",
    )
}

fn kata(args: &[&str], logs: &Path) -> Output {
    Command::new(KATA)
        .args(args)
        .env("KATA_LOG_DIR", logs)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// An episode `id` of `n` messages of 1 kB (its text says `tag`), labelled.
fn record(dir: &Path, id: &str, n: u64, style: &str, tag: &str) {
    let meta = EpisodeMeta {
        labels: BTreeMap::from([("f_style".into(), style.into())]),
        operator: "ada".into(),
        robot: "tendon-1dof".into(),
        robot_profile: "tendon-1dof".into(),
        robot_profile_hash: "h1".into(),
        device: "keyboard".into(),
        kind: EpisodeKind::Demonstration,
    };
    let mut rec = Recorder::create(dir, id, meta, RecordOptions::default()).unwrap();
    let ch = rec
        .add_channel("/chatter", "std_msgs/msg/String", "string data")
        .unwrap();
    for i in 0..n {
        let text = format!("{tag} {i} {}", "x".repeat(1000));
        let mut cdr = vec![0, 1, 0, 0];
        cdr.extend_from_slice(&(text.len() as u32 + 1).to_le_bytes());
        cdr.extend_from_slice(text.as_bytes());
        cdr.push(0);
        rec.write(ch, 1_000_000 * (i + 1), 0, &cdr).unwrap();
    }
    rec.finish(Outcome::Success, "").unwrap();
}

fn bytes(dir: &Path, id: &str) -> Vec<u8> {
    std::fs::read(EpisodeStore::new(dir).file_path(id)).unwrap()
}

#[test]
fn stations_push_and_pull_through_a_router_verified_and_resumable() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let endpoint = format!("tcp/127.0.0.1:{}", sim_node::free_port());
    let _router = start(&["router", "--listen", &endpoint], &logs, "listening");
    let store_dir = tmp.path().join("store");
    let d = |p: &Path| p.to_str().unwrap().to_string();
    let _store = serve_lab(&store_dir, &endpoint, &logs);

    // Station A pushes two episodes, one of them bigger than a query's chunk.
    let a = tmp.path().join("station-a");
    record(&a, "ep-gentle", 40, "100", "a");
    record(&a, "ep-strong", 2_600, "200", "a");
    let said = ok(&kata(
        &[
            "episodes",
            "--dir",
            &d(&a),
            "push",
            "--store",
            "lab",
            "--connect",
            &endpoint,
        ],
        &logs,
    ));
    assert!(said.starts_with("pushed 2 episodes"), "{said}");
    for id in ["ep-gentle", "ep-strong"] {
        assert_eq!(bytes(&store_dir, id), bytes(&a, id), "{id} in the store");
    }
    assert_eq!(
        EpisodeStore::new(&store_dir)
            .get("ep-strong")
            .unwrap()
            .meta
            .labels["f_style"],
        "200"
    );
    // Pushing again copies nothing.
    let said = ok(&kata(
        &[
            "episodes",
            "--dir",
            &d(&a),
            "push",
            "--store",
            "lab",
            "--connect",
            &endpoint,
        ],
        &logs,
    ));
    assert!(
        said.contains("pushed 0 episodes") && said.contains("2 already there"),
        "{said}"
    );

    // Station B pulls by label, then the rest.
    let b = tmp.path().join("station-b");
    let pull = |dir: &Path, extra: &[&str]| {
        let mut args = vec![
            "episodes",
            "--dir",
            dir.to_str().unwrap(),
            "pull",
            "--store",
            "lab",
        ];
        args.extend_from_slice(&["--connect", &endpoint]);
        args.extend_from_slice(extra);
        kata(&args, &logs)
    };
    let said = ok(&pull(&b, &["--label", "f_style=200"]));
    assert!(said.starts_with("pulled 1 episodes"), "{said}");
    assert_eq!(bytes(&b, "ep-strong"), bytes(&a, "ep-strong"));
    let said = ok(&pull(&b, &[]));
    assert!(
        said.starts_with("pulled 1 episodes") && said.contains("1 already there"),
        "{said}"
    );
    let listed = EpisodeStore::new(&b).list().unwrap();
    assert_eq!(listed.len(), 2);

    // Station C has other content under one of the ids: left alone.
    let c = tmp.path().join("station-c");
    record(&c, "ep-gentle", 40, "100", "c");
    let before = bytes(&c, "ep-gentle");
    let out = pull(&c, &[]);
    assert!(!out.status.success());
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains("other content under the same id, left alone: ep-gentle"),
        "{said}"
    );
    assert_eq!(bytes(&c, "ep-gentle"), before);

    // Station D's earlier pull broke off halfway: the next one resumes.
    let dd = tmp.path().join("station-d");
    std::fs::create_dir_all(&dd).unwrap();
    let full = bytes(&a, "ep-strong");
    let partial = dd.join("ep-strong.mcap.download");
    std::fs::write(&partial, &full[..full.len() / 2]).unwrap();
    let said = ok(&pull(&dd, &["ep-strong"]));
    assert!(
        said.contains(&format!("resumed after {} bytes", full.len() / 2)),
        "{said}"
    );
    assert_eq!(bytes(&dd, "ep-strong"), full);
    assert!(!partial.exists());
    // A corrupt partial copy fails the hash, is removed, and the next pull works.
    let e = tmp.path().join("station-e");
    std::fs::create_dir_all(&e).unwrap();
    let partial = e.join("ep-strong.mcap.download");
    std::fs::write(&partial, vec![7u8; full.len() / 3]).unwrap();
    let out = pull(&e, &["ep-strong"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("SHA-256"), "{err}");
    assert!(!partial.exists());
    let said = ok(&pull(&e, &["ep-strong"]));
    assert!(said.starts_with("pulled 1 episodes"), "{said}");
    assert_eq!(bytes(&e, "ep-strong"), full);
    // An id the store does not have is named.
    let out = pull(&e, &["no-such-episode"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("not in `lab`: no-such-episode"));
}

#[test]
fn the_station_lists_the_store_and_pulls_the_episodes_it_lacks() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    let endpoint = format!("tcp/127.0.0.1:{}", sim_node::free_port());
    let _router = start(&["router", "--listen", &endpoint], &logs, "listening");
    let store_dir = tmp.path().join("store");
    record(&store_dir, "arm-2-20250302-090000-001", 40, "100", "arm-2");
    record(&store_dir, "arm-2-20250302-090100-002", 60, "200", "arm-2");
    let _store = serve_lab(&store_dir, &endpoint, &logs);
    let data = tmp.path().join("station");
    record(
        &data.join("episodes"),
        "lab-pc-20250301-142233-123",
        20,
        "50",
        "here",
    );

    let mut st = station::Station::start_with(&data, &["--store", "lab", "--connect", &endpoint]);
    st.expect(20, "ready", |v| v["event"] == "ready");
    st.send("store list");
    let listed = st.expect(30, "the store's index", |v| v["event"] == "store");
    assert_eq!(
        listed["episodes"],
        serde_json::json!(["arm-2-20250302-090000-001", "arm-2-20250302-090100-002"]),
        "{listed}"
    );
    st.send("wait store");
    st.expect(30, "the listing's end", |v| v["event"] == "waited");

    st.send("store pull");
    let said = st.expect(60, "the pull's notice", |v| {
        v["event"] == "notice"
            && v["text"]
                .as_str()
                .is_some_and(|t| t.starts_with("store lab: pulled"))
    });
    assert!(
        said["text"]
            .as_str()
            .unwrap()
            .starts_with("store lab: pulled 2 episodes"),
        "{said}"
    );
    st.expect(30, "the new local index", |v| {
        v["event"] == "episodes" && v["count"] == 3
    });
    st.send("wait store");
    st.expect(30, "the pull's end", |v| v["event"] == "waited");
    for id in ["arm-2-20250302-090000-001", "arm-2-20250302-090100-002"] {
        assert_eq!(
            bytes(&data.join("episodes"), id),
            bytes(&store_dir, id),
            "{id}"
        );
    }
    let why = st.refused("store pull");
    assert!(why.contains("here already"), "{why}");
    st.send("quit");
}
