//! The 6-DOF hand-target jog of a muscle-driven arm: keys move a target
//! pose for the hand in the robot's base frame (position and orientation),
//! inverse kinematics ([`super::ik`]) turns it into joint angles, at most a
//! bounded step a tick, warm-started from the last solution, and the body
//! image (the learned one where trained, else the nominal map) turns those
//! into the muscle lengths to command, `l_ref = h(theta_ref, f_ref)`.

use std::sync::Arc;

use k::nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use super::ik::{ChainIk, HandPose, IkSolution, IkTarget};
use super::{CommandSource, JogAxis, Reading, SourceInfo, SourceKey, SourceKind, SourceStatus};
use crate::model::body_image::BodyImage;
use crate::sim::musculo::BodyParams;

/// What the jog needs of the robot: the solver, the body image and where
/// it rests.
#[derive(Debug, Clone)]
pub struct HandJogSetup {
    /// Inverse kinematics of the arm's chain to its hand point.
    pub ik: ChainIk,
    /// The body whose nominal moment arms are the body image.
    pub body: BodyParams,
    /// The posture the arm homes to and the jog starts from [rad].
    pub home_rad: Vec<f64>,
    /// Every muscle's tension the body image is asked for, `f_ref` [N].
    pub f_ref_n: f64,
    /// The learned body image, when one is trained; else the nominal map
    /// of [`HandJogSetup::body`].
    pub learned: Option<Arc<BodyImage>>,
}

impl HandJogSetup {
    /// The muscle lengths of joint angles `q_rad` [m]: `h(q, f_ref)` by the
    /// learned body image, or by the nominal map without one (or should the
    /// learned one fail on these inputs).
    pub fn lengths_m(&self, q_rad: &[f64]) -> Vec<f64> {
        self.learned
            .as_ref()
            .and_then(|h| h.lengths_at_tension_m(q_rad, self.f_ref_n).ok())
            .unwrap_or_else(|| self.body.nominal_lengths_m(q_rad, self.f_ref_n))
    }

    /// The hand's pose in the home posture (where every hand target
    /// starts, and where a tracker is calibrated).
    pub fn home_pose(&self) -> HandPose {
        self.ik.hand_pose(&self.home_rad)
    }

    /// The muscle lengths of the home posture [m]: what a hand source
    /// starts with and the arm homes to.
    pub fn home_lengths_m(&self) -> Vec<f64> {
        self.lengths_m(&self.home_rad)
    }
}

/// The jog's axes: the hand target's x (Down/Up), y (Right/Left), z
/// (`j`/`k`) 1 cm a press, and its roll (`u`/`i`), pitch (`h`/`m`) and yaw
/// (`b`/`w`) about the base frame's axes, 5 deg a press.
pub fn hand_target_axes() -> Vec<JogAxis> {
    let axis = |name, unit, step, keys| JogAxis {
        name,
        unit,
        step,
        keys,
    };
    vec![
        axis(
            "hand x (forward)",
            "cm",
            1.0,
            (SourceKey::Down, SourceKey::Up),
        ),
        axis(
            "hand y (left)",
            "cm",
            1.0,
            (SourceKey::Right, SourceKey::Left),
        ),
        axis(
            "hand z (up)",
            "cm",
            1.0,
            (SourceKey::Char('j'), SourceKey::Char('k')),
        ),
        axis(
            "hand roll",
            "deg",
            5.0,
            (SourceKey::Char('u'), SourceKey::Char('i')),
        ),
        axis(
            "hand pitch",
            "deg",
            5.0,
            (SourceKey::Char('h'), SourceKey::Char('m')),
        ),
        axis(
            "hand yaw",
            "deg",
            5.0,
            (SourceKey::Char('b'), SourceKey::Char('w')),
        ),
    ]
}

/// How far the target may go from the home hand position [m], so a held
/// key cannot wind it away.
const JOG_REACH_M: f64 = 0.7;

/// The hand-target jog as a station source.
#[derive(Debug, Clone)]
pub struct HandJogKind {
    setup: Arc<HandJogSetup>,
    info: SourceInfo,
}

impl HandJogKind {
    /// The source for `setup`.
    pub fn new(setup: HandJogSetup) -> Self {
        HandJogKind {
            setup: Arc::new(setup),
            info: SourceInfo {
                name: "jog",
                title: "keyboard jog of the hand (IK and body image)",
                device: "keyboard",
                params: Vec::new(),
                axes: hand_target_axes(),
                scripted: false,
            },
        }
    }
}

impl SourceKind for HandJogKind {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn build(&self, _params: &[f64]) -> Box<dyn CommandSource> {
        Box::new(HandTargetJog::new(self.setup.clone()))
    }
}

/// The joint angles and muscle lengths that follow a hand target through
/// inverse kinematics (warm-started, a bounded step a tick) and the body
/// image: the part every hand-target source shares (keyboard jog, tracker).
#[derive(Debug, Clone)]
pub struct HandFollower {
    /// The robot's solver, body image and home.
    pub setup: Arc<HandJogSetup>,
    /// The joint angles commanded, the last IK solution [rad].
    pub q_ref_rad: Vec<f64>,
    /// The last solve, if any.
    pub last: Option<IkSolution>,
}

impl HandFollower {
    /// At home, nothing solved yet.
    pub fn new(setup: Arc<HandJogSetup>) -> Self {
        HandFollower {
            q_ref_rad: setup.home_rad.clone(),
            last: None,
            setup,
        }
    }

    /// The hand's pose at the commanded joint angles.
    pub fn commanded_pose(&self) -> HandPose {
        self.setup.ik.hand_pose(&self.q_ref_rad)
    }

    /// Back home, nothing solved.
    pub fn reset(&mut self) {
        self.q_ref_rad.clone_from(&self.setup.home_rad);
        self.last = None;
    }

    /// Solve toward `target` from the last solution (a bounded step) and
    /// keep it.
    pub fn follow(&mut self, target: &IkTarget) -> &IkSolution {
        let sol = self.setup.ik.solve(target, &self.q_ref_rad);
        self.q_ref_rad.clone_from(&sol.q_rad);
        self.last.insert(sol)
    }

    /// The muscle lengths of the commanded joint angles [m].
    pub fn lengths_m(&self) -> Vec<f64> {
        self.setup.lengths_m(&self.q_ref_rad)
    }

    /// The hand target `target_m` [m] and how the last solve reached it:
    /// status lines, and a warning when it did not.
    pub fn status(&self, target_m: &Vector3<f64>) -> SourceStatus {
        let mut lines = vec![
            ("hand target".to_string(), cm_text(target_m.as_slice())),
            (
                "hand reached".to_string(),
                cm_text(self.commanded_pose().position_m.as_slice()),
            ),
        ];
        let mut warning = None;
        if let Some(sol) = &self.last {
            lines.push((
                "IK error".into(),
                format!(
                    "{:.1} mm, {:.1} deg",
                    sol.position_error_m * 1000.0,
                    sol.orientation_error_rad.to_degrees()
                ),
            ));
            let state = if sol.reached {
                "reached"
            } else if sol.step_limited {
                "following (step-limited)"
            } else {
                "out of reach: closest pose"
            };
            lines.push(("IK".into(), state.into()));
            if !sol.reached && !sol.step_limited {
                warning = Some(format!(
                    "hand target out of reach: holding the closest pose, {:.0} mm away",
                    sol.position_error_m * 1000.0
                ));
            }
        }
        SourceStatus { lines, warning }
    }
}

/// A position [m] as the Capture tab shows it, `+26.3 +1.5 -15.4 cm`.
pub fn cm_text(position_m: &[f64]) -> String {
    let cm: Vec<String> = position_m
        .iter()
        .map(|v| format!("{:+.1}", v * 100.0))
        .collect();
    format!("{} cm", cm.join(" "))
}

/// A target pose moved by keys and the joint angles that follow it.
#[derive(Debug, Clone)]
pub struct HandTargetJog {
    follower: HandFollower,
    home_m: Vector3<f64>,
    home_rotation: Matrix3<f64>,
    /// The hand target's position in the base frame [m].
    pub target_m: Vector3<f64>,
    /// The hand target's orientation.
    pub target_rotation: Matrix3<f64>,
}

impl HandTargetJog {
    /// At home: the target where the hand is in the home posture.
    pub fn new(setup: Arc<HandJogSetup>) -> Self {
        let home = setup.home_pose();
        let follower = HandFollower::new(setup);
        HandTargetJog {
            follower,
            home_m: home.position_m,
            home_rotation: home.rotation,
            target_m: home.position_m,
            target_rotation: home.rotation,
        }
    }

    /// The joint angles commanded, the last IK solution [rad].
    pub fn q_ref_rad(&self) -> &[f64] {
        &self.follower.q_ref_rad
    }

    /// The last solve, if any.
    pub fn last(&self) -> Option<&IkSolution> {
        self.follower.last.as_ref()
    }

    /// Move the target by `[x_cm, y_cm, z_cm, roll_deg, pitch_deg,
    /// yaw_deg]` (missing or non-finite values: no change).
    pub fn move_target(&mut self, deltas: &[f64]) {
        let d = |k: usize| {
            deltas
                .get(k)
                .copied()
                .filter(|v| v.is_finite())
                .unwrap_or(0.0)
        };
        for k in 0..3 {
            let v = self.target_m[k] + d(k) / 100.0;
            self.target_m[k] = v.clamp(self.home_m[k] - JOG_REACH_M, self.home_m[k] + JOG_REACH_M);
        }
        for (k, axis) in [Vector3::x(), Vector3::y(), Vector3::z()]
            .into_iter()
            .enumerate()
        {
            let angle = d(3 + k).to_radians();
            if angle != 0.0 {
                let turn = Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle);
                self.target_rotation = turn.into_inner() * self.target_rotation;
            }
        }
    }

    /// One tick: solve toward the target from the last solution (a bounded
    /// step) and return it.
    pub fn solve(&mut self) -> &IkSolution {
        let target = IkTarget::pose(self.target_m, &self.target_rotation);
        self.follower.follow(&target)
    }
}

impl CommandSource for HandTargetJog {
    fn start_command(&self) -> Vec<f64> {
        self.follower.setup.home_lengths_m()
    }

    fn reset(&mut self) {
        self.target_m = self.home_m;
        self.target_rotation = self.home_rotation;
        self.follower.reset();
    }

    /// `[x_cm, y_cm, z_cm, roll_deg, pitch_deg, yaw_deg]` ([`hand_target_axes`]).
    fn jog(&mut self, deltas: &[f64]) {
        self.move_target(deltas);
    }

    fn next_command(&mut self, _reading: &Reading<'_>) -> Vec<f64> {
        self.solve();
        self.follower.lengths_m()
    }

    fn status(&self) -> Option<SourceStatus> {
        Some(self.follower.status(&self.target_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robots::musashi::hand_jog_setup;
    use crate::sim::musashi::robot::MusashiSetup;
    use crate::sim::SimRobot;

    fn setup() -> (MusashiSetup, HandJogSetup) {
        let profile = crate::robots::profile("musashilarm").unwrap();
        let sim = MusashiSetup::from_profile(&profile).unwrap();
        let jog = hand_jog_setup(&sim);
        (sim, jog)
    }

    #[test]
    fn jogging_moves_the_target_and_the_arm_follows_through_ik_and_the_body_image() {
        let (sim, setup) = setup();
        let mut robot = sim.robot(None);
        let mut jog = HandTargetJog::new(Arc::new(setup));
        robot.apply(&jog.start_command());
        robot.advance(3.0);
        let start = robot.sim().hand_m();
        // 8 cm forward and 5 cm up, a press a tick.
        for tick in 0..30 {
            if tick < 8 {
                jog.jog(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
            }
            if tick < 5 {
                jog.jog(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
            }
            let u = jog.next_command(&Reading::default());
            assert_eq!(u.len(), 18);
            robot.apply(&u);
            robot.advance(0.2);
        }
        let sol = jog.last().cloned().unwrap();
        assert!(sol.reached, "{sol:?}");
        let end = robot.sim().hand_m();
        let (dx, dz) = (end[0] - start[0], end[2] - start[2]);
        // The body image ignores gravity and the build errors: the hand goes
        // the right way, most of the way.
        assert!((0.04..0.12).contains(&dx), "dx {dx}");
        assert!((0.02..0.09).contains(&dz), "dz {dz}");
    }

    #[test]
    fn turning_the_target_turns_the_ik_solution_and_reset_goes_home() {
        let (_, setup) = setup();
        let home = setup.home_rad.clone();
        let mut jog = HandTargetJog::new(Arc::new(setup));
        for _ in 0..4 {
            jog.jog(&[0.0, 0.0, 0.0, 0.0, 5.0, 0.0]);
        }
        for _ in 0..10 {
            jog.next_command(&Reading::default());
        }
        let sol = jog.last().cloned().unwrap();
        assert!(sol.reached, "{sol:?}");
        let turned = sol
            .q_rad
            .iter()
            .zip(&home)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            turned > 0.1,
            "the arm should turn the hand: {:?}",
            sol.q_rad
        );
        jog.reset();
        assert_eq!(jog.q_ref_rad(), home);
        assert!(jog.last().is_none());
    }
}
