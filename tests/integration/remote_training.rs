//! Training on a training server, with real processes that meet only
//! through `kata router`: `kata trainer serve`, stations running `kata
//! train --on`, and a headless station with `--trainer`. The same episodes
//! and seed give the same model remotely as locally; a station killed
//! mid-job sees its job again when it comes back; a second station's job
//! queues behind it and can be cancelled; the station's Train tab trains
//! remotely with progress and a verified checkpoint.

use crate::common::cli;
use crate::common::process;
use crate::common::sim_node;
use crate::common::station;

use std::path::Path;
use std::process::{Command, Output, Stdio};

use kata::model::checkpoint::Checkpoint;
use process::{lines_of, start, wait_line, Running};
use serde_json::Value;
use sim_node::SimNode;

const KATA: &str = env!("CARGO_BIN_EXE_kata");

/// `kata args...` as station `station` with data under `data`.
fn kata_as(station: &str, data: &Path, args: &[&str]) -> Command {
    let mut cmd = Command::new(KATA);
    cmd.args(args)
        .env("KATA_DATA_DIR", data)
        .env("KATA_LOG_DIR", data.join("logs"))
        .env("KATA_STATION", station)
        .stdin(Stdio::null());
    cmd
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// `kata train` of robot `arm`'s episodes into `out` (`--on t1` through
/// `router` when `remote`), `epochs` epochs at `seed`.
fn train_args<'a>(
    out: &'a str,
    epochs: &'a str,
    seed: &'a str,
    remote: Option<&'a str>,
) -> Vec<&'a str> {
    let mut args = vec![
        "train", "--robot", "arm", "--epochs", epochs, "--seed", seed, "--out", out,
    ];
    if let Some(router) = remote {
        args.extend(["--on", "t1", "--connect", router]);
    }
    args
}

fn jobs(data: &Path, router: &str) -> Vec<Value> {
    let out = kata_as(
        "lab-a",
        data,
        &[
            "trainer",
            "jobs",
            "--on",
            "t1",
            "--json",
            "--connect",
            router,
        ],
    )
    .output()
    .unwrap();
    assert!(out.status.success(), "{}", text(&out));
    cli::json_lines(&out)
}

#[test]
fn stations_train_on_a_training_server_as_they_would_here() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let logs = tmp.path().join("logs");
    let router = format!("tcp/127.0.0.1:{}", sim_node::free_port());
    let _router = start(&["router", "--listen", &router], &logs, "listening");
    let server_dir = tmp.path().join("server");
    let serve = || {
        start(
            &[
                "trainer",
                "serve",
                "--name",
                "t1",
                "--dir",
                server_dir.to_str().unwrap(),
                "--connect",
                &router,
            ],
            &logs,
            "ready",
        )
    };
    let server = serve();

    // Two demonstrations, recorded from a simulated arm.
    let node = SimNode::start("arm", 20.0, &["--seed", "5"]);
    for f_style in ["20", "200"] {
        cli::kata(
            &data,
            &[
                "record",
                "--robot",
                "arm",
                "--connect",
                &node.endpoint,
                "--f-style",
                f_style,
            ],
        );
    }
    drop(node);

    // The same data, settings and seed: the same model, here and there.
    let local = tmp.path().join("local.safetensors");
    let remote = tmp.path().join("remote.safetensors");
    cli::kata(
        &data,
        &train_args(local.to_str().unwrap(), "200", "1", None),
    );
    let out = cli::kata(
        &data,
        &train_args(remote.to_str().unwrap(), "200", "1", Some(&router)),
    );
    let said = text(&out);
    assert!(said.contains("2 episodes (2 sent"), "{said}");
    assert!(said.contains("checkpoint verified"), "{said}");
    let (l, r) = (
        Checkpoint::load(&local).unwrap(),
        Checkpoint::load(&remote).unwrap(),
    );
    assert_eq!(r.meta.epochs_done, 200);
    assert_eq!(l.meta.loss_history, r.meta.loss_history);
    assert_eq!(l.params, r.params, "the weights differ");
    assert_eq!(l.meta.pb, r.meta.pb);

    // Station A's job: killed mid-job, the job trains on.
    let long = tmp.path().join("long.safetensors");
    let long_args = train_args(long.to_str().unwrap(), "1500", "2", Some(&router));
    let mut a = kata_as("lab-a", &data, &long_args)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let a_lines = lines_of(a.stderr.take().unwrap());
    let first = wait_line(&a_lines, "job ", 30, "station A");
    assert!(
        first.contains("0 sent"),
        "the server had both episodes: {first}"
    );
    wait_line(&a_lines, "epoch", 60, "station A");
    a.kill().unwrap();
    a.wait().unwrap();
    let job_a = jobs(&data, &router)
        .into_iter()
        .find(|j| j["station"] == "lab-a" && j["epochs"] == 1500)
        .expect("station A's job");
    assert_eq!(job_a["state"], "training", "{job_a}");

    // Station B's job queues behind it, and is cancelled.
    let b_out = tmp.path().join("b.safetensors");
    let mut b = kata_as(
        "lab-b",
        &data,
        &train_args(b_out.to_str().unwrap(), "300", "3", Some(&router)),
    )
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let b_lines = lines_of(b.stderr.take().unwrap());
    let queued = wait_line(&b_lines, "queued, position 1", 30, "station B");
    let b_job = queued
        .split_whitespace()
        .nth(1)
        .expect("a job id")
        .trim_end_matches(':')
        .to_string();
    let b = Running(b);
    let out = kata_as(
        "lab-b",
        &data,
        &[
            "trainer",
            "cancel",
            "--on",
            "t1",
            &b_job,
            "--connect",
            &router,
        ],
    )
    .output()
    .unwrap();
    assert!(text(&out).contains("cancelled"), "{}", text(&out));
    wait_line(&b_lines, "was cancelled", 30, "station B");
    drop(b);
    assert!(!b_out.exists());

    // Station A comes back: the same command attaches to its job.
    let out = cli::kata(&data, &long_args);
    let said = text(&out);
    assert!(said.contains("attached to job"), "{said}");
    let got = Checkpoint::load(&long).unwrap();
    assert_eq!(got.meta.seed, 2);
    assert!(got.meta.epochs_done <= 1500);
    let states: Vec<(String, String)> = jobs(&data, &router)
        .iter()
        .map(|j| {
            (
                j["id"].as_str().unwrap().to_string(),
                j["state"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    assert!(
        states.contains(&(b_job.clone(), "cancelled".into())),
        "{states:?}"
    );
    assert_eq!(
        states.iter().filter(|(_, s)| s == "finished").count(),
        2,
        "{states:?}"
    );

    // The station's Train tab, on the server.
    let station_data = data.join("arm");
    let mut st = station::Station::start_with(
        &station_data,
        &["--robot", "arm", "--trainer", "t1", "--connect", &router],
    );
    st.expect(20, "ready", |v| v["event"] == "ready");
    st.send("train start --epochs 200");
    st.expect(30, "the job's note", |v| {
        v["event"] == "trainer"
            && v["detail"]["notice"] == "note"
            && v["detail"]["text"]
                .as_str()
                .is_some_and(|t| t.contains("on `t1`"))
    });
    st.expect(60, "remote progress", |v| v["event"] == "training");
    let done = st.expect(60, "the end of training", |v| {
        v["event"] == "trainer" && v["detail"]["notice"] == "finished"
    });
    let start_text = done["detail"]["start"].as_str().unwrap();
    assert!(start_text.contains("checkpoint verified"), "{done}");
    st.expect(30, "the new policy", |v| v["event"] == "policy");
    // Cancel in the Train tab cancels the job on the server.
    st.send("train start --epochs 20000 --scratch");
    st.expect(60, "the long run's progress", |v| v["event"] == "training");
    st.send("train cancel");
    st.expect(60, "the cancelled run", |v| {
        v["event"] == "trainer" && v["detail"]["notice"] == "cancelled"
    });
    st.send("quit");
    assert!(
        jobs(&data, &router)
            .iter()
            .any(|j| j["epochs"] == 20000 && j["state"] == "cancelled"),
        "the station's cancelled job"
    );
    let current = station_data.join("checkpoints").join("current.safetensors");
    assert_eq!(Checkpoint::load(&current).unwrap().meta.pb.len(), 2);

    // The server is killed and started again: it knows every job it had,
    // and a finished job's checkpoint is still there to fetch.
    let before = jobs(&data, &router);
    drop(server);
    let _server = serve();
    let after = jobs(&data, &router);
    let states = |js: &[Value]| -> Vec<(Value, Value)> {
        js.iter()
            .map(|j| (j["id"].clone(), j["state"].clone()))
            .collect()
    };
    assert_eq!(states(&before), states(&after));
    let again = tmp.path().join("remote-again.safetensors");
    let out = cli::kata(
        &data,
        &train_args(again.to_str().unwrap(), "200", "1", Some(&router)),
    );
    assert!(text(&out).contains("attached to job 1-"), "{}", text(&out));
    assert_eq!(Checkpoint::load(&again).unwrap().params, r.params);
}

/// `kata trainer ARGS --on lab-gpu` with Zenoh config `config` (none: no
/// credentials) to `endpoint`.
fn secured(data: &Path, config: Option<&Path>, endpoint: &str, args: &[&str]) -> Output {
    let mut cmd = kata_as("lab-a", data, args);
    cmd.args(["--connect", endpoint]);
    if let Some(c) = config {
        cmd.arg("--zenoh-config").arg(c);
    }
    cmd.output().unwrap()
}

#[test]
fn the_example_secure_config_lets_operators_train_and_observers_only_watch() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let logs = tmp.path().join("logs");
    let endpoint = format!("tcp/127.0.0.1:{}", sim_node::free_port());
    let server_dir = tmp.path().join("server");
    let _server = start(
        &[
            "trainer",
            "serve",
            "--name",
            "lab-gpu",
            "--dir",
            server_dir.to_str().unwrap(),
            "--zenoh-config",
            "configs/zenoh/trainer-secure.json5",
            "--listen",
            &endpoint,
        ],
        &logs,
        "ready",
    );
    let node = SimNode::start("arm", 20.0, &["--seed", "6"]);
    cli::kata(
        &data,
        &["record", "--robot", "arm", "--connect", &node.endpoint],
    );
    drop(node);
    let operator = Path::new("configs/zenoh/station-operator.json5");
    let observer = tmp.path().join("observer.json5");
    let text_of = std::fs::read_to_string(operator)
        .unwrap()
        .replace("operator-example-password", "observer-example-password")
        .replace("user: \"operator\"", "user: \"observer\"");
    std::fs::write(&observer, text_of).unwrap();

    let out = tmp.path().join("secure.safetensors");
    let trained = secured(
        &data,
        Some(operator),
        &endpoint,
        &[
            "train",
            "--robot",
            "arm",
            "--epochs",
            "50",
            "--out",
            out.to_str().unwrap(),
            "--on",
            "lab-gpu",
        ],
    );
    assert!(trained.status.success(), "{}", text(&trained));
    assert_eq!(Checkpoint::load(&out).unwrap().meta.epochs_done, 50);

    let watch = secured(
        &data,
        Some(&observer),
        &endpoint,
        &["trainer", "jobs", "--on", "lab-gpu"],
    );
    assert!(watch.status.success(), "{}", text(&watch));
    assert!(text(&watch).contains("finished"), "{}", text(&watch));
    let job = text(&watch).split_whitespace().next().unwrap().to_string();

    // An observer's cancel never reaches the server; the operator's does.
    let denied = secured(
        &data,
        Some(&observer),
        &endpoint,
        &["trainer", "cancel", "--on", "lab-gpu", &job],
    );
    assert!(!denied.status.success());
    assert!(
        text(&denied).contains("no training server"),
        "{}",
        text(&denied)
    );
    let allowed = secured(
        &data,
        Some(operator),
        &endpoint,
        &["trainer", "cancel", "--on", "lab-gpu", &job],
    );
    assert!(allowed.status.success(), "{}", text(&allowed));
    assert!(text(&allowed).contains("finished"), "{}", text(&allowed));

    let stranger = secured(
        &data,
        None,
        &endpoint,
        &["trainer", "jobs", "--on", "lab-gpu"],
    );
    assert!(!stranger.status.success());
    assert!(
        text(&stranger).contains("no training server"),
        "{}",
        text(&stranger)
    );
}
