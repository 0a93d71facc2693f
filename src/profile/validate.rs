//! From a profile file as written (raw serde types) to a [`RobotProfile`]:
//! every field checked, defaults filled in, and every error naming the file,
//! the field and what was expected ([`FieldChecker`], which the simulators'
//! own tables use too).

use std::collections::HashSet;
use std::path::Path;

use super::{
    CameraSpec, ImageFormat, JointField, LinkTopics, MirrorPair, ProfileError, RobotProfile,
    Signal, SignalKind, SignalRole, SimTable, Wire, FORMAT_VERSION,
};

/// A profile file as written, before validation.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawProfile {
    format_version: i64,
    name: String,
    #[serde(default)]
    description: String,
    control_rate_hz: f64,
    pb_dim: i64,
    state_timeout_s: f64,
    signals: Vec<RawSignal>,
    #[serde(default)]
    link: RawLink,
    #[serde(default)]
    camera: Option<RawCamera>,
    #[serde(default)]
    mirror: Vec<RawMirror>,
    #[serde(default)]
    sim: Option<toml::Table>,
}

/// The `[camera]` table as written.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    topic: String,
    #[serde(default = "default_image_format")]
    format: ImageFormat,
    #[serde(default = "default_image_px")]
    width_px: i64,
    #[serde(default = "default_image_px")]
    height_px: i64,
}

fn default_image_format() -> ImageFormat {
    ImageFormat::Raw
}

/// The autoencoder's input size [px].
fn default_image_px() -> i64 {
    96
}

/// One `[[mirror]]` entry as written.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMirror {
    leader: String,
    follower: String,
    sign: f64,
}

/// The `[link]` table as written.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    #[serde(default)]
    liveliness: Option<String>,
    #[serde(default)]
    ros2dds_publisher: Option<String>,
    #[serde(default)]
    estop: Option<String>,
    #[serde(default)]
    status: Option<String>,
}

/// A signal's `wire = { ... }` as written; every field optional, with
/// defaults from the signal's kind and role.
#[derive(Debug, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWire {
    #[serde(default)]
    topic: Option<String>,
    #[serde(default)]
    field: Option<JointField>,
    #[serde(default)]
    joint: Option<String>,
    #[serde(default)]
    index: Option<i64>,
}

/// One `[[signals]]` entry as written.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSignal {
    name: String,
    kind: SignalKind,
    unit: String,
    role: SignalRole,
    min: f64,
    max: f64,
    #[serde(default)]
    max_delta_per_tick: Option<f64>,
    #[serde(default)]
    wire: Option<RawWire>,
}

impl RawProfile {
    /// Check every field and build the typed profile (its hash is set by the caller).
    pub(super) fn validate(self, origin: &Path) -> Result<RobotProfile, ProfileError> {
        let ck = FieldChecker {
            origin,
            prefix: String::new(),
        };
        if self.format_version != FORMAT_VERSION {
            return Err(ck.err(
                "format_version",
                format!(
                    "expected {FORMAT_VERSION} (the only version this kata reads), found {}",
                    self.format_version
                ),
            ));
        }
        if self.name.trim().is_empty() {
            return Err(ck.err("name", "expected a non-empty name, found an empty string"));
        }
        ck.positive("control_rate_hz", self.control_rate_hz)?;
        if self.pb_dim < 1 {
            return Err(ck.err(
                "pb_dim",
                format!("expected an integer >= 1, found {}", self.pb_dim),
            ));
        }
        let pb_dim = usize::try_from(self.pb_dim)
            .map_err(|_| ck.err("pb_dim", format!("too large: {}", self.pb_dim)))?;
        ck.positive("state_timeout_s", self.state_timeout_s)?;

        let mut seen = HashSet::new();
        let mut states = Vec::new();
        let mut commands = Vec::new();
        let mut observed = Vec::new();
        for (i, s) in self.signals.into_iter().enumerate() {
            let f = |name: &str| format!("signals[{i}].{name}");
            if s.name.trim().is_empty() {
                return Err(ck.err(
                    f("name"),
                    "expected a non-empty name, found an empty string",
                ));
            }
            if !seen.insert(s.name.clone()) {
                return Err(ck.err(
                    f("name"),
                    format!("expected a unique name, found `{}` a second time", s.name),
                ));
            }
            if s.unit.trim().is_empty() {
                return Err(ck.err(
                    f("unit"),
                    "expected a unit such as `rad`, found an empty string",
                ));
            }
            ck.finite(&f("min"), s.min)?;
            ck.finite(&f("max"), s.max)?;
            if s.min >= s.max {
                return Err(ck.err(
                    f("max"),
                    format!(
                        "expected max > min, found min = {} and max = {}",
                        s.min, s.max
                    ),
                ));
            }
            if let Some(d) = s.max_delta_per_tick {
                ck.positive(&f("max_delta_per_tick"), d)?;
            }
            let wire = validate_wire(&ck, i, &s, commands.len())?;
            let sig = Signal {
                name: s.name,
                kind: s.kind,
                unit: s.unit,
                role: s.role,
                min: s.min,
                max: s.max,
                max_delta_per_tick: s.max_delta_per_tick,
                wire,
            };
            match sig.role {
                SignalRole::State => states.push(sig),
                SignalRole::Command => commands.push(sig),
                SignalRole::Observed => observed.push(sig),
            }
        }
        let read: Vec<Signal> = states.iter().chain(&observed).cloned().collect();
        check_wire_layout(&ck, &read, &commands)?;
        let camera = validate_camera(&ck, self.camera, &read, &commands)?;
        let mirror = validate_mirror(&ck, self.mirror, &read, &commands)?;
        let link = LinkTopics {
            liveliness: optional_topic(&ck, "link.liveliness", self.link.liveliness)?,
            ros2dds_publisher: optional_topic(
                &ck,
                "link.ros2dds_publisher",
                self.link.ros2dds_publisher,
            )?,
            estop: optional_topic(&ck, "link.estop", self.link.estop)?,
            status: optional_topic(&ck, "link.status", self.link.status)?,
        };
        if link.liveliness.is_some() && link.ros2dds_publisher.is_some() {
            return Err(ck.err(
                "link.ros2dds_publisher",
                "either `liveliness` (a token the robot declares) or `ros2dds_publisher` \
                 (a robot behind zenoh-bridge-ros2dds), not both",
            ));
        }
        if states.is_empty() {
            return Err(ck.err(
                "signals",
                "expected at least one signal with role = \"state\", found none",
            ));
        }
        if commands.is_empty() {
            return Err(ck.err(
                "signals",
                "expected at least one signal with role = \"command\", found none",
            ));
        }
        let mut signals = states;
        signals.extend(commands);
        let sim = match self.sim {
            None => None,
            Some(table) => Some(validate_sim(&ck, table)?),
        };

        Ok(RobotProfile {
            name: self.name,
            description: self.description,
            control_rate_hz: self.control_rate_hz,
            pb_dim,
            state_timeout_s: self.state_timeout_s,
            signals,
            observed,
            camera,
            mirror,
            link,
            sim,
            source_hash: String::new(),
            source_toml: String::new(),
            origin: origin.to_path_buf(),
        })
    }
}

/// A topic name must be a relative Zenoh key without wildcards: non-empty
/// `/`-separated chunks of anything but `* $ # ?`, no leading or trailing `/`.
fn check_topic(ck: &FieldChecker<'_>, field: &str, topic: &str) -> Result<(), ProfileError> {
    let bad_char = topic.chars().find(|c| matches!(c, '*' | '$' | '#' | '?'));
    if topic.is_empty() || topic.split('/').any(str::is_empty) || bad_char.is_some() {
        return Err(ck.err(
            field,
            format!(
                "expected a topic relative to the robot name, like `joint_states` or \
                 `arm_controller/commands` (no leading `/`, no empty parts, no `* $ # ?`), found `{topic}`"
            ),
        ));
    }
    Ok(())
}

fn optional_topic(
    ck: &FieldChecker<'_>,
    field: &str,
    topic: Option<String>,
) -> Result<Option<String>, ProfileError> {
    if let Some(t) = &topic {
        check_topic(ck, field, t)?;
    }
    Ok(topic)
}

/// Validates signal `i`'s `wire` table, filling in defaults: joint angles and
/// velocities on `joint_states`, muscles on `muscle_states` (length as
/// `position`, tension as `effort`), the entry named like the signal;
/// commands on `commands`, in file order. `n_commands_before` is how many
/// command signals precede this one.
fn validate_wire(
    ck: &FieldChecker<'_>,
    i: usize,
    s: &RawSignal,
    n_commands_before: usize,
) -> Result<Wire, ProfileError> {
    let f = |name: &str| format!("signals[{i}].wire.{name}");
    let raw = s.wire.as_ref();
    let given = |field: &'static str| -> Option<&'static str> {
        let raw = raw?;
        let present = match field {
            "topic" => raw.topic.is_some(),
            "field" => raw.field.is_some(),
            "joint" => raw.joint.is_some(),
            _ => raw.index.is_some(),
        };
        present.then_some(field)
    };
    match s.role {
        SignalRole::State if s.kind == SignalKind::ImageLatent => {
            if raw.is_some() {
                return Err(ck.err(
                    format!("signals[{i}].wire"),
                    "expected no `wire` on an `image_latent` signal: kata computes it from a camera",
                ));
            }
            Ok(Wire::Derived)
        }
        SignalRole::Observed if s.kind == SignalKind::ImageLatent => Err(ck.err(
            format!("signals[{i}].role"),
            "expected role = \"state\" on an `image_latent` signal: kata computes it for the network",
        )),
        SignalRole::State | SignalRole::Observed => {
            if let Some(field) = given("index") {
                return Err(ck.err(
                    f(field),
                    "expected `topic`, `field` and `joint` on a state signal; `index` is for commands",
                ));
            }
            let (default_topic, default_field) = match s.kind {
                SignalKind::JointAngle => ("joint_states", JointField::Position),
                SignalKind::JointVelocity => ("joint_states", JointField::Velocity),
                SignalKind::MuscleTension => ("muscle_states", JointField::Effort),
                SignalKind::MuscleLength => ("muscle_states", JointField::Position),
                SignalKind::ImageLatent => ("", JointField::Position),
            };
            let topic = raw
                .and_then(|w| w.topic.clone())
                .unwrap_or_else(|| default_topic.to_string());
            check_topic(ck, &f("topic"), &topic)?;
            let joint = raw
                .and_then(|w| w.joint.clone())
                .unwrap_or_else(|| s.name.clone());
            if joint.is_empty() {
                return Err(ck.err(f("joint"), "expected a non-empty joint name"));
            }
            Ok(Wire::JointState {
                topic,
                field: raw.and_then(|w| w.field).unwrap_or(default_field),
                joint,
            })
        }
        SignalRole::Command => {
            if let Some(field) = given("field").or_else(|| given("joint")) {
                return Err(ck.err(
                    f(field),
                    "expected `topic` and `index` on a command signal; `field` and `joint` are for state",
                ));
            }
            let topic = raw
                .and_then(|w| w.topic.clone())
                .unwrap_or_else(|| "commands".to_string());
            check_topic(ck, &f("topic"), &topic)?;
            let index = match raw.and_then(|w| w.index) {
                None => n_commands_before,
                Some(ix) => usize::try_from(ix).map_err(|_| {
                    ck.err(f("index"), format!("expected an index >= 0, found {ix}"))
                })?,
            };
            Ok(Wire::ArrayElement { topic, index })
        }
    }
}

/// No two state signals read the same entry, no topic carries both state and
/// commands, and each command topic's indices are exactly `0..width`.
fn check_wire_layout(
    ck: &FieldChecker<'_>,
    states: &[Signal],
    commands: &[Signal],
) -> Result<(), ProfileError> {
    let mut read = HashSet::new();
    let mut state_topics = HashSet::new();
    for s in states {
        if let Wire::JointState {
            topic,
            field,
            joint,
        } = &s.wire
        {
            if !read.insert((topic, *field, joint)) {
                return Err(ck.err(
                    format!("signals.{}.wire", s.name),
                    format!("expected each state entry once, found `{joint}` {field:?} on `{topic}` a second time"),
                ));
            }
            state_topics.insert(topic.as_str());
        }
    }
    let mut by_topic: std::collections::BTreeMap<&str, Vec<(usize, &str)>> = Default::default();
    for s in commands {
        if let Wire::ArrayElement { topic, index } = &s.wire {
            if state_topics.contains(topic.as_str()) {
                return Err(ck.err(
                    format!("signals.{}.wire.topic", s.name),
                    format!(
                        "expected a topic that carries no state, found `{topic}`, a state topic"
                    ),
                ));
            }
            by_topic.entry(topic).or_default().push((*index, &s.name));
        }
    }
    for (topic, mut entries) in by_topic {
        entries.sort();
        for (want, (index, name)) in entries.iter().enumerate() {
            if *index != want {
                return Err(ck.err(
                    format!("signals.{name}.wire.index"),
                    format!(
                        "expected the commands on `{topic}` to use each index 0..{} once, found index {index}",
                        entries.len()
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The `[camera]` table: a topic of its own, a sane size; and a camera
/// wherever a state signal is an image latent.
fn validate_camera(
    ck: &FieldChecker<'_>,
    raw: Option<RawCamera>,
    read: &[Signal],
    commands: &[Signal],
) -> Result<Option<CameraSpec>, ProfileError> {
    let Some(raw) = raw else {
        if let Some(z) = read.iter().find(|s| s.kind == SignalKind::ImageLatent) {
            return Err(ck.err(
                "camera",
                format!(
                    "expected a `[camera]` table: signal `{}` is an image latent, computed from a camera",
                    z.name
                ),
            ));
        }
        return Ok(None);
    };
    check_topic(ck, "camera.topic", &raw.topic)?;
    let on_topic = |s: &Signal| match &s.wire {
        Wire::JointState { topic, .. } | Wire::ArrayElement { topic, .. } => *topic == raw.topic,
        Wire::Derived => false,
    };
    if let Some(s) = read.iter().chain(commands).find(|s| on_topic(s)) {
        return Err(ck.err(
            "camera.topic",
            format!(
                "expected a topic of the camera's own, found `{}`, which signal `{}` uses",
                raw.topic, s.name
            ),
        ));
    }
    let px = |field: &str, v: i64| -> Result<u32, ProfileError> {
        match u32::try_from(v) {
            Ok(p) if (8..=1024).contains(&p) => Ok(p),
            _ => Err(ck.err(field, format!("expected a size in 8..=1024 px, found {v}"))),
        }
    };
    Ok(Some(CameraSpec {
        width_px: px("camera.width_px", raw.width_px)?,
        height_px: px("camera.height_px", raw.height_px)?,
        topic: raw.topic,
        format: raw.format,
    }))
}

/// `[[mirror]]`: each leader a signal read from the robot, each follower a
/// command driven once, each sign +1 or -1.
fn validate_mirror(
    ck: &FieldChecker<'_>,
    raw: Vec<RawMirror>,
    read: &[Signal],
    commands: &[Signal],
) -> Result<Vec<MirrorPair>, ProfileError> {
    let mut driven = HashSet::new();
    let mut pairs = Vec::with_capacity(raw.len());
    for (i, m) in raw.into_iter().enumerate() {
        let f = |name: &str| format!("mirror[{i}].{name}");
        if !read
            .iter()
            .any(|s| s.name == m.leader && s.wire != Wire::Derived)
        {
            return Err(ck.err(
                f("leader"),
                format!(
                    "expected the name of a state or observed signal read from the robot, found `{}`",
                    m.leader
                ),
            ));
        }
        if !commands.iter().any(|s| s.name == m.follower) {
            return Err(ck.err(
                f("follower"),
                format!(
                    "expected the name of a command signal, found `{}`",
                    m.follower
                ),
            ));
        }
        if !driven.insert(m.follower.clone()) {
            return Err(ck.err(
                f("follower"),
                format!(
                    "expected each follower once, found `{}` a second time",
                    m.follower
                ),
            ));
        }
        if m.sign != 1.0 && m.sign != -1.0 {
            return Err(ck.err(f("sign"), format!("expected 1 or -1, found {}", m.sign)));
        }
        pairs.push(MirrorPair {
            leader: m.leader,
            follower: m.follower,
            sign: m.sign,
        });
    }
    Ok(pairs)
}

/// `[sim]` must hold exactly one table, `[sim.NAME]`, naming the simulator.
fn validate_sim(ck: &FieldChecker<'_>, table: toml::Table) -> Result<SimTable, ProfileError> {
    let mut entries = table.into_iter();
    match (entries.next(), entries.next()) {
        (None, _) => Err(ck.err(
            "sim",
            "expected a `[sim.NAME]` table naming the simulator (e.g. `[sim.tendon]`), found an empty `[sim]`",
        )),
        (Some((name, toml::Value::Table(table))), None) => Ok(SimTable { name, table }),
        (Some((name, other)), None) => Err(ck.err(
            format!("sim.{name}"),
            format!(
                "expected a table of the simulator's constants (`[sim.{name}]`), found a {}",
                other.type_str()
            ),
        )),
        (Some((a, _)), Some((b, _))) => Err(ck.err(
            "sim",
            format!("expected one simulator table, found `[sim.{a}]` and `[sim.{b}]`"),
        )),
    }
}

/// Builds [`ProfileError::Invalid`] for a field of the profile file
/// `origin`, with checks shared by the simulators' tables.
pub struct FieldChecker<'a> {
    origin: &'a Path,
    prefix: String,
}

impl<'a> FieldChecker<'a> {
    /// Checks of fields under `prefix` (e.g. `sim.tendon`) of `profile`'s file.
    pub fn new(profile: &'a RobotProfile, prefix: impl Into<String>) -> Self {
        Self {
            origin: &profile.origin,
            prefix: prefix.into(),
        }
    }
    fn field(&self, name: &str) -> String {
        if self.prefix.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.prefix)
        }
    }
    /// The error for field `name` (under the prefix): `expected`.
    pub fn err(&self, name: impl AsRef<str>, expected: impl Into<String>) -> ProfileError {
        ProfileError::Invalid {
            path: self.origin.to_path_buf(),
            field: self.field(name.as_ref()),
            expected: expected.into(),
        }
    }
    /// The error for a table that does not parse (unknown field, wrong type).
    pub fn parse_err(&self, message: impl std::fmt::Display) -> ProfileError {
        ProfileError::Parse {
            path: self.origin.to_path_buf(),
            message: format!("`{}`: {message}", self.prefix),
        }
    }
    /// Field `name` must be finite and > 0.
    pub fn positive(&self, name: &str, value: f64) -> Result<(), ProfileError> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(self.err(name, format!("expected a finite number > 0, found {value}")))
        }
    }
    /// Field `name` must be finite and >= 0.
    pub fn non_negative(&self, name: &str, value: f64) -> Result<(), ProfileError> {
        if value.is_finite() && value >= 0.0 {
            Ok(())
        } else {
            Err(self.err(
                name,
                format!("expected a finite number >= 0, found {value}"),
            ))
        }
    }
    /// Field `name` must be finite.
    pub fn finite(&self, name: &str, value: f64) -> Result<(), ProfileError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(self.err(name, format!("expected a finite number, found {value}")))
        }
    }
}
