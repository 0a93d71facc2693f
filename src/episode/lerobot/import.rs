//! A LeRobot dataset v3.0 to kata episodes.
//!
//! Each dataset episode becomes one kata episode file holding the messages
//! a robot of the given profile would have sent: per frame `k` at time
//! `t_k` (the `timestamp` column, else `frame_index / fps`), the camera
//! frame and the command at `t_k - dt/2`, then the JointState of `s_k` at
//! `t_k`, so that aligning the file gives back tick `k = (s_k, u_k)`.
//! Observed signals the dataset does not hold are NaN (missing), as ROS
//! allows.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use arrow_array::RecordBatch;

use super::{
    camera_feature, is_measured, read_info, FeatureV3, InfoV3, LeRobotError, ACTION_FEATURE,
    STATE_FEATURE,
};
use crate::episode::meta::{self, EpisodeKind, EpisodeMeta, Outcome};
use crate::episode::recording::{ChannelId, RecordOptions, Recorder};
use crate::episode::store::EpisodeStore;
use crate::profile::{ImageFormat, RobotProfile, SignalRole};
use crate::wire::codec::{CommandCodec, StateCodec};
use crate::wire::image::{encode_png, Frame};
use crate::wire::msg::{self, CompressedImage, Header, Time};
use crate::wire::topics::{key_expr, robot_topics};

mod read;

use read::{
    batch_reader, data_files, float_column, image_column, int_column, read_extras, read_tasks,
    vector_column, EpisodeExtras,
};

/// What to import, and how its features map to the profile's signals.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// The dataset's root directory (holding `meta/info.json`).
    pub dataset: PathBuf,
    /// The episode directory to add the episodes to.
    pub out: PathBuf,
    /// Robot name the episodes are recorded as [default: the profile's name].
    pub robot: Option<String>,
    /// The feature holding the state signals: matched by the feature's
    /// entry names when it has them, else by position.
    pub state_feature: String,
    /// The feature holding the command signals, matched the same way.
    pub action_feature: String,
    /// The camera's feature [default: the profile's camera name, else the
    /// dataset's only image feature].
    pub image_feature: Option<String>,
}

impl ImportOptions {
    /// Import `dataset` into `out` with LeRobot's usual feature names.
    pub fn new(dataset: impl Into<PathBuf>, out: impl Into<PathBuf>) -> Self {
        ImportOptions {
            dataset: dataset.into(),
            out: out.into(),
            robot: None,
            state_feature: STATE_FEATURE.into(),
            action_feature: ACTION_FEATURE.into(),
            image_feature: None,
        }
    }
}

/// What an import did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ImportReport {
    /// Episodes written.
    pub episodes: usize,
    /// Frames written.
    pub frames: usize,
    /// Episodes left alone because their id is already in the directory.
    pub skipped_existing: usize,
    /// Values outside the profile's signal limits (kept as they are).
    pub out_of_limits: usize,
}

/// Where each of the profile's signals of one role is in a feature.
struct Mapping {
    feature: String,
    /// Per signal of the role, in profile order, its entry in the
    /// feature's vector (`None`: a camera latent, computed, not imported).
    entries: Vec<Option<usize>>,
    /// The feature's width.
    width: usize,
}

/// One episode's frames as read.
#[derive(Default)]
struct EpisodeRows {
    frame_index: Vec<i64>,
    timestamp: Vec<Option<f64>>,
    task_index: Vec<Option<i64>>,
    state: Vec<Vec<f64>>,
    action: Vec<Vec<f64>>,
    images: Vec<Vec<u8>>,
}

/// Import the LeRobot dataset `opts.dataset` into the episode directory
/// `opts.out` as `profile`'s episodes. `progress(done, total)` is called
/// after each episode. Never overwrites: an episode whose id is taken is
/// skipped and counted.
pub fn import(
    opts: &ImportOptions,
    profile: &RobotProfile,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ImportReport, LeRobotError> {
    let root = &opts.dataset;
    let info = read_info(root)?;
    let info_path = root.join(super::INFO_FILE);
    let state = mapping(
        &info,
        &info_path,
        &opts.state_feature,
        profile,
        SignalRole::State,
    )?;
    let action = mapping(
        &info,
        &info_path,
        &opts.action_feature,
        profile,
        SignalRole::Command,
    )?;
    let image = image_feature(&info, &info_path, opts, profile)?;
    let tasks = read_tasks(root)?;
    let extras = read_extras(root)?;
    let files = data_files(root)?;
    if files.is_empty() {
        return Err(LeRobotError::Empty {
            path: root.join("data"),
            what: "no Parquet data files".into(),
        });
    }
    let robot = opts.robot.clone().unwrap_or_else(|| profile.name.clone());
    let writer = EpisodeWriter::new(profile, &robot, &opts.out, &info, root);
    let total = info.total_episodes as usize;
    let mut report = ImportReport::default();
    let mut current: Option<(i64, EpisodeRows)> = None;
    let mut done: Vec<i64> = Vec::new();
    let mut flush = |index: i64, rows: EpisodeRows, report: &mut ImportReport, done: usize| {
        let extra = extras.get(&index).cloned().unwrap_or_default();
        let task = extra.task.clone().or_else(|| {
            rows.task_index
                .first()
                .copied()
                .flatten()
                .and_then(|t| tasks.get(&t).cloned())
        });
        writer.write(index, rows, extra, task, report)?;
        progress(done, total.max(done));
        Ok::<(), LeRobotError>(())
    };
    for path in &files {
        for batch in batch_reader(path)? {
            let batch = batch.map_err(LeRobotError::arrow(path))?;
            let columns = BatchColumns::of(&batch, path, &state, &action, image.as_deref())?;
            for r in 0..batch.num_rows() {
                let ep = columns.episode_index[r];
                if current.as_ref().map(|(i, _)| *i) != Some(ep) {
                    if let Some((i, rows)) = current.take() {
                        done.push(i);
                        flush(i, rows, &mut report, done.len())?;
                    }
                    if done.contains(&ep) {
                        return Err(LeRobotError::field(
                            path,
                            "episode_index",
                            format!(
                                "the rows of episode {ep} to be contiguous (they restart here)"
                            ),
                        ));
                    }
                    current = Some((ep, EpisodeRows::default()));
                }
                if let Some((_, rows)) = current.as_mut() {
                    columns.push_row(r, rows, &state, &action);
                }
            }
        }
    }
    if let Some((i, rows)) = current.take() {
        done.push(i);
        flush(i, rows, &mut report, done.len())?;
    }
    Ok(report)
}

/// The state signals the dataset must hold: those measured on the wire
/// (a camera latent is computed from the images, not imported).
fn wanted_signals(profile: &RobotProfile, role: SignalRole) -> Vec<&crate::profile::Signal> {
    profile
        .signals
        .iter()
        .filter(|s| s.role == role && is_measured(s))
        .collect()
}

/// Where `profile`'s signals of `role` are in feature `name`.
fn mapping(
    info: &InfoV3,
    path: &Path,
    name: &str,
    profile: &RobotProfile,
    role: SignalRole,
) -> Result<Mapping, LeRobotError> {
    let signals = wanted_signals(profile, role);
    let wanted: Vec<&str> = signals.iter().map(|s| s.name.as_str()).collect();
    let all: Vec<&crate::profile::Signal> =
        profile.signals.iter().filter(|s| s.role == role).collect();
    // Per profile signal, its place among the wanted ones.
    let place = |found: &[usize]| -> Vec<Option<usize>> {
        let mut next = found.iter();
        all.iter()
            .map(|s| {
                if is_measured(s) {
                    next.next().copied()
                } else {
                    None
                }
            })
            .collect()
    };
    let Some(feature) = info.features.get(name) else {
        if wanted.is_empty() {
            return Ok(Mapping {
                feature: name.into(),
                entries: place(&[]),
                width: 0,
            });
        }
        return Err(LeRobotError::field(
            path,
            format!("features.{name}"),
            format!(
                "a feature holding the profile's {} [{}]; the dataset has [{}]",
                role_name(role),
                wanted.join(", "),
                info.features.keys().cloned().collect::<Vec<_>>().join(", ")
            ),
        ));
    };
    check_vector(feature, path, name)?;
    let width = feature.shape[0];
    let entries: Vec<usize> = match feature.entry_names() {
        Some(names) if wanted.iter().all(|w| names.iter().any(|n| n == w)) => wanted
            .iter()
            .filter_map(|w| names.iter().position(|n| n == w))
            .collect(),
        _ if width == wanted.len() => (0..width).collect(),
        names => {
            return Err(LeRobotError::field(
                path,
                format!("features.{name}.names"),
                format!(
                "the profile's {} [{}] by name, or {} entries to take in order; found {} entries{}",
                role_name(role),
                wanted.join(", "),
                wanted.len(),
                width,
                names.map_or(String::new(), |n| format!(" named [{}]", n.join(", ")))
            ),
            ))
        }
    };
    Ok(Mapping {
        feature: name.into(),
        entries: place(&entries),
        width,
    })
}

fn role_name(role: SignalRole) -> &'static str {
    match role {
        SignalRole::State => "state signals",
        SignalRole::Command => "command signals",
        SignalRole::Observed => "observed signals",
    }
}

fn check_vector(feature: &FeatureV3, path: &Path, name: &str) -> Result<(), LeRobotError> {
    if !matches!(feature.dtype.as_str(), "float32" | "float64") {
        return Err(LeRobotError::field(
            path,
            format!("features.{name}.dtype"),
            format!("float32 or float64, found `{}`", feature.dtype),
        ));
    }
    if feature.shape.len() != 1 {
        return Err(LeRobotError::field(
            path,
            format!("features.{name}.shape"),
            format!("a vector ([N]), found {:?}", feature.shape),
        ));
    }
    Ok(())
}

/// The image feature to read, for a profile with a camera.
fn image_feature(
    info: &InfoV3,
    path: &Path,
    opts: &ImportOptions,
    profile: &RobotProfile,
) -> Result<Option<String>, LeRobotError> {
    if profile.camera.is_none() {
        return Ok(None);
    }
    let visual: Vec<&String> = info
        .features
        .iter()
        .filter(|(_, f)| matches!(f.dtype.as_str(), "image" | "video"))
        .map(|(k, _)| k)
        .collect();
    let name = match (&opts.image_feature, camera_feature(profile)) {
        (Some(n), _) => n.clone(),
        (None, Some(c)) if info.features.contains_key(&c) => c,
        _ if visual.len() == 1 => visual[0].clone(),
        _ => {
            return Err(LeRobotError::field(
                path,
                "features",
                format!(
                    "one image feature for the profile's camera (or name one); found [{}]",
                    visual
                        .iter()
                        .map(|s| s.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            ))
        }
    };
    match info.features.get(&name).map(|f| f.dtype.as_str()) {
        Some("image") => Ok(Some(name)),
        Some("video") => Err(LeRobotError::field(
            path,
            format!("features.{name}.dtype"),
            "embedded images (`image`): kata does not decode MP4 video; convert the dataset with the images embedded",
        )),
        Some(other) => Err(LeRobotError::field(
            path,
            format!("features.{name}.dtype"),
            format!("`image`, found `{other}`"),
        )),
        None => Err(LeRobotError::field(
            path,
            format!("features.{name}"),
            "an image feature of that name",
        )),
    }
}

/// The columns of one record batch that an import uses.
struct BatchColumns {
    episode_index: Vec<i64>,
    frame_index: Option<Vec<i64>>,
    timestamp: Option<Vec<Option<f64>>>,
    task_index: Option<Vec<i64>>,
    state: Vec<Vec<f64>>,
    action: Vec<Vec<f64>>,
    images: Option<Vec<Vec<u8>>>,
}

impl BatchColumns {
    fn of(
        batch: &RecordBatch,
        path: &Path,
        state: &Mapping,
        action: &Mapping,
        image: Option<&str>,
    ) -> Result<Self, LeRobotError> {
        let optional_int = |name: &str| {
            batch
                .column_by_name(name)
                .map(|_| int_column(batch, name, path))
                .transpose()
        };
        let vectors = |m: &Mapping| {
            if m.entries.iter().all(Option::is_none) {
                Ok(vec![Vec::new(); batch.num_rows()])
            } else {
                vector_column(batch, &m.feature, m.width, path)
            }
        };
        Ok(BatchColumns {
            episode_index: int_column(batch, "episode_index", path)?,
            frame_index: optional_int("frame_index")?,
            timestamp: float_column(batch, "timestamp", path)?,
            task_index: optional_int("task_index")?,
            state: vectors(state)?,
            action: vectors(action)?,
            images: image.map(|n| image_column(batch, n, path)).transpose()?,
        })
    }

    fn push_row(&self, r: usize, rows: &mut EpisodeRows, state: &Mapping, action: &Mapping) {
        let pick = |v: &[f64], m: &Mapping| {
            m.entries
                .iter()
                .map(|e| e.and_then(|i| v.get(i).copied()).unwrap_or(f64::NAN))
                .collect::<Vec<_>>()
        };
        rows.frame_index.push(
            self.frame_index
                .as_ref()
                .map_or(rows.frame_index.len() as i64, |f| f[r]),
        );
        rows.timestamp
            .push(self.timestamp.as_ref().and_then(|t| t[r]));
        rows.task_index.push(self.task_index.as_ref().map(|t| t[r]));
        rows.state.push(pick(&self.state[r], state));
        rows.action.push(pick(&self.action[r], action));
        if let Some(images) = &self.images {
            rows.images.push(images[r].clone());
        }
    }
}

/// Writes imported episodes into the episode directory.
struct EpisodeWriter<'a> {
    profile: &'a RobotProfile,
    robot: &'a str,
    out: &'a Path,
    fps: f64,
    dataset: &'a Path,
    prefix: String,
    states: StateCodec,
    commands: CommandCodec,
}

impl<'a> EpisodeWriter<'a> {
    fn new(
        profile: &'a RobotProfile,
        robot: &'a str,
        out: &'a Path,
        info: &InfoV3,
        dataset: &'a Path,
    ) -> Self {
        let name = dataset
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let clean: String = name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                    c
                } else {
                    '_'
                }
            })
            .take(80)
            .collect();
        EpisodeWriter {
            profile,
            robot,
            out,
            fps: info.fps,
            dataset,
            prefix: format!("lerobot-{clean}"),
            states: StateCodec::new(profile),
            commands: CommandCodec::new(profile),
        }
    }

    /// Write dataset episode `index` as a kata episode.
    fn write(
        &self,
        index: i64,
        mut rows: EpisodeRows,
        extra: EpisodeExtras,
        task: Option<String>,
        report: &mut ImportReport,
    ) -> Result<(), LeRobotError> {
        let id = match extra.id.filter(|id| meta::validate_id(id).is_ok()) {
            Some(id) => id,
            None => format!("{}-{index:06}", self.prefix),
        };
        let store = EpisodeStore::new(self.out);
        if store.get(&id).is_ok() || store.file_path(&id).exists() {
            report.skipped_existing += 1;
            return Ok(());
        }
        sort_by_frame(&mut rows);
        let mut labels = extra.labels;
        if let Some(task) = task {
            let task: String = task
                .chars()
                .map(|c| if c.is_control() { ' ' } else { c })
                .collect();
            labels
                .entry(super::export::TASK_LABEL.into())
                .or_insert(task);
        }
        labels.retain(|k, v| meta::validate_label(k, v).is_ok());
        let meta = EpisodeMeta::for_robot(
            self.profile,
            self.robot,
            "lerobot-import",
            EpisodeKind::Demonstration,
            labels,
        );
        let mut rec = Recorder::create(self.out, &id, meta, RecordOptions::default())?;
        let mut channels: BTreeMap<String, ChannelId> = BTreeMap::new();
        for t in robot_topics(self.profile, self.robot) {
            let ch = rec.add_channel(&t.ros_topic, t.type_name, t.schema)?;
            channels.insert(t.key.clone(), ch);
        }
        let base_ns = meta::time_to_ns(std::time::SystemTime::now());
        let dt = 1.0 / self.fps;
        let observed = vec![f64::NAN; self.profile.observed.len()];
        let n = rows.state.len();
        for k in 0..n {
            let t = rows.timestamp[k].unwrap_or(rows.frame_index[k] as f64 * dt);
            // The state at t (one period after the log's start, so the
            // camera frame and the command half a period before it fit).
            let state_ns = base_ns + ((t.max(0.0) + dt) * 1e9).round() as u64;
            let before_ns = state_ns - (dt * 0.5e9) as u64;
            report.out_of_limits += self.out_of_limits(&rows.state[k], &rows.action[k]);
            if let Some(bytes) = rows.images.get(k) {
                if let Some((key, data)) = self.camera_message(bytes, t, index, k)? {
                    if let Some(ch) = channels.get(&key) {
                        rec.write(*ch, before_ns, before_ns, &data)?;
                    }
                }
            }
            for (topic, a) in self.commands.encode(&rows.action[k]) {
                let log = before_ns + 1;
                if let (Some(ch), Ok(data)) =
                    (channels.get(&key_expr(self.robot, topic)), msg::encode(&a))
                {
                    rec.write(*ch, log, log, &data)?;
                }
            }
            for (topic, js) in self.states.encode(&rows.state[k], &observed, t) {
                let log = state_ns;
                if let (Some(ch), Ok(data)) =
                    (channels.get(&key_expr(self.robot, topic)), msg::encode(&js))
                {
                    rec.write(*ch, log, log, &data)?;
                }
            }
        }
        let notes = format!(
            "imported from the LeRobot dataset {} (episode {index})",
            self.dataset.display()
        );
        rec.finish(extra.outcome.unwrap_or(Outcome::Unknown), &notes)?;
        report.episodes += 1;
        report.frames += n;
        Ok(())
    }

    /// The camera message of one frame as the profile's camera sends it:
    /// (its Zenoh key, the encoded message).
    fn camera_message(
        &self,
        bytes: &[u8],
        t: f64,
        index: i64,
        k: usize,
    ) -> Result<Option<(String, Vec<u8>)>, LeRobotError> {
        let Some(camera) = &self.profile.camera else {
            return Ok(None);
        };
        let bad = |what: String| {
            LeRobotError::field(self.dataset, format!("episode {index} frame {k}"), what)
        };
        let decoded = image::load_from_memory(bytes)
            .map_err(|e| bad(format!("a PNG or JPEG image: {e}")))?
            .to_rgb8();
        let (w, h) = decoded.dimensions();
        let frame = Frame::new(w, h, decoded.into_raw())
            .map_err(|e| bad(e.to_string()))?
            .resized(camera.width_px, camera.height_px);
        let header = Header {
            stamp: Time::from_secs_f64(t),
            frame_id: String::new(),
        };
        let data = match camera.format {
            ImageFormat::Raw => msg::encode(&frame.to_image_msg(header)),
            ImageFormat::Compressed => {
                let png = encode_png(&frame).map_err(|e| bad(e.to_string()))?;
                msg::encode(&CompressedImage {
                    header,
                    format: "png".into(),
                    data: png,
                })
            }
        }
        .map_err(|e| bad(e.to_string()))?;
        Ok(Some((key_expr(self.robot, &camera.topic), data)))
    }

    /// How many of `s` and `u` lie outside their signals' limits.
    fn out_of_limits(&self, s: &[f64], u: &[f64]) -> usize {
        let check = |role: SignalRole, v: &[f64]| {
            self.profile
                .signals
                .iter()
                .filter(|s| s.role == role)
                .zip(v)
                .filter(|(sig, x)| x.is_finite() && !(sig.min..=sig.max).contains(*x))
                .count()
        };
        check(SignalRole::State, s) + check(SignalRole::Command, u)
    }
}

/// Put an episode's rows in frame order.
fn sort_by_frame(rows: &mut EpisodeRows) {
    let mut order: Vec<usize> = (0..rows.frame_index.len()).collect();
    order.sort_by_key(|&i| rows.frame_index[i]);
    if order.iter().enumerate().all(|(i, &j)| i == j) {
        return;
    }
    fn permute<T: Clone>(v: &mut Vec<T>, order: &[usize]) {
        if v.len() == order.len() {
            *v = order.iter().map(|&i| v[i].clone()).collect();
        }
    }
    permute(&mut rows.frame_index, &order);
    permute(&mut rows.timestamp, &order);
    permute(&mut rows.task_index, &order);
    permute(&mut rows.state, &order);
    permute(&mut rows.action, &order);
    permute(&mut rows.images, &order);
}
