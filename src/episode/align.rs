//! From a recorded episode file to the per-tick [`Episode`] that training
//! uses: decode the state and command messages as the profile lays them out,
//! and align them to the profile's control rate.
//!
//! States are assembled from the state topics as the live link assembles
//! them ([`StateAssembler`]) and placed on a grid at the control period,
//! timed by their header stamps (robot time). Tick `t` holds the latest state
//! stamped up to half a period after the grid time, and as its command `u_t`
//! the last complete command received (log time) before that state arrived:
//! the command the robot was executing while `s_t` was measured, as in the
//! closed loop (`x_t = (s_t, u_t) -> x_{t+1}`). Leading states with no command
//! before them are skipped, and the episode ends at the first state after the
//! last command (the robot only held it after that); a tick whose state is
//! missing holds the previous one and is counted.

use std::path::{Path, PathBuf};

use crate::episode::meta::{EpisodeInfo, EpisodeKind, Status};
use crate::episode::reading::{EpisodeFile, ReadError};
use crate::episode::store::{EpisodeStore, StoreError};
use crate::episode::Episode;
use crate::profile::RobotProfile;
use crate::wire::codec::{CodecError, CommandCodec, StateAssembler, StateCodec};
use crate::wire::msg::{self, Float64MultiArray, JointState, WireError};
use crate::wire::topics::relative_topic;

/// Label that keeps an episode out of training when set to `true`.
pub const EXCLUDE_LABEL: &str = "exclude";

/// Why an episode file could not be turned into training data.
#[derive(Debug, thiserror::Error)]
pub enum AlignError {
    /// The file could not be read.
    #[error(transparent)]
    Read(#[from] ReadError),
    /// The episode directory could not be listed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A message did not decode as its type.
    #[error("{path}: message {index} on `{topic}`: {source}")]
    Wire {
        /// The file.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Message number in the file (0-based).
        index: u64,
        /// What was wrong.
        source: Box<WireError>,
    },
    /// A message did not carry what the profile says.
    #[error("{path}: message {index} on `{topic}`: {source}")]
    Codec {
        /// The file.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Message number in the file (0-based).
        index: u64,
        /// What was missing.
        source: Box<CodecError>,
    },
    /// The episode was recorded for another robot profile.
    #[error("{path}: recorded with robot profile `{recorded}`, not `{expected}`")]
    Profile {
        /// The file.
        path: PathBuf,
        /// Profile named in the file's metadata.
        recorded: String,
        /// Profile in use.
        expected: String,
    },
    /// Too little data for even two ticks.
    #[error("{path}: {what}")]
    TooShort {
        /// The file.
        path: PathBuf,
        /// What was missing, in words.
        what: String,
    },
}

/// How an episode's messages became ticks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AlignReport {
    /// Complete states assembled.
    pub states: usize,
    /// Complete commands received.
    pub commands: usize,
    /// Ticks in the result.
    pub ticks: usize,
    /// Ticks that held the previous state (no new state on time).
    pub held_ticks: usize,
    /// Leading states dropped because no command had been sent yet.
    pub skipped_leading: usize,
    /// Trailing states dropped: after the first state that followed the last
    /// command, the robot was only holding it.
    pub skipped_trailing: usize,
}

/// One episode read for training.
#[derive(Debug, Clone)]
pub struct LoadedEpisode {
    /// Its index entry (metadata, labels as now).
    pub info: EpisodeInfo,
    /// The aligned ticks.
    pub episode: Episode,
    /// How they were aligned.
    pub report: AlignReport,
}

/// Read episode file `path` and align it to `profile`'s control rate.
pub fn load_episode(path: &Path, profile: &RobotProfile) -> Result<LoadedEpisode, AlignError> {
    let file = EpisodeFile::open(path)?;
    let info = file.info()?;
    if !info.meta.robot_profile.is_empty() && info.meta.robot_profile != profile.name {
        return Err(AlignError::Profile {
            path: path.to_path_buf(),
            recorded: info.meta.robot_profile.clone(),
            expected: profile.name.clone(),
        });
    }
    let mut assembler = StateAssembler::new(StateCodec::new(profile));
    let commands = CommandCodec::new(profile);
    // (stamp [s], log time [ns], s)
    let mut states: Vec<(f64, u64, Vec<f64>)> = Vec::new();
    // (log time [ns], u)
    let mut sent: Vec<(u64, Vec<f64>)> = Vec::new();
    let mut command = vec![f64::NAN; commands.n_command()];
    for (index, m) in file.messages()?.enumerate() {
        let m = m?;
        let index = index as u64;
        let topic = relative_topic(&m.channel.topic, &info.meta.robot);
        let wire = |source| AlignError::Wire {
            path: path.to_path_buf(),
            topic: m.channel.topic.clone(),
            index,
            source: Box::new(source),
        };
        let codec = |source| AlignError::Codec {
            path: path.to_path_buf(),
            topic: m.channel.topic.clone(),
            index,
            source: Box::new(source),
        };
        if let Some(i) = assembler.codec().topic_index(topic) {
            let js = msg::decode::<JointState>(&m.data).map_err(wire)?;
            if let Some(s) = assembler.on_message(i, &js).map_err(codec)? {
                states.push((s.stamp_s, m.log_time_ns, s.values));
            }
        } else if let Some(i) = commands.topic_index(topic) {
            let a = msg::decode::<Float64MultiArray>(&m.data).map_err(wire)?;
            commands.decode_into(i, &a, &mut command).map_err(codec)?;
            if command.iter().all(|v| v.is_finite()) {
                sent.push((m.log_time_ns, command.clone()));
            }
        }
    }
    let (episode, report) =
        align(&info, &states, &sent, profile.control_period_s()).ok_or_else(|| {
            AlignError::TooShort {
                path: path.to_path_buf(),
                what: format!(
                    "{} states and {} commands do not make two ticks with a command before them",
                    states.len(),
                    sent.len()
                ),
            }
        })?;
    Ok(LoadedEpisode {
        info,
        episode,
        report,
    })
}

/// Put `states` on a grid at `period_s` and pair each with its command.
fn align(
    info: &EpisodeInfo,
    states: &[(f64, u64, Vec<f64>)],
    sent: &[(u64, Vec<f64>)],
    period_s: f64,
) -> Option<(Episode, AlignReport)> {
    let mut report = AlignReport {
        states: states.len(),
        commands: sent.len(),
        ..AlignReport::default()
    };
    let first_cmd_ns = sent.first()?.0;
    let start = states.iter().position(|s| s.1 > first_cmd_ns)?;
    report.skipped_leading = start;
    let last_cmd_ns = sent.last()?.0;
    let end = states
        .iter()
        .position(|s| s.1 > last_cmd_ns)
        .map_or(states.len(), |i| i + 1);
    report.skipped_trailing = states.len() - end;
    let states = states.get(start..end)?;
    let t0 = states[0].0;
    let t_end = states.last()?.0;
    let n_ticks = ((t_end - t0) / period_s + 0.5).floor() as usize + 1;
    let mut episode = Episode {
        id: info.id.clone(),
        labels: info.meta.labels.clone(),
        state: Vec::with_capacity(n_ticks),
        command: Vec::with_capacity(n_ticks),
    };
    let (mut si, mut ci) = (0usize, 0usize);
    let mut last_used = None;
    for k in 0..n_ticks {
        let grid_s = t0 + k as f64 * period_s;
        while si + 1 < states.len() && states[si + 1].0 <= grid_s + 0.5 * period_s {
            si += 1;
        }
        if last_used == Some(si) {
            report.held_ticks += 1;
        }
        last_used = Some(si);
        let (_, log_ns, s) = &states[si];
        while ci + 1 < sent.len() && sent[ci + 1].0 < *log_ns {
            ci += 1;
        }
        episode.state.push(s.clone());
        episode.command.push(sent[ci].1.clone());
    }
    report.ticks = episode.len();
    (episode.len() >= 2).then_some((episode, report))
}

/// Whether an episode is training data: a finished demonstration not labelled
/// `exclude=true`.
pub fn is_training_episode(info: &EpisodeInfo) -> bool {
    info.meta.kind == EpisodeKind::Demonstration
        && matches!(
            info.status,
            Status::Complete | Status::Recovered | Status::Truncated
        )
        && info.meta.labels.get(EXCLUDE_LABEL).map(String::as_str) != Some("true")
}

/// Every training episode of the episode directory `dir`, in index order.
pub fn load_training_set(
    dir: &Path,
    profile: &RobotProfile,
) -> Result<Vec<LoadedEpisode>, AlignError> {
    let store = EpisodeStore::new(dir);
    let mut out = Vec::new();
    for info in store.list()? {
        if !is_training_episode(&info) {
            continue;
        }
        let mut loaded = load_episode(&store.file_path(&info.id), profile)?;
        // The index holds the current labels (relabelled after recording).
        loaded.episode.labels = info.meta.labels.clone();
        loaded.info = info;
        out.push(loaded);
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
