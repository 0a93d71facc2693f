//! Typed robot profiles: what a robot is to kata.
//!
//! A profile is read from TOML into raw serde types (`RawProfile`), then
//! validated into a [`RobotProfile`]. Every validation error names the file,
//! the field and what was expected.
//!
//! A profile knows no robot in particular: a simulated robot's `[sim.NAME]`
//! table is kept as written ([`SimTable`]) and checked by the simulator NAME
//! (see `crate::robots`, which also holds the built-in profiles and finds
//! profiles by name). `profiles/tendon-1dof.toml` is the commented template.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

mod validate;

pub use validate::FieldChecker;
use validate::RawProfile;

/// The only profile schema version this build reads (`format_version`).
pub const FORMAT_VERSION: i64 = 1;

/// What physical quantity a signal carries. PB constraint terms find their
/// signals through the kind, never through fixed indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SignalKind {
    /// Joint angle [rad].
    JointAngle,
    /// Joint velocity [rad/s].
    JointVelocity,
    /// Muscle (tendon) tension [N].
    MuscleTension,
    /// Muscle (tendon) length [m], measured or commanded.
    MuscleLength,
    /// One dimension of an image autoencoder's latent code [1].
    ImageLatent,
}

/// Whether a signal is part of the state `s` or the command `u`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SignalRole {
    /// Sensor state `s`.
    State,
    /// Control command `u`.
    Command,
    /// Read from the robot and recorded, given to demonstration sources and
    /// shown, but not an input of the network (e.g. a leader arm's joints,
    /// or a follower's measured angles when `s` is a camera latent).
    Observed,
}

/// One channel of the robot's state or command.
#[derive(Debug, Clone, PartialEq)]
pub struct Signal {
    /// Unique name within the profile, e.g. `theta` or `lref0`.
    pub name: String,
    /// Physical quantity.
    pub kind: SignalKind,
    /// Unit, as text (`rad`, `N`, `m`).
    pub unit: String,
    /// State or command.
    pub role: SignalRole,
    /// Lowest allowed value, in `unit`.
    pub min: f64,
    /// Highest allowed value, in `unit`.
    pub max: f64,
    /// Largest allowed change of a command between two ticks, in `unit`; `None` for no limit.
    pub max_delta_per_tick: Option<f64>,
    /// Where the signal travels on the wire.
    pub wire: Wire,
}

/// Which field of a `sensor_msgs/msg/JointState` entry carries a state signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JointField {
    /// `position`: joint angle [rad] or, for a muscle, its length [m].
    Position,
    /// `velocity` [rad/s].
    Velocity,
    /// `effort`: joint torque [N m] or, for a muscle, its tension [N].
    Effort,
}

/// Where one signal travels on the wire. Topics are relative to the robot's
/// name: topic `joint_states` of robot `arm` is the Zenoh key `arm/joint_states`,
/// as `zenoh-bridge-ros2dds` lays out the ROS 2 topic `/arm/joint_states`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Wire {
    /// A state signal: field `field` of the entry named `joint` of the
    /// `sensor_msgs/msg/JointState` messages on `topic`.
    JointState {
        /// Topic, relative to the robot name.
        topic: String,
        /// Which array of the message.
        field: JointField,
        /// Entry name in the message's `name` array.
        joint: String,
    },
    /// A command signal: element `index` of the `data` of the
    /// `std_msgs/msg/Float64MultiArray` commands on `topic` (the ros2_control
    /// forward-command convention).
    ArrayElement {
        /// Topic, relative to the robot name.
        topic: String,
        /// Index into `data`.
        index: usize,
    },
    /// Not on the wire: computed by kata (an image autoencoder's latent).
    Derived,
}

/// How a camera's frames travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageFormat {
    /// `sensor_msgs/msg/Image` (rgb8, bgr8, rgba8, bgra8 or mono8, any size).
    Raw,
    /// `sensor_msgs/msg/CompressedImage` (JPEG or PNG).
    Compressed,
}

/// A robot's camera: where its frames come from and the size kata scales
/// them to (the autoencoder's input).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CameraSpec {
    /// Topic, relative to the robot name.
    pub topic: String,
    /// Message type on it.
    pub format: ImageFormat,
    /// Width kata scales every frame to [px].
    pub width_px: u32,
    /// Height kata scales every frame to [px].
    pub height_px: u32,
}

/// One entry of a leader-follower mirror map: the follower's command
/// `follower` is `sign` times the leader's measured signal `leader`.
#[derive(Debug, Clone, PartialEq)]
pub struct MirrorPair {
    /// Name of the leader's signal (an observed or state signal).
    pub leader: String,
    /// Name of the follower's command signal it drives.
    pub follower: String,
    /// +1 or -1: reflecting across the body's x-z plane flips rotations
    /// about z and x.
    pub sign: f64,
}

/// Optional topics of a robot beyond its state and commands, relative to its name.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LinkTopics {
    /// Liveliness token the robot declares while it runs; without one, the
    /// robot counts as alive while its state is fresh.
    pub liveliness: Option<String>,
    /// The robot is a ROS 2 robot behind `zenoh-bridge-ros2dds`, and this is
    /// one of its state topics: it counts as alive while the bridge routes a
    /// DDS publisher of the topic (the bridge's liveliness token
    /// `@/*/@ros2_lv/MP/NAME§TOPIC/**`), so kata sees the robot's DDS
    /// participant come and go. Exclusive with `liveliness`.
    pub ros2dds_publisher: Option<String>,
    /// `std_msgs/msg/Bool` the robot obeys as an e-stop: `true` stops, `false` resets.
    pub estop: Option<String>,
    /// `std_msgs/msg/String` with the robot's status as JSON (kata's simulators).
    pub status: Option<String>,
}

/// A simulated robot's `[sim.NAME]` table, as written: the simulator called
/// `name` parses and checks it (errors name the file and `sim.NAME.FIELD`).
#[derive(Debug, Clone, PartialEq)]
pub struct SimTable {
    /// The simulator, e.g. `tendon` for `[sim.tendon]`.
    pub name: String,
    /// Its constants, unparsed.
    pub table: toml::Table,
}

/// How fast a robot runs in wall-clock time: its control period and the
/// oldest state a command may be computed from, both scaled for a simulator
/// sped up by `rate_scale` (1 for a real robot). The one place the state
/// timeout is made effective: the control loop, the safety filter, the link
/// and the status bar all use it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Simulated seconds per wall second (1: real time).
    pub rate_scale: f64,
    /// Time between states [s of wall time].
    pub period_s: f64,
    /// A state older than this is stale, and a link that sent none for this
    /// long is down [s of wall time].
    pub state_timeout_s: f64,
}

/// Scaling down for a sped-up simulator stops at this [s] (or at the
/// profile's own timeout, if shorter): scheduling delays on a loaded machine
/// do not shrink with the simulator's speed.
pub const MIN_SCALED_STATE_TIMEOUT_S: f64 = 0.5;

/// A validated robot profile.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotProfile {
    /// Robot name, also its Zenoh namespace.
    pub name: String,
    /// Free text.
    pub description: String,
    /// Control rate [Hz].
    pub control_rate_hz: f64,
    /// Default dimension of the parametric bias `p`.
    pub pb_dim: usize,
    /// Oldest state a command may be computed from [s].
    pub state_timeout_s: f64,
    /// State signals first, then command signals, in file order within each
    /// role: `x = (s, u)`, what the network sees.
    pub signals: Vec<Signal>,
    /// Observed signals, in file order: read and recorded, not network inputs.
    pub observed: Vec<Signal>,
    /// The robot's camera, if it has one.
    pub camera: Option<CameraSpec>,
    /// Leader-follower mirroring (`[[mirror]]`), empty when the robot has none.
    pub mirror: Vec<MirrorPair>,
    /// The robot's other topics.
    pub link: LinkTopics,
    /// The simulator's `[sim.NAME]` table, for simulated robots.
    pub sim: Option<SimTable>,
    /// Hex SHA-256 of the profile's source text.
    pub source_hash: String,
    /// The profile's TOML source text (what a remote trainer is sent).
    pub source_toml: String,
    /// Where it came from (a path, or `builtin:NAME`).
    pub origin: PathBuf,
}

/// A profile that could not be read or validated.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The file could not be read.
    #[error("{path}: cannot read profile: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// The TOML did not parse or did not match the schema.
    #[error("{path}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// Parser's message, naming the field.
        message: String,
    },
    /// A field has a value that is not allowed.
    #[error("{path}: field `{field}`: {expected}")]
    Invalid {
        /// File.
        path: PathBuf,
        /// Dotted path of the field, e.g. `signals[2].max`.
        field: String,
        /// What was expected, and what was found.
        expected: String,
    },
    /// A name that is neither a built-in profile nor a readable file.
    #[error(
        "`{name}` is not a built-in profile (built-ins: {}) and cannot be read as a file: {source}",
        builtins.join(", ")
    )]
    Unknown {
        /// What was asked for.
        name: String,
        /// The built-in names.
        builtins: Vec<String>,
        /// Why it could not be read as a file.
        source: std::io::Error,
    },
}

impl RobotProfile {
    /// Control period [s].
    pub fn control_period_s(&self) -> f64 {
        1.0 / self.control_rate_hz
    }
    /// Number of state channels `N_s`.
    pub fn n_state(&self) -> usize {
        self.signals
            .iter()
            .filter(|s| s.role == SignalRole::State)
            .count()
    }
    /// Number of command channels `N_u`.
    pub fn n_command(&self) -> usize {
        self.signals
            .iter()
            .filter(|s| s.role == SignalRole::Command)
            .count()
    }
    /// Indices into `x = (s, u)` of every signal of `kind`, state and
    /// command alike (what the PB update's terms read).
    pub fn x_indices_of_kind(&self, kind: SignalKind) -> Vec<usize> {
        kind_indices(&self.signals, kind)
    }
    /// Indices into the state `s` of the state signals of `kind`.
    pub fn state_indices_of_kind(&self, kind: SignalKind) -> Vec<usize> {
        kind_indices(self.state_signals(), kind)
    }
    /// Indices into the command `u` of the command signals of `kind`.
    pub fn command_indices_of_kind(&self, kind: SignalKind) -> Vec<usize> {
        kind_indices(self.command_signals(), kind)
    }
    /// The measured muscle tensions of state `s` [N], in profile order
    /// (missing entries of a short `s` are left out).
    pub fn muscle_tensions_n<'a>(&self, s: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
        self.state_indices_of_kind(SignalKind::MuscleTension)
            .into_iter()
            .filter_map(move |i| s.get(i).copied())
    }
    /// Total muscle tension of state `s`, the sum over the muscles [N] (what
    /// the station shows); `None` when the profile has no tension signals.
    pub fn total_tension_n(&self, s: &[f64]) -> Option<f64> {
        self.has_state_kind(SignalKind::MuscleTension)
            .then(|| self.muscle_tensions_n(s).sum())
    }
    /// `||f||_2` of state `s`'s muscle tensions [N] (the paper's figures);
    /// `None` when the profile has no tension signals.
    pub fn tension_norm_n(&self, s: &[f64]) -> Option<f64> {
        self.has_state_kind(SignalKind::MuscleTension)
            .then(|| self.muscle_tensions_n(s).map(|f| f * f).sum::<f64>().sqrt())
    }
    /// Whether some state signal is of `kind`.
    pub fn has_state_kind(&self, kind: SignalKind) -> bool {
        self.state_signals().iter().any(|s| s.kind == kind)
    }
    /// The timing of this robot run `rate_scale` times faster than real time
    /// (a simulator; 1 for a real robot): period and state timeout divided
    /// by it, the timeout no lower than [`MIN_SCALED_STATE_TIMEOUT_S`] or its
    /// own value, whichever is less.
    pub fn timing(&self, rate_scale: f64) -> Timing {
        let rate_scale = if rate_scale.is_finite() && rate_scale > 0.0 {
            rate_scale
        } else {
            1.0
        };
        let floor = self.state_timeout_s.min(MIN_SCALED_STATE_TIMEOUT_S);
        Timing {
            rate_scale,
            period_s: self.control_period_s() / rate_scale,
            state_timeout_s: (self.state_timeout_s / rate_scale).max(floor),
        }
    }
}

/// Positions in `signals` of the ones of `kind`.
fn kind_indices(signals: &[Signal], kind: SignalKind) -> Vec<usize> {
    signals
        .iter()
        .enumerate()
        .filter(|(_, s)| s.kind == kind)
        .map(|(i, _)| i)
        .collect()
}

impl RobotProfile {
    /// Parse and validate a profile from its TOML source `text`; `origin`
    /// (a path, or `builtin:NAME`) is named in every error.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<RobotProfile, ProfileError> {
        let raw: RawProfile = toml::from_str(text).map_err(|e| ProfileError::Parse {
            path: origin.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let mut profile = raw.validate(origin)?;
        profile.source_hash = sha256_hex(text);
        profile.source_toml = text.to_string();
        Ok(profile)
    }

    /// Read and validate the profile file at `path`.
    pub fn load(path: &Path) -> Result<RobotProfile, ProfileError> {
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, path)
    }

    /// The profile at `name_or_path`: one of `builtins` (`(name, TOML
    /// source)`, origin `builtin:NAME`) by name, else the profile file at that
    /// path. The error for a name that is neither lists the built-in names.
    pub fn resolve_in(
        name_or_path: &str,
        builtins: &[(&str, &str)],
    ) -> Result<RobotProfile, ProfileError> {
        if let Some((n, text)) = builtins.iter().find(|(n, _)| *n == name_or_path) {
            return Self::from_toml_str(text, Path::new(&format!("builtin:{n}")));
        }
        let path = Path::new(name_or_path);
        match std::fs::read_to_string(path) {
            Ok(text) => Self::from_toml_str(&text, path),
            Err(source) => Err(ProfileError::Unknown {
                name: name_or_path.to_string(),
                builtins: builtins.iter().map(|(n, _)| n.to_string()).collect(),
                source,
            }),
        }
    }

    /// Index into the observed signals of the one called `name`.
    pub fn observed_index(&self, name: &str) -> Option<usize> {
        self.observed.iter().position(|s| s.name == name)
    }

    /// Index into `x = (s, u)` of the signal called `name`.
    pub fn signal_index(&self, name: &str) -> Option<usize> {
        self.signals.iter().position(|s| s.name == name)
    }

    /// The state signals.
    pub fn state_signals(&self) -> &[Signal] {
        &self.signals[..self.n_state()]
    }

    /// The command signals.
    pub fn command_signals(&self) -> &[Signal] {
        &self.signals[self.n_state()..]
    }

    /// Every topic that carries state or observed signals, in order of
    /// first appearance.
    pub fn state_topics(&self) -> Vec<&str> {
        let mut topics: Vec<&str> = Vec::new();
        for s in self.state_signals().iter().chain(&self.observed) {
            if let Wire::JointState { topic, .. } = &s.wire {
                if !topics.contains(&topic.as_str()) {
                    topics.push(topic);
                }
            }
        }
        topics
    }

    /// Every command topic with its array width, in order of first appearance.
    pub fn command_topics(&self) -> Vec<(&str, usize)> {
        let mut topics: Vec<(&str, usize)> = Vec::new();
        for s in self.command_signals() {
            if let Wire::ArrayElement { topic, index } = &s.wire {
                match topics.iter_mut().find(|(t, _)| t == topic) {
                    Some((_, width)) => *width = (*width).max(index + 1),
                    None => topics.push((topic, index + 1)),
                }
            }
        }
        topics
    }
}

/// Hex SHA-256 of `text`.
fn sha256_hex(text: &str) -> String {
    use std::fmt::Write;
    let digest = Sha256::digest(text.as_bytes());
    let mut out = String::with_capacity(64);
    for b in digest {
        let _ = write!(out, "{b:02x}");
    }
    out
}

#[cfg(test)]
mod tests;
