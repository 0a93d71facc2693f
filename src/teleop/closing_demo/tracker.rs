//! The scripted box-closing demonstrator holding a tracker: the same
//! [`ClosingHand`] as the station's scripted source, but carried the way a
//! person's VIVE controller carries a hand, so that a demonstration goes
//! through the whole capture path: a pose stream at the tracker's own rate
//! (90 Hz), in the tracker's own frame, with the hand's physiological
//! tremor, a calibration held at the robot's hand, then the tracked hand's
//! inverse kinematics and body image at the control rate.

use std::sync::Arc;

use k::nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::ClosingHand;
use crate::sim::box_scene::SceneParams;
use crate::teleop::ik::HandPose;
use crate::teleop::tracker::{Calibration, PoseSlot, TrackerButtons, TrackerSample};

/// A VIVE controller's pose rate [Hz].
pub const TRACKER_RATE_HZ: f64 = 90.0;

/// The hand's physiological tremor: a few sinusoids of 8-12 Hz per axis,
/// about this large in all [m].
pub const TREMOR_M: f64 = 0.0015;

/// The tracker's own jitter on each pose, per axis (std) [m].
pub const JITTER_M: f64 = 0.0003;

/// The hand's rotational tremor, per axis [rad].
pub const TREMOR_RAD: f64 = 0.004;

/// One tremor sinusoid: amplitude [m or rad], frequency [Hz], phase [rad].
#[derive(Debug, Clone, Copy)]
struct Wave {
    amplitude: f64,
    frequency_hz: f64,
    phase_rad: f64,
}

/// A person's tremor on six axes (three of position, three of rotation).
#[derive(Debug, Clone)]
struct Tremor {
    waves: [[Wave; 3]; 6],
    jitter: ChaCha8Rng,
}

impl Tremor {
    fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let waves = std::array::from_fn(|axis| {
            let size = if axis < 3 { TREMOR_M } else { TREMOR_RAD };
            std::array::from_fn(|_| Wave {
                amplitude: size / 3.0 * rng.random_range(0.5..1.5),
                frequency_hz: rng.random_range(8.0..12.0),
                phase_rad: rng.random_range(0.0..std::f64::consts::TAU),
            })
        });
        Tremor { waves, jitter: rng }
    }

    /// The offset at time `t_s`: position [m] and rotation vector [rad].
    fn at(&mut self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let mut v = [0.0; 6];
        for (axis, waves) in self.waves.iter().enumerate() {
            v[axis] = waves
                .iter()
                .map(|w| {
                    w.amplitude * (std::f64::consts::TAU * w.frequency_hz * t_s + w.phase_rad).sin()
                })
                .sum();
        }
        let jitter = Vector3::from_fn(|_, _| self.jitter.random_range(-1.0..1.0) * JITTER_M);
        (
            Vector3::new(v[0], v[1], v[2]) + jitter,
            Vector3::new(v[3], v[4], v[5]),
        )
    }
}

/// Where a tracker's frame sits in the robot's base when nobody has said:
/// a SteamVR room frame (y up) turned 30 deg about the vertical, its origin
/// on the floor 1.5 m in front of the robot and 0.4 m to its right.
pub fn room_frame() -> Calibration {
    // Tracker axes in the base frame: x_t, y_t (up), z_t.
    let yaw = 30f64.to_radians();
    let up = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner() * up;
    Calibration {
        rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
        translation_m: [1.5, -0.4, -0.9],
    }
}

/// A person holding a tracker and closing the box: each control tick they
/// look at the robot's hand and move the controller toward the next target
/// over the tick, its poses at [`TRACKER_RATE_HZ`] going into `slot`.
#[derive(Debug)]
pub struct ScriptedTracker {
    hand: ClosingHand,
    slot: Arc<PoseSlot>,
    base_from_tracker: Calibration,
    tremor: Tremor,
    last_target_m: Vector3<f64>,
    last_sample_s: Option<f64>,
    battery_fraction: f64,
}

impl ScriptedTracker {
    /// A person at `home` (the robot's hand pose at home), the tracker's
    /// frame at `base_from_tracker` in the robot's base, its poses into
    /// `slot`; the tremor seeded by `seed`.
    pub fn new(
        home: &HandPose,
        slot: Arc<PoseSlot>,
        base_from_tracker: Calibration,
        seed: u64,
    ) -> Self {
        ScriptedTracker {
            hand: ClosingHand::new(home),
            slot,
            base_from_tracker,
            tremor: Tremor::new(seed),
            last_target_m: home.position_m,
            last_sample_s: None,
            battery_fraction: 0.95,
        }
    }

    /// The demonstration's hand.
    pub fn hand(&self) -> &ClosingHand {
        &self.hand
    }

    /// Start a demonstration at the box of `scene` turned to `yaw_deg` at
    /// `speed`, from home.
    pub fn start(&mut self, scene: &SceneParams, yaw_deg: f64, speed: f64) {
        self.hand.start(scene, yaw_deg, speed);
        self.last_target_m = self.hand.target_m();
    }

    /// The controller held still, with the hand's tremor, at `pose` (in the
    /// base frame) from `from_s` until `to_s` on the station's clock: how
    /// it is held at the robot's hand for the calibration.
    pub fn hold(&mut self, pose: &HandPose, from_s: f64, to_s: f64) {
        self.last_target_m = pose.position_m;
        self.stream(from_s, to_s, |_| pose.position_m, &pose.rotation.clone());
    }

    /// One control tick ending at `now_s`: the person sees the robot's
    /// hand at `hand_m` (`None`: not seen), takes the next target and moves
    /// the controller there over the `period_s` before `now_s`.
    pub fn tick(&mut self, hand_m: Option<Vector3<f64>>, now_s: f64, period_s: f64) {
        let from = self.last_target_m;
        let to = self.hand.next_target_m(hand_m);
        self.last_target_m = to;
        let start_s = now_s - period_s;
        let rotation = self.hand.rotation;
        self.stream(
            start_s,
            now_s,
            |t| from + (to - from) * ((t - start_s) / period_s).clamp(0.0, 1.0),
            &rotation,
        );
    }

    /// Poses at the tracker's rate in `(from_s, to_s]`, each at `at(t)`
    /// turned as `rotation`, with tremor, in the tracker's frame.
    fn stream(
        &mut self,
        from_s: f64,
        to_s: f64,
        at: impl Fn(f64) -> Vector3<f64>,
        rotation: &Matrix3<f64>,
    ) {
        let dt = 1.0 / TRACKER_RATE_HZ;
        let mut t = self.last_sample_s.map_or(from_s, |s| s.max(from_s - dt)) + dt;
        while t <= to_s + 1e-9 {
            let (dp, dr) = self.tremor.at(t);
            let turned = Rotation3::new(dr).into_inner() * rotation;
            let in_base = HandPose {
                position_m: at(t) + dp,
                rotation: turned,
            };
            self.slot.put(TrackerSample {
                pose: self.base_from_tracker.to_tracker(&in_base),
                received_s: t,
                buttons: Some(TrackerButtons::default()),
                battery_fraction: Some(self.battery_fraction),
            });
            // A controller's charge lasts some hours.
            self.battery_fraction = (self.battery_fraction - dt / 20_000.0).max(0.0);
            self.last_sample_s = Some(t);
            t += dt;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::tracker::PoseSource;

    /// The most the tremor and jitter can put a pose off its target: three
    /// axes of at most 1.5 x TREMOR_M of waves and JITTER_M each [m].
    const MOST_OFF_M: f64 = 1.8 * (1.5 * TREMOR_M + JITTER_M);

    fn home() -> HandPose {
        HandPose {
            position_m: Vector3::new(0.3, 0.1, -0.2),
            rotation: Rotation3::from_euler_angles(0.1, -0.4, 0.3).into_inner(),
        }
    }

    /// Held at the hand, the stream comes at 90 Hz in the room's frame;
    /// its calibration puts it back at the hand within the tremor.
    #[test]
    fn a_held_controller_streams_at_its_rate_and_calibrates_to_the_hand() {
        let slot = Arc::new(PoseSlot::new("scripted"));
        let mut person = ScriptedTracker::new(&home(), slot.clone(), room_frame(), 4);
        person.hold(&home(), 0.0, 1.0);
        assert_eq!(slot.counts().received, 90);
        let s = slot.latest().unwrap();
        assert!((s.received_s - 1.0).abs() < 1e-9, "{}", s.received_s);
        // In the tracker's frame the hand is far from where it is in the base.
        assert!((s.pose.position_m - home().position_m).norm() > 0.5);
        let c = Calibration::from_pair(&s.pose, &home());
        let back = room_frame().apply(&s.pose);
        assert!((back.position_m - home().position_m).norm() < MOST_OFF_M);
        // The calibration found on one pose maps the next ones near the hand.
        person.hold(&home(), 1.0, 1.5);
        let next = c.apply(&slot.latest().unwrap().pose);
        assert!((next.position_m - home().position_m).norm() < 0.01);
    }

    /// Over a tick the controller moves from the last target to the next,
    /// and no pose is sent twice for the same instant.
    #[test]
    fn a_tick_moves_the_controller_to_the_next_target_without_repeating_poses() {
        let slot = Arc::new(PoseSlot::new("scripted"));
        let mut person = ScriptedTracker::new(&home(), slot.clone(), room_frame(), 5);
        let scene = SceneParams::default();
        person.start(&scene, 10.0, 1.0);
        person.hold(&home(), 0.0, 0.2);
        let before = slot.counts().received;
        person.tick(Some(home().position_m), 0.4, 0.2);
        assert_eq!(slot.counts().received - before, 18);
        let latest = room_frame().apply(&slot.latest().unwrap().pose);
        let target = person.hand().target_m();
        assert!((latest.position_m - target).norm() < MOST_OFF_M);
        assert!((target - home().position_m).norm() > 0.005);
    }
}
