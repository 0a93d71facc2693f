//! A recorded pose stream played back as a tracker: the `PoseStamped`
//! messages an episode recorded from a tracker's topic, each given out at
//! its original offset from the first (by its receive time) on the
//! station's clock, from the start of each episode. The arm then repeats a
//! demonstrator's hand motion through today's calibration, IK and body
//! image.

use std::path::Path;
use std::sync::{Arc, Mutex};

use super::{pose_from_msg, PoseCounts, PoseSource, TrackerSample};
use crate::clock::Clock;
use crate::episode::reading::EpisodeFile;
use crate::teleop::ik::HandPose;
use crate::wire::msg::{self, PoseStamped, RosMessage};

/// Poses at their times, replayed.
pub struct PoseReplay {
    name: String,
    /// `(seconds after the first, pose)`, in time order.
    poses: Vec<(f64, HandPose)>,
    clock: Arc<dyn Clock>,
    start_s: Mutex<f64>,
}

impl std::fmt::Debug for PoseReplay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseReplay")
            .field("name", &self.name)
            .field("poses", &self.poses.len())
            .finish_non_exhaustive()
    }
}

impl PoseReplay {
    /// `poses` (`(time [s], pose)`, any origin) replayed on `clock` from
    /// now; an error for an empty stream or a time that is not finite.
    pub fn new(
        name: impl Into<String>,
        mut poses: Vec<(f64, HandPose)>,
        clock: Arc<dyn Clock>,
    ) -> Result<Self, String> {
        let name = name.into();
        if poses.iter().any(|(t, _)| !t.is_finite()) {
            return Err(format!("{name}: a pose's time is not finite"));
        }
        poses.sort_by(|a, b| a.0.total_cmp(&b.0));
        let Some(&(t0, _)) = poses.first() else {
            return Err(format!("{name}: no poses to replay"));
        };
        for p in &mut poses {
            p.0 -= t0;
        }
        let start_s = Mutex::new(clock.now_s());
        Ok(PoseReplay {
            name,
            poses,
            clock,
            start_s,
        })
    }

    /// The `geometry_msgs/msg/PoseStamped` stream of episode file `path`:
    /// on `topic` where given, else on its one channel of that type; an
    /// error naming the file for none, several, or a message that does not
    /// decode.
    pub fn from_episode(
        path: &Path,
        topic: Option<&str>,
        clock: Arc<dyn Clock>,
    ) -> Result<Self, String> {
        let shown = path.display();
        let file = EpisodeFile::open(path).map_err(|e| e.to_string())?;
        let channels: Vec<_> = file
            .channels
            .iter()
            .filter(|c| c.schema_name == PoseStamped::TYPE_NAME)
            .filter(|c| topic.is_none_or(|t| c.topic == t || c.topic.trim_start_matches('/') == t))
            .collect();
        let channel = match channels.as_slice() {
            [one] => one.topic.clone(),
            [] => {
                return Err(format!(
                    "{shown}: no {} channel{} to replay",
                    PoseStamped::TYPE_NAME,
                    topic.map(|t| format!(" on `{t}`")).unwrap_or_default()
                ))
            }
            several => {
                let names: Vec<&str> = several.iter().map(|c| c.topic.as_str()).collect();
                return Err(format!(
                    "{shown}: several pose channels ({}): name one",
                    names.join(", ")
                ));
            }
        };
        let mut poses = Vec::new();
        for m in file.messages().map_err(|e| e.to_string())? {
            let m = m.map_err(|e| e.to_string())?;
            if m.channel.topic != channel {
                continue;
            }
            let pose = msg::decode::<PoseStamped>(&m.data)
                .map_err(|e| e.to_string())
                .and_then(|p| pose_from_msg(&p.pose))
                .map_err(|e| format!("{shown}: {channel}, message {}: {e}", m.sequence))?;
            poses.push((m.log_time_ns as f64 * 1e-9, pose));
        }
        PoseReplay::new(format!("replay {channel}"), poses, clock)
            .map_err(|e| format!("{shown}: {e}"))
    }

    /// How long the stream lasts [s].
    pub fn duration_s(&self) -> f64 {
        self.poses.last().map_or(0.0, |p| p.0)
    }

    fn start_s(&self) -> f64 {
        *self.start_s.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// How many poses are due by now.
    fn due(&self) -> usize {
        let t = self.clock.now_s() - self.start_s();
        self.poses.partition_point(|(ts, _)| *ts <= t)
    }
}

impl PoseSource for PoseReplay {
    fn name(&self) -> &str {
        &self.name
    }

    fn latest(&self) -> Option<TrackerSample> {
        let due = self.due();
        let (t, pose) = *self.poses.get(due.checked_sub(1)?)?;
        // At the end of the stream its last pose ages: the arm holds.
        Some(TrackerSample {
            pose,
            received_s: self.start_s() + t,
            buttons: None,
            battery_fraction: None,
        })
    }

    fn counts(&self) -> PoseCounts {
        PoseCounts {
            received: self.due() as u64,
            ..PoseCounts::default()
        }
    }

    fn restart(&self) {
        *self.start_s.lock().unwrap_or_else(|e| e.into_inner()) = self.clock.now_s();
    }
}
