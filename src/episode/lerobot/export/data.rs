//! The data files of an export: each episode's per-tick columns, their
//! Parquet schema, and the writer that rolls the files as LeRobot does.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Int64Array, RecordBatch, StringArray,
    StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use super::super::rolling::{EpisodeFile, RollingFiles};
use super::super::stats::{vector_stats, Stats};
use super::super::{
    chunk_file_path, LeRobotError, ACTION_FEATURE, CHUNK_SIZE, DATA_FILE_SIZE_MB, DATA_PATH,
    STATE_FEATURE,
};
use crate::episode::align::LoadedEpisode;

/// The frames' per-tick columns of one episode (and of all, extended).
#[derive(Default)]
pub(super) struct FrameColumns {
    state: Vec<Vec<f64>>,
    action: Vec<Vec<f64>>,
    timestamp: Vec<f32>,
    frame_index: Vec<i64>,
    episode_index: Vec<i64>,
    index: Vec<i64>,
    task_index: Vec<i64>,
}

impl FrameColumns {
    /// Episode `ep`'s columns, with the state entries `state_signals`.
    pub(super) fn of(
        ep: &LoadedEpisode,
        state_signals: &[usize],
        episode: i64,
        from: i64,
        task: i64,
        fps: u32,
    ) -> Self {
        let n = ep.episode.len() as i64;
        FrameColumns {
            state: ep
                .episode
                .state
                .iter()
                .map(|s| state_signals.iter().map(|&i| s[i]).collect())
                .collect(),
            action: ep.episode.command.clone(),
            timestamp: (0..n).map(|i| (i as f64 / fps as f64) as f32).collect(),
            frame_index: (0..n).collect(),
            episode_index: vec![episode; n as usize],
            index: (from..from + n).collect(),
            task_index: vec![task; n as usize],
        }
    }

    pub(super) fn extend(&mut self, other: FrameColumns) {
        self.state.extend(other.state);
        self.action.extend(other.action);
        self.timestamp.extend(other.timestamp);
        self.frame_index.extend(other.frame_index);
        self.episode_index.extend(other.episode_index);
        self.index.extend(other.index);
        self.task_index.extend(other.task_index);
    }

    /// Statistics of every numeric feature, by feature name. Values are
    /// taken as stored (state and action rounded to float32).
    pub(super) fn stats(&self) -> BTreeMap<String, Stats> {
        let as_f32 = |rows: &[Vec<f64>]| -> Vec<Vec<f64>> {
            rows.iter()
                .map(|r| r.iter().map(|v| *v as f32 as f64).collect())
                .collect()
        };
        let scalar = |v: &[f64]| -> Stats {
            let rows: Vec<[f64; 1]> = v.iter().map(|x| [*x]).collect();
            vector_stats(&rows.iter().map(|r| r.as_slice()).collect::<Vec<_>>())
        };
        let ints = |v: &[i64]| scalar(&v.iter().map(|x| *x as f64).collect::<Vec<_>>());
        let mut out = BTreeMap::new();
        for (name, rows) in [(STATE_FEATURE, &self.state), (ACTION_FEATURE, &self.action)] {
            if rows.first().is_some_and(|r| r.is_empty()) {
                continue;
            }
            let rows = as_f32(rows);
            out.insert(
                name.to_string(),
                vector_stats(&rows.iter().map(|r| r.as_slice()).collect::<Vec<_>>()),
            );
        }
        out.insert(
            "timestamp".into(),
            scalar(&self.timestamp.iter().map(|t| *t as f64).collect::<Vec<_>>()),
        );
        out.insert("frame_index".into(), ints(&self.frame_index));
        out.insert("episode_index".into(), ints(&self.episode_index));
        out.insert("index".into(), ints(&self.index));
        out.insert("task_index".into(), ints(&self.task_index));
        out
    }
}

fn list_field(item: DataType) -> Arc<Field> {
    Arc::new(Field::new_list_field(item, true))
}

/// HuggingFace `datasets.Image()` storage: `struct<bytes: binary, path: string>`.
fn image_fields() -> Fields {
    Fields::from(vec![
        Field::new("bytes", DataType::Binary, true),
        Field::new("path", DataType::Utf8, true),
    ])
}

/// The data files' schema.
pub(super) fn data_schema(n_state: usize, n_action: usize, camera: Option<&str>) -> SchemaRef {
    let vector = |name: &str, n: usize| {
        Field::new(
            name,
            DataType::FixedSizeList(list_field(DataType::Float32), n as i32),
            false,
        )
    };
    let mut fields = Vec::new();
    if n_state > 0 {
        fields.push(vector(STATE_FEATURE, n_state));
    }
    fields.push(vector(ACTION_FEATURE, n_action));
    if let Some(cam) = camera {
        fields.push(Field::new(cam, DataType::Struct(image_fields()), true));
    }
    fields.push(Field::new("timestamp", DataType::Float32, false));
    for name in ["frame_index", "episode_index", "index", "task_index"] {
        fields.push(Field::new(name, DataType::Int64, false));
    }
    Arc::new(Schema::new(fields))
}

pub(super) fn writer_properties() -> WriterProperties {
    WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build()
}

/// One open data file.
struct ParquetFile {
    path: PathBuf,
    writer: ArrowWriter<File>,
}

impl EpisodeFile for ParquetFile {
    fn bytes(&self) -> u64 {
        self.writer.bytes_written() as u64
    }

    fn close(self) -> Result<(), LeRobotError> {
        self.writer
            .close()
            .map_err(LeRobotError::parquet(&self.path))?;
        Ok(())
    }
}

/// The data files: one row group per episode, a new file once one passes
/// [`DATA_FILE_SIZE_MB`], a new chunk directory every [`CHUNK_SIZE`] files.
pub(super) struct DataWriter<'a> {
    root: &'a Path,
    schema: SchemaRef,
    files: RollingFiles<ParquetFile>,
}

impl<'a> DataWriter<'a> {
    pub(super) fn new(root: &'a Path, schema: SchemaRef) -> Self {
        DataWriter {
            root,
            schema,
            files: RollingFiles::new(CHUNK_SIZE, DATA_FILE_SIZE_MB * 1024 * 1024),
        }
    }

    /// Write one episode; returns the chunk and file it went to.
    pub(super) fn write(
        &mut self,
        c: &FrameColumns,
        images: Option<Vec<Vec<u8>>>,
    ) -> Result<(u64, u64), LeRobotError> {
        let (root, schema) = (self.root, &self.schema);
        let (slot, open) = self.files.current(|slot| {
            let path = root.join(chunk_file_path(DATA_PATH, slot.chunk, slot.file));
            let file = create_file(&path)?;
            let writer = ArrowWriter::try_new(file, schema.clone(), Some(writer_properties()))
                .map_err(LeRobotError::parquet(&path))?;
            Ok(ParquetFile { path, writer })
        })?;
        let path = &open.path;
        let batch = frame_batch(schema, c, images).map_err(LeRobotError::arrow(path))?;
        open.writer
            .write(&batch)
            .map_err(LeRobotError::parquet(path))?;
        open.writer.flush().map_err(LeRobotError::parquet(path))?;
        self.files.episode_done()?;
        Ok((slot.chunk, slot.file))
    }

    /// Close the last file; returns how many files were written.
    pub(super) fn finish(self) -> Result<usize, LeRobotError> {
        self.files.finish()
    }
}

pub(super) fn create_file(path: &Path) -> Result<File, LeRobotError> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(LeRobotError::io(parent))?;
    }
    File::create(path).map_err(LeRobotError::io(path))
}

/// A fixed-size list of float32 from `rows` of width `n`.
fn f32_rows(rows: &[Vec<f64>], n: usize) -> Result<FixedSizeListArray, arrow_schema::ArrowError> {
    let values: Float32Array = rows
        .iter()
        .flat_map(|r| r.iter().map(|v| *v as f32))
        .collect();
    FixedSizeListArray::try_new(
        list_field(DataType::Float32),
        n as i32,
        Arc::new(values),
        None,
    )
}

fn frame_batch(
    schema: &SchemaRef,
    c: &FrameColumns,
    images: Option<Vec<Vec<u8>>>,
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let width = |name: &str| match schema.field_with_name(name).map(|f| f.data_type()) {
        Ok(DataType::FixedSizeList(_, n)) => *n as usize,
        _ => 0,
    };
    let mut columns: Vec<ArrayRef> = Vec::new();
    if schema.field_with_name(STATE_FEATURE).is_ok() {
        columns.push(Arc::new(f32_rows(&c.state, width(STATE_FEATURE))?));
    }
    columns.push(Arc::new(f32_rows(&c.action, width(ACTION_FEATURE))?));
    if let Some(images) = images {
        let paths: Vec<Option<String>> = vec![None; images.len()];
        let bytes = BinaryArray::from_iter_values(images.iter());
        columns.push(Arc::new(StructArray::try_new(
            image_fields(),
            vec![Arc::new(bytes), Arc::new(StringArray::from(paths))],
            None,
        )?));
    }
    columns.push(Arc::new(Float32Array::from(c.timestamp.clone())));
    for v in [&c.frame_index, &c.episode_index, &c.index, &c.task_index] {
        columns.push(Arc::new(Int64Array::from(v.clone())));
    }
    RecordBatch::try_new(schema.clone(), columns)
}
