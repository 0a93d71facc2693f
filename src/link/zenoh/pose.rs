//! A hand tracker over Zenoh: `geometry_msgs/msg/PoseStamped` on any key
//! (a ROS 2 VIVE driver behind `zenoh-bridge-ros2dds`, say SteamVR on a
//! laptop beside the robot), each pose put into a [`PoseSlot`] for the
//! station's tracked-hand source ([`crate::teleop::tracker`]).

use std::fmt;
use std::sync::Arc;

use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Wait;

use super::setup;
use crate::clock::Clock;
use crate::link::LinkError;
use crate::teleop::tracker::{pose_from_msg, PoseCounts, PoseSlot, PoseSource, TrackerSample};
use crate::wire::msg::{self, PoseStamped};

/// Poses from a `PoseStamped` topic, taken as they arrive.
pub struct ZenohPoseSource {
    slot: Arc<PoseSlot>,
    _subscriber: Subscriber<()>,
    // The session lives as long as the source (a session of its own, for a
    // station whose robot is embedded, would close when dropped).
    _session: zenoh::Session,
}

impl fmt::Debug for ZenohPoseSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ZenohPoseSource")
            .field("slot", &self.slot)
            .finish_non_exhaustive()
    }
}

impl ZenohPoseSource {
    /// Subscribe to `key` (e.g. `vive/controller/pose`) on `session`,
    /// timing each pose on `clock`. Messages that do not decode or hold no
    /// rotation are counted and logged, never followed. Each message is
    /// also put, unchanged, on `forward` where given (the station's own
    /// session, where its recorder listens, when the tracker is on another).
    pub fn subscribe(
        session: &zenoh::Session,
        key: &str,
        clock: Arc<dyn Clock>,
        forward: Option<zenoh::Session>,
    ) -> Result<Self, LinkError> {
        let slot = Arc::new(PoseSlot::new(format!("zenoh {key}")));
        let writer = slot.clone();
        let forward_key = key.to_string();
        let subscriber = session
            .declare_subscriber(key.to_string())
            .callback(move |sample: Sample| {
                let bytes = sample.payload().to_bytes();
                if let Some(f) = &forward {
                    // A session without transports delivers at once, to its
                    // own subscribers.
                    if let Err(e) = f.put(&forward_key, bytes.to_vec()).wait() {
                        tracing::warn!("tracker pose not passed to the recorder: {e}");
                    }
                }
                let pose = msg::decode::<PoseStamped>(&bytes)
                    .map_err(|e| e.to_string())
                    .and_then(|m| pose_from_msg(&m.pose));
                match pose {
                    Ok(pose) => writer.put(TrackerSample {
                        pose,
                        received_s: clock.now_s(),
                        buttons: None,
                        battery_fraction: None,
                    }),
                    Err(e) => {
                        if writer.counts().rejected == 0 {
                            tracing::warn!(key = %sample.key_expr(), "bad tracker pose: {e}");
                        }
                        writer.reject(e);
                    }
                }
            })
            .wait()
            .map_err(setup("subscribe to", key))?;
        Ok(ZenohPoseSource {
            slot,
            _subscriber: subscriber,
            _session: session.clone(),
        })
    }
}

impl PoseSource for ZenohPoseSource {
    fn name(&self) -> &str {
        self.slot.name()
    }

    fn latest(&self) -> Option<TrackerSample> {
        self.slot.latest()
    }

    fn counts(&self) -> PoseCounts {
        self.slot.counts()
    }
}
