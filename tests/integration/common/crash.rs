//! Helpers for crash tests: run a recorder process, SIGKILL it at a chosen
//! moment, and check what recovery salvaged.
//!
//! The recorder process prints one line per sync to stdout, as
//! [`kata::episode::recording::SyncReport`]'s `Display` writes it:
//! `synced N messages, B bytes in T ms`. Every such line printed before the
//! kill is a promise that N messages were durable.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, ExitStatus, Stdio};
use std::thread;
use std::time::{Duration, Instant};

use kata::episode::reading::{verify, EpisodeFile, RecordedMessage};

/// The message count of a sync line (`synced N messages, ...`), if it is one.
pub fn parse_synced(line: &str) -> Option<u64> {
    line.strip_prefix("synced ")?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// What a killed run reported.
#[derive(Debug)]
pub struct KillRun {
    /// The largest message count in a sync line before the kill (0 if none).
    pub synced: u64,
    /// Sync lines seen.
    pub sync_lines: usize,
    /// How long the process ran [s].
    pub ran: Duration,
    /// Its exit status (a signal).
    pub status: ExitStatus,
}

/// Start `cmd` with stdout piped, SIGKILL it `after` its start, and collect its sync lines.
pub fn run_and_kill(cmd: &mut Command, after: Duration) -> KillRun {
    let started = Instant::now();
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .stdin(Stdio::null())
        .spawn()
        .expect("spawn the recorder process");
    let stdout = child.stdout.take().expect("piped stdout");
    let reader = thread::spawn(move || {
        let mut synced = 0;
        let mut lines = 0;
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if let Some(n) = parse_synced(&line) {
                assert!(n >= synced, "sync counts go down: {synced} then {n}");
                synced = n;
                lines += 1;
            }
        }
        (synced, lines)
    });
    if let Some(rest) = after.checked_sub(started.elapsed()) {
        thread::sleep(rest);
    }
    child.kill().expect("SIGKILL the recorder process");
    let status = child.wait().expect("wait for the recorder process");
    let ran = started.elapsed();
    // The pipe closes with the process; lines already written are still read.
    let (synced, sync_lines) = reader.join().expect("stdout reader");
    KillRun {
        synced,
        sync_lines,
        ran,
        status,
    }
}

/// Check a recovered episode file: it passes [`verify`] (the mcap crate's
/// strict reader), holds at least `synced` messages, and `check` accepts
/// every message in order (`check(k, message)` for k = 0, 1, ...). Returns
/// the number of messages.
pub fn check_recovered(
    path: &Path,
    synced: u64,
    mut check: impl FnMut(u64, &RecordedMessage) -> Result<(), String>,
) -> u64 {
    let report = verify(path).expect("open the recovered file");
    assert!(report.ok(), "{}: {report:?}", path.display());
    let file = EpisodeFile::open(path).expect("open the recovered file");
    let mut n = 0u64;
    for m in file.messages().expect("read the recovered file") {
        let m = m.unwrap_or_else(|e| panic!("{e}"));
        if let Err(e) = check(n, &m) {
            panic!("{}: message {n}: {e}", path.display());
        }
        n += 1;
    }
    assert_eq!(n, report.messages);
    assert!(
        n >= synced,
        "{}: {n} messages recovered, {synced} were reported synced",
        path.display()
    );
    n
}
