//! Gamepads on every robot: the sticks jog the current source's axes (the
//! tendon joint, PR2's leader hand, MusashiLarm's hand target), buttons
//! start, stop and discard a recording, the D-pad nudges the speed and force
//! alphas, one button is the e-stop latch. The mapping is a TOML file
//! ([`GamepadMapping`], [`DEFAULT_MAPPING`] for common pads) and
//! [`PadMapper`] turns a pad's inputs into [`PadAction`]s and jog steps.
//! No I/O here: the device adapter (`gamepad/device.rs`, feature
//! `gamepad`, through `gilrs`) feeds it [`PadInput`]s.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

#[cfg(feature = "gamepad")]
pub mod device;

/// A pad's button, by its position on a standard pad (Xbox: `south` is A,
/// `east` B, `west` X, `north` Y).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PadButton {
    /// Bottom face button.
    South,
    /// Right face button.
    East,
    /// Left face button.
    West,
    /// Top face button.
    North,
    /// Left shoulder (bumper).
    LeftTrigger,
    /// Left trigger.
    LeftTrigger2,
    /// Right shoulder (bumper).
    RightTrigger,
    /// Right trigger.
    RightTrigger2,
    /// Select / back / view.
    Select,
    /// Start / menu.
    Start,
    /// The vendor's button in the middle.
    Mode,
    /// Left stick pressed.
    LeftThumb,
    /// Right stick pressed.
    RightThumb,
    /// D-pad up.
    DpadUp,
    /// D-pad down.
    DpadDown,
    /// D-pad left.
    DpadLeft,
    /// D-pad right.
    DpadRight,
}

/// A pad's analog axis, in -1..1 (up and right positive).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PadAxis {
    /// Left stick, left (-1) to right (+1).
    LeftStickX,
    /// Left stick, down (-1) to up (+1).
    LeftStickY,
    /// Right stick, left to right.
    RightStickX,
    /// Right stick, down to up.
    RightStickY,
}

/// What a button asks of the station.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PadAction {
    /// Start a recording, or stop the one running and keep it.
    Record,
    /// Stop the recording and discard it.
    Discard,
    /// Latch the e-stop.
    Estop,
    /// Release the e-stop.
    ResetEstop,
    /// The next teleoperation source.
    NextSource,
    /// Pause or resume the control loop.
    Pause,
    /// Speed alpha one step up.
    SpeedUp,
    /// Speed alpha one step down.
    SpeedDown,
    /// Force alpha one step up.
    ForceUp,
    /// Force alpha one step down.
    ForceDown,
}

/// Where a stick axis jogs: the current source's jog axis `jog` (0 is its
/// first), `steps_per_s` of that axis' steps each second at full
/// deflection (negative: the other way).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisBinding {
    /// The source's jog axis, from 0.
    pub jog: usize,
    /// Its steps per second at full deflection [1/s].
    pub steps_per_s: f64,
}

/// A pad's mapping, as its TOML file says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GamepadMapping {
    /// Deflection under which a stick counts as centred [0..1).
    pub deadzone: f64,
    /// What each button does.
    pub buttons: BTreeMap<PadButton, PadAction>,
    /// Where each stick axis jogs.
    pub axes: BTreeMap<PadAxis, AxisBinding>,
}

/// The mapping of a new station, for common pads (Xbox, PlayStation and
/// their clones as `gilrs` names their buttons): A/cross records (again:
/// stops and keeps), X/square discards, B/circle is the e-stop, Select
/// releases it, Y/triangle the next source, Start pauses; the D-pad nudges
/// the speed (up/down) and force (right/left) alphas; the left stick jogs
/// the source's first two axes (up: the first, left: the second), the right
/// stick its third (up) and sixth (right, negative: a hand's yaw turns
/// left with the stick left).
pub const DEFAULT_MAPPING: &str = r#"# kata's gamepad mapping. Buttons: south east west north left_trigger
# left_trigger2 right_trigger right_trigger2 select start mode left_thumb
# right_thumb dpad_up dpad_down dpad_left dpad_right. Actions: record
# discard estop reset_estop next_source pause speed_up speed_down force_up
# force_down. Axes (up and right positive): left_stick_x left_stick_y
# right_stick_x right_stick_y, each jogging the source's axis `jog` (0 its
# first) by `steps_per_s` of its steps a second at full deflection.
deadzone = 0.15

[buttons]
south = "record"
west = "discard"
east = "estop"
select = "reset_estop"
north = "next_source"
start = "pause"
dpad_up = "speed_up"
dpad_down = "speed_down"
dpad_right = "force_up"
dpad_left = "force_down"

[axes]
left_stick_y = { jog = 0, steps_per_s = 5.0 }
left_stick_x = { jog = 1, steps_per_s = -5.0 }
right_stick_y = { jog = 2, steps_per_s = 5.0 }
right_stick_x = { jog = 5, steps_per_s = -4.0 }
"#;

/// A mapping file that cannot be used; the message names the file and the
/// field.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct MappingError {
    /// The file.
    pub path: std::path::PathBuf,
    /// What is wrong, naming the field.
    pub message: String,
}

impl Default for GamepadMapping {
    fn default() -> Self {
        // The embedded default parses: a test holds it to that.
        GamepadMapping::parse(DEFAULT_MAPPING, Path::new("(built-in gamepad mapping)")).unwrap_or(
            GamepadMapping {
                deadzone: 0.15,
                buttons: BTreeMap::new(),
                axes: BTreeMap::new(),
            },
        )
    }
}

impl GamepadMapping {
    /// The mapping in `text` (the TOML of file `path`, for messages).
    pub fn parse(text: &str, path: &Path) -> Result<Self, MappingError> {
        let err = |message: String| MappingError {
            path: path.to_path_buf(),
            message,
        };
        let m: GamepadMapping = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        if !(m.deadzone.is_finite() && (0.0..1.0).contains(&m.deadzone)) {
            return Err(err(format!(
                "deadzone: expected 0 <= deadzone < 1, found {}",
                m.deadzone
            )));
        }
        for (axis, b) in &m.axes {
            if !b.steps_per_s.is_finite() || b.steps_per_s.abs() > 100.0 {
                return Err(err(format!(
                    "axes.{}.steps_per_s: expected a finite value within -100..100, found {}",
                    axis_name(*axis),
                    b.steps_per_s
                )));
            }
        }
        Ok(m)
    }

    /// The mapping of file `path`, or [`GamepadMapping::default`] when
    /// there is no such file.
    pub fn load_or_default(path: &Path) -> Result<Self, MappingError> {
        match std::fs::read_to_string(path) {
            Ok(text) => GamepadMapping::parse(&text, path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(GamepadMapping::default()),
            Err(e) => Err(MappingError {
                path: path.to_path_buf(),
                message: e.to_string(),
            }),
        }
    }
}

fn axis_name(axis: PadAxis) -> String {
    serde_json::to_value(axis)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// One input from a pad, as its adapter reads it.
#[derive(Debug, Clone, PartialEq)]
pub enum PadInput {
    /// A pad was plugged in (or found at start), with its name.
    Connected(String),
    /// The pad went away.
    Disconnected,
    /// A button went down (`true`) or up.
    Button(PadButton, bool),
    /// A stick axis moved, to -1..1.
    Axis(PadAxis, f64),
}

/// What the pad's inputs ask of the station.
#[derive(Debug, Clone, PartialEq)]
pub enum PadEvent {
    /// A mapped button was pressed.
    Action(PadAction),
    /// A pad came (its name) or went (`None`).
    Connection(Option<String>),
}

/// A pad's state under a mapping: which way the sticks are held.
#[derive(Debug, Clone)]
pub struct PadMapper {
    mapping: GamepadMapping,
    deflection: BTreeMap<PadAxis, f64>,
}

impl PadMapper {
    /// A centred pad under `mapping`.
    pub fn new(mapping: GamepadMapping) -> Self {
        PadMapper {
            mapping,
            deflection: BTreeMap::new(),
        }
    }

    /// Take one input: a mapped button's press gives its action (its
    /// release, nothing); an axis sets the stick's deflection; a pad that
    /// goes away centres its sticks, so nothing jogs on by itself.
    pub fn on_input(&mut self, input: PadInput) -> Option<PadEvent> {
        match input {
            PadInput::Connected(name) => Some(PadEvent::Connection(Some(name))),
            PadInput::Disconnected => {
                self.deflection.clear();
                Some(PadEvent::Connection(None))
            }
            PadInput::Button(b, true) => {
                self.mapping.buttons.get(&b).copied().map(PadEvent::Action)
            }
            PadInput::Button(_, false) => None,
            PadInput::Axis(axis, value) => {
                let v = if value.is_finite() {
                    value.clamp(-1.0, 1.0)
                } else {
                    0.0
                };
                self.deflection.insert(axis, v);
                None
            }
        }
    }

    /// The jog over `dt_s` [s] for a source with `n_axes` jog axes: steps
    /// of each axis (outside the deadzone, rescaled so motion starts from
    /// zero at its edge), or `None` when every stick is centred. Axes the
    /// source does not have are left out.
    pub fn jog_steps(&self, n_axes: usize, dt_s: f64) -> Option<Vec<f64>> {
        let dz = self.mapping.deadzone;
        let mut steps = vec![0.0; n_axes];
        let mut any = false;
        for (axis, &v) in &self.deflection {
            let Some(b) = self.mapping.axes.get(axis) else {
                continue;
            };
            if b.jog >= n_axes || v.abs() <= dz {
                continue;
            }
            let live = (v.abs() - dz) / (1.0 - dz) * v.signum();
            steps[b.jog] += live * b.steps_per_s * dt_s;
            any = true;
        }
        any.then_some(steps)
    }
}

#[cfg(test)]
mod tests;
