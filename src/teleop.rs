//! Sources of demonstrations: scripted demonstrators, keyboard jog, and
//! (later) gamepad, VIVE + IK and leader-arm mirroring. Each is a
//! [`CommandSource`], so the recorder and the station's control loop drive
//! them all alike, and each kind of source describes itself ([`SourceInfo`]:
//! its named parameters and jog axes) so that the station, its keys and its
//! settings know nothing of any robot in particular.

use std::fmt;
use std::sync::Arc;

use crate::episode::Episode;
use crate::link::{RobotLink, StateSample};
use crate::sim::lockstep::LockstepLink;
use crate::sim::SimRobot;

pub mod closing_demo;
pub mod gamepad;
pub mod hand_jog;
pub mod ik;
pub mod keyboard;
pub mod mirror;
pub mod pr2_demo;
pub mod pr2_person;
pub mod scripted;
pub mod tracker;

/// A key a source binds on the Capture tab (the station maps it to the
/// terminal's keys).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum SourceKey {
    /// A character key.
    Char(char),
    /// Arrow left.
    Left,
    /// Arrow right.
    Right,
    /// Arrow up.
    Up,
    /// Arrow down.
    Down,
}

impl fmt::Display for SourceKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SourceKey::Char(c) => write!(f, "{c}"),
            SourceKey::Left => f.write_str("Left"),
            SourceKey::Right => f.write_str("Right"),
            SourceKey::Up => f.write_str("Up"),
            SourceKey::Down => f.write_str("Down"),
        }
    }
}

/// One named parameter of a source (a style the demonstrator keeps, such
/// as a force or a gain). Its value becomes the episode's label `key`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ParamSpec {
    /// Label key and settings key, e.g. `force` or `gain`.
    pub key: &'static str,
    /// Other names a command may use for it, e.g. `force`.
    pub aliases: &'static [&'static str],
    /// As shown, e.g. `force style`.
    pub name: &'static str,
    /// Unit, e.g. `N` (empty for a pure number).
    pub unit: &'static str,
    /// Lowest value.
    pub min: f64,
    /// Highest value.
    pub max: f64,
    /// Change of one key press.
    pub step: f64,
    /// Value of a new station.
    pub default: f64,
    /// Decimal places values are kept to (and shown with).
    pub decimals: u32,
    /// Keys on the Capture tab: (down, up).
    pub keys: (SourceKey, SourceKey),
}

impl ParamSpec {
    /// `value` clamped to the range and rounded to the kept decimals.
    pub fn snap(&self, value: f64) -> f64 {
        let scale = 10f64.powi(self.decimals as i32);
        let v = (value * scale).round() / scale;
        if v.is_finite() {
            v.clamp(self.min, self.max)
        } else {
            self.default
        }
    }

    /// Whether `name` names this parameter (its key or an alias).
    pub fn is_called(&self, name: &str) -> bool {
        self.key == name || self.aliases.contains(&name)
    }

    /// The command-line flag for it, e.g. `f-style`.
    pub fn flag(&self) -> String {
        self.key.replace('_', "-")
    }

    /// A value as text for a label, e.g. `100` or `0.1`.
    pub fn label_value(&self, value: f64) -> String {
        format!("{}", self.snap(value))
    }
}

/// One axis a source can be jogged along (keyboard or gamepad).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct JogAxis {
    /// As shown, e.g. `angle`.
    pub name: &'static str,
    /// Unit of a step, e.g. `deg`.
    pub unit: &'static str,
    /// Change of one key press.
    pub step: f64,
    /// Keys on the Capture tab: (minus, plus).
    pub keys: (SourceKey, SourceKey),
}

/// What a kind of source is, as the station shows and drives it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SourceInfo {
    /// Short name for commands and settings, e.g. `scripted` or `jog`.
    pub name: &'static str,
    /// As shown, e.g. `scripted demonstrator`.
    pub title: &'static str,
    /// What an episode records as its `device`, e.g. `keyboard`.
    pub device: &'static str,
    /// Its parameters, in order.
    pub params: Vec<ParamSpec>,
    /// Its jog axes, in order.
    pub axes: Vec<JogAxis>,
    /// It ends an episode by itself after the station's episode length
    /// (a script), rather than when the demonstrator stops.
    pub scripted: bool,
}

impl SourceInfo {
    /// Every parameter at its default.
    pub fn defaults(&self) -> Vec<f64> {
        self.params.iter().map(|p| p.default).collect()
    }

    /// The parameter `name` (key or alias) and its position.
    pub fn param(&self, name: &str) -> Option<(usize, &ParamSpec)> {
        self.params
            .iter()
            .enumerate()
            .find(|(_, p)| p.is_called(name))
    }

    /// Its defaults with the parameters in `given` (`(key, value)`, from
    /// command-line flags) set; an unknown key or a value out of range is an
    /// error naming the flag.
    pub fn values_with(&self, given: &[(String, f64)]) -> Result<Vec<f64>, String> {
        let mut values = self.defaults();
        for (key, v) in given {
            let Some((i, p)) = self.param(key) else {
                return Err(format!(
                    "--{}: the {} has no such parameter",
                    key.replace('_', "-"),
                    self.title
                ));
            };
            if !(v.is_finite() && (p.min..=p.max).contains(v)) {
                return Err(format!(
                    "--{} must be within {}..{} {}, got {v}",
                    p.flag(),
                    p.min,
                    p.max,
                    p.unit
                ));
            }
            values[i] = *v;
        }
        Ok(values)
    }

    /// The labels an episode from this source gets: each parameter's key
    /// with its value.
    pub fn labels(&self, values: &[f64]) -> Vec<(String, String)> {
        self.params
            .iter()
            .zip(values)
            .map(|(p, &v)| (p.key.to_string(), p.label_value(v)))
            .collect()
    }
}

/// A kind of source that the control loop can build, with its parameters.
pub trait SourceKind: Send + Sync + fmt::Debug {
    /// What it is.
    fn info(&self) -> &SourceInfo;
    /// A fresh source with parameter values `params` (in [`SourceInfo`]
    /// order), ready for an episode.
    fn build(&self, params: &[f64]) -> Box<dyn CommandSource>;
}

/// Something that produces the robot's next command from its state, once per
/// control tick.
pub trait CommandSource: Send {
    /// The command to hold before the episode starts (homing), profile
    /// order and units.
    fn start_command(&self) -> Vec<f64>;
    /// Forget the episode so far (the next call starts a new one).
    fn reset(&mut self);
    /// The next command from what the robot reports now.
    fn next_command(&mut self, reading: &Reading<'_>) -> Vec<f64>;
    /// Scene commands for a simulated robot (its `sim/command` topic: a
    /// simulated person placing the leader arm, turning the box), taken
    /// once a tick after [`CommandSource::next_command`]. None by default.
    fn scene_commands(&mut self) -> Vec<String> {
        Vec::new()
    }
    /// New parameter values (in [`SourceInfo`] order) from now on.
    fn set_params(&mut self, params: &[f64]) {
        let _ = params;
    }
    /// Move along the jog axes by `deltas` (one per axis, in its unit).
    fn jog(&mut self, deltas: &[f64]) {
        let _ = deltas;
    }
    /// What it shows of itself after its last command (the hand target
    /// and how well inverse kinematics reached it, a tracker's
    /// connection). None by default.
    fn status(&self) -> Option<SourceStatus> {
        None
    }
}

/// What a source shows of itself on the Capture tab, each tick: named
/// values in order, and a warning when something needs the demonstrator's
/// eye (an unreachable target, a lost tracker).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SourceStatus {
    /// `(name, value with its unit)`, e.g. `("IK error", "0.4 mm")`.
    pub lines: Vec<(String, String)>,
    /// Something wrong, in words.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
}

/// What a source sees of the robot in one tick: the state `s` and the
/// observed signals (profile order and units).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Reading<'a> {
    /// State `s` (NaN where the station computes it, e.g. a camera latent).
    pub state: &'a [f64],
    /// The observed signals (e.g. a leader arm's joints).
    pub observed: &'a [f64],
}

impl<'a> Reading<'a> {
    /// A reading of a state alone.
    pub fn of_state(state: &'a [f64]) -> Self {
        Reading {
            state,
            observed: &[],
        }
    }
}

impl<'a> From<&'a StateSample> for Reading<'a> {
    fn from(s: &'a StateSample) -> Self {
        Reading {
            state: &s.values,
            observed: &s.observed,
        }
    }
}

/// The sources of a robot, shared by the station's threads.
pub type Sources = Vec<Arc<dyn SourceKind>>;

/// Record one demonstration by `source` on simulated `robot` stepped in
/// lockstep at `period_s`: hold the source's start command for `home_s`
/// (homing, as the station does, not recorded), then `steps` ticks of
/// (measured `s_t`, held `u_t`), each followed by the source's next command
/// and one control period. The episode has no id and no labels yet.
pub fn record_lockstep(
    robot: Box<dyn SimRobot>,
    n_command: usize,
    period_s: f64,
    home_s: f64,
    source: &mut dyn CommandSource,
    steps: usize,
) -> Episode {
    let mut link = LockstepLink::new(robot, n_command, period_s);
    source.reset();
    let mut u = source.start_command();
    {
        let robot = link.robot_mut();
        robot.apply(&u);
        robot.advance(home_s);
    }
    let mut state = Vec::with_capacity(steps);
    let mut command = Vec::with_capacity(steps);
    for _ in 0..steps {
        // The lockstep link always has a state and takes the robot's
        // commands; should that ever change, the episode ends early rather
        // than panicking.
        let Ok(Some(sample)) = link.latest_state() else {
            break;
        };
        let next = source.next_command(&Reading::from(&sample));
        for text in source.scene_commands() {
            // The lockstep link applies scene commands at once; it
            // refuses none.
            let _ = link.scene_command(&text);
        }
        state.push(sample.values);
        command.push(u);
        u = next;
        if link.send_command(&u).is_err() {
            break;
        }
    }
    Episode {
        id: String::new(),
        labels: Default::default(),
        state,
        command,
    }
}
