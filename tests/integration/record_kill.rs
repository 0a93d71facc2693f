//! `kata record` itself is SIGKILLed at random (seeded) moments while it
//! records a simulated robot over Zenoh. Whatever it had reported synced
//! (`{"event":"synced","messages":N}`) must come back: alternately by `kata
//! episodes recover` and by the next `kata record`, which salvages what an
//! earlier crash left before it starts.

use crate::common::sim_node;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use rand::{Rng, SeedableRng};

use kata::episode::align::load_episode;
use kata::episode::meta::Status;
use kata::episode::reading::verify;
use kata::episode::store::EpisodeStore;

fn kata(data: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_kata"));
    c.env("KATA_DATA_DIR", data)
        .env("KATA_LOG_DIR", data.join("logs"))
        .stdin(Stdio::null());
    c
}

/// `kata episodes rm --yes ID`: what a user does with a part that holds nothing.
fn remove(data: &Path, id: &str) {
    let rm = kata(data)
        .args(["episodes", "rm", "--robot", "arm-kill", "--yes", id])
        .output()
        .unwrap();
    assert!(rm.status.success(), "{rm:?}");
}

#[test]
fn sigkilled_kata_record_loses_no_synced_message() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path();
    let node = SimNode::start("arm-kill", 25.0, &[]);
    let dir = data.join("arm-kill").join("episodes");
    let profile = kata::robots::profile("tendon-1dof").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x6b696c6c);
    let mut checked = 0;
    for round in 0..6 {
        let id = format!("killed-{round}");
        let mut child = kata(data)
            .args(["record", "--json", "--robot", "arm-kill", "--connect"])
            .arg(&node.endpoint)
            .args(["--id", &id, "--duration", "60"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = mpsc::channel();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                let v: serde_json::Value = serde_json::from_str(&line).unwrap();
                let _ = tx.send(v);
            }
        });
        let first = rx.recv_timeout(Duration::from_secs(30)).unwrap();
        assert_eq!(first["event"], "started", "round {round}: {first}");
        std::thread::sleep(Duration::from_millis(rng.random_range(500..3500)));
        child.kill().unwrap();
        child.wait().unwrap();
        reader.join().unwrap();
        let synced = rx
            .try_iter()
            .filter(|e| e["event"] == "synced")
            .filter_map(|e| e["messages"].as_u64())
            .max()
            .unwrap_or(0);
        assert!(
            dir.join(format!("{id}.mcap.part")).exists(),
            "round {round}"
        );

        if round % 2 == 0 {
            let out = kata(data)
                .args(["episodes", "recover", "--robot", "arm-kill"])
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            if synced == 0 && text.contains(&format!("NOT recovered {id}")) {
                // Killed before its first sync: nothing was promised.
                eprintln!("round {round}: killed before the first sync");
                remove(data, &id);
                continue;
            }
            assert!(out.status.success(), "round {round}: {text}");
            assert!(text.contains(&format!("recovered {id}")), "{text}");
        } else {
            // The next recording salvages the killed one first.
            let out = kata(data)
                .args(["record", "--robot", "arm-kill", "--connect"])
                .arg(&node.endpoint)
                .args(["--id", &format!("after-{round}"), "--ticks", "5"])
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(out.status.success(), "round {round}: {err}");
            if synced == 0 && !err.contains(&format!("recovered episode {id}")) {
                eprintln!("round {round}: killed before the first sync");
                remove(data, &id);
                continue;
            }
            assert!(err.contains(&format!("recovered episode {id}")), "{err}");
        }
        let path = dir.join(format!("{id}.mcap"));
        let report = verify(&path).unwrap();
        assert!(report.ok(), "round {round}: {report:?}");
        assert!(
            report.messages >= synced,
            "round {round}: {} messages recovered, {synced} reported synced",
            report.messages
        );
        let info = EpisodeStore::new(&dir).get(&id).unwrap();
        assert_eq!(info.status, Status::Recovered);
        if synced > 0 {
            // What survived is still training data.
            let l = load_episode(&path, &profile).unwrap();
            assert!(l.episode.len() >= 2);
            checked += 1;
        }
        eprintln!(
            "round {round}: {synced} synced, {} recovered",
            report.messages
        );
    }
    assert!(
        checked >= 3,
        "most kills should come after a sync ({checked})"
    );
}

use sim_node::SimNode;
