//! Background kata processes for integration tests: started, waited for
//! until they say they are ready, killed when dropped.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::Receiver;
use std::time::{Duration, Instant};

const KATA: &str = env!("CARGO_BIN_EXE_kata");

/// A background kata process, killed when dropped.
pub struct Running(pub Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The lines `read` gives, on a channel, read on a thread of their own.
pub fn lines_of(read: impl std::io::Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(read).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

/// The first line of `lines` that contains `what`, within `secs`; panics
/// with `who` and the lines seen.
pub fn wait_line(lines: &Receiver<String>, what: &str, secs: u64, who: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(secs);
    let mut seen = Vec::new();
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) if line.contains(what) => return line,
            Ok(line) => seen.push(line),
            Err(_) => panic!("{who} did not print `{what}` within {secs} s; it printed {seen:#?}"),
        }
    }
}

/// Start `kata args...` and wait until its stdout prints a line with `ready`.
pub fn start(args: &[&str], logs: &Path, ready: &str) -> Running {
    let mut child = Command::new(KATA)
        .args(args)
        .env("KATA_LOG_DIR", logs)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let lines = lines_of(child.stdout.take().unwrap());
    let running = Running(child);
    wait_line(&lines, ready, 20, &format!("kata {args:?}"));
    running
}
