//! Typed robot profiles: what a robot is to kata.
//!
//! A profile is read from TOML into raw serde types (`RawProfile`), then
//! validated into a [`RobotProfile`]. Every validation error names the file,
//! the field and what was expected.
//!
//! OWNED BY HELPER H1 (profile + simulator). Public API below is the contract.

use std::path::{Path, PathBuf};

use crate::sim::tendon::TendonParams;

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
}

/// The simulator a profile describes, if it is a simulated robot.
#[derive(Debug, Clone, PartialEq)]
pub enum SimConfig {
    /// The paper's 1-DOF tendon arm.
    Tendon(TendonParams),
}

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
    /// State signals first, then command signals, in file order within each role.
    pub signals: Vec<Signal>,
    /// Simulator constants, for simulated robots.
    pub sim: Option<SimConfig>,
    /// Hex SHA-256 of the profile's source text.
    pub source_hash: String,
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
    /// Indices into `x = (s, u)` of every signal of `kind`.
    pub fn indices_of_kind(&self, kind: SignalKind) -> Vec<usize> {
        self.signals
            .iter()
            .enumerate()
            .filter(|(_, s)| s.kind == kind)
            .map(|(i, _)| i)
            .collect()
    }
    /// The tendon simulator's constants, if this profile is a tendon arm.
    pub fn tendon_params(&self) -> Option<&TendonParams> {
        match &self.sim {
            Some(SimConfig::Tendon(p)) => Some(p),
            None => None,
        }
    }
}

#[allow(unused)]
fn _api_contract(_: &Path) {}
