//! `kata station --headless` as a child process, driven line by line:
//! commands in, JSON events out, with waits that fail with what was seen.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

use serde_json::Value;

/// A headless station and the events it printed.
pub struct Station {
    child: Child,
    stdin: ChildStdin,
    events: Receiver<Value>,
    seen: Vec<Value>,
}

impl Station {
    pub fn start(data: &std::path::Path) -> Self {
        Self::start_with(data, &["--embedded", "--rate-scale", "10"])
    }

    pub fn start_with(data: &std::path::Path, robot: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_kata"))
            .args(["station", "--headless"])
            .args(robot)
            .arg("--data")
            .arg(data)
            .env("KATA_LOG_DIR", data.join("logs"))
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start kata station --headless");
        let stdin = child.stdin.take().unwrap();
        let stdout = child.stdout.take().unwrap();
        let (tx, events) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                let v: Value = serde_json::from_str(&line)
                    .unwrap_or_else(|e| panic!("not a JSON line: {line}: {e}"));
                if tx.send(v).is_err() {
                    break;
                }
            }
        });
        Self {
            child,
            stdin,
            events,
            seen: Vec::new(),
        }
    }

    pub fn send(&mut self, line: &str) {
        writeln!(self.stdin, "{line}").unwrap();
        self.stdin.flush().unwrap();
    }

    /// Wait for an event matching `pred`, failing after `secs`.
    pub fn expect(&mut self, secs: u64, what: &str, pred: impl Fn(&Value) -> bool) -> Value {
        let until = Instant::now() + Duration::from_secs(secs);
        loop {
            let left = until.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(v) => {
                    assert_ne!(v["event"], "error", "the station refused a command: {v}");
                    self.seen.push(v.clone());
                    if pred(&v) {
                        return v;
                    }
                }
                Err(_) => panic!("no {what} within {secs} s; seen: {:#?}", self.seen),
            }
        }
    }

    /// The answer to the command just sent: `ok` or `error`, with its text.
    pub fn answer(&mut self, command: &str) -> Value {
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            let left = until.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(v) => {
                    self.seen.push(v.clone());
                    if v["command"] == command && (v["event"] == "ok" || v["event"] == "error") {
                        return v;
                    }
                }
                Err(_) => panic!("no answer to `{command}`; seen: {:#?}", self.seen),
            }
        }
    }

    /// Send `command` and return the text of its `error` answer.
    pub fn refused(&mut self, command: &str) -> String {
        self.send(command);
        let v = self.answer(command);
        assert_eq!(v["event"], "error", "`{command}` was not refused: {v}");
        v["text"].as_str().unwrap_or_default().to_string()
    }

    /// Started as [`Station::start_with`], ready, with the robot's first
    /// state in.
    pub fn start_waited(data: &std::path::Path, robot: &[&str]) -> Self {
        let mut st = Self::start_with(data, robot);
        st.expect(30, "ready", |v| v["event"] == "ready");
        st.send("wait robot");
        st.expect(60, "the robot", |v| v["event"] == "waited");
        st
    }

    pub fn kept(&mut self) -> String {
        let v = self.expect(60, "a kept episode", |v| v["detail"]["notice"] == "kept");
        v["detail"]["id"].as_str().unwrap().to_string()
    }

    /// The next finished play run's event.
    pub fn played_event(&mut self) -> Value {
        self.expect(60, "a finished play run", |v| v["event"] == "played")
    }

    /// The mean tension of the next finished play run [N].
    pub fn played(&mut self) -> f64 {
        self.played_event()["mean_tension_n"].as_f64().unwrap()
    }
}

/// How far an episode's command went, first tick to last: the Euclidean
/// distance between them (profile units).
pub fn command_travel(ep: &kata::episode::Episode) -> f64 {
    match (ep.command.first(), ep.command.last()) {
        (Some(first), Some(last)) => first
            .iter()
            .zip(last)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt(),
        _ => 0.0,
    }
}

impl Drop for Station {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
