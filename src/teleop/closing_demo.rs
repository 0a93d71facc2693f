//! The scripted box-closing demonstrator of a muscle-driven arm, for the
//! station when no one holds the tracker: a hand-pose stream as a VIVE
//! would give it (with tremor) goes through the same inverse kinematics and
//! body image as a person's. It turns the box (`yaw DEG`, which opens the
//! lid), brings the hand to the open lid's face on the arm's side, pushes
//! it along its arc back over the vertical, so it falls shut, and
//! withdraws home. Like a person watching the arm, it corrects its target
//! by where the hand really is (the arm sags under gravity and the body
//! image is not exact).

use std::sync::Arc;

use k::nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::hand_jog::{HandFollower, HandJogSetup};
use super::ik::{HandPose, IkTarget};
use super::{CommandSource, ParamSpec, Reading, SourceInfo, SourceKey, SourceKind, SourceStatus};
use crate::sim::box_scene::{BoxScene, SceneCommand, SceneParams};
use crate::sim::musculo::layout::BodyLayout;

pub mod tracker;

/// The device an episode of the scripted demonstrator records.
pub const DEMO_DEVICE: &str = "hand tracker (scripted demonstrator)";

/// Gain of the demonstrator's correction of its target by the hand's
/// position error, per tick [1].
const CORRECTION_GAIN: f64 = 0.25;

/// Largest correction of the target [m].
const MAX_CORRECTION_M: f64 = 0.1;

/// The scripted demonstrator's parameters: speed and box yaw.
pub fn closing_params() -> Vec<ParamSpec> {
    vec![
        ParamSpec {
            key: "speed",
            aliases: &[],
            name: "speed",
            unit: "",
            // Past 1.3 the hand outruns the lid at some yaws and slips off it.
            min: 0.5,
            max: 1.3,
            step: 0.1,
            default: 1.0,
            decimals: 2,
            keys: (SourceKey::Char('b'), SourceKey::Char('w')),
        },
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
        },
    ]
}

/// One demonstration's plan: hand positions, one per tick.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosingPlan {
    /// The hand's planned position at each tick [m].
    pub points_m: Vec<Vector3<f64>>,
}

impl ClosingPlan {
    /// The plan at box `scene` (its lid open) from the home hand position
    /// `home_m` at `speed` (1: the paper-like pace, about 8 s).
    pub fn new(scene: &BoxScene, home_m: Vector3<f64>, speed: f64) -> ClosingPlan {
        let speed = speed.clamp(0.1, 10.0);
        let h = scene.hinge_box_m();
        // Near the lid's edge, where a hand catches it, with room for the
        // arm's sag before it slips off the band.
        let radius = 0.88 * scene.lid_length_m();
        let on_arc = |angle: f64| -> Vector3<f64> {
            Vector3::from(scene.to_world([
                h[0] - radius * angle.cos(),
                0.0,
                h[2] + radius * angle.sin(),
            ]))
        };
        let ticks = |n: f64| ((n / speed).round() as usize).max(1);
        let mut points = Vec::new();
        let go = |from: Vector3<f64>, to: Vector3<f64>, n: usize, points: &mut Vec<_>| {
            for k in 1..=n {
                points.push(from + (to - from) * (k as f64 / n as f64));
            }
        };
        // To the lid's face on the arm's side, a little off it.
        let start = scene.lid_rad() + 0.25;
        go(home_m, on_arc(start), ticks(10.0), &mut points);
        // Along its arc, back over the vertical.
        let mut angle = start;
        while angle > 0.9 {
            let from = on_arc(angle);
            angle -= 0.06 * speed;
            go(from, on_arc(angle), 1, &mut points);
        }
        // Hold a moment, then home.
        let last = *points.last().unwrap_or(&home_m);
        go(last, last, ticks(3.0).max(2), &mut points);
        go(last, home_m, ticks(10.0), &mut points);
        ClosingPlan { points_m: points }
    }
}

/// What the demonstrator needs: the capture path, where the hand is in
/// the readings, the box's constants.
#[derive(Debug, Clone)]
pub struct ClosingSetup {
    /// IK and the body image (the same as a person's tracker goes through).
    pub jog: Arc<HandJogSetup>,
    /// Where the joint angles are in a reading.
    pub layout: BodyLayout,
    /// The table, box and lid.
    pub scene: SceneParams,
}

/// The scripted demonstrator as a station source.
#[derive(Debug, Clone)]
pub struct ScriptedClosingKind {
    setup: Arc<ClosingSetup>,
    info: SourceInfo,
}

impl ScriptedClosingKind {
    /// The source for `setup`.
    pub fn new(setup: ClosingSetup) -> Self {
        ScriptedClosingKind {
            setup: Arc::new(setup),
            info: SourceInfo {
                name: "scripted",
                title: "scripted demonstrator (a tracker's pose stream, IK and body image)",
                device: DEMO_DEVICE,
                params: closing_params(),
                axes: Vec::new(),
                scripted: true,
            },
        }
    }
}

impl SourceKind for ScriptedClosingKind {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn build(&self, params: &[f64]) -> Box<dyn CommandSource> {
        let mut s = ScriptedClosing::new(self.setup.clone());
        s.set_params(params);
        s.reset();
        Box::new(s)
    }
}

/// The scripted demonstrator's hand, whatever carries it to the arm (the
/// station's source here, a tracker's pose stream in `closing_demo::tracker`):
/// one demonstration's plan and the correction of its target by where the
/// robot's hand really is, a hand target per tick in the base frame.
#[derive(Debug, Clone)]
pub struct ClosingHand {
    plan: ClosingPlan,
    tick: usize,
    correction_m: Vector3<f64>,
    last_plan_m: Vector3<f64>,
    home_m: Vector3<f64>,
    /// The hand's orientation throughout: the home pose's.
    pub rotation: Matrix3<f64>,
}

impl ClosingHand {
    /// A hand resting at `home`, with no plan yet.
    pub fn new(home: &HandPose) -> Self {
        ClosingHand {
            plan: ClosingPlan {
                points_m: Vec::new(),
            },
            tick: 0,
            correction_m: Vector3::zeros(),
            last_plan_m: home.position_m,
            home_m: home.position_m,
            rotation: home.rotation,
        }
    }

    /// Plan a demonstration at the box of `scene` turned to `yaw_deg` (its
    /// lid open) at `speed`, from home.
    pub fn start(&mut self, scene: &SceneParams, yaw_deg: f64, speed: f64) {
        let mut scene = BoxScene::new(scene.clone());
        scene.command(&SceneCommand::Yaw(yaw_deg));
        scene.command(&SceneCommand::Open);
        self.plan = ClosingPlan::new(&scene, self.home_m, speed);
        self.tick = 0;
        self.correction_m = Vector3::zeros();
        self.last_plan_m = self.home_m;
    }

    /// The next tick's target [m]: the plan's next point, corrected by how
    /// far the hand, seen at `hand_m` (`None`: not seen this tick), is off
    /// the last one. Home once the plan has run out.
    pub fn next_target_m(&mut self, hand_m: Option<Vector3<f64>>) -> Vector3<f64> {
        if let Some(hand) = hand_m {
            self.correction_m += CORRECTION_GAIN * (self.last_plan_m - hand);
            self.correction_m = self
                .correction_m
                .map(|v| v.clamp(-MAX_CORRECTION_M, MAX_CORRECTION_M));
        }
        let plan = self
            .plan
            .points_m
            .get(self.tick)
            .copied()
            .unwrap_or(self.home_m);
        self.tick += 1;
        self.last_plan_m = plan;
        self.target_m()
    }

    /// The target of the last tick [m].
    pub fn target_m(&self) -> Vector3<f64> {
        self.last_plan_m + self.correction_m
    }

    /// Whether the plan has run out (the hand is home).
    pub fn is_done(&self) -> bool {
        self.tick >= self.plan.points_m.len()
    }
}

/// One scripted demonstration in progress.
#[derive(Debug, Clone)]
pub struct ScriptedClosing {
    setup: Arc<ClosingSetup>,
    speed: f64,
    yaw_deg: f64,
    hand: ClosingHand,
    follower: HandFollower,
    tremor: ChaCha8Rng,
    pending: Vec<String>,
}

impl ScriptedClosing {
    fn new(setup: Arc<ClosingSetup>) -> Self {
        ScriptedClosing {
            speed: 1.0,
            yaw_deg: 0.0,
            hand: ClosingHand::new(&setup.jog.home_pose()),
            follower: HandFollower::new(setup.jog.clone()),
            tremor: ChaCha8Rng::seed_from_u64(0),
            pending: Vec::new(),
            setup,
        }
    }

    /// Whether the plan has run out (the hand is home).
    pub fn is_done(&self) -> bool {
        self.hand.is_done()
    }
}

impl CommandSource for ScriptedClosing {
    fn start_command(&self) -> Vec<f64> {
        self.setup.jog.home_lengths_m()
    }

    fn reset(&mut self) {
        self.hand.start(&self.setup.scene, self.yaw_deg, self.speed);
        self.follower.reset();
        // The tremor differs between styles, the same for the same style.
        self.tremor = ChaCha8Rng::seed_from_u64(
            (self.speed * 1000.0) as u64 ^ (self.yaw_deg * 10.0) as i64 as u64,
        );
        self.pending = vec![format!("yaw {}", self.yaw_deg)];
    }

    /// `[speed, yaw_deg]` ([`closing_params`]), for the next episode.
    fn set_params(&mut self, params: &[f64]) {
        let specs = closing_params();
        let value = |i: usize| specs[i].snap(params.get(i).copied().unwrap_or(specs[i].default));
        self.speed = value(0);
        self.yaw_deg = value(1);
    }

    fn next_command(&mut self, reading: &Reading<'_>) -> Vec<f64> {
        let (theta, _) = self.setup.layout.read(reading.state, reading.observed);
        let seen = theta
            .iter()
            .all(|q| q.is_finite())
            .then(|| self.setup.jog.ik.hand_pose(&theta).position_m);
        let target = self.hand.next_target_m(seen);
        let tremor = Vector3::from_fn(|_, _| self.tremor.random_range(-0.002..0.002));
        self.follower
            .follow(&IkTarget::pose(target + tremor, &self.hand.rotation));
        self.follower.lengths_m()
    }

    fn status(&self) -> Option<SourceStatus> {
        Some(self.follower.status(&self.hand.target_m()))
    }

    fn scene_commands(&mut self) -> Vec<String> {
        std::mem::take(&mut self.pending)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robots::musashi::closing_setup;
    use crate::sim::musashi::robot::MusashiSetup;
    use crate::sim::SimRobot;

    /// Run one scripted demonstration on the simulated arm the way the
    /// station's control loop does; the tick the lid shut, if it did.
    fn demonstrate(speed: f64, yaw: f64) -> (Option<usize>, usize) {
        let profile = crate::robots::profile("musashilarm").unwrap();
        let sim = MusashiSetup::from_profile(&profile).unwrap();
        let kind = ScriptedClosingKind::new(closing_setup(&sim, &profile).unwrap());
        let mut src = kind.build(&[speed, yaw]);
        let mut robot = sim.robot(Some(3));
        for text in src.scene_commands() {
            robot.scene_command(&text).unwrap();
        }
        assert!(robot.sim().scene().is_open());
        robot.apply(&src.start_command());
        robot.advance(2.0);
        let mut shut = None;
        let ticks = 60;
        for tick in 0..ticks {
            let (state, observed) = (robot.measure(), robot.observe());
            let u = src.next_command(&Reading {
                state: &state,
                observed: &observed,
            });
            robot.apply(&u);
            robot.advance(0.2);
            if shut.is_none() && robot.probes()[0].1 == 0.0 {
                shut = Some(tick);
            }
        }
        (shut, ticks)
    }

    #[test]
    fn the_scripted_demonstrator_closes_the_lid_at_several_yaws_faster_when_faster() {
        let mut times = Vec::new();
        for (speed, yaw) in [
            (1.0, -20.0),
            (1.0, 0.0),
            (1.0, 20.0),
            (1.3, 10.0),
            (0.6, -10.0),
        ] {
            let (shut, _) = demonstrate(speed, yaw);
            let t =
                shut.unwrap_or_else(|| panic!("the lid stayed open (speed {speed}, yaw {yaw})"));
            times.push(t);
        }
        assert!(times[3] < times[1] && times[1] < times[4], "{times:?}");
    }
}
