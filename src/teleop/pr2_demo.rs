//! The scripted demonstrator of the PR2 box opening: a person's hand path
//! for the box's pose (to the lid's front edge, under its lip, up along the
//! lid's arc past its stop, back to rest), solved for the left arm's tool
//! frame by inverse kinematics and mirrored to the right arm the person
//! moves. Each episode draws a style: speed, hesitation pauses and the
//! height of the approach; its labels record them with the box yaw.

use std::sync::Arc;

use rand::Rng;

use crate::sim::box_scene::BoxScene;
use crate::sim::pr2::kinematics::{IkParams, Pr2Arms, Side};
use crate::sim::pr2::{mirrored, ArmJoints};

/// The speed of the hand along straight parts of the path at style speed 1
/// [m/s].
pub const BASE_HAND_SPEED_M_S: f64 = 0.14;

/// One demonstrator's way of opening the box.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoStyle {
    /// Speed factor of the whole motion (0.6..1.6: slow to fast).
    pub speed: f64,
    /// Pauses [s] at the ends of the path's legs (approach, under the lip,
    /// lid lifted halfway, lid open); 0 for none.
    pub pauses_s: [f64; 4],
    /// Extra height of the approach's via point above the lid [m].
    pub approach_height_m: f64,
    /// A first try that comes down over the lid's lip instead of in front
    /// of it, hesitates there this long [s], then goes out, down and under
    /// the lip (a recovery from the closed loop's typical miss); 0 for none.
    pub hover_first_s: f64,
}

impl DemoStyle {
    /// A style drawn with `rng`: speed uniform in 0.6..1.6, each pause
    /// taken with probability 0.3 and lasting 0.4..1.2 s, approach height
    /// 0.02..0.12 m, a first try over the lip with probability 0.3 and a
    /// hesitation there of 0.3..0.8 s.
    pub fn draw(rng: &mut impl Rng) -> DemoStyle {
        let speed = rng.random_range(0.6..1.6);
        let pauses_s = std::array::from_fn(|_| {
            if rng.random_bool(0.3) {
                rng.random_range(0.4..1.2)
            } else {
                0.0
            }
        });
        let approach_height_m = rng.random_range(0.02..0.12);
        let hover_first_s = if rng.random_bool(0.3) {
            rng.random_range(0.3..0.8)
        } else {
            0.0
        };
        DemoStyle {
            speed,
            pauses_s,
            approach_height_m,
            hover_first_s,
        }
    }

    /// Total pause time [s].
    pub fn total_pause_s(&self) -> f64 {
        self.pauses_s.iter().sum()
    }

    /// The episode labels of this style and the box yaw `yaw_deg`.
    pub fn labels(&self, yaw_deg: f64) -> Vec<(String, String)> {
        vec![
            ("speed".into(), format!("{:.3}", self.speed)),
            ("pause_s".into(), format!("{:.2}", self.total_pause_s())),
            (
                "approach_height_m".into(),
                format!("{:.3}", self.approach_height_m),
            ),
            ("hover_first_s".into(), format!("{:.2}", self.hover_first_s)),
            ("yaw_deg".into(), format!("{yaw_deg:.2}")),
        ]
    }
}

impl Default for DemoStyle {
    fn default() -> Self {
        DemoStyle {
            speed: 1.0,
            pauses_s: [0.0; 4],
            approach_height_m: 0.06,
            hover_first_s: 0.0,
        }
    }
}

/// One leg of the hand path.
#[derive(Debug, Clone, PartialEq)]
enum Leg {
    /// Straight from the previous point to this one (world, [m]).
    Line([f64; 3]),
    /// Along the lid's arc at `radius_m` from the hinge, to lid angle `to_rad`.
    Arc { radius_m: f64, to_rad: f64 },
    /// Hold still [s].
    Pause(f64),
}

/// How deep below the closed lid's plane the hand goes under the lip [m]:
/// deep enough that a policy a few centimetres short of it is still under
/// the lid, and not below the capture angle of the lid's contact.
pub const UNDER_LIP_DEPTH_M: f64 = 0.05;

/// The fixed points of the hand path for one box pose and style.
#[derive(Debug, Clone, PartialEq)]
struct Plan {
    style: DemoStyle,
    /// Above and in front of the lid's edge (world) [m].
    via: [f64; 3],
    /// Just above the closed lid, inside its edge: where a first try that
    /// misses the lip ends up (world) [m].
    over_lip: [f64; 3],
    /// In front of the box's front wall, below the lip (world) [m].
    front_low: [f64; 3],
    /// Radius of the lifting arc about the hinge [m].
    radius_m: f64,
    /// Lid angle of the tool under the lip, where the lift starts [rad].
    lip_angle_rad: f64,
    /// Under the lip, on the arc (world) [m].
    under: [f64; 3],
    /// Back and up, out of the lid's way (world) [m].
    withdraw: [f64; 3],
    /// The hand at rest (world) [m].
    rest: [f64; 3],
    /// The lid angle the arc ends at, past the stop [rad].
    end_rad: f64,
}

impl Plan {
    fn new(scene: &BoxScene, style: &DemoStyle, rest: [f64; 3]) -> Plan {
        let params = scene.params();
        let radius = scene.lid_length_m() + 0.005;
        let h = scene.hinge_box_m();
        let lip_angle = (-UNDER_LIP_DEPTH_M / radius).asin();
        let front = -params.box_size_m[0] / 2.0 - params.lid_lip_m;
        Plan {
            style: style.clone(),
            via: scene.to_world([front - 0.10, 0.0, 0.03 + style.approach_height_m]),
            over_lip: scene.to_world([front + 0.015, 0.0, 0.025]),
            front_low: scene.to_world([front - 0.05, 0.0, -UNDER_LIP_DEPTH_M - 0.01]),
            radius_m: radius,
            lip_angle_rad: lip_angle,
            under: scene.to_world([
                h[0] - radius * lip_angle.cos(),
                0.0,
                h[2] + radius * lip_angle.sin(),
            ]),
            withdraw: scene.to_world([front - 0.18, 0.0, 0.22]),
            rest,
            end_rad: params.lid_stop_rad + 0.06,
        }
    }

    /// The legs of one opening from wherever the hand is: (after `react_s`
    /// of stillness) to the via point, a first try over the lip held
    /// `hover_s` when that is > 0, in front of the box and down, in under
    /// the lip, up along the arc past the stop, back and to rest.
    fn opening(&self, hover_s: f64, react_s: f64) -> Vec<Leg> {
        let p = &self.style.pauses_s;
        let mut legs = vec![Leg::Pause(react_s), Leg::Line(self.via)];
        if hover_s > 0.0 {
            legs.push(Leg::Line(self.over_lip));
            legs.push(Leg::Pause(hover_s));
        }
        legs.extend([
            Leg::Line(self.front_low),
            Leg::Line(self.under),
            Leg::Pause(p[0]),
            Leg::Arc {
                radius_m: self.radius_m,
                to_rad: 0.9,
            },
            Leg::Pause(p[1]),
            Leg::Arc {
                radius_m: self.radius_m,
                to_rad: self.end_rad,
            },
            Leg::Pause(p[2]),
            Leg::Line(self.withdraw),
            Leg::Pause(p[3]),
            Leg::Line(self.rest),
        ]);
        legs
    }
}

/// The scripted demonstrator for one episode: call [`BoxOpeningDemo::step`]
/// once a tick for the leader arm's joints.
#[derive(Debug, Clone)]
pub struct BoxOpeningDemo {
    arms: Arc<Pr2Arms>,
    scene: BoxScene,
    style: DemoStyle,
    legs: Vec<Leg>,
    leg: usize,
    arc_angle_rad: f64,
    plan: Plan,
    pause_left_s: f64,
    hand: [f64; 3],
    left: ArmJoints,
    ik: IkParams,
    worst_ik_error_m: f64,
}

impl BoxOpeningDemo {
    /// A demonstration for the box as `scene` has it (its yaw), with the
    /// left arm starting at `left_start` [rad] (where the follower is).
    pub fn new(
        arms: Arc<Pr2Arms>,
        scene: &BoxScene,
        left_start: ArmJoints,
        style: DemoStyle,
    ) -> BoxOpeningDemo {
        let rest_hand = arms.tool_pose(Side::Left, &left_start).position;
        let plan = Plan::new(scene, &style, rest_hand);
        let legs = plan.opening(style.hover_first_s, 0.0);
        BoxOpeningDemo {
            arms,
            scene: scene.clone(),
            style,
            legs,
            leg: 0,
            arc_angle_rad: plan.lip_angle_rad,
            plan,
            pause_left_s: f64::NAN,
            hand: rest_hand,
            left: left_start,
            ik: IkParams {
                max_restarts: 0,
                max_iterations: 60,
                ..IkParams::default()
            },
            worst_ik_error_m: 0.0,
        }
    }

    /// Its style.
    pub fn style(&self) -> &DemoStyle {
        &self.style
    }

    /// Whether the hand is back at rest.
    pub fn is_done(&self) -> bool {
        self.leg >= self.legs.len()
    }

    /// The lid fell shut (the box was disturbed): after `react_s` [s] the
    /// hand goes back in front of the box, under the lip and opens it
    /// again, from wherever it is.
    pub fn reopen(&mut self, react_s: f64) {
        self.legs = self.plan.opening(0.0, react_s);
        self.leg = 0;
        self.arc_angle_rad = self.plan.lip_angle_rad;
        self.pause_left_s = f64::NAN;
    }

    /// Where the hand is now, world [m].
    pub fn hand_m(&self) -> [f64; 3] {
        self.hand
    }

    /// The largest inverse-kinematics miss so far [m] (0 when every hand
    /// target was reached).
    pub fn worst_ik_error_m(&self) -> f64 {
        self.worst_ik_error_m
    }

    /// Move the hand on by `dt_s` [s] of the path and return where the
    /// person puts the leader (right) arm: the left arm's solution,
    /// mirrored.
    pub fn step(&mut self, dt_s: f64) -> ArmJoints {
        let mut time_left = if dt_s.is_finite() { dt_s.max(0.0) } else { 0.0 };
        let speed = BASE_HAND_SPEED_M_S * self.style.speed.clamp(0.1, 10.0);
        while time_left > 0.0 && !self.is_done() {
            match self.legs[self.leg].clone() {
                Leg::Pause(total) => {
                    if self.pause_left_s.is_nan() {
                        self.pause_left_s = total;
                    }
                    let used = time_left.min(self.pause_left_s);
                    self.pause_left_s -= used;
                    time_left -= used;
                    if self.pause_left_s <= 0.0 {
                        self.next_leg();
                    }
                }
                Leg::Line(to) => {
                    let d: [f64; 3] = std::array::from_fn(|k| to[k] - self.hand[k]);
                    let dist = d.iter().map(|v| v * v).sum::<f64>().sqrt();
                    let can = speed * time_left;
                    if dist <= can {
                        self.hand = to;
                        time_left -= dist / speed;
                        self.next_leg();
                    } else {
                        self.hand = std::array::from_fn(|k| self.hand[k] + d[k] * can / dist);
                        time_left = 0.0;
                    }
                }
                Leg::Arc { radius_m, to_rad } => {
                    let rate = speed / radius_m;
                    let left = to_rad - self.arc_angle_rad;
                    let can = rate * time_left;
                    if left <= can {
                        self.arc_angle_rad = to_rad;
                        time_left -= left / rate;
                        self.next_leg();
                    } else {
                        self.arc_angle_rad += can;
                        time_left = 0.0;
                    }
                    let h = self.scene.hinge_box_m();
                    let a = self.arc_angle_rad;
                    self.hand = self.scene.to_world([
                        h[0] - radius_m * a.cos(),
                        0.0,
                        h[2] + radius_m * a.sin(),
                    ]);
                }
            }
        }
        if let Ok(solved) = self
            .arms
            .solve_position_ik(Side::Left, self.hand, &self.left, &self.ik)
        {
            self.left = solved.q;
            self.worst_ik_error_m = self.worst_ik_error_m.max(solved.position_error_m);
        }
        mirrored(&self.left)
    }

    fn next_leg(&mut self) {
        self.leg += 1;
        self.pause_left_s = f64::NAN;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::box_scene::SceneCommand;
    use crate::sim::pr2::Pr2Sim;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// One mirrored episode in lockstep at `rate_hz`: the demonstrator puts
    /// the leader, the follower gets the mirrored measured angles. Returns
    /// (time the lid first passed the vertical, whether it ended open,
    /// episode length [s], worst IK miss [m]).
    fn episode(yaw_deg: f64, style: DemoStyle, rate_hz: f64) -> (Option<f64>, bool, f64, f64) {
        let mut sim = Pr2Sim::with_defaults(Some(3)).unwrap();
        sim.scene_command(&SceneCommand::Yaw(yaw_deg));
        let mut demo = BoxOpeningDemo::new(
            sim.arms().clone(),
            sim.scene(),
            sim.joints(Side::Left),
            style,
        );
        let dt = 1.0 / rate_hz;
        let mut opened_at = None;
        let mut t = 0.0;
        while !demo.is_done() && t < 60.0 {
            let leader = demo.step(dt);
            sim.place_leader(&leader);
            let measured = sim.measure();
            sim.command_left(&mirrored(&measured.right));
            sim.advance(dt);
            t += dt;
            if opened_at.is_none() && sim.scene().is_open() {
                opened_at = Some(t);
            }
        }
        // Let the follower settle and the lid come to rest.
        sim.advance(2.0);
        (opened_at, sim.scene().is_open(), t, demo.worst_ik_error_m())
    }

    #[test]
    fn mirrored_demonstrations_open_the_box_at_every_yaw_and_speed() {
        for yaw in [-30.0, 0.0, 30.0] {
            for speed in [0.6, 1.6] {
                let style = DemoStyle {
                    speed,
                    ..DemoStyle::default()
                };
                let (opened, open_at_end, length, ik_miss) = episode(yaw, style, 5.0);
                assert!(opened.is_some() && open_at_end, "yaw {yaw} speed {speed}");
                assert!(ik_miss < 0.005, "yaw {yaw}: IK missed by {ik_miss} m");
                assert!(length < 30.0, "{length} s");
            }
        }
    }

    #[test]
    fn a_faster_style_opens_sooner_and_pauses_delay_it() {
        let time = |style| episode(10.0, style, 5.0).0.unwrap();
        let slow = time(DemoStyle {
            speed: 0.6,
            ..DemoStyle::default()
        });
        let fast = time(DemoStyle {
            speed: 1.6,
            ..DemoStyle::default()
        });
        assert!(fast < 0.75 * slow, "fast {fast} s, slow {slow} s");
        let hesitant = time(DemoStyle {
            pauses_s: [1.0, 1.0, 0.0, 0.0],
            ..DemoStyle::default()
        });
        let plain = time(DemoStyle::default());
        assert!(hesitant > plain + 1.5, "{hesitant} vs {plain}");
    }

    #[test]
    fn a_first_try_over_the_lip_still_opens_the_box() {
        for yaw in [-30.0, 15.0] {
            let style = DemoStyle {
                hover_first_s: 0.6,
                ..DemoStyle::default()
            };
            let (opened, open_at_end, _, ik_miss) = episode(yaw, style, 5.0);
            assert!(opened.is_some() && open_at_end, "yaw {yaw}");
            assert!(ik_miss < 0.005, "yaw {yaw}: IK missed by {ik_miss} m");
        }
    }

    #[test]
    fn after_the_lid_is_dropped_the_demonstrator_opens_it_again() {
        for yaw in [-25.0, 20.0] {
            let mut sim = Pr2Sim::with_defaults(Some(4)).unwrap();
            sim.scene_command(&SceneCommand::Yaw(yaw));
            let mut demo = BoxOpeningDemo::new(
                sim.arms().clone(),
                sim.scene(),
                sim.joints(Side::Left),
                DemoStyle::default(),
            );
            let dt = 0.2;
            let (mut t, mut opened_at, mut dropped_at, mut reopened_at) = (0.0, None, None, None);
            while !demo.is_done() && t < 40.0 {
                let leader = demo.step(dt);
                sim.place_leader(&leader);
                let measured = sim.measure();
                sim.command_left(&mirrored(&measured.right));
                sim.advance(dt);
                t += dt;
                let open = sim.scene().is_open();
                match (opened_at, dropped_at) {
                    (None, _) if open => opened_at = Some(t),
                    (Some(o), None) if t - o >= 1.0 => {
                        sim.scene_command(&SceneCommand::Close);
                        demo.reopen(0.4);
                        dropped_at = Some(t);
                    }
                    (_, Some(_)) if open && reopened_at.is_none() => reopened_at = Some(t),
                    _ => {}
                }
            }
            let (d, r) = (dropped_at.unwrap(), reopened_at.expect("not reopened"));
            assert!(
                r - d < 8.0,
                "yaw {yaw}: reopened {} s after the drop",
                r - d
            );
            sim.advance(2.0);
            assert!(sim.scene().is_open());
        }
    }

    #[test]
    fn styles_are_drawn_in_range_and_labelled() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..50 {
            let s = DemoStyle::draw(&mut rng);
            assert!((0.6..1.6).contains(&s.speed));
            assert!(s
                .pauses_s
                .iter()
                .all(|p| *p == 0.0 || (0.4..1.2).contains(p)));
            assert!((0.02..0.12).contains(&s.approach_height_m));
            assert!(s.hover_first_s == 0.0 || (0.3..0.8).contains(&s.hover_first_s));
        }
        let labels = DemoStyle::default().labels(-12.0);
        assert!(labels.contains(&("yaw_deg".into(), "-12.00".into())));
        assert!(labels.contains(&("speed".into(), "1.000".into())));
    }
}
