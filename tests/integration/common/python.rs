//! The Python interpreter for interop tests, shared by every `tests/integration/interop_*.rs`.
//!
//! The interpreter is `KATA_PYTHON` if set, else `<crate>/.venv/bin/python`
//! (made by `.ci/run`). Without one, a test skips loudly, or fails when
//! `KATA_REQUIRE_INTEROP=1`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The interpreter to run, or `None` (after a loud `SKIPPED` on stderr) when
/// there is none and interop is not required. Panics when it is required
/// (`KATA_REQUIRE_INTEROP=1`) and missing.
pub fn interpreter(test: &str) -> Option<PathBuf> {
    let candidate = match std::env::var_os("KATA_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"),
    };
    if candidate.exists() {
        return Some(candidate);
    }
    skip_unless_required(&format!(
        "no python venv (run .ci/run or set KATA_PYTHON): {test} looked for {}",
        candidate.display()
    ));
    None
}

/// An interop test lacks what it needs (`why` says what): panic when interop
/// is required (`KATA_REQUIRE_INTEROP=1`, as in CI), else print a loud
/// `SKIPPED` so the caller can return.
pub fn skip_unless_required(why: &str) {
    if std::env::var("KATA_REQUIRE_INTEROP").as_deref() == Ok("1") {
        panic!("KATA_REQUIRE_INTEROP=1 but there is {why}");
    }
    // Straight to the stderr handle: the test harness captures `eprintln!`
    // of passing tests, and a skip must be seen.
    let _ = writeln!(
        std::io::stderr(),
        "\n**********\nSKIPPED: {why}\n**********"
    );
}

/// `tests/interop/NAME`, the absolute path of an interop script.
pub fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/interop")
        .join(name)
}

/// Run `python script args...` with `stdin` piped in; its stdout. Panics
/// with the script's stderr when it fails.
pub fn run(python: &Path, script: &Path, args: &[&str], stdin: &str) -> String {
    let mut child = Command::new(python)
        .arg(script)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", python.display()));
    let mut input = child.stdin.take().expect("stdin is piped");
    // Write from a thread so a script that prints before reading cannot deadlock.
    let stdin = stdin.to_owned();
    let writer = std::thread::spawn(move || input.write_all(stdin.as_bytes()));
    let out = child
        .wait_with_output()
        .unwrap_or_else(|e| panic!("{} did not finish: {e}", script.display()));
    writer
        .join()
        .expect("stdin writer thread")
        .unwrap_or_else(|e| panic!("cannot write to {}: {e}", script.display()));
    assert!(
        out.status.success(),
        "{} {args:?} failed ({}):\n{}",
        script.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("script prints UTF-8")
}
