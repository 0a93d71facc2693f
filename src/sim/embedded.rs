//! A simulated robot on a thread of the station's own process, as a node on
//! a private Zenoh session ([`ZenohOptions::private_pair`]), so that the
//! station, its recorder and its safety filter take the same path as with a
//! real robot.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use super::node::{run_node, NodeSettings};
use super::SimRobot;
use crate::link::zenoh::robot::ZenohRobotPort;
use crate::link::zenoh::ZenohOptions;
use crate::link::LinkError;
use crate::profile::RobotProfile;

/// The running simulator; dropping it stops the node and waits for it.
pub struct EmbeddedSim {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl EmbeddedSim {
    /// Start `robot` as robot `name` laid out as `profile`, run by
    /// `settings`. Returns it with the options the station connects with.
    pub fn start(
        mut robot: Box<dyn SimRobot>,
        profile: &RobotProfile,
        name: &str,
        settings: NodeSettings,
    ) -> Result<(EmbeddedSim, ZenohOptions), LinkError> {
        let (robot_opts, station_opts) = ZenohOptions::private_pair();
        let mut port = ZenohRobotPort::open(profile, name, &robot_opts)?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::Builder::new()
            .name("kata-sim".into())
            .spawn(move || {
                if let Err(e) = run_node(robot.as_mut(), &mut port, &settings, &flag) {
                    tracing::error!("embedded simulator stopped: {e}");
                }
            })
            .map_err(|e| LinkError::Setup(format!("cannot start the simulator thread: {e}")))?;
        Ok((
            EmbeddedSim {
                stop,
                handle: Some(handle),
            },
            station_opts,
        ))
    }
}

impl Drop for EmbeddedSim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}
