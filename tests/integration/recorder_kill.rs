//! A real recorder process is SIGKILLed at random (seeded) moments; recovery
//! must give a valid file holding at least every message the process had
//! reported synced, in order, with intact bytes.
//!
//! The test binary re-executes itself as the recorder (environment variable
//! `KATA_KILL_CHILD_DIR`), which writes messages at a steady rate and prints
//! a line after every sync.

use crate::common::crash;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};

use kata::episode::meta::{EpisodeMeta, Status};
use kata::episode::reading::RecordedMessage;
use kata::episode::recording::{RecordOptions, Recorder};
use kata::episode::recover::recover_dir;
use kata::episode::store::EpisodeStore;

const CHILD_ENV: &str = "KATA_KILL_CHILD_DIR";
const ID: &str = "killed";
/// This test's name in the test binary, as `--exact` wants it: its module
/// path without the crate's name.
fn test_name() -> String {
    let module = module_path!().split_once("::").map_or("", |(_, m)| m);
    format!("{module}::sigkill_at_random_moments_loses_no_synced_message")
}

/// Message `k`: every 20th a 27 KB "image" on `/image`, else a string on `/joint`.
fn expected(k: u64) -> (&'static str, Vec<u8>) {
    if k % 20 == 19 {
        let mut v = vec![0, 1, 0, 0];
        v.extend_from_slice(&(96u32 * 96 * 3).to_le_bytes());
        let mut x = k.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        for _ in 0..96 * 96 * 3 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            v.push(x as u8);
        }
        ("/image", v)
    } else {
        let s = format!("joint {k}");
        let mut v = vec![0, 1, 0, 0];
        v.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
        v.extend_from_slice(s.as_bytes());
        v.push(0);
        ("/joint", v)
    }
}

/// The recorder process: 2 messages per millisecond, a sync at least every 20 ms.
fn child(dir: &Path) -> ! {
    let options = RecordOptions {
        sync_interval: Duration::from_millis(20),
        chunk_size: 64 << 10,
        ..RecordOptions::default()
    };
    let meta = EpisodeMeta {
        operator: "kill-test".into(),
        robot: "none".into(),
        ..EpisodeMeta::default()
    };
    let mut rec = Recorder::create(dir, ID, meta, options).expect("create");
    let joint = rec
        .add_channel("/joint", "std_msgs/msg/String", "string data")
        .expect("channel");
    let image = rec
        .add_channel("/image", "std_msgs/msg/UInt8MultiArray", "uint8[] data")
        .expect("channel");
    let start = Instant::now();
    for k in 0.. {
        let due = Duration::from_micros(k * 500);
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        if start.elapsed() > Duration::from_secs(60) {
            break; // never reached when the parent kills it
        }
        let (topic, bytes) = expected(k);
        let ch = if topic == "/image" { image } else { joint };
        let t = 1_000_000_000 + k * 500_000;
        if let Some(report) = rec.write(ch, t, t - 1, &bytes).expect("write") {
            println!("{report}");
        }
    }
    std::process::exit(0)
}

fn check_message(k: u64, m: &RecordedMessage) -> Result<(), String> {
    let (topic, bytes) = expected(k);
    if m.channel.topic != topic {
        return Err(format!("topic {} instead of {topic}", m.channel.topic));
    }
    if m.log_time_ns != 1_000_000_000 + k * 500_000 {
        return Err(format!("log time {}", m.log_time_ns));
    }
    if m.data != bytes {
        return Err("bytes differ".into());
    }
    Ok(())
}

#[test]
fn sigkill_at_random_moments_loses_no_synced_message() {
    if let Ok(dir) = std::env::var(CHILD_ENV) {
        child(Path::new(&dir));
    }
    let exe = std::env::current_exe().unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x6b61_7461);
    let (mut with_data, mut total_synced) = (0, 0);
    for round in 0..24 {
        let dir = tempfile::tempdir().unwrap();
        let after = Duration::from_millis(rng.random_range(5..700));
        let run = crash::run_and_kill(
            Command::new(&exe)
                .args([
                    test_name().as_str(),
                    "--exact",
                    "--nocapture",
                    "--test-threads=1",
                ])
                .env(CHILD_ENV, dir.path()),
            after,
        );
        assert!(
            !run.status.success(),
            "round {round}: the recorder was not killed"
        );
        let part = dir.path().join(format!("{ID}.mcap.part"));
        let had_part = part.exists();
        let report = recover_dir(dir.path()).unwrap();
        let path = dir.path().join(format!("{ID}.mcap"));
        if report.recovered.is_empty() {
            assert_eq!(run.synced, 0, "round {round}: {run:?} but {report:?}");
            assert_eq!(
                report.unsalvageable.len(),
                usize::from(had_part),
                "round {round}: a part must be reported: {report:?}"
            );
            continue;
        }
        let n = crash::check_recovered(&path, run.synced, check_message);
        assert!(!part.exists());
        let info = EpisodeStore::new(dir.path()).get(ID).unwrap();
        assert_eq!((info.status, info.message_count), (Status::Recovered, n));
        assert_eq!(info.meta.operator, "kill-test");
        eprintln!(
            "round {round}: killed after {:?}, {} syncs reported {} messages, recovered {n}",
            run.ran, run.sync_lines, run.synced
        );
        with_data += 1;
        total_synced += run.synced;
    }
    assert!(
        with_data >= 15,
        "most kills should come after some syncs ({with_data})"
    );
    assert!(total_synced > 0);
}
