//! kata episodes to a LeRobot dataset v3.0.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{
    Float32Builder, Float64Builder, Int64Builder, ListBuilder, StringBuilder,
};
use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use serde_json::{json, Value};

use super::stats::{stats_json, ImageStats, Stats};
use super::video::{EpisodeVideo, VideoFiles, VIDEO_CODEC, VIDEO_PIX_FMT};
use super::{
    camera_feature, is_measured, signal_names, FeatureV3, InfoV3, LeRobotError, ACTION_FEATURE,
    CHUNK_SIZE, CODEBASE_VERSION, DATA_FILE_SIZE_MB, DATA_PATH, EPISODES_FILE, INFO_FILE,
    KATA_ID_COLUMN, KATA_LABELS_COLUMN, KATA_OUTCOME_COLUMN, KATA_PB_COLUMN, STATE_FEATURE,
    STATS_FILE, TASKS_FILE, VIDEO_FILE_SIZE_MB, VIDEO_PATH,
};
use crate::episode::align::{load_training_set, LoadedEpisode};
use crate::profile::{RobotProfile, SignalRole};
use crate::wire::image::encode_png;

mod data;

use data::{create_file, data_schema, writer_properties, DataWriter, FrameColumns};

/// The label whose value is an episode's task text, when it has one.
pub const TASK_LABEL: &str = "task";

/// What to export, and where.
#[derive(Debug, Clone)]
pub struct ExportOptions {
    /// The episode directory (its training episodes are exported).
    pub episodes: PathBuf,
    /// The dataset directory to create (must not exist, or be empty).
    pub out: PathBuf,
    /// `robot_type` in `info.json` [default: the profile's name].
    pub robot_type: Option<String>,
    /// How the camera's frames go into the dataset (profiles with a camera).
    pub frames: FrameExport,
    /// A checkpoint trained on these episodes: its `p_k` go into the
    /// `kata/p` episode column.
    pub checkpoint: Option<PathBuf>,
    /// The task of episodes without a `task` label [default: the
    /// profile's description, else its name].
    pub task: Option<String>,
}

/// How an export writes the camera's frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FrameExport {
    /// Embedded in the data files as PNG images (feature dtype `image`).
    #[default]
    Images,
    /// As MP4 video under `videos/` (feature dtype `video`).
    Video,
    /// Left out.
    None,
}

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExportReport {
    /// Episodes written.
    pub episodes: usize,
    /// Frames (ticks) written.
    pub frames: usize,
    /// Data files written.
    pub data_files: usize,
    /// Video files written.
    pub video_files: usize,
    /// Distinct tasks.
    pub tasks: usize,
    /// Episodes that got a `p_k` from the checkpoint.
    pub with_pb: usize,
    /// Bytes written, every file together.
    pub bytes: u64,
}

/// One exported episode's row of `meta/episodes`.
struct EpisodeRow {
    index: i64,
    task: String,
    length: i64,
    chunk: u64,
    file: u64,
    from: i64,
    stats: BTreeMap<String, Stats>,
    id: String,
    labels: String,
    outcome: String,
    pb: Option<Vec<f64>>,
    video: Option<EpisodeVideo>,
}

/// Export the training episodes of `opts.episodes`, read as `profile`, to
/// a new LeRobot dataset at `opts.out`. `progress(done, total)` is called
/// after each episode.
pub fn export(
    opts: &ExportOptions,
    profile: &RobotProfile,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ExportReport, LeRobotError> {
    let out = &opts.out;
    refuse_non_empty(out)?;
    let fps = integral_fps(profile)?;
    let episodes = load_training_set(&opts.episodes, profile)?;
    if episodes.is_empty() {
        return Err(LeRobotError::Empty {
            path: opts.episodes.clone(),
            what: "no training episodes to export".into(),
        });
    }
    let pbs = match &opts.checkpoint {
        Some(path) => checkpoint_pbs(path)?,
        None => BTreeMap::new(),
    };
    let camera = camera_feature(profile).filter(|_| opts.frames != FrameExport::None);
    let mut videos = match (&camera, &profile.camera) {
        (Some(cam), Some(spec)) if opts.frames == FrameExport::Video => Some(VideoFiles::new(
            out,
            VIDEO_PATH,
            cam,
            (spec.width_px, spec.height_px),
            fps,
            (CHUNK_SIZE, VIDEO_FILE_SIZE_MB * 1024 * 1024),
        )),
        _ => None,
    };
    let embedded = camera.as_deref().filter(|_| videos.is_none());
    // A camera latent is computed from the images, not a measurement: it
    // stays out of `observation.state` (absent when the state is all latent).
    let state_signals: Vec<usize> = profile
        .signals
        .iter()
        .filter(|s| s.role == SignalRole::State)
        .enumerate()
        .filter(|(_, s)| is_measured(s))
        .map(|(i, _)| i)
        .collect();
    let state_names: Vec<String> = signal_names(profile, SignalRole::State)
        .into_iter()
        .enumerate()
        .filter(|(i, _)| state_signals.contains(i))
        .map(|(_, n)| n)
        .collect();
    let action_names = signal_names(profile, SignalRole::Command);
    let default_task = opts.task.clone().unwrap_or_else(|| {
        if profile.description.is_empty() {
            profile.name.clone()
        } else {
            profile.description.clone()
        }
    });
    let mut tasks: Vec<String> = Vec::new();
    let schema = data_schema(state_names.len(), action_names.len(), embedded);
    let mut data = DataWriter::new(out, schema);
    let mut rows = Vec::with_capacity(episodes.len());
    let mut all = FrameColumns::default();
    let mut image_stats = ImageStats::default();
    let mut report = ExportReport::default();
    for (k, ep) in episodes.iter().enumerate() {
        let task = ep
            .episode
            .labels
            .get(TASK_LABEL)
            .cloned()
            .unwrap_or_else(|| default_task.clone());
        let task_index = match tasks.iter().position(|t| *t == task) {
            Some(i) => i,
            None => {
                tasks.push(task.clone());
                tasks.len() - 1
            }
        };
        let from = report.frames as i64;
        let columns = FrameColumns::of(ep, &state_signals, k as i64, from, task_index as i64, fps);
        if camera.is_some() {
            episode_frames(ep, &opts.episodes, &mut image_stats)?;
        }
        let video = match &mut videos {
            Some(v) => Some(v.write(&ep.frames)?),
            None => None,
        };
        let images = match embedded {
            Some(_) => Some(episode_pngs(ep, &opts.episodes)?),
            None => None,
        };
        let (chunk, file) = data.write(&columns, images)?;
        let pb = pbs.get(&ep.info.id).cloned();
        report.with_pb += usize::from(pb.is_some());
        rows.push(EpisodeRow {
            index: k as i64,
            task,
            length: ep.episode.len() as i64,
            chunk,
            file,
            from,
            stats: columns.stats(),
            id: ep.info.id.clone(),
            labels: serde_json::to_string(&ep.episode.labels).unwrap_or_else(|_| "{}".into()),
            outcome: ep.info.outcome.as_str().to_string(),
            pb,
            video,
        });
        report.frames += ep.episode.len();
        all.extend(columns);
        progress(k + 1, episodes.len());
    }
    report.data_files = data.finish()?;
    if let Some(v) = videos {
        report.video_files = v.finish()?;
    }
    report.episodes = rows.len();
    report.tasks = tasks.len();
    write_episodes(out, &rows, !pbs.is_empty(), camera.as_deref())?;
    write_tasks(out, &tasks)?;
    let mut stats = serde_json::Map::new();
    for (name, s) in all.stats() {
        stats.insert(name, stats_json(&s));
    }
    if let (Some(cam), Some(s)) = (&camera, image_stats.to_json()) {
        stats.insert(cam.clone(), s);
    }
    write_json(&out.join(STATS_FILE), &Value::Object(stats))?;
    let info = info(
        profile,
        opts,
        fps,
        &report,
        &state_names,
        &action_names,
        camera.as_deref(),
    );
    write_json(
        &out.join(INFO_FILE),
        &serde_json::to_value(&info).unwrap_or(Value::Null),
    )?;
    report.bytes = dir_size(out)?;
    Ok(report)
}

/// Refuse to write into a directory that holds anything.
fn refuse_non_empty(out: &Path) -> Result<(), LeRobotError> {
    match std::fs::read_dir(out) {
        Ok(mut entries) => {
            if entries.next().is_some() {
                return Err(LeRobotError::Io {
                    path: out.to_path_buf(),
                    source: std::io::Error::new(
                        std::io::ErrorKind::AlreadyExists,
                        "the dataset directory exists and is not empty (nothing is overwritten)",
                    ),
                });
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(LeRobotError::io(out)(e)),
    }
}

/// LeRobot's `fps` is an integer: the profile's control rate must be one.
fn integral_fps(profile: &RobotProfile) -> Result<u32, LeRobotError> {
    let hz = profile.control_rate_hz;
    if (hz - hz.round()).abs() > 1e-9 || hz < 1.0 {
        return Err(LeRobotError::field(
            &profile.origin,
            "control_rate_hz",
            format!("LeRobot datasets need a whole number of frames per second, found {hz}"),
        ));
    }
    Ok(hz.round() as u32)
}

/// The `p_k` of every episode of the checkpoint at `path`, by episode id.
fn checkpoint_pbs(path: &Path) -> Result<BTreeMap<String, Vec<f64>>, LeRobotError> {
    let ckpt =
        crate::model::checkpoint::Checkpoint::load(path).map_err(|e| LeRobotError::Json {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    Ok(ckpt
        .meta
        .pb
        .into_iter()
        .map(|e| (e.episode_id, e.p))
        .collect())
}

/// Check that `ep` has a frame for each tick and add them to `stats`.
fn episode_frames(
    ep: &LoadedEpisode,
    dir: &Path,
    stats: &mut ImageStats,
) -> Result<(), LeRobotError> {
    if ep.frames.len() != ep.episode.len() {
        return Err(LeRobotError::field(
            &dir.join(&ep.info.id),
            "camera",
            format!(
                "a frame for each of the {} ticks, found {}",
                ep.episode.len(),
                ep.frames.len()
            ),
        ));
    }
    for f in &ep.frames {
        stats.add(&f.rgb);
    }
    Ok(())
}

/// Each tick's frame of `ep` as PNG bytes.
fn episode_pngs(ep: &LoadedEpisode, dir: &Path) -> Result<Vec<Vec<u8>>, LeRobotError> {
    ep.frames
        .iter()
        .map(|f| {
            encode_png(f)
                .map_err(|e| LeRobotError::field(&dir.join(&ep.info.id), "camera", e.to_string()))
        })
        .collect()
}

/// `meta/episodes/chunk-000/file-000.parquet`: one row per episode.
fn write_episodes(
    out: &Path,
    rows: &[EpisodeRow],
    with_pb: bool,
    camera: Option<&str>,
) -> Result<(), LeRobotError> {
    let path = out.join(EPISODES_FILE);
    let int_column = |f: &dyn Fn(&EpisodeRow) -> i64| -> ArrayRef {
        Arc::new(Int64Array::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    let mut fields = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    let mut push = |name: &str, column: ArrayRef| {
        fields.push(Field::new(name, column.data_type().clone(), true));
        columns.push(column);
    };
    push("episode_index", int_column(&|r| r.index));
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for r in rows {
        tasks.values().append_value(&r.task);
        tasks.append(true);
    }
    push("tasks", Arc::new(tasks.finish()));
    push("length", int_column(&|r| r.length));
    push("data/chunk_index", int_column(&|r| r.chunk as i64));
    push("data/file_index", int_column(&|r| r.file as i64));
    push("dataset_from_index", int_column(&|r| r.from));
    push("dataset_to_index", int_column(&|r| r.from + r.length));
    push("meta/episodes/chunk_index", int_column(&|_| 0));
    push("meta/episodes/file_index", int_column(&|_| 0));
    let videos: Option<Vec<EpisodeVideo>> = rows.iter().map(|r| r.video).collect();
    if let (Some(cam), Some(videos)) = (camera, videos) {
        let ints = |f: fn(&EpisodeVideo) -> u64| -> ArrayRef {
            Arc::new(Int64Array::from_iter_values(
                videos.iter().map(|v| f(v) as i64),
            ))
        };
        let times = |f: fn(&EpisodeVideo) -> f64| -> ArrayRef {
            Arc::new(Float64Array::from_iter_values(videos.iter().map(f)))
        };
        push(&format!("videos/{cam}/chunk_index"), ints(|v| v.chunk));
        push(&format!("videos/{cam}/file_index"), ints(|v| v.file));
        push(&format!("videos/{cam}/from_timestamp"), times(|v| v.from_s));
        push(&format!("videos/{cam}/to_timestamp"), times(|v| v.to_s));
    }
    if let Some(first) = rows.first() {
        for (feature, stats) in &first.stats {
            for stat in stats.keys() {
                let name = format!("stats/{feature}/{stat}");
                let column: ArrayRef = if stat == "count" {
                    let mut b = ListBuilder::new(Int64Builder::new());
                    for r in rows {
                        let v = r.stats.get(feature).and_then(|s| s.get(stat));
                        b.values().append_slice(
                            &v.map_or(Vec::new(), |v| v.iter().map(|c| *c as i64).collect()),
                        );
                        b.append(true);
                    }
                    Arc::new(b.finish())
                } else {
                    let mut b = ListBuilder::new(Float64Builder::new());
                    for r in rows {
                        let v = r.stats.get(feature).and_then(|s| s.get(stat));
                        b.values().append_slice(v.map_or(&[][..], |v| v.as_slice()));
                        b.append(true);
                    }
                    Arc::new(b.finish())
                };
                push(&name, column);
            }
        }
    }
    let strings = |f: &dyn Fn(&EpisodeRow) -> &str| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<_>>()))
    };
    push(KATA_ID_COLUMN, strings(&|r| &r.id));
    push(KATA_LABELS_COLUMN, strings(&|r| &r.labels));
    push(KATA_OUTCOME_COLUMN, strings(&|r| &r.outcome));
    if with_pb {
        let mut b = ListBuilder::new(Float32Builder::new());
        for r in rows {
            match &r.pb {
                Some(p) => {
                    b.values()
                        .append_slice(&p.iter().map(|v| *v as f32).collect::<Vec<_>>());
                    b.append(true);
                }
                None => b.append(false),
            }
        }
        push(KATA_PB_COLUMN, Arc::new(b.finish()));
    }
    let schema = Arc::new(Schema::new(fields));
    write_table(&path, schema, columns)
}

/// `meta/tasks.parquet`: `task_index` with the task text as the pandas
/// index `task`, as LeRobot's `write_tasks` (`DataFrame.to_parquet`) leaves it.
fn write_tasks(out: &Path, tasks: &[String]) -> Result<(), LeRobotError> {
    let path = out.join(TASKS_FILE);
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{
            "name": null, "field_name": null, "pandas_type": "unicode",
            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}
        }],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode",
             "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "kata", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.0"
    });
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, true),
        Field::new("task", DataType::Utf8, true),
    ])
    .with_metadata(std::collections::HashMap::from([(
        "pandas".to_string(),
        pandas.to_string(),
    )]));
    let columns: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(0..tasks.len() as i64)),
        Arc::new(StringArray::from_iter_values(tasks.iter())),
    ];
    write_table(&path, Arc::new(schema), columns)
}

/// One Parquet file holding one record batch.
fn write_table(path: &Path, schema: SchemaRef, columns: Vec<ArrayRef>) -> Result<(), LeRobotError> {
    let batch = RecordBatch::try_new(schema.clone(), columns).map_err(LeRobotError::arrow(path))?;
    let file = create_file(path)?;
    let mut writer = ArrowWriter::try_new(file, schema, Some(writer_properties()))
        .map_err(LeRobotError::parquet(path))?;
    writer.write(&batch).map_err(LeRobotError::parquet(path))?;
    writer.close().map_err(LeRobotError::parquet(path))?;
    Ok(())
}

fn write_json(path: &Path, value: &Value) -> Result<(), LeRobotError> {
    let file = create_file(path)?;
    serde_json::to_writer_pretty(std::io::BufWriter::new(file), value).map_err(|e| {
        LeRobotError::Json {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    })
}

/// `meta/info.json`.
fn info(
    profile: &RobotProfile,
    opts: &ExportOptions,
    fps: u32,
    report: &ExportReport,
    state_names: &[String],
    action_names: &[String],
    camera: Option<&str>,
) -> InfoV3 {
    let mut features = BTreeMap::new();
    if !state_names.is_empty() {
        features.insert(
            STATE_FEATURE.to_string(),
            FeatureV3::vector(state_names.to_vec()),
        );
    }
    features.insert(
        ACTION_FEATURE.to_string(),
        FeatureV3::vector(action_names.to_vec()),
    );
    let video = camera.is_some() && opts.frames == FrameExport::Video;
    if let (Some(cam), Some(spec)) = (camera, &profile.camera) {
        features.insert(
            cam.to_string(),
            FeatureV3 {
                dtype: if video { "video" } else { "image" }.into(),
                shape: vec![spec.height_px as usize, spec.width_px as usize, 3],
                names: json!(["height", "width", "channel"]),
                info: video.then(|| {
                    json!({
                        "video.height": spec.height_px,
                        "video.width": spec.width_px,
                        "video.codec": VIDEO_CODEC,
                        "video.pix_fmt": VIDEO_PIX_FMT,
                        "video.is_depth_map": false,
                        "video.fps": fps,
                        "video.channels": 3,
                        "has_audio": false,
                    })
                }),
            },
        );
    }
    features.insert("timestamp".into(), FeatureV3::scalar("float32"));
    for name in ["frame_index", "episode_index", "index", "task_index"] {
        features.insert(name.into(), FeatureV3::scalar("int64"));
    }
    InfoV3 {
        codebase_version: CODEBASE_VERSION.into(),
        robot_type: Some(
            opts.robot_type
                .clone()
                .unwrap_or_else(|| profile.name.clone()),
        ),
        total_episodes: report.episodes as u64,
        total_frames: report.frames as u64,
        total_tasks: report.tasks as u64,
        chunks_size: CHUNK_SIZE,
        data_files_size_in_mb: DATA_FILE_SIZE_MB,
        video_files_size_in_mb: VIDEO_FILE_SIZE_MB,
        fps: fps as f64,
        splits: [("train".to_string(), format!("0:{}", report.episodes))].into(),
        data_path: DATA_PATH.into(),
        video_path: video.then(|| VIDEO_PATH.into()),
        features,
    }
}

/// Bytes of every file under `dir`.
fn dir_size(dir: &Path) -> Result<u64, LeRobotError> {
    let mut total = 0;
    for entry in std::fs::read_dir(dir).map_err(LeRobotError::io(dir))? {
        let entry = entry.map_err(LeRobotError::io(dir))?;
        let meta = entry.metadata().map_err(LeRobotError::io(&entry.path()))?;
        total += if meta.is_dir() {
            dir_size(&entry.path())?
        } else {
            meta.len()
        };
    }
    Ok(total)
}
