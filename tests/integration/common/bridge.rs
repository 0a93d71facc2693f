//! The real ROS 2 path for interop tests: kata's `kata-bridge-ros2dds` (the
//! real `zenoh-plugin-ros2dds`) between kata and a real DDS participant
//! (Python's `cyclonedds`), everything on 127.0.0.1.
//!
//! The bridge is a workspace package of its own (it needs cmake and libclang
//! to build Cyclone DDS), so `cargo test` does not build it: `.ci/run` does,
//! with `cargo build --profile bridge -p kata-bridge-ros2dds`. Without it a test
//! skips loudly, or fails when `KATA_REQUIRE_INTEROP=1`.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Cyclone DDS on loopback only, unicast discovery to localhost (what the
/// bridge's `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` asks of its own
/// participant), for the bridge and the Python participants alike.
pub const CYCLONEDDS_URI: &str = "<CycloneDDS><Domain><General><Interfaces>\
<NetworkInterface address=\"127.0.0.1\"/></Interfaces><AllowMulticast>false</AllowMulticast>\
</General><Discovery><ParticipantIndex>auto</ParticipantIndex>\
<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex><Peers><Peer address=\"localhost\"/>\
</Peers></Discovery></Domain></CycloneDDS>";

/// The bridge binary, or `None` (after a loud `SKIPPED`) when it is not built
/// and interop is not required.
pub fn binary(test: &str) -> Option<PathBuf> {
    let name = format!("kata-bridge-ros2dds{}", std::env::consts::EXE_SUFFIX);
    let target = Path::new(env!("CARGO_BIN_EXE_kata"))
        .parent()
        .and_then(Path::parent)
        .unwrap_or(Path::new("target"));
    // The `bridge` profile's build (CI's), else a release build.
    let candidates = match std::env::var_os("KATA_BRIDGE_ROS2DDS") {
        Some(p) => vec![PathBuf::from(p)],
        None => vec![
            target.join("bridge").join(&name),
            target.join("release").join(&name),
        ],
    };
    if let Some(exe) = candidates.iter().find(|p| p.exists()) {
        return Some(exe.clone());
    }
    let exe = &candidates[0];
    super::python::skip_unless_required(&format!(
        "no {} (build it with `cargo build --profile bridge -p kata-bridge-ros2dds`, or \
         set KATA_BRIDGE_ROS2DDS): {test}",
        exe.display()
    ));
    None
}

/// A DDS domain no other test of this run uses: tests of one binary run in
/// parallel, and binaries may too.
pub fn fresh_domain() -> u32 {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let k = NEXT.fetch_add(1, Ordering::SeqCst);
    1 + (std::process::id() % 40) * 5 + k % 5
}

/// A running bridge, killed when dropped.
pub struct Bridge {
    /// The process.
    pub child: Child,
    /// The zenoh endpoint it listens on.
    pub endpoint: String,
    /// Its DDS domain.
    pub domain: u32,
}

impl Bridge {
    /// Start `kata-bridge-ros2dds` on `domain` with the ROS namespace
    /// `/NAMESPACE`, listening on a free loopback port.
    pub fn start(exe: &Path, domain: u32, namespace: &str) -> Bridge {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("a free loopback port");
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let child = Command::new(exe)
            .args(["--listen", &endpoint, "--no-multicast-scouting"])
            .args(["--namespace", &format!("/{namespace}")])
            .args(["--domain", &domain.to_string()])
            .args(["--ros-automatic-discovery-range", "LOCALHOST"])
            .env("CYCLONEDDS_URI", CYCLONEDDS_URI)
            .env_remove("ROS_DOMAIN_ID")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
        let bridge = Bridge {
            child,
            endpoint,
            domain,
        };
        let deadline = Instant::now() + Duration::from_secs(20);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "the bridge never listened on {port}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        bridge
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `python tests/interop/dds_robot.py args...` with the loopback DDS
/// configuration, its stdin and stdout piped.
pub fn dds_robot(python: &Path, args: &[&str]) -> Child {
    Command::new(python)
        .arg(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/interop")
                .join("dds_robot.py"),
        )
        .args(args)
        .env("CYCLONEDDS_URI", CYCLONEDDS_URI)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", python.display()))
}

/// Wait for a `dds_robot.py` child (closing its stdin first) and parse the
/// JSON it printed.
pub fn finish(mut child: Child) -> serde_json::Value {
    drop(child.stdin.take());
    let out = child.wait_with_output().expect("dds_robot.py finishes");
    assert!(out.status.success(), "dds_robot.py failed: {}", out.status);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "dds_robot.py printed no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// The tendon arm's profile for a ROS 2 robot behind the bridge: no kata
/// liveliness token (the bridge does not carry one) but the bridge's own
/// token for the robot's `joint_states` publisher. Written under `dir`.
pub fn bridged_tendon_profile(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/tendon-1dof.toml"),
    )
    .expect("profiles/tendon-1dof.toml");
    let bridged = text.replace(
        "liveliness = \"alive\"",
        "ros2dds_publisher = \"joint_states\"",
    );
    assert_ne!(
        bridged, text,
        "the tendon profile declares `liveliness = \"alive\"`"
    );
    let path = dir.join("tendon-ros2dds.toml");
    std::fs::write(&path, bridged).expect("write the bridged profile");
    path
}
