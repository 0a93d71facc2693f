//! The simulated PR2 as a [`SimRobot`] laid out by a profile: what a node
//! (`kata sim pr2 serve`) or the embedded station runs. Joint signals are
//! found by their JointState entry name (`l_shoulder_pan_joint`, ...), the
//! commands are the left arm's seven positions, the camera is the head
//! camera, the lid angle is the probe `lid`, and the scene commands are the
//! box's (`yaw DEG`, `close`, `open`, `reset`) plus the simulated person's
//! hold on the leader arm (`leader Q1 .. Q7` [rad]).

use std::sync::Arc;

use serde::Deserialize;

use super::kinematics::{Pr2Arms, Side, ARM_JOINTS};
use super::{ArmJoints, Pr2Measurement, Pr2Params, Pr2Sim};
use crate::profile::{FieldChecker, JointField, ProfileError, RobotProfile, Wire};
use crate::sim::box_scene::SceneCommand;
use crate::sim::SimRobot;
use crate::wire::image::Frame;

/// The name of the simulator's profile table, `[sim.pr2]`.
pub const SIM_NAME: &str = "pr2";

/// The `[sim.pr2]` table: the constants a profile may set.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pr2Config {
    /// Time constant of the follower's position controller [s].
    #[serde(default = "default_lag_s")]
    pub position_lag_s: f64,
    /// Standard deviation of the joint-angle sensor noise [rad].
    #[serde(default = "default_joint_noise")]
    pub joint_noise_rad: f64,
    /// Standard deviation of the pixel noise [intensity, 0..255].
    #[serde(default = "default_pixel_noise")]
    pub pixel_noise: f64,
    /// Settling before an episode, not recorded [s].
    #[serde(default = "default_settle_s")]
    pub settle_s: f64,
    /// The box's yaw when the simulator starts [deg].
    #[serde(default)]
    pub box_yaw_deg: f64,
}

fn default_lag_s() -> f64 {
    Pr2Params::default().position_lag_s
}
fn default_joint_noise() -> f64 {
    Pr2Params::default().joint_noise_rad
}
fn default_pixel_noise() -> f64 {
    Pr2Params::default().pixel_noise
}
fn default_settle_s() -> f64 {
    2.0
}

/// Where a profile signal is read from on the simulated PR2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Joint {
    /// Joint `i` of an arm (position).
    Arm(Side, usize),
    /// Not a PR2 joint position (a camera latent): NaN.
    None,
}

/// A configured simulated PR2: its constants and how the profile lays out
/// its signals.
#[derive(Debug, Clone)]
pub struct Pr2Setup {
    /// The `[sim.pr2]` table.
    pub config: Pr2Config,
    /// The simulator's constants (the table applied to the defaults).
    pub params: Pr2Params,
    /// Both arms' kinematics.
    pub arms: Arc<Pr2Arms>,
    state: Vec<Joint>,
    observed: Vec<Joint>,
}

impl Pr2Setup {
    /// Parse and check `profile`'s `[sim.pr2]` table and its signals:
    /// every JointState position must name a PR2 arm joint and the seven
    /// commands must be the left arm's, with errors naming the file and the
    /// field.
    pub fn from_profile(profile: &RobotProfile) -> Result<Pr2Setup, ProfileError> {
        let ck = FieldChecker::new(profile, format!("sim.{SIM_NAME}"));
        let table = match &profile.sim {
            Some(t) if t.name == SIM_NAME => t.table.clone(),
            _ => {
                return Err(FieldChecker::new(profile, "").err(
                    "sim",
                    format!("expected a `[sim.{SIM_NAME}]` table: this is not a simulated PR2"),
                ))
            }
        };
        let config: Pr2Config = toml::Value::Table(table)
            .try_into()
            .map_err(|e| ck.parse_err(e.to_string().trim_end()))?;
        ck.positive("position_lag_s", config.position_lag_s)?;
        ck.non_negative("joint_noise_rad", config.joint_noise_rad)?;
        ck.non_negative("pixel_noise", config.pixel_noise)?;
        ck.non_negative("settle_s", config.settle_s)?;
        ck.finite("box_yaw_deg", config.box_yaw_deg)?;
        if config.box_yaw_deg.abs() > 90.0 {
            return Err(ck.err("box_yaw_deg", "expected a yaw within -90..90 deg"));
        }
        if profile.n_command() != ARM_JOINTS {
            return Err(FieldChecker::new(profile, "").err(
                "signals",
                format!(
                    "expected the left arm's {ARM_JOINTS} joint commands, found {} commands",
                    profile.n_command()
                ),
            ));
        }
        let sig = FieldChecker::new(profile, "signals");
        let joint_of = |s: &crate::profile::Signal| -> Result<Joint, ProfileError> {
            match &s.wire {
                Wire::JointState { field, joint, .. } => {
                    if *field != JointField::Position {
                        return Err(sig.err(
                            &s.name,
                            "expected `field = \"position\"`: the simulated PR2 reports joint positions",
                        ));
                    }
                    Side::BOTH
                        .iter()
                        .find_map(|&side| {
                            side.joint_names()
                                .iter()
                                .position(|n| n == joint)
                                .map(|i| Joint::Arm(side, i))
                        })
                        .ok_or_else(|| {
                            sig.err(
                                &s.name,
                                format!("expected a PR2 arm joint, found `{joint}`"),
                            )
                        })
                }
                _ => Ok(Joint::None),
            }
        };
        let state = profile
            .state_signals()
            .iter()
            .map(joint_of)
            .collect::<Result<Vec<_>, _>>()?;
        let observed = profile
            .observed
            .iter()
            .map(joint_of)
            .collect::<Result<Vec<_>, _>>()?;
        let arms = Pr2Arms::new().map_err(|e| ck.err("", format!("the PR2 URDF: {e}")))?;
        let mut params = Pr2Params {
            position_lag_s: config.position_lag_s,
            joint_noise_rad: config.joint_noise_rad,
            pixel_noise: config.pixel_noise,
            ..Pr2Params::default()
        };
        if let Some(c) = &profile.camera {
            if c.width_px != c.height_px {
                return Err(FieldChecker::new(profile, "camera").err(
                    "height_px",
                    "expected a square frame: the simulated head camera renders square frames",
                ));
            }
            params.image_size_px = c.width_px;
        }
        Ok(Pr2Setup {
            config,
            params,
            arms: Arc::new(arms),
            state,
            observed,
        })
    }

    /// A new simulated PR2 at rest, the box at the configured yaw; noise
    /// seeded by `noise_seed` (`None`: off).
    pub fn robot(&self, noise_seed: Option<u64>) -> Pr2Robot {
        let mut sim = Pr2Sim::new(self.params.clone(), self.arms.clone(), noise_seed);
        sim.scene_command(&SceneCommand::Yaw(self.config.box_yaw_deg));
        Pr2Robot {
            sim,
            state: self.state.clone(),
            observed: self.observed.clone(),
            reading: None,
        }
    }
}

/// The simulated PR2 behind [`SimRobot`].
pub struct Pr2Robot {
    sim: Pr2Sim,
    state: Vec<Joint>,
    observed: Vec<Joint>,
    /// This instant's sensor reading, shared by `measure` and `observe`
    /// (one noise draw per instant); cleared when the arms move.
    reading: Option<Pr2Measurement>,
}

impl std::fmt::Debug for Pr2Robot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pr2Robot")
            .field("time_s", &self.sim.time_s())
            .finish_non_exhaustive()
    }
}

impl Pr2Robot {
    /// The simulator inside.
    pub fn sim(&self) -> &Pr2Sim {
        &self.sim
    }

    /// `layout`'s signals from this instant's sensor reading.
    fn read(&mut self, of_state: bool) -> Vec<f64> {
        let m = self.reading.get_or_insert_with(|| self.sim.measure());
        let layout = if of_state {
            &self.state
        } else {
            &self.observed
        };
        layout
            .iter()
            .map(|j| match j {
                Joint::Arm(Side::Left, i) => m.left[*i],
                Joint::Arm(Side::Right, i) => m.right[*i],
                Joint::None => f64::NAN,
            })
            .collect()
    }
}

/// Parse `leader Q1 .. Q7` [rad]: where the simulated person holds the
/// leader arm.
fn parse_leader(words: &[&str]) -> Result<ArmJoints, String> {
    if words.len() != ARM_JOINTS {
        return Err(format!(
            "`leader` takes the {ARM_JOINTS} right-arm joint angles [rad], got {}",
            words.len()
        ));
    }
    let mut q = [0.0; ARM_JOINTS];
    for (slot, w) in q.iter_mut().zip(words) {
        *slot = w
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("`leader`: `{w}` is not a finite angle"))?;
    }
    Ok(q)
}

impl SimRobot for Pr2Robot {
    fn measure(&mut self) -> Vec<f64> {
        self.read(true)
    }

    fn observe(&mut self) -> Vec<f64> {
        self.read(false)
    }

    fn apply(&mut self, command: &[f64]) {
        let q: ArmJoints = std::array::from_fn(|i| command.get(i).copied().unwrap_or(f64::NAN));
        self.sim.command_left(&q);
    }

    fn advance(&mut self, duration_s: f64) {
        self.reading = None;
        self.sim.advance(duration_s);
    }

    fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    fn camera(&mut self) -> Option<Frame> {
        Some(self.sim.render())
    }

    fn scene_command(&mut self, text: &str) -> Result<String, String> {
        let words: Vec<&str> = text.split_whitespace().collect();
        if words
            .first()
            .is_some_and(|w| w.eq_ignore_ascii_case("leader"))
        {
            let q = parse_leader(&words[1..])?;
            self.sim.place_leader(&q);
            self.reading = None;
            return Ok("leader placed".into());
        }
        let command = SceneCommand::parse(text)
            .map_err(|e| format!("{e}, or `leader Q1 .. Q{ARM_JOINTS}` [rad]"))?;
        self.sim.scene_command(&command);
        Ok(format!("{command:?}"))
    }

    /// `lid`: the lid's angle [rad] (0 shut, past pi/2 open).
    fn probes(&self) -> Vec<(&'static str, f64)> {
        vec![("lid", self.sim.scene().lid_rad())]
    }
}

/// The scene command that puts the leader arm at `q` [rad].
pub fn leader_command(q: &ArmJoints) -> String {
    let mut text = String::from("leader");
    for v in q {
        text.push_str(&format!(" {v:.6}"));
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> Pr2Setup {
        Pr2Setup::from_profile(&crate::robots::profile("pr2").unwrap()).unwrap()
    }

    #[test]
    fn the_profile_lays_out_both_arms_and_a_camera() {
        let s = setup();
        let mut r = s.robot(None);
        let state = r.measure();
        assert_eq!(state.len(), 12);
        assert!(
            state.iter().all(|v| v.is_nan()),
            "camera latents are kata's"
        );
        let observed = r.observe();
        assert_eq!(observed.len(), 14);
        let rest = super::super::REST_LEFT;
        for i in 0..ARM_JOINTS {
            assert!((observed[i] - rest[i]).abs() < 1e-9);
            assert!((observed[7 + i] - super::super::MIRROR_SIGNS[i] * rest[i]).abs() < 1e-9);
        }
        let f = r.camera().unwrap();
        assert_eq!((f.width, f.height), (96, 96));
    }

    #[test]
    fn scene_commands_turn_the_box_and_place_the_leader() {
        let mut r = setup().robot(None);
        assert!(r.scene_command("open").is_ok());
        assert!(r.probes()[0].1 > 1.5);
        assert!(r.scene_command("yaw 20").is_ok());
        assert_eq!(r.probes()[0].1, 0.0);
        assert!((r.sim().scene().yaw_rad() - 20f64.to_radians()).abs() < 1e-12);
        let q = [-0.3, 0.4, -0.2, -1.0, 0.1, -0.5, 0.2];
        r.scene_command(&leader_command(&q)).unwrap();
        assert!(r.observe()[7..]
            .iter()
            .zip(&q)
            .all(|(a, b)| (a - b).abs() < 1e-6));
        let err = r.scene_command("leader 1 2").unwrap_err();
        assert!(err.contains("7 right-arm joint angles"), "{err}");
        let err = r.scene_command("fly").unwrap_err();
        assert!(err.contains("yaw DEG") && err.contains("leader"), "{err}");
    }

    #[test]
    fn commands_move_the_follower() {
        let mut r = setup().robot(None);
        let target = [0.5, 0.2, 0.3, -1.0, 0.0, -0.6, 0.0];
        r.apply(&target);
        r.advance(3.0);
        let got = r.observe();
        for i in 0..ARM_JOINTS {
            assert!((got[i] - target[i]).abs() < 0.01, "joint {i}: {}", got[i]);
        }
    }

    #[test]
    fn a_bad_table_names_its_field() {
        let text = include_str!("../../../profiles/pr2.toml")
            .replace("position_lag_s = 0.12", "position_lag_s = -1.0");
        let p = RobotProfile::from_toml_str(&text, std::path::Path::new("p.toml")).unwrap();
        let err = Pr2Setup::from_profile(&p).unwrap_err().to_string();
        assert!(
            err.contains("p.toml") && err.contains("sim.pr2.position_lag_s"),
            "{err}"
        );
    }
}
