//! Hand poses from a tracker and the demonstration source that follows
//! them. A tracker (a VIVE controller through OpenVR, a ROS 2
//! `geometry_msgs/msg/PoseStamped` topic over Zenoh, a recorded pose
//! stream) is a [`PoseSource`]: its adapter puts each pose, in the
//! tracker's own frame, into a [`PoseSlot`]. A [`Calibration`] maps that
//! frame to the robot's base; [`TrackedHand`] solves inverse kinematics
//! toward the calibrated pose and sends the body image's muscle lengths,
//! like the keyboard jog ([`super::hand_jog`]). No I/O here: the adapters
//! live in `link::zenoh::pose` and, behind feature `vive`, `tracker/vive`.

use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard};

use k::nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::hand_jog::{HandFollower, HandJogSetup};
use super::ik::{HandPose, IkTarget};
use super::{CommandSource, Reading, SourceInfo, SourceKind, SourceStatus};
use crate::clock::Clock;
use crate::wire::msg;

/// A tracker's buttons, where it has them (a VIVE controller's).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackerButtons {
    /// The trigger: start or stop a recording.
    pub trigger: bool,
    /// The grip: discard the recording.
    pub grip: bool,
    /// The menu button: open the label form.
    pub menu: bool,
}

/// One reading of a tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSample {
    /// The controller's pose in the tracker's own frame.
    pub pose: HandPose,
    /// When the station received it, on its clock [s].
    pub received_s: f64,
    /// Its buttons, where the tracker reports them.
    pub buttons: Option<TrackerButtons>,
    /// Its battery's charge, where known [fraction 0..1].
    pub battery_fraction: Option<f64>,
}

/// How many poses a tracker delivered and refused.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PoseCounts {
    /// Poses taken.
    pub received: u64,
    /// Messages refused (not decodable, not a finite pose).
    pub rejected: u64,
    /// Why the last one was refused.
    pub last_error: Option<String>,
}

/// Where a tracker's poses come from.
pub trait PoseSource: Send + Sync + fmt::Debug {
    /// What it is, e.g. `zenoh vive/controller/pose`.
    fn name(&self) -> &str;
    /// Its newest sample, if it has had one.
    fn latest(&self) -> Option<TrackerSample>;
    /// What it has delivered and refused so far.
    fn counts(&self) -> PoseCounts;
    /// An episode starts (a replay starts its stream again). Nothing by
    /// default: a live tracker goes on.
    fn restart(&self) {}
}

/// The newest sample of a tracker, written by its adapter (a subscriber's
/// callback, a polling thread, a replay) and read by the control loop.
#[derive(Debug)]
pub struct PoseSlot {
    name: String,
    inner: Mutex<(Option<TrackerSample>, PoseCounts)>,
}

impl PoseSlot {
    /// An empty slot for the tracker called `name`.
    pub fn new(name: impl Into<String>) -> Self {
        PoseSlot {
            name: name.into(),
            inner: Mutex::new((None, PoseCounts::default())),
        }
    }

    fn lock(&self) -> MutexGuard<'_, (Option<TrackerSample>, PoseCounts)> {
        // Plain data: a writer that panicked left it whole.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Take `sample` as the newest.
    pub fn put(&self, sample: TrackerSample) {
        let mut g = self.lock();
        g.0 = Some(sample);
        g.1.received += 1;
    }

    /// Count a refused message and why.
    pub fn reject(&self, why: impl Into<String>) {
        let mut g = self.lock();
        g.1.rejected += 1;
        g.1.last_error = Some(why.into());
    }
}

impl PoseSource for PoseSlot {
    fn name(&self) -> &str {
        &self.name
    }

    fn latest(&self) -> Option<TrackerSample> {
        self.lock().0
    }

    fn counts(&self) -> PoseCounts {
        self.lock().1.clone()
    }
}

/// The pose of a `geometry_msgs/msg/Pose`: its quaternion normalised; an
/// error for non-finite values or a quaternion far from unit length (not a
/// rotation at all).
pub fn pose_from_msg(pose: &msg::Pose) -> Result<HandPose, String> {
    let p = &pose.position;
    let o = &pose.orientation;
    let values = [p.x, p.y, p.z, o.x, o.y, o.z, o.w];
    if !values.iter().all(|v| v.is_finite()) {
        return Err(format!("pose has non-finite values: {values:?}"));
    }
    let q = Quaternion::new(o.w, o.x, o.y, o.z);
    let norm = q.norm();
    if !(0.5..=1.5).contains(&norm) {
        return Err(format!(
            "orientation is not a unit quaternion (norm {norm:.3})"
        ));
    }
    Ok(HandPose {
        position_m: Vector3::new(p.x, p.y, p.z),
        rotation: UnitQuaternion::from_quaternion(q)
            .to_rotation_matrix()
            .into_inner(),
    })
}

/// `pose` as a `geometry_msgs/msg/Pose`.
pub fn pose_to_msg(pose: &HandPose) -> msg::Pose {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(pose.rotation));
    msg::Pose {
        position: msg::Point {
            x: pose.position_m[0],
            y: pose.position_m[1],
            z: pose.position_m[2],
        },
        orientation: msg::Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    }
}

/// Where the tracker's frame sits in the robot's base frame: a pose `T` in
/// the tracker's frame is `rotation * T + translation` in the base. Kept
/// in the station's settings (`station.toml`), one per robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The tracker frame's axes in the base frame, row-major.
    pub rotation: [[f64; 3]; 3],
    /// The tracker frame's origin in the base frame [m].
    pub translation_m: [f64; 3],
}

impl Default for Calibration {
    /// The tracker's frame is the base's.
    fn default() -> Self {
        Calibration {
            rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            translation_m: [0.0; 3],
        }
    }
}

impl Calibration {
    /// The calibration that puts the controller, read at `tracker`, where
    /// the robot's hand is (`hand`), turned as the hand is: the
    /// demonstrator holds the controller at the robot's hand, aligned with
    /// it, and presses the calibration key.
    pub fn from_pair(tracker: &HandPose, hand: &HandPose) -> Calibration {
        let r = hand.rotation * tracker.rotation.transpose();
        // Re-orthonormalised: a rotation built of two rounded rotations.
        let r = Rotation3::from_matrix(&r).into_inner();
        let t = hand.position_m - r * tracker.position_m;
        Calibration {
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
            translation_m: t.into(),
        }
    }

    fn rotation_matrix(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|i, j| self.rotation[i][j])
    }

    /// `tracker` (a pose in the tracker's frame) in the base frame.
    pub fn apply(&self, tracker: &HandPose) -> HandPose {
        let r = self.rotation_matrix();
        HandPose {
            position_m: r * tracker.position_m + Vector3::from(self.translation_m),
            rotation: r * tracker.rotation,
        }
    }

    /// The pose in the tracker's frame that [`Calibration::apply`] puts at
    /// `base` (a pose in the base frame).
    pub fn to_tracker(&self, base: &HandPose) -> HandPose {
        let r = self.rotation_matrix();
        HandPose {
            position_m: r.transpose() * (base.position_m - Vector3::from(self.translation_m)),
            rotation: r.transpose() * base.rotation,
        }
    }

    /// Whether every number is finite and the rotation is one (orthonormal,
    /// determinant +1, within 1e-6): a hand-edited `station.toml` may say
    /// otherwise.
    pub fn check(&self) -> Result<(), String> {
        let r = self.rotation_matrix();
        let finite = r
            .iter()
            .chain(self.translation_m.iter())
            .all(|v| v.is_finite());
        let orthonormal = (r * r.transpose() - Matrix3::identity()).abs().max() < 1e-6;
        if finite && orthonormal && (r.determinant() - 1.0).abs() < 1e-6 {
            Ok(())
        } else {
            Err("tracker calibration: `rotation` must be a rotation matrix (orthonormal, determinant 1) and every value finite".into())
        }
    }
}

/// What a tracker's buttons ask of the station.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackerAction {
    /// Start a recording, or stop the one running (trigger).
    ToggleRecording,
    /// Discard the recording (grip).
    Discard,
    /// Open the label form (menu).
    Label,
}

/// Turns button states into actions on their presses (not while held).
#[derive(Debug, Clone, Default)]
pub struct ButtonEdges {
    last: TrackerButtons,
}

impl ButtonEdges {
    /// The actions of the buttons pressed since the last call.
    pub fn update(&mut self, now: TrackerButtons) -> Vec<TrackerAction> {
        let pressed = |was: bool, is: bool| is && !was;
        let mut out = Vec::new();
        if pressed(self.last.trigger, now.trigger) {
            out.push(TrackerAction::ToggleRecording);
        }
        if pressed(self.last.grip, now.grip) {
            out.push(TrackerAction::Discard);
        }
        if pressed(self.last.menu, now.menu) {
            out.push(TrackerAction::Label);
        }
        self.last = now;
        out
    }
}

/// The name of the tracked hand's source (its calibration key is shown
/// while it is the active source).
pub const TRACKER_SOURCE: &str = "tracker";

/// How old a tracker's pose may be and still be followed [s]; past it the
/// arm holds where it is.
pub const MAX_POSE_AGE_S: f64 = 0.25;

/// What a tracked hand shares between the station and its sources: the
/// tracker, the calibration (set while the station runs) and the clock.
pub struct TrackedHandKind {
    setup: Arc<HandJogSetup>,
    tracker: Arc<dyn PoseSource>,
    calibration: Arc<Mutex<Option<Calibration>>>,
    clock: Arc<dyn Clock>,
    info: SourceInfo,
}

impl fmt::Debug for TrackedHandKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TrackedHandKind")
            .field("tracker", &self.tracker)
            .field("calibration", &self.calibration())
            .finish_non_exhaustive()
    }
}

impl TrackedHandKind {
    /// The source following `tracker` through `setup`'s IK and body
    /// image, with `calibration` (from the station's settings) if any.
    pub fn new(
        setup: Arc<HandJogSetup>,
        tracker: Arc<dyn PoseSource>,
        calibration: Option<Calibration>,
        clock: Arc<dyn Clock>,
    ) -> Self {
        TrackedHandKind {
            setup,
            tracker,
            calibration: Arc::new(Mutex::new(calibration)),
            clock,
            info: SourceInfo {
                name: TRACKER_SOURCE,
                title: "hand tracker (IK and body image)",
                device: "tracker",
                params: Vec::new(),
                axes: Vec::new(),
                scripted: false,
            },
        }
    }

    /// The tracker it follows.
    pub fn tracker(&self) -> &Arc<dyn PoseSource> {
        &self.tracker
    }

    /// The calibration in force, if any.
    pub fn calibration(&self) -> Option<Calibration> {
        *self.calibration.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A fresh source for an episode (a replayed tracker starts again).
    pub fn source(&self) -> TrackedHand {
        self.tracker.restart();
        TrackedHand {
            follower: HandFollower::new(self.setup.clone()),
            tracker: self.tracker.clone(),
            calibration: self.calibration.clone(),
            clock: self.clock.clone(),
            target_m: None,
            age_s: None,
            battery_fraction: None,
            calibrated: false,
        }
    }

    /// Calibrate on the tracker's newest pose, taken to be at the robot's
    /// hand in its home posture (where the arm rests between recordings),
    /// and use it from now on. An error when there is no fresh pose.
    pub fn calibrate(&self) -> Result<Calibration, String> {
        let now = self.clock.now_s();
        let sample = self
            .tracker
            .latest()
            .filter(|s| now - s.received_s <= MAX_POSE_AGE_S)
            .ok_or_else(|| {
                let why = self
                    .tracker
                    .counts()
                    .last_error
                    .map(|e| format!(" (its last error: {e})"))
                    .unwrap_or_default();
                format!(
                    "no fresh pose from {} to calibrate on{why}",
                    self.tracker.name()
                )
            })?;
        let c = Calibration::from_pair(&sample.pose, &self.setup.home_pose());
        *self.calibration.lock().unwrap_or_else(|e| e.into_inner()) = Some(c);
        Ok(c)
    }
}

impl SourceKind for TrackedHandKind {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn build(&self, _params: &[f64]) -> Box<dyn CommandSource> {
        Box::new(self.source())
    }
}

/// The hand following a tracker: each tick, the newest pose through the
/// calibration into inverse kinematics (a bounded step) and the body image.
/// Without a fresh pose, or without a calibration, the arm holds.
pub struct TrackedHand {
    follower: HandFollower,
    tracker: Arc<dyn PoseSource>,
    calibration: Arc<Mutex<Option<Calibration>>>,
    clock: Arc<dyn Clock>,
    target_m: Option<Vector3<f64>>,
    age_s: Option<f64>,
    battery_fraction: Option<f64>,
    calibrated: bool,
}

impl fmt::Debug for TrackedHand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TrackedHand")
            .field("tracker", &self.tracker)
            .field("q_ref_rad", &self.follower.q_ref_rad)
            .field("target_m", &self.target_m)
            .finish_non_exhaustive()
    }
}

impl TrackedHand {
    /// The joint angles commanded [rad].
    pub fn q_ref_rad(&self) -> &[f64] {
        &self.follower.q_ref_rad
    }

    /// The hand target of the last tick, in the base frame [m].
    pub fn target_m(&self) -> Option<Vector3<f64>> {
        self.target_m
    }
}

impl CommandSource for TrackedHand {
    fn start_command(&self) -> Vec<f64> {
        self.follower.setup.home_lengths_m()
    }

    fn reset(&mut self) {
        self.follower.reset();
        self.target_m = None;
    }

    fn next_command(&mut self, _reading: &Reading<'_>) -> Vec<f64> {
        let calibration = *self.calibration.lock().unwrap_or_else(|e| e.into_inner());
        self.calibrated = calibration.is_some();
        let sample = self.tracker.latest();
        self.age_s = sample.map(|s| self.clock.now_s() - s.received_s);
        self.battery_fraction = sample.and_then(|s| s.battery_fraction);
        let fresh = self.age_s.is_some_and(|a| a <= MAX_POSE_AGE_S);
        if let (Some(c), Some(s), true) = (calibration, sample, fresh) {
            let target = c.apply(&s.pose);
            self.target_m = Some(target.position_m);
            self.follower
                .follow(&IkTarget::pose(target.position_m, &target.rotation));
        }
        self.follower.lengths_m()
    }

    fn status(&self) -> Option<SourceStatus> {
        let target = self
            .target_m
            .unwrap_or_else(|| self.follower.commanded_pose().position_m);
        let mut status = self.follower.status(&target);
        let counts = self.tracker.counts();
        let link = match self.age_s {
            None => "no pose yet".to_string(),
            Some(a) => format!("{} poses, last {:.0} ms ago", counts.received, a * 1000.0),
        };
        status.lines.insert(
            0,
            ("tracker".into(), format!("{}: {link}", self.tracker.name())),
        );
        if let Some(b) = self.battery_fraction {
            status
                .lines
                .insert(1, ("battery".into(), format!("{:.0} %", b * 100.0)));
        }
        if counts.rejected > 0 {
            status.lines.push((
                "refused".into(),
                format!(
                    "{} ({})",
                    counts.rejected,
                    counts.last_error.unwrap_or_default()
                ),
            ));
        }
        let stale = self.age_s.is_none_or(|a| a > MAX_POSE_AGE_S);
        if !self.calibrated {
            status.warning = Some(
                "tracker not calibrated: hold the controller at the robot's hand (home), turned as the hand is, and calibrate".into(),
            );
        } else if stale {
            status.warning = Some(match self.age_s {
                None => format!("no pose from {} yet: holding", self.tracker.name()),
                Some(a) => format!("tracker lost ({a:.1} s without a pose): holding"),
            });
        }
        Some(status)
    }
}

/// The OpenVR side of a VIVE controller, as pure conversions (the
/// `openvr` calls themselves are behind feature `vive`).
pub mod openvr_map {
    use super::{HandPose, Matrix3, TrackerButtons, Vector3};

    /// `k_EButton_ApplicationMenu`.
    pub const BUTTON_MENU: u32 = 1;
    /// `k_EButton_Grip`.
    pub const BUTTON_GRIP: u32 = 2;
    /// `k_EButton_SteamVR_Trigger` (`k_EButton_Axis1`).
    pub const BUTTON_TRIGGER: u32 = 33;

    /// The buttons of `VRControllerState_t::ulButtonPressed` (bit `1 << id`).
    pub fn buttons(pressed: u64) -> TrackerButtons {
        let bit = |id: u32| pressed & (1u64 << id) != 0;
        TrackerButtons {
            trigger: bit(BUTTON_TRIGGER),
            grip: bit(BUTTON_GRIP),
            menu: bit(BUTTON_MENU),
        }
    }

    /// A device pose, `HmdMatrix34_t::m` (row-major 3x4: rotation, then
    /// translation [m]) in OpenVR's standing frame (x right, y up, z toward
    /// the user), as a pose in a z-up frame (x forward, y left, z up), as
    /// ROS drivers give it; `None` for non-finite values.
    pub fn pose(m: &[[f32; 4]; 3]) -> Option<HandPose> {
        if !m.iter().flatten().all(|v| v.is_finite()) {
            return None;
        }
        // Rows: x' = -z, y' = -x, z' = y.
        let c = Matrix3::new(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        let r = Matrix3::from_fn(|i, j| f64::from(m[i][j]));
        let t = Vector3::new(f64::from(m[0][3]), f64::from(m[1][3]), f64::from(m[2][3]));
        Some(HandPose {
            position_m: c * t,
            rotation: c * r * c.transpose(),
        })
    }
}

pub mod replay;
#[cfg(feature = "vive")]
pub mod vive;

#[cfg(test)]
mod tests;
