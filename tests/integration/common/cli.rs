//! Running `kata` commands from integration tests, with their data and logs
//! in a directory of the test's own.

use std::path::Path;
use std::process::{Command, Output, Stdio};

use serde_json::Value;

/// Run `kata args...` with `KATA_DATA_DIR=data` (logs under it); panics with
/// its output when it fails.
pub fn kata(data: &Path, args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_kata"))
        .args(args)
        .env("KATA_DATA_DIR", data)
        .env("KATA_LOG_DIR", data.join("logs"))
        .stdin(Stdio::null())
        .output()
        .expect("run kata");
    assert!(
        out.status.success(),
        "kata {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Every line of a `--json` command's stdout, parsed.
pub fn json_lines(out: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect()
}

/// The `finished` event of a `kata record --json`.
pub fn finished(out: &Output) -> Value {
    json_lines(out)
        .into_iter()
        .find(|e| e["event"] == "finished")
        .expect("a finished event")
}
