//! Spawning `kata sim tendon serve` for integration tests.

use std::process::{Child, Command, Stdio};

/// A TCP port that was free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}

/// A running simulated robot, killed when dropped.
pub struct SimNode {
    /// The process.
    pub child: Child,
    /// The endpoint it listens on.
    pub endpoint: String,
}

impl SimNode {
    /// Start `kata sim tendon serve --rate-scale SCALE` listening on a free
    /// loopback port, with `extra` arguments.
    pub fn start(robot: &str, rate_scale: f64, extra: &[&str]) -> SimNode {
        let endpoint = format!("tcp/127.0.0.1:{}", free_port());
        let log_dir = std::env::temp_dir().join("kata-test-logs");
        let child = Command::new(env!("CARGO_BIN_EXE_kata"))
            .args([
                "sim", "tendon", "serve", "--robot", robot, "--listen", &endpoint,
            ])
            .args(["--rate-scale", &rate_scale.to_string()])
            .args(extra)
            .env("KATA_LOG_DIR", log_dir)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("spawn kata sim tendon serve");
        SimNode { child, endpoint }
    }
}

impl Drop for SimNode {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
