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
//!
//! With a `[camera]` in the profile, each tick also gets the latest camera
//! frame received (log time) at or before its state, decoded and scaled to
//! the camera's size; states before the first frame are skipped like those
//! before the first command. The state's image-latent entries stay NaN:
//! the autoencoder fills them in when it is trained
//! ([`crate::model::policy_train`]).

use std::path::{Path, PathBuf};

use crate::episode::meta::{EpisodeInfo, EpisodeKind, Status};
use crate::episode::reading::RecordedMessage;
use crate::episode::reading::{EpisodeFile, ReadError};
use crate::episode::store::{EpisodeStore, StoreError};
use crate::episode::Episode;
use crate::profile::{CameraSpec, ImageFormat, RobotProfile};
use crate::wire::codec::{CodecError, CommandCodec, StateAssembler, StateCodec};
use crate::wire::image::{frame_from_compressed, frame_from_image, Frame, ImageError};
use crate::wire::msg::{
    self, CompressedImage, Float64MultiArray, Image, JointState, RosMessage, WireError,
};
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
    /// A camera message did not decode into a frame.
    #[error("{path}: message {index} on `{topic}`: {source}")]
    Image {
        /// The file.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Message number in the file (0-based).
        index: u64,
        /// What was wrong.
        source: Box<ImageError>,
    },
    /// The profile has a camera and the episode no frames from it.
    #[error("{path}: no camera frames on `{topic}` (the profile's [camera] topic)")]
    NoFrames {
        /// The file.
        path: PathBuf,
        /// The camera topic looked for.
        topic: String,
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
    /// Leading states dropped because no command had been sent yet (or, with
    /// a camera, no frame had been received).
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
    /// The camera frame of each tick (scaled to the profile's camera size);
    /// empty when the profile has no camera.
    pub frames: Vec<Frame>,
    /// How they were aligned.
    pub report: AlignReport,
}

/// One state as read: robot stamp [s], publish time [ns] (see
/// [`publish_or_log_ns`]), `s`, and the index of the latest camera frame
/// received by then.
type ReadState = (f64, u64, Vec<f64>, Option<usize>);

/// When `m` was sent [ns since the Unix epoch]: its publish time, or its log
/// time where the file has none (0).
fn publish_or_log_ns(m: &RecordedMessage) -> u64 {
    if m.publish_time_ns != 0 {
        m.publish_time_ns
    } else {
        m.log_time_ns
    }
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
    // A profile whose state is all derived (the camera latent) ticks on its
    // observed JointStates, which the codec reads beside the state.
    let mut assembler = StateAssembler::new(StateCodec::new(profile));
    let mut camera = profile.camera.as_ref().map(CameraTrack::new);
    let commands = CommandCodec::new(profile);
    let mut states: Vec<ReadState> = Vec::new();
    // (publish time [ns], u)
    let mut sent: Vec<(u64, Vec<f64>)> = Vec::new();
    let mut command = vec![f64::NAN; commands.n_command()];
    // The latest publish time among the messages of the state being
    // assembled: the state is complete only once all of them were sent.
    let mut state_ns = 0u64;
    for (index, m) in file.messages()?.enumerate() {
        let m = m?;
        let index = index as u64;
        let sent_ns = publish_or_log_ns(&m);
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
        let state = if let Some(i) = assembler.codec().topic_index(topic) {
            state_ns = state_ns.max(sent_ns);
            let js = msg::decode::<JointState>(&m.data).map_err(wire)?;
            assembler
                .on_message(i, &js)
                .map_err(codec)?
                .map(|s| (s.stamp_s, s.values))
        } else if let Some(i) = commands.topic_index(topic) {
            let a = msg::decode::<Float64MultiArray>(&m.data).map_err(wire)?;
            commands.decode_into(i, &a, &mut command).map_err(codec)?;
            if command.iter().all(|v| v.is_finite()) {
                sent.push((sent_ns, command.clone()));
            }
            None
        } else {
            if let Some(c) = camera.as_mut().filter(|c| c.spec.topic == topic) {
                c.pending = Some((index, m));
            }
            None
        };
        if let Some((stamp_s, values)) = state {
            let frame = match camera.as_mut() {
                Some(c) => c.latest(path)?,
                None => None,
            };
            states.push((stamp_s, std::mem::take(&mut state_ns), values, frame));
        }
    }
    // One publisher's clock only moves forward; commands of several are
    // put in publication order.
    sent.sort_by_key(|(ns, _)| *ns);
    let mut skipped_no_frame = 0;
    if let Some(c) = &camera {
        if c.frames.is_empty() && c.pending.is_none() {
            return Err(AlignError::NoFrames {
                path: path.to_path_buf(),
                topic: c.spec.topic.clone(),
            });
        }
        skipped_no_frame = states.iter().take_while(|s| s.3.is_none()).count();
        states.drain(..skipped_no_frame);
    }
    let (episode, used, mut report) = align(&info, &states, &sent, profile.control_period_s())
        .ok_or_else(|| AlignError::TooShort {
            path: path.to_path_buf(),
            what: format!(
                "{} states{} and {} commands do not make two ticks with a command before them",
                states.len() + skipped_no_frame,
                if camera.is_some() {
                    format!(" ({skipped_no_frame} before the first camera frame)")
                } else {
                    String::new()
                },
                sent.len()
            ),
        })?;
    report.states += skipped_no_frame;
    report.skipped_leading += skipped_no_frame;
    let frames = match camera {
        Some(c) => used
            .iter()
            .filter_map(|&si| states[si].3.and_then(|f| c.frames.get(f).cloned()))
            .collect(),
        None => Vec::new(),
    };
    Ok(LoadedEpisode {
        info,
        episode,
        frames,
        report,
    })
}

/// The camera messages of an episode: the latest one is kept as it came
/// and decoded only when a state follows it, so frames no tick uses are
/// never decoded.
struct CameraTrack<'p> {
    spec: &'p CameraSpec,
    /// The latest camera message not decoded yet, with its number.
    pending: Option<(u64, RecordedMessage)>,
    /// The frames decoded so far.
    frames: Vec<Frame>,
}

impl<'p> CameraTrack<'p> {
    fn new(spec: &'p CameraSpec) -> Self {
        CameraTrack {
            spec,
            pending: None,
            frames: Vec::new(),
        }
    }

    /// Index into `frames` of the latest frame received so far.
    fn latest(&mut self, path: &Path) -> Result<Option<usize>, AlignError> {
        if let Some((index, m)) = self.pending.take() {
            let frame = self.decode(&m).map_err(|e| match e {
                Ok(wire) => AlignError::Wire {
                    path: path.to_path_buf(),
                    topic: m.channel.topic.clone(),
                    index,
                    source: Box::new(wire),
                },
                Err(image) => AlignError::Image {
                    path: path.to_path_buf(),
                    topic: m.channel.topic.clone(),
                    index,
                    source: Box::new(image),
                },
            })?;
            self.frames.push(frame);
        }
        Ok(self.frames.len().checked_sub(1))
    }

    /// The frame in `m` at the camera's size: the message's recorded type
    /// says raw or compressed (the profile's format when it names neither).
    fn decode(&self, m: &RecordedMessage) -> Result<Frame, Result<WireError, ImageError>> {
        let (w, h) = (self.spec.width_px, self.spec.height_px);
        let compressed = match m.channel.schema_name.as_str() {
            CompressedImage::TYPE_NAME => true,
            Image::TYPE_NAME => false,
            _ => self.spec.format == ImageFormat::Compressed,
        };
        if compressed {
            let msg = msg::decode::<CompressedImage>(&m.data).map_err(Ok)?;
            frame_from_compressed(&msg, w, h).map_err(Err)
        } else {
            let msg = msg::decode::<Image>(&m.data).map_err(Ok)?;
            frame_from_image(&msg, w, h).map_err(Err)
        }
    }
}

/// Put `states` on a grid at `period_s` and pair each with its command;
/// also which state each tick took.
fn align(
    info: &EpisodeInfo,
    states: &[ReadState],
    sent: &[(u64, Vec<f64>)],
    period_s: f64,
) -> Option<(Episode, Vec<usize>, AlignReport)> {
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
    let window = states.get(start..end)?;
    let t0 = window[0].0;
    let t_end = window.last()?.0;
    let n_ticks = ((t_end - t0) / period_s + 0.5).floor() as usize + 1;
    let mut episode = Episode {
        id: info.id.clone(),
        labels: info.meta.labels.clone(),
        state: Vec::with_capacity(n_ticks),
        command: Vec::with_capacity(n_ticks),
    };
    let mut used = Vec::with_capacity(n_ticks);
    let (mut si, mut ci) = (0usize, 0usize);
    let mut last_used = None;
    for k in 0..n_ticks {
        let grid_s = t0 + k as f64 * period_s;
        while si + 1 < window.len() && window[si + 1].0 <= grid_s + 0.5 * period_s {
            si += 1;
        }
        if last_used == Some(si) {
            report.held_ticks += 1;
        }
        last_used = Some(si);
        let (_, sent_ns, s, _) = &window[si];
        while ci + 1 < sent.len() && sent[ci + 1].0 < *sent_ns {
            ci += 1;
        }
        episode.state.push(s.clone());
        episode.command.push(sent[ci].1.clone());
        used.push(start + si);
    }
    report.ticks = episode.len();
    (episode.len() >= 2).then_some((episode, used, report))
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
        if is_training_episode(&info) {
            out.push(load_indexed(&store, info, profile)?);
        }
    }
    Ok(out)
}

/// The episodes `ids` of the episode directory `dir`, in that order, with
/// their labels as the index holds them now (a training server's cache
/// holds several robots' episodes; a job names the ones it trains on).
pub fn load_listed(
    dir: &Path,
    profile: &RobotProfile,
    ids: &[String],
) -> Result<Vec<LoadedEpisode>, AlignError> {
    let store = EpisodeStore::new(dir);
    let index = store.list()?;
    ids.iter()
        .map(|id| {
            let info = index
                .iter()
                .find(|i| &i.id == id)
                .cloned()
                .ok_or_else(|| store.unknown(id))?;
            load_indexed(&store, info, profile)
        })
        .collect()
}

/// The episode of index entry `info`, with the labels the index holds (an
/// episode is relabelled after recording).
fn load_indexed(
    store: &EpisodeStore,
    info: EpisodeInfo,
    profile: &RobotProfile,
) -> Result<LoadedEpisode, AlignError> {
    let mut loaded = load_episode(&store.file_path(&info.id), profile)?;
    loaded.episode.labels = info.meta.labels.clone();
    loaded.info = info;
    Ok(loaded)
}

#[cfg(test)]
mod tests;
