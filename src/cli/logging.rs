//! Logging setup: `tracing` to a log file (never to stdout, which belongs to
//! the TUI or to JSON output), warnings also to stderr for plain commands.

use std::path::PathBuf;
use std::sync::Mutex;

use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{fmt, EnvFilter, Layer};

/// Where logs go: `$KATA_LOG_DIR`, else `<data dir>/kata/logs`.
pub fn log_dir() -> PathBuf {
    match std::env::var_os("KATA_LOG_DIR") {
        Some(d) => PathBuf::from(d),
        None => dirs::data_dir()
            .unwrap_or_else(std::env::temp_dir)
            .join("kata")
            .join("logs"),
    }
}

/// Start logging for `command` into `<log dir>/kata-<command>.log`
/// (appended; filter from `KATA_LOG`, default `info,zenoh=warn`), and
/// warnings to stderr when `warnings_to_stderr`. Returns the log file's path,
/// or `None` if it could not be opened (then stderr gets everything at warn).
pub fn init(command: &str, warnings_to_stderr: bool) -> Option<PathBuf> {
    let filter = || {
        EnvFilter::try_from_env("KATA_LOG").unwrap_or_else(|_| EnvFilter::new("info,zenoh=warn"))
    };
    let path = log_dir().join(format!("kata-{command}.log"));
    let file = std::fs::create_dir_all(log_dir())
        .and_then(|_| {
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&path)
        })
        .ok();
    let file_layer = file.as_ref().and_then(|f| f.try_clone().ok()).map(|f| {
        fmt::layer()
            .with_ansi(false)
            .with_writer(Mutex::new(f))
            .with_filter(filter())
    });
    let stderr_layer = (warnings_to_stderr || file.is_none()).then(|| {
        fmt::layer()
            .with_writer(std::io::stderr)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .without_time()
            .with_target(false)
            .with_filter(EnvFilter::new("warn,zenoh=error"))
    });
    let _ = tracing_subscriber::registry()
        .with(file_layer)
        .with(stderr_layer)
        .try_init();
    file.map(|_| path)
}
