//! A simulated robot on a thread of the station's own process, as a node on
//! the station's own Zenoh session
//! ([`crate::link::zenoh::ZenohOptions::open_local`]), so that
//! the station, its recorder and its safety filter take the same path as
//! with a real robot: the same keys, messages and codecs, with Zenoh's
//! in-process delivery instead of a transport.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use super::node::{run_node, NodeSettings};
use super::SimRobot;
use crate::link::zenoh::robot::ZenohRobotPort;
use crate::link::LinkError;
use crate::profile::RobotProfile;

/// The running simulator; dropping it stops the node and waits for it.
pub struct EmbeddedSim {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl EmbeddedSim {
    /// Start `robot` as robot `name` laid out as `profile`, run by
    /// `settings`, on `session` (shared with the station, whose link
    /// should be on it first: a session's own liveliness token reaches only
    /// the liveliness subscribers declared before it).
    pub fn start(
        mut robot: Box<dyn SimRobot>,
        profile: &RobotProfile,
        name: &str,
        settings: NodeSettings,
        session: zenoh::Session,
    ) -> Result<EmbeddedSim, LinkError> {
        let mut port = ZenohRobotPort::with_session(session, profile, name)?;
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
        Ok(EmbeddedSim {
            stop,
            handle: Some(handle),
        })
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
