//! Simulated persons at the simulated PR2's leader arm, for the station when
//! no one stands at the robot. Each one moves the leader (right) arm through
//! the simulator's scene commands (`leader Q1 .. Q7`), exactly where a
//! person's hands would put it, and the follower is then commanded as with
//! a real person: the mirror of the leader's *reported* angles
//! ([`MirrorFollower`]), through the safety filter. Both set the box's yaw
//! at the start of an episode (`yaw DEG`), as the experimenter turns the box
//! between demonstrations.
//!
//! - [`ScriptedPersonKind`] (`scripted`): the box-opening demonstrator of
//!   [`super::pr2_demo`] with its style as parameters.
//! - [`HandJogKind`] (`jog`): the keyboard moves the left hand in Cartesian
//!   steps; inverse kinematics turns the hand's target into the left arm's
//!   angles, mirrored onto the leader.

use std::sync::Arc;

use super::hand_jog::cm_text;
use super::mirror::{MirrorFollower, MirrorMap};
use super::pr2_demo::{BoxOpeningDemo, DemoStyle};
use super::{
    CommandSource, JogAxis, ParamSpec, Reading, SourceInfo, SourceKey, SourceKind, SourceStatus,
};
use crate::sim::box_scene::{BoxScene, SceneCommand, SceneParams};
use crate::sim::pr2::kinematics::{IkParams, Pr2Arms, Side};
use crate::sim::pr2::robot::leader_command;
use crate::sim::pr2::{mirrored, ArmJoints};

/// The device an episode of a simulated person records.
pub const PERSON_DEVICE: &str = "leader arm (simulated person)";

/// What both simulated persons need: the arms, the box's constants, the
/// mirror map, the home posture and the control period.
#[derive(Debug, Clone)]
pub struct PersonSetup {
    /// Both arms' kinematics.
    pub arms: Arc<Pr2Arms>,
    /// The table, box and lid (as the simulator has them).
    pub scene: SceneParams,
    /// The profile's mirror map.
    pub map: MirrorMap,
    /// The follower's home posture [rad].
    pub home_left: ArmJoints,
    /// Control period [s].
    pub period_s: f64,
}

impl PersonSetup {
    fn follower(&self) -> MirrorFollower {
        MirrorFollower::new(self.map.clone(), self.home_left.to_vec())
    }

    fn scene_at(&self, yaw_deg: f64) -> BoxScene {
        let mut scene = BoxScene::new(self.scene.clone());
        scene.command(&SceneCommand::Yaw(yaw_deg));
        scene
    }

    /// The scene commands that start an episode: the box turned (its lid
    /// shut) and the leader at rest.
    fn episode_start(&self, yaw_deg: f64) -> Vec<String> {
        vec![
            format!("yaw {yaw_deg}"),
            leader_command(&mirrored(&self.home_left)),
        ]
    }
}

fn yaw_param() -> ParamSpec {
    ParamSpec {
        key: "yaw_deg",
        aliases: &["yaw"],
        name: "box yaw",
        unit: "deg",
        min: -30.0,
        max: 30.0,
        step: 5.0,
        default: 0.0,
        decimals: 1,
        keys: (SourceKey::Char('y'), SourceKey::Char('Y')),
    }
}

/// The scripted person's parameters: speed, hesitation, approach height,
/// box yaw (the labels of an episode, as in `kata experiment pr2-box`).
pub fn scripted_params() -> Vec<ParamSpec> {
    vec![
        ParamSpec {
            key: "speed",
            aliases: &[],
            name: "speed",
            unit: "x",
            min: 0.6,
            max: 1.6,
            step: 0.1,
            default: 1.0,
            decimals: 2,
            keys: (SourceKey::Char('w'), SourceKey::Char('W')),
        },
        ParamSpec {
            key: "pause_s",
            aliases: &["pause"],
            name: "hesitation under the lip",
            unit: "s",
            min: 0.0,
            max: 3.0,
            step: 0.2,
            default: 0.0,
            decimals: 2,
            keys: (SourceKey::Char('h'), SourceKey::Char('H')),
        },
        ParamSpec {
            key: "approach_height_m",
            aliases: &["approach"],
            name: "approach height",
            unit: "m",
            min: 0.02,
            max: 0.12,
            step: 0.01,
            default: 0.06,
            decimals: 3,
            keys: (SourceKey::Char('a'), SourceKey::Char('A')),
        },
        yaw_param(),
    ]
}

/// The scripted box-opening person as a station source.
#[derive(Debug, Clone)]
pub struct ScriptedPersonKind {
    setup: PersonSetup,
    info: SourceInfo,
}

impl ScriptedPersonKind {
    /// The source for `setup`.
    pub fn new(setup: PersonSetup) -> Self {
        ScriptedPersonKind {
            setup,
            info: SourceInfo {
                name: "scripted",
                title: "scripted demonstrator at the leader arm",
                device: PERSON_DEVICE,
                params: scripted_params(),
                axes: Vec::new(),
                scripted: true,
            },
        }
    }
}

impl SourceKind for ScriptedPersonKind {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn build(&self, params: &[f64]) -> Box<dyn CommandSource> {
        let mut p = ScriptedPerson {
            setup: self.setup.clone(),
            follower: self.setup.follower(),
            style: DemoStyle::default(),
            yaw_deg: 0.0,
            demo: None,
            pending: Vec::new(),
        };
        p.set_params(params);
        p.reset();
        Box::new(p)
    }
}

/// One scripted person's episode.
struct ScriptedPerson {
    setup: PersonSetup,
    follower: MirrorFollower,
    style: DemoStyle,
    yaw_deg: f64,
    demo: Option<BoxOpeningDemo>,
    pending: Vec<String>,
}

impl CommandSource for ScriptedPerson {
    fn start_command(&self) -> Vec<f64> {
        self.follower.start().to_vec()
    }

    fn reset(&mut self) {
        self.follower.reset();
        self.demo = None;
        self.pending = self.setup.episode_start(self.yaw_deg);
    }

    /// `[speed, pause_s, approach_height_m, yaw_deg]` ([`scripted_params`]),
    /// for the next episode.
    fn set_params(&mut self, params: &[f64]) {
        let spec = scripted_params();
        let value = |i: usize| spec[i].snap(params.get(i).copied().unwrap_or(spec[i].default));
        self.style = DemoStyle {
            speed: value(0),
            pauses_s: [value(1), 0.0, 0.0, 0.0],
            approach_height_m: value(2),
            ..DemoStyle::default()
        };
        self.yaw_deg = value(3);
    }

    fn next_command(&mut self, reading: &Reading<'_>) -> Vec<f64> {
        let setup = &self.setup;
        let (style, yaw) = (&self.style, self.yaw_deg);
        let demo = self.demo.get_or_insert_with(|| {
            BoxOpeningDemo::new(
                setup.arms.clone(),
                &setup.scene_at(yaw),
                setup.home_left,
                style.clone(),
            )
        });
        let leader = demo.step(setup.period_s);
        self.pending.push(leader_command(&leader));
        self.follower.follow(reading)
    }

    fn scene_commands(&mut self) -> Vec<String> {
        std::mem::take(&mut self.pending)
    }
}

/// The hand jog's axes: forward/back (Up/Down), left/right (Left/Right),
/// up/down (`k`/`j`), 1 cm a press, in the robot's base frame.
pub fn hand_axes() -> Vec<JogAxis> {
    vec![
        JogAxis {
            name: "hand x (forward)",
            unit: "cm",
            step: 1.0,
            keys: (SourceKey::Down, SourceKey::Up),
        },
        JogAxis {
            name: "hand y (left)",
            unit: "cm",
            step: 1.0,
            keys: (SourceKey::Right, SourceKey::Left),
        },
        JogAxis {
            name: "hand z (up)",
            unit: "cm",
            step: 1.0,
            keys: (SourceKey::Char('j'), SourceKey::Char('k')),
        },
    ]
}

/// The keyboard jog of the leader's hand as a station source.
#[derive(Debug, Clone)]
pub struct HandJogKind {
    setup: PersonSetup,
    info: SourceInfo,
}

impl HandJogKind {
    /// The source for `setup`.
    pub fn new(setup: PersonSetup) -> Self {
        HandJogKind {
            setup,
            info: SourceInfo {
                name: "jog",
                title: "keyboard jog of the hand (IK, mirrored to the leader)",
                device: "keyboard",
                params: vec![yaw_param()],
                axes: hand_axes(),
                scripted: false,
            },
        }
    }
}

impl SourceKind for HandJogKind {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn build(&self, params: &[f64]) -> Box<dyn CommandSource> {
        let home_hand = self
            .setup
            .arms
            .tool_pose(Side::Left, &self.setup.home_left)
            .position;
        let mut j = HandJog {
            setup: self.setup.clone(),
            follower: self.setup.follower(),
            yaw_deg: 0.0,
            home_hand,
            target_m: home_hand,
            left: self.setup.home_left,
            pending: Vec::new(),
            ik_error_m: 0.0,
        };
        j.set_params(params);
        j.reset();
        Box::new(j)
    }
}

/// The hand jog: a Cartesian target for the left tool frame.
struct HandJog {
    setup: PersonSetup,
    follower: MirrorFollower,
    yaw_deg: f64,
    home_hand: [f64; 3],
    target_m: [f64; 3],
    left: ArmJoints,
    pending: Vec<String>,
    ik_error_m: f64,
}

/// How far the jogged hand may go from its rest position [m]: the arm's
/// reach around the box, so a held key cannot wind the target away.
const JOG_REACH_M: f64 = 0.6;

impl CommandSource for HandJog {
    fn start_command(&self) -> Vec<f64> {
        self.follower.start().to_vec()
    }

    fn reset(&mut self) {
        self.follower.reset();
        self.target_m = self.home_hand;
        self.left = self.setup.home_left;
        self.pending = self.setup.episode_start(self.yaw_deg);
    }

    /// `[yaw_deg]`, for the next episode.
    fn set_params(&mut self, params: &[f64]) {
        let spec = yaw_param();
        self.yaw_deg = spec.snap(params.first().copied().unwrap_or(spec.default));
    }

    /// `[x_cm, y_cm, z_cm]` ([`hand_axes`]).
    fn jog(&mut self, deltas: &[f64]) {
        let mut moved = false;
        for (k, d) in deltas.iter().take(3).enumerate() {
            if d.is_finite() && *d != 0.0 {
                let v = self.target_m[k] + d / 100.0;
                self.target_m[k] = v.clamp(
                    self.home_hand[k] - JOG_REACH_M,
                    self.home_hand[k] + JOG_REACH_M,
                );
                moved = true;
            }
        }
        if !moved {
            return;
        }
        let ik = IkParams {
            max_restarts: 0,
            max_iterations: 60,
            ..IkParams::default()
        };
        if let Ok(r) = self
            .setup
            .arms
            .solve_position_ik(Side::Left, self.target_m, &self.left, &ik)
        {
            self.left = r.q;
            self.ik_error_m = r.position_error_m;
            self.pending.push(leader_command(&mirrored(&self.left)));
        }
    }

    fn next_command(&mut self, reading: &Reading<'_>) -> Vec<f64> {
        self.follower.follow(reading)
    }

    fn scene_commands(&mut self) -> Vec<String> {
        std::mem::take(&mut self.pending)
    }

    /// The tool frame's target and how far the left arm's IK left it.
    fn status(&self) -> Option<SourceStatus> {
        let lines = vec![
            ("hand target".to_string(), cm_text(&self.target_m)),
            (
                "IK error".to_string(),
                format!("{:.1} mm", self.ik_error_m * 1000.0),
            ),
        ];
        let warning = (self.ik_error_m > JOG_TOLERANCE_M).then(|| {
            format!(
                "hand target out of reach: the closest pose is {:.0} mm away",
                self.ik_error_m * 1000.0
            )
        });
        Some(SourceStatus { lines, warning })
    }
}

/// IK error over which the jogged target counts as out of reach [m].
const JOG_TOLERANCE_M: f64 = 0.005;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::pr2::robot::Pr2Setup;
    use crate::sim::SimRobot;

    fn setup() -> (Pr2Setup, PersonSetup) {
        let profile = crate::robots::profile("pr2").unwrap();
        let sim = Pr2Setup::from_profile(&profile).unwrap();
        let person = PersonSetup {
            arms: sim.arms.clone(),
            scene: sim.params.scene.clone(),
            map: MirrorMap::from_profile(&profile).unwrap(),
            home_left: sim.params.rest_left,
            period_s: profile.control_period_s(),
        };
        (sim, person)
    }

    /// Run `source` on a simulated PR2 for `ticks`, the way the station's
    /// control loop does: read, command, scene commands, one period.
    fn drive(sim: &Pr2Setup, source: &mut dyn CommandSource, ticks: usize) -> f64 {
        let mut robot = sim.robot(None);
        let mut most_open = 0.0f64;
        let start = source.start_command();
        robot.apply(&start);
        for text in source.scene_commands() {
            robot.scene_command(&text).unwrap();
        }
        for _ in 0..ticks {
            let (state, observed) = (robot.measure(), robot.observe());
            let u = source.next_command(&Reading {
                state: &state,
                observed: &observed,
            });
            for text in source.scene_commands() {
                robot.scene_command(&text).unwrap();
            }
            robot.apply(&u);
            robot.advance(0.2);
            most_open = most_open.max(robot.probes()[0].1);
        }
        most_open
    }

    #[test]
    fn the_scripted_person_opens_the_box_through_the_mirror() {
        let (sim, person) = setup();
        let kind = ScriptedPersonKind::new(person);
        let mut values = kind.info().defaults();
        values[3] = 15.0;
        let mut src = kind.build(&values);
        assert!(src.scene_commands().iter().any(|c| c == "yaw 15"));
        src.reset();
        let most_open = drive(&sim, src.as_mut(), 100);
        assert!(most_open > std::f64::consts::FRAC_PI_2, "{most_open}");
        let labels = kind.info().labels(&values);
        assert!(labels.contains(&("yaw_deg".into(), "15".into())));
    }

    #[test]
    fn the_hand_jog_moves_the_follower_through_the_leader() {
        let (sim, person) = setup();
        let kind = HandJogKind::new(person.clone());
        let mut src = kind.build(&[0.0]);
        let hand0 = person
            .arms
            .tool_pose(Side::Left, &person.home_left)
            .position;
        let mut robot = sim.robot(None);
        for text in src.scene_commands() {
            robot.scene_command(&text).unwrap();
        }
        for _ in 0..5 {
            src.jog(&[2.0, 0.0, 0.0]);
        }
        for _ in 0..20 {
            for text in src.scene_commands() {
                robot.scene_command(&text).unwrap();
            }
            let (state, observed) = (robot.measure(), robot.observe());
            let u = src.next_command(&Reading {
                state: &state,
                observed: &observed,
            });
            robot.apply(&u);
            robot.advance(0.2);
        }
        let left: ArmJoints = std::array::from_fn(|i| robot.observe()[i]);
        let hand = person.arms.tool_pose(Side::Left, &left).position;
        assert!(
            (hand[0] - hand0[0] - 0.10).abs() < 0.01,
            "hand moved {:.3} m forward",
            hand[0] - hand0[0]
        );
        assert!((hand[2] - hand0[2]).abs() < 0.01);
        let status = src.status().unwrap();
        assert!(status.warning.is_none(), "{status:?}");
        assert_eq!(status.lines[0].0, "hand target");
        // 60 cm up and forward of rest is beyond the arm: flagged.
        for _ in 0..30 {
            src.jog(&[2.0, 0.0, 2.0]);
        }
        let warning = src.status().unwrap().warning.unwrap();
        assert!(warning.contains("out of reach"), "{warning}");
    }
}
