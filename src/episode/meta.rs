//! What is known about a recorded episode, in memory and on disk.
//!
//! In memory: [`EpisodeMeta`] (given when recording starts) and
//! [`EpisodeInfo`] (everything the index knows). On disk the same facts live
//! in two places, each with its own versioned form:
//!
//! - inside the MCAP file as metadata records (string maps): the start record
//!   [`START_RECORD`] written when the file is created, so that a crash keeps
//!   it, and the final record [`FINAL_RECORD`] written when it is closed
//!   (finish, recovery, relabelling). Keys are listed at [`keys`]; labels are
//!   stored one per key as `label.KEY`. The final record repeats every start
//!   key, so a reader needs only the last final record when there is one;
//! - in the directory's index `episodes.json` as [`IndexEntryV1`].
//!
//! Times are UTC; `*_ns` values are nanoseconds since the UNIX epoch.

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

/// Version of the metadata records and of the index entries this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// Name of the MCAP metadata record written when recording starts.
pub const START_RECORD: &str = "kata.episode.start";
/// Name of the MCAP metadata record written when the file is closed.
pub const FINAL_RECORD: &str = "kata.episode.final";
/// Prefix of label keys in the metadata records (`label.task` = `reach`).
pub const LABEL_PREFIX: &str = "label.";

/// Keys of the MCAP metadata records.
pub mod keys {
    /// [`super::FORMAT_VERSION`] as a decimal string.
    pub const FORMAT_VERSION: &str = "format_version";
    /// Episode id (the file stem).
    pub const ID: &str = "id";
    /// `demonstration` or `policy-run`.
    pub const KIND: &str = "kind";
    /// Who demonstrated or supervised.
    pub const OPERATOR: &str = "operator";
    /// Robot name.
    pub const ROBOT: &str = "robot";
    /// Robot profile name.
    pub const ROBOT_PROFILE: &str = "robot_profile";
    /// Hash of the robot profile's source.
    pub const ROBOT_PROFILE_HASH: &str = "robot_profile_hash";
    /// Teleoperation source (keyboard, gamepad, leader arm, policy, ...).
    pub const DEVICE: &str = "device";
    /// Start time, RFC 3339 UTC (for people).
    pub const START_TIME: &str = "start_time";
    /// Start time [ns since the UNIX epoch] (authoritative).
    pub const START_TIME_NS: &str = "start_time_ns";
    /// Final record only: `complete`, `recovered` or `truncated`.
    pub const STATUS: &str = "status";
    /// Final record only: `success`, `failure`, `aborted` or `unknown`.
    pub const OUTCOME: &str = "outcome";
    /// Final record only: free text.
    pub const NOTES: &str = "notes";
    /// Final record only, when known: end time [ns since the UNIX epoch].
    pub const END_TIME_NS: &str = "end_time_ns";
}

/// A malformed id, label or metadata value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MetaError {
    /// An episode id that cannot be a file name.
    #[error("bad episode id `{0}`: use 1 to 128 of A-Z a-z 0-9 _ - . (not starting with `.`)")]
    BadId(String),
    /// A label key that is not allowed.
    #[error("bad label key `{0}`: use 1 to 64 of A-Z a-z 0-9 _ - .")]
    BadLabelKey(String),
    /// A label value with control characters.
    #[error("bad value for label `{0}`: no control characters allowed")]
    BadLabelValue(String),
    /// A field with an unknown value.
    #[error("bad {field} `{value}` (expected one of: {expected})")]
    BadValue {
        /// Which field.
        field: &'static str,
        /// What was found.
        value: String,
        /// The values allowed.
        expected: &'static str,
    },
    /// A required metadata key is missing.
    #[error("metadata record has no `{0}`")]
    Missing(&'static str),
    /// The record's format version is not [`FORMAT_VERSION`].
    #[error("unsupported metadata format_version `{0}` (this build reads {FORMAT_VERSION})")]
    Version(String),
}

macro_rules! string_enum {
    ($(#[$m:meta])* $name:ident, $field:literal, { $($(#[$vm:meta])* $var:ident => $s:literal),+ $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name { $($(#[$vm])* $var),+ }
        impl $name {
            /// Every value, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$var),+];
            /// The name used on disk and on the command line.
            pub fn as_str(self) -> &'static str {
                match self { $($name::$var => $s),+ }
            }
        }
        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }
        impl FromStr for $name {
            type Err = MetaError;
            fn from_str(s: &str) -> Result<Self, MetaError> {
                match s {
                    $($s => Ok($name::$var),)+
                    _ => Err(MetaError::BadValue {
                        field: $field,
                        value: s.to_string(),
                        expected: concat!($($s, " "),+),
                    }),
                }
            }
        }
    };
}

string_enum!(
    /// What an episode is.
    EpisodeKind, "kind", {
        /// A person (or script) demonstrating through a teleoperation device.
        Demonstration => "demonstration",
        /// A trained policy driving the robot.
        PolicyRun => "policy-run",
    }
);

string_enum!(
    /// How the task went, as the operator judged it.
    Outcome, "outcome", {
        /// Not judged.
        Unknown => "unknown",
        /// The task was done.
        Success => "success",
        /// The task was not done.
        Failure => "failure",
        /// Stopped before the end.
        Aborted => "aborted",
    }
);

string_enum!(
    /// The state of an episode's file.
    Status, "status", {
        /// Being written (`ID.mcap.part`); after a crash, waiting for recovery.
        Recording => "recording",
        /// Finished normally.
        Complete => "complete",
        /// Salvaged from a part file after a crash.
        Recovered => "recovered",
        /// Closed early after a write error (e.g. a full disk), holding what was written before it.
        Truncated => "truncated",
    }
);

/// What the station knows when recording starts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EpisodeMeta {
    /// Labels as key=value (style, configuration, task, ...).
    pub labels: BTreeMap<String, String>,
    /// Who demonstrated or supervised.
    pub operator: String,
    /// Robot name.
    pub robot: String,
    /// Robot profile name.
    pub robot_profile: String,
    /// Hash of the robot profile's source ([`crate::profile::RobotProfile::source_hash`]).
    pub robot_profile_hash: String,
    /// Teleoperation source (keyboard, gamepad, leader arm, policy, ...).
    pub device: String,
    /// Demonstration or policy run.
    pub kind: EpisodeKind,
}

impl Default for EpisodeMeta {
    fn default() -> Self {
        Self {
            labels: BTreeMap::new(),
            operator: String::new(),
            robot: String::new(),
            robot_profile: String::new(),
            robot_profile_hash: String::new(),
            device: String::new(),
            kind: EpisodeKind::Demonstration,
        }
    }
}

impl EpisodeMeta {
    /// The metadata of a new episode of robot `robot` laid out as
    /// `profile`: the robot and its profile (name and hash), who recorded it
    /// (`$USER`; [`Self::operator`] may be set after), the device, the kind
    /// and `labels`. The one place episodes get their metadata.
    pub fn for_robot(
        profile: &crate::profile::RobotProfile,
        robot: &str,
        device: &str,
        kind: EpisodeKind,
        labels: BTreeMap<String, String>,
    ) -> Self {
        Self {
            labels,
            operator: std::env::var("USER").unwrap_or_default(),
            robot: robot.to_string(),
            robot_profile: profile.name.clone(),
            robot_profile_hash: profile.source_hash.clone(),
            device: device.to_string(),
            kind,
        }
    }
}

/// A new episode's id at time `t` on station `station` (a [`station_part`]):
/// `STATION-` [`episode_id_at`], with `play-` after the station's name for a
/// policy run, e.g. `lab-pc-20250301-142233-123`, `lab-pc-play-...`. The
/// station's name keeps ids from several stations apart in one store.
pub fn new_episode_id(kind: EpisodeKind, station: &str, t: SystemTime) -> String {
    match kind {
        EpisodeKind::Demonstration => format!("{station}-{}", episode_id_at(t)),
        EpisodeKind::PolicyRun => format!("{station}-play-{}", episode_id_at(t)),
    }
}

/// The environment variable that names this station in its episode ids
/// (default: the host's name).
pub const STATION_ENV: &str = "KATA_STATION";

/// This station's name for its episode ids: `$KATA_STATION` if set, else the
/// host's short name, made an id part by [`station_part`].
pub fn station_name() -> String {
    let given = std::env::var(STATION_ENV)
        .ok()
        .filter(|s| !s.trim().is_empty());
    station_part(&given.or_else(host_name).unwrap_or_default())
}

/// The host's name as the kernel has it, if it can be read.
fn host_name() -> Option<String> {
    ["/proc/sys/kernel/hostname", "/etc/hostname"]
        .iter()
        .find_map(|p| std::fs::read_to_string(p).ok())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
}

/// `name` as the station part of an id: its first DNS label, lower case,
/// every character outside `a-z 0-9 _ -` made `-`, at most 32 characters,
/// no `-` at either end; `station` when nothing is left.
pub fn station_part(name: &str) -> String {
    let short = name.trim().split('.').next().unwrap_or_default();
    let part: String = short
        .chars()
        .map(|c| {
            let c = c.to_ascii_lowercase();
            if c.is_ascii_alphanumeric() || c == '_' {
                c
            } else {
                '-'
            }
        })
        .take(32)
        .collect();
    let part = part.trim_matches('-');
    if part.is_empty() {
        "station".to_string()
    } else {
        part.to_string()
    }
}

/// Everything known about one episode: its index entry.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeInfo {
    /// Episode id; the file is `ID.mcap` (or `ID.mcap.part` while recording).
    pub id: String,
    /// What was given when recording started (labels may be edited later).
    pub meta: EpisodeMeta,
    /// When recording started.
    pub start_time: SystemTime,
    /// State of the file.
    pub status: Status,
    /// How the task went.
    pub outcome: Outcome,
    /// Free text.
    pub notes: String,
    /// When recording ended, when known.
    pub end_time: Option<SystemTime>,
    /// Span of the messages' log times [s], when there are messages.
    pub duration_s: Option<f64>,
    /// Messages in the file.
    pub message_count: u64,
    /// Size of the file [bytes].
    pub size_bytes: u64,
}

impl EpisodeInfo {
    /// A fresh entry for an episode that starts recording now.
    pub fn starting(id: &str, meta: EpisodeMeta, start_time: SystemTime) -> Self {
        Self {
            id: id.to_string(),
            meta,
            start_time,
            status: Status::Recording,
            outcome: Outcome::Unknown,
            notes: String::new(),
            end_time: None,
            duration_s: None,
            message_count: 0,
            size_bytes: 0,
        }
    }

    /// The file name of a closed episode: `ID.mcap`.
    pub fn file_name(&self) -> String {
        file_name(&self.id)
    }

    /// The start record's string map.
    pub fn start_record(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        let mut put = |k: &str, v: String| {
            m.insert(k.to_string(), v);
        };
        put(keys::FORMAT_VERSION, FORMAT_VERSION.to_string());
        put(keys::ID, self.id.clone());
        put(keys::KIND, self.meta.kind.to_string());
        put(keys::OPERATOR, self.meta.operator.clone());
        put(keys::ROBOT, self.meta.robot.clone());
        put(keys::ROBOT_PROFILE, self.meta.robot_profile.clone());
        put(
            keys::ROBOT_PROFILE_HASH,
            self.meta.robot_profile_hash.clone(),
        );
        put(keys::DEVICE, self.meta.device.clone());
        put(keys::START_TIME, format_time(self.start_time));
        put(keys::START_TIME_NS, time_to_ns(self.start_time).to_string());
        for (k, v) in &self.meta.labels {
            m.insert(format!("{LABEL_PREFIX}{k}"), v.clone());
        }
        m
    }

    /// The final record's string map: the start keys plus status, outcome, notes and end time.
    pub fn final_record(&self) -> BTreeMap<String, String> {
        let mut m = self.start_record();
        m.insert(keys::STATUS.into(), self.status.to_string());
        m.insert(keys::OUTCOME.into(), self.outcome.to_string());
        m.insert(keys::NOTES.into(), self.notes.clone());
        if let Some(t) = self.end_time {
            m.insert(keys::END_TIME_NS.into(), time_to_ns(t).to_string());
        }
        m
    }

    /// Read a start or final record back. The status is `Recording` when the
    /// record has none (a start record); counts and size are zero (they come
    /// from the file, not the record).
    pub fn from_record(m: &BTreeMap<String, String>) -> Result<Self, MetaError> {
        let get = |k: &'static str| m.get(k).ok_or(MetaError::Missing(k));
        let version = get(keys::FORMAT_VERSION)?;
        if version.parse::<u32>().ok() != Some(FORMAT_VERSION) {
            return Err(MetaError::Version(version.clone()));
        }
        let id = get(keys::ID)?.clone();
        validate_id(&id)?;
        let start_ns: u64 = get(keys::START_TIME_NS)?
            .parse()
            .map_err(|_| MetaError::BadValue {
                field: "start_time_ns",
                value: m[keys::START_TIME_NS].clone(),
                expected: "an integer",
            })?;
        let end_time = match m.get(keys::END_TIME_NS) {
            None => None,
            Some(v) => Some(ns_to_time(v.parse().map_err(|_| MetaError::BadValue {
                field: "end_time_ns",
                value: v.clone(),
                expected: "an integer",
            })?)),
        };
        let labels = m
            .iter()
            .filter_map(|(k, v)| Some((k.strip_prefix(LABEL_PREFIX)?.to_string(), v.clone())))
            .collect();
        let text = |k: &str| m.get(k).cloned().unwrap_or_default();
        Ok(Self {
            id,
            meta: EpisodeMeta {
                labels,
                operator: text(keys::OPERATOR),
                robot: text(keys::ROBOT),
                robot_profile: text(keys::ROBOT_PROFILE),
                robot_profile_hash: text(keys::ROBOT_PROFILE_HASH),
                device: text(keys::DEVICE),
                kind: get(keys::KIND)?.parse()?,
            },
            start_time: ns_to_time(start_ns),
            status: match m.get(keys::STATUS) {
                Some(s) => s.parse()?,
                None => Status::Recording,
            },
            outcome: match m.get(keys::OUTCOME) {
                Some(s) => s.parse()?,
                None => Outcome::Unknown,
            },
            notes: text(keys::NOTES),
            end_time,
            duration_s: None,
            message_count: 0,
            size_bytes: 0,
        })
    }

    /// The index's on-disk form.
    pub fn to_disk(&self) -> IndexEntryV1 {
        IndexEntryV1 {
            id: self.id.clone(),
            file: self.file_name(),
            status: self.status.to_string(),
            kind: self.meta.kind.to_string(),
            operator: self.meta.operator.clone(),
            robot: self.meta.robot.clone(),
            robot_profile: self.meta.robot_profile.clone(),
            robot_profile_hash: self.meta.robot_profile_hash.clone(),
            device: self.meta.device.clone(),
            labels: self.meta.labels.clone(),
            outcome: self.outcome.to_string(),
            notes: self.notes.clone(),
            start_time: format_time(self.start_time),
            start_time_ns: time_to_ns(self.start_time),
            end_time_ns: self.end_time.map(time_to_ns),
            duration_s: self.duration_s,
            message_count: self.message_count,
            size_bytes: self.size_bytes,
        }
    }

    /// From the index's on-disk form, validating every field.
    pub fn from_disk(e: &IndexEntryV1) -> Result<Self, MetaError> {
        validate_id(&e.id)?;
        validate_labels(&e.labels)?;
        Ok(Self {
            id: e.id.clone(),
            meta: EpisodeMeta {
                labels: e.labels.clone(),
                operator: e.operator.clone(),
                robot: e.robot.clone(),
                robot_profile: e.robot_profile.clone(),
                robot_profile_hash: e.robot_profile_hash.clone(),
                device: e.device.clone(),
                kind: e.kind.parse()?,
            },
            start_time: ns_to_time(e.start_time_ns),
            status: e.status.parse()?,
            outcome: e.outcome.parse()?,
            notes: e.notes.clone(),
            end_time: e.end_time_ns.map(ns_to_time),
            duration_s: e.duration_s,
            message_count: e.message_count,
            size_bytes: e.size_bytes,
        })
    }
}

/// One episode in `episodes.json`, format version 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IndexEntryV1 {
    /// Episode id.
    pub id: String,
    /// File name in the directory (`ID.mcap`).
    pub file: String,
    /// [`Status`] name.
    pub status: String,
    /// [`EpisodeKind`] name.
    pub kind: String,
    /// Operator.
    pub operator: String,
    /// Robot name.
    pub robot: String,
    /// Robot profile name.
    pub robot_profile: String,
    /// Robot profile hash.
    pub robot_profile_hash: String,
    /// Teleoperation source.
    pub device: String,
    /// Labels.
    pub labels: BTreeMap<String, String>,
    /// [`Outcome`] name.
    pub outcome: String,
    /// Notes.
    pub notes: String,
    /// Start time, RFC 3339 UTC (for people; `start_time_ns` is authoritative).
    pub start_time: String,
    /// Start time [ns since the UNIX epoch].
    pub start_time_ns: u64,
    /// End time [ns since the UNIX epoch], when known.
    pub end_time_ns: Option<u64>,
    /// Span of the messages' log times [s].
    pub duration_s: Option<f64>,
    /// Messages in the file.
    pub message_count: u64,
    /// File size [bytes].
    pub size_bytes: u64,
}

/// `episodes.json`, format version 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IndexFileV1 {
    /// Always [`FORMAT_VERSION`].
    pub format_version: u32,
    /// Episodes by start time, then id.
    pub episodes: Vec<IndexEntryV1>,
}

/// The file name of a closed episode: `ID.mcap`.
pub fn file_name(id: &str) -> String {
    format!("{id}.mcap")
}

/// The file name of an episode being recorded: `ID.mcap.part`.
pub fn part_name(id: &str) -> String {
    format!("{id}.mcap.part")
}

/// Check that `id` can be used as a file stem: 1 to 128 of `A-Z a-z 0-9 _ - .`, not starting with `.`.
pub fn validate_id(id: &str) -> Result<(), MetaError> {
    let ok = !id.is_empty()
        && id.len() <= 128
        && !id.starts_with('.')
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(MetaError::BadId(id.to_string()))
    }
}

/// Check a label key (1 to 64 of `A-Z a-z 0-9 _ - .`) and its value (no control characters).
pub fn validate_label(key: &str, value: &str) -> Result<(), MetaError> {
    let ok = !key.is_empty()
        && key.len() <= 64
        && key
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b));
    if !ok {
        return Err(MetaError::BadLabelKey(key.to_string()));
    }
    if value.chars().any(char::is_control) {
        return Err(MetaError::BadLabelValue(key.to_string()));
    }
    Ok(())
}

/// Check every label with [`validate_label`].
pub fn validate_labels(labels: &BTreeMap<String, String>) -> Result<(), MetaError> {
    labels.iter().try_for_each(|(k, v)| validate_label(k, v))
}

/// Parse `key=value` (split at the first `=`), validated.
pub fn parse_label(s: &str) -> Result<(String, String), MetaError> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| MetaError::BadLabelKey(s.to_string()))?;
    validate_label(k, v)?;
    Ok((k.to_string(), v.to_string()))
}

/// Nanoseconds since the UNIX epoch (0 before it, saturating far in the future).
pub fn time_to_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

/// The time `ns` nanoseconds after the UNIX epoch.
pub fn ns_to_time(ns: u64) -> SystemTime {
    UNIX_EPOCH + Duration::from_nanos(ns)
}

/// RFC 3339 UTC with milliseconds, e.g. `2025-03-01T14:22:33.123Z`.
pub fn format_time(t: SystemTime) -> String {
    humantime::format_rfc3339_millis(t).to_string()
}

/// An id from a time: `YYYYMMDD-HHMMSS-mmm` (UTC, milliseconds), e.g. `20250301-142233-123`.
pub fn episode_id_at(t: SystemTime) -> String {
    // 2025-03-01T14:22:33.123Z
    let s = format_time(t);
    let digits: String = s.chars().filter(char::is_ascii_digit).collect();
    if digits.len() >= 17 {
        format!("{}-{}-{}", &digits[..8], &digits[8..14], &digits[14..17])
    } else {
        digits
    }
}

#[cfg(test)]
mod tests;
