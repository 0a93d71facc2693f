//! The simulated MusashiLarm as a [`SimRobot`] laid out by a profile: its
//! `[sim.musashilarm]` table (the body, its build errors, sensors, camera)
//! and where each profile signal is read. Joint angles are found by their
//! JointState entry on `joint_states` (position), muscles by theirs on
//! `muscle_states` (effort = tension [N], position = length [m]); the
//! commands are the muscles' target lengths in the body's muscle order;
//! camera latents are NaN (kata computes them). Scene commands are the
//! box's (`yaw DEG`, `close`, `open`, `reset`; turning it opens the lid),
//! and the probe `lid` is the lid's angle.

use serde::Deserialize;

use super::{MusashiMeasurement, MusashiParams, MusashiSim};
use crate::profile::{FieldChecker, JointField, ProfileError, RobotProfile, SignalKind, Wire};
use crate::sim::box_scene::{SceneCommand, SceneParams};
use crate::sim::musculo::table::BodyTable;
use crate::sim::render::FixedCamera;
use crate::sim::SimRobot;
use crate::wire::image::Frame;

/// The name of the simulator's profile table, `[sim.musashilarm]`.
pub const SIM_NAME: &str = "musashilarm";

/// The `[sim.musashilarm]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MusashiTable {
    /// The design: joints, links and muscles (`[sim.musashilarm.body]`).
    pub body: BodyTable,
    /// The hand's contact point in the last link's frame [m].
    pub hand_m: [f64; 3],
    /// Per-muscle moment-arm scale error of the built robot (std) [1].
    #[serde(default)]
    pub moment_arm_error: f64,
    /// Per-muscle rest-length error of the built robot (std) [m].
    #[serde(default)]
    pub rest_length_error_m: f64,
    /// Seed of the build errors.
    #[serde(default)]
    pub build_seed: u64,
    /// Joint sensor noise (std) [deg].
    #[serde(default)]
    pub joint_noise_deg: f64,
    /// Tension sensor noise (std) [N].
    #[serde(default)]
    pub tension_noise_n: f64,
    /// Pixel noise (std) [0..255].
    #[serde(default)]
    pub pixel_noise: f64,
    /// The posture the arm homes to and waits in between episodes, one
    /// angle per joint [deg].
    pub home_deg: Vec<f64>,
    /// Settling before an episode, not recorded [s].
    pub settle_s: f64,
    /// Every muscle's tension when homing at the rest posture [N].
    pub home_tension_n: f64,
    /// The box's yaw when the simulator starts [deg].
    #[serde(default)]
    pub box_yaw_deg: f64,
    /// Head camera position in the base frame [m].
    pub camera_eye_m: [f64; 3],
    /// The point the camera looks at [m].
    pub camera_target_m: [f64; 3],
    /// Vertical field of view [deg].
    pub camera_fov_deg: f64,
    /// The table and the box (`[sim.musashilarm.scene]`).
    pub scene: SceneTable,
}

/// The table, the box and its lid, in the arm's base frame.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneTable {
    /// Height of the table top [m].
    pub table_z_m: f64,
    /// Table top centre, x and y [m].
    pub table_center_m: [f64; 2],
    /// Table top size along x and y [m].
    pub table_size_m: [f64; 2],
    /// Box footprint centre, x and y [m].
    pub box_center_m: [f64; 2],
    /// Box depth, width and height [m].
    pub box_size_m: [f64; 3],
    /// The open lid's stop, past the vertical [deg].
    pub lid_stop_deg: f64,
}

/// Where a profile signal is read on the simulated MusashiLarm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Channel {
    Joint(usize),
    Tension(usize),
    Length(usize),
    /// Not the robot's to measure (a camera latent): NaN.
    None,
}

/// A configured simulated MusashiLarm: its constants and how the profile
/// lays out its signals.
#[derive(Debug, Clone)]
pub struct MusashiSetup {
    /// The `[sim.musashilarm]` table.
    pub table: MusashiTable,
    /// The simulator's constants.
    pub params: MusashiParams,
    state: Vec<Channel>,
    observed: Vec<Channel>,
}

impl MusashiSetup {
    /// Parse and check `profile`'s `[sim.musashilarm]` table and its
    /// signals, with errors naming the file and the field.
    pub fn from_profile(profile: &RobotProfile) -> Result<MusashiSetup, ProfileError> {
        let ck = FieldChecker::new(profile, format!("sim.{SIM_NAME}"));
        let raw = match &profile.sim {
            Some(t) if t.name == SIM_NAME => t.table.clone(),
            _ => {
                return Err(FieldChecker::new(profile, "").err(
                    "sim",
                    format!(
                        "expected a `[sim.{SIM_NAME}]` table: this is not a simulated MusashiLarm"
                    ),
                ))
            }
        };
        let table: MusashiTable = toml::Value::Table(raw)
            .try_into()
            .map_err(|e| ck.parse_err(e.to_string().trim_end()))?;
        let body_ck = FieldChecker::new(profile, format!("sim.{SIM_NAME}.body"));
        let body = table.body.to_params(&body_ck)?;
        for (name, v) in [
            ("moment_arm_error", table.moment_arm_error),
            ("rest_length_error_m", table.rest_length_error_m),
            ("joint_noise_deg", table.joint_noise_deg),
            ("tension_noise_n", table.tension_noise_n),
            ("pixel_noise", table.pixel_noise),
            ("settle_s", table.settle_s),
            ("home_tension_n", table.home_tension_n),
        ] {
            ck.non_negative(name, v)?;
        }
        ck.positive("camera_fov_deg", table.camera_fov_deg)?;
        if table.home_deg.len() != body.n_joints() {
            return Err(ck.err(
                "home_deg",
                format!(
                    "expected {} angles, one per joint, found {}",
                    body.n_joints(),
                    table.home_deg.len()
                ),
            ));
        }
        for (q, [lo, hi]) in table.home_deg.iter().zip(&body.joint_limits_rad) {
            if !(q.is_finite() && (*lo..=*hi).contains(&q.to_radians())) {
                return Err(ck.err(
                    "home_deg",
                    format!("expected angles inside the joints' ranges, found {q}"),
                ));
            }
        }
        for (name, v) in table
            .hand_m
            .iter()
            .map(|v| ("hand_m", *v))
            .chain(table.camera_eye_m.iter().map(|v| ("camera_eye_m", *v)))
            .chain(
                table
                    .camera_target_m
                    .iter()
                    .map(|v| ("camera_target_m", *v)),
            )
        {
            ck.finite(name, v)?;
        }
        if !(table.box_yaw_deg.is_finite() && table.box_yaw_deg.abs() <= 90.0) {
            return Err(ck.err("box_yaw_deg", "expected a yaw within -90..90 deg"));
        }
        let scene = scene_params(
            &table.scene,
            &FieldChecker::new(profile, format!("sim.{SIM_NAME}.scene")),
        )?;
        let period = profile.control_period_s();
        if body.dt_s > period {
            return Err(body_ck.err(
                "dt_s",
                format!("expected at most the control period {period} s"),
            ));
        }
        let muscles: Vec<&str> = body.muscles.iter().map(|m| m.name.as_str()).collect();
        let joints: Vec<String> = body.chain.specs().map(|s| s.name.clone()).collect();
        let sig = FieldChecker::new(profile, "signals");
        let channel = |s: &crate::profile::Signal| -> Result<Channel, ProfileError> {
            let Wire::JointState { field, joint, .. } = &s.wire else {
                return Ok(Channel::None);
            };
            let j = joints.iter().position(|n| n == joint);
            let m = muscles.iter().position(|n| n == joint);
            match (field, j, m) {
                (JointField::Position, Some(j), _) => Ok(Channel::Joint(j)),
                (JointField::Effort, _, Some(m)) => Ok(Channel::Tension(m)),
                (JointField::Position, None, Some(m)) => Ok(Channel::Length(m)),
                _ => Err(sig.err(
                    &s.name,
                    format!("expected a joint's position or a muscle's position or effort, found `{joint}` ({field:?})"),
                )),
            }
        };
        let state = profile
            .state_signals()
            .iter()
            .map(channel)
            .collect::<Result<Vec<_>, _>>()?;
        let observed = profile
            .observed
            .iter()
            .map(channel)
            .collect::<Result<Vec<_>, _>>()?;
        let commands = profile.command_signals();
        if commands.len() != muscles.len()
            || commands.iter().any(|c| c.kind != SignalKind::MuscleLength)
        {
            return Err(FieldChecker::new(profile, "").err(
                "signals",
                format!(
                    "expected {} muscle_length commands, one per muscle in `sim.{SIM_NAME}.body.muscles` order, found {} commands",
                    muscles.len(),
                    commands.len()
                ),
            ));
        }
        let mut params = MusashiParams {
            body,
            scene,
            hand_m: table.hand_m,
            moment_arm_error: table.moment_arm_error,
            rest_length_error_m: table.rest_length_error_m,
            build_seed: table.build_seed,
            joint_noise_rad: table.joint_noise_deg.to_radians(),
            tension_noise_n: table.tension_noise_n,
            camera: FixedCamera {
                eye_m: table.camera_eye_m,
                target_m: table.camera_target_m,
                fov_deg: table.camera_fov_deg,
                size_px: 96,
                pixel_noise: table.pixel_noise,
            },
            scene_step_s: 0.01,
        };
        if let Some(c) = &profile.camera {
            if c.width_px != c.height_px {
                return Err(FieldChecker::new(profile, "camera").err(
                    "height_px",
                    "expected a square frame: the simulated head camera renders square frames",
                ));
            }
            params.camera.size_px = c.width_px;
        }
        Ok(MusashiSetup {
            table,
            params,
            state,
            observed,
        })
    }

    /// The home posture [rad].
    pub fn home_rad(&self) -> Vec<f64> {
        self.table.home_deg.iter().map(|d| d.to_radians()).collect()
    }

    /// The command that holds the arm in its home posture with every muscle
    /// at the table's home tension, by the nominal body image [m].
    pub fn home_command(&self) -> Vec<f64> {
        self.params
            .body
            .nominal_lengths_m(&self.home_rad(), self.table.home_tension_n)
    }

    /// A new simulated MusashiLarm at rest in its home posture, holding
    /// [`MusashiSetup::home_command`] (as a robot is switched on at home),
    /// the box at the configured yaw with its lid open; noise seeded by
    /// `noise_seed` (`None`: off).
    pub fn robot(&self, noise_seed: Option<u64>) -> MusashiRobot {
        let mut sim = MusashiSim::new(self.params.clone(), noise_seed);
        sim.place(&self.home_rad());
        sim.command(&self.home_command());
        sim.scene_command(&SceneCommand::Yaw(self.table.box_yaw_deg));
        MusashiRobot {
            sim,
            state: self.state.clone(),
            observed: self.observed.clone(),
            reading: None,
        }
    }
}

fn scene_params(t: &SceneTable, ck: &FieldChecker<'_>) -> Result<SceneParams, ProfileError> {
    ck.finite("table_z_m", t.table_z_m)?;
    for v in t.table_center_m.iter().chain(&t.box_center_m) {
        ck.finite("box_center_m", *v)?;
    }
    for v in t.table_size_m {
        ck.positive("table_size_m", v)?;
    }
    for v in t.box_size_m {
        ck.positive("box_size_m", v)?;
    }
    if !(t.lid_stop_deg > 90.0 && t.lid_stop_deg < 180.0) {
        return Err(ck.err(
            "lid_stop_deg",
            "expected an angle past the vertical, within 90..180 deg",
        ));
    }
    Ok(SceneParams {
        table_z_m: t.table_z_m,
        table_center_m: t.table_center_m,
        table_size_m: t.table_size_m,
        box_center_m: t.box_center_m,
        box_size_m: t.box_size_m,
        // The hinge on the arm's side: the open lid leans towards the arm,
        // and the hand pushes it back over and shut.
        base_yaw_rad: std::f64::consts::PI,
        lid_stop_rad: t.lid_stop_deg.to_radians(),
        ..SceneParams::default()
    })
}

/// The simulated MusashiLarm behind [`SimRobot`].
pub struct MusashiRobot {
    sim: MusashiSim,
    state: Vec<Channel>,
    observed: Vec<Channel>,
    /// This instant's sensor reading, shared by `measure` and `observe`.
    reading: Option<MusashiMeasurement>,
}

impl std::fmt::Debug for MusashiRobot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MusashiRobot")
            .field("sim", &self.sim)
            .finish_non_exhaustive()
    }
}

impl MusashiRobot {
    /// The simulator inside.
    pub fn sim(&self) -> &MusashiSim {
        &self.sim
    }

    fn read(&mut self, of_state: bool) -> Vec<f64> {
        let m = self.reading.get_or_insert_with(|| self.sim.measure());
        let layout = if of_state {
            &self.state
        } else {
            &self.observed
        };
        layout
            .iter()
            .map(|c| match *c {
                Channel::Joint(j) => m.joints_rad[j],
                Channel::Tension(i) => m.tensions_n[i],
                Channel::Length(i) => m.lengths_m[i],
                Channel::None => f64::NAN,
            })
            .collect()
    }
}

impl SimRobot for MusashiRobot {
    fn measure(&mut self) -> Vec<f64> {
        self.read(true)
    }

    fn observe(&mut self) -> Vec<f64> {
        self.read(false)
    }

    fn apply(&mut self, command: &[f64]) {
        self.sim.command(command);
        self.reading = None;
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
        let command = SceneCommand::parse(text)?;
        self.sim.scene_command(&command);
        Ok(format!("{command:?}"))
    }

    /// `lid`: the lid's angle [rad] (0 shut, past pi/2 open); `hand_x`,
    /// `hand_y`, `hand_z`: the hand's contact point [m].
    fn probes(&self) -> Vec<(&'static str, f64)> {
        let h = self.sim.hand_m();
        vec![
            ("lid", self.sim.scene().lid_rad()),
            ("hand_x", h[0]),
            ("hand_y", h[1]),
            ("hand_z", h[2]),
        ]
    }
}
