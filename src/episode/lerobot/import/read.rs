//! Reading a LeRobot dataset's Parquet files: the data and metadata files
//! that are there, the tasks, kata's own episode columns, and the columns of
//! a record batch as plain values, every mismatch named by file and column.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int64Type};
use arrow_array::{Array, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};

use super::super::{
    LeRobotError, KATA_ID_COLUMN, KATA_LABELS_COLUMN, KATA_OUTCOME_COLUMN, TASKS_FILE,
};
use crate::episode::meta::Outcome;

/// kata's own columns of `meta/episodes`, when the dataset came from kata.
#[derive(Default, Clone)]
pub(super) struct EpisodeExtras {
    pub(super) id: Option<String>,
    pub(super) labels: BTreeMap<String, String>,
    pub(super) outcome: Option<Outcome>,
    pub(super) task: Option<String>,
}

/// Every `data/chunk-*/file-*.parquet`, in path order.
pub(super) fn data_files(root: &Path) -> Result<Vec<PathBuf>, LeRobotError> {
    parquet_files(&root.join("data"))
}

/// `*/*.parquet` under `dir`, sorted; empty when `dir` is missing.
fn parquet_files(dir: &Path) -> Result<Vec<PathBuf>, LeRobotError> {
    let mut out = Vec::new();
    let chunks = match std::fs::read_dir(dir) {
        Ok(c) => c,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(LeRobotError::io(dir)(e)),
    };
    for chunk in chunks {
        let chunk = chunk.map_err(LeRobotError::io(dir))?.path();
        if !chunk.is_dir() {
            continue;
        }
        for f in std::fs::read_dir(&chunk).map_err(LeRobotError::io(&chunk))? {
            let f = f.map_err(LeRobotError::io(&chunk))?.path();
            if f.extension().is_some_and(|e| e == "parquet") {
                out.push(f);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The record batches of the Parquet file `path`, read as they are asked for.
pub(super) fn batch_reader(path: &Path) -> Result<ParquetRecordBatchReader, LeRobotError> {
    let file = File::open(path).map_err(LeRobotError::io(path))?;
    ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|b| b.build())
        .map_err(LeRobotError::parquet(path))
}

/// Every record batch of the Parquet file `path`.
fn read_batches(path: &Path) -> Result<Vec<RecordBatch>, LeRobotError> {
    batch_reader(path)?
        .map(|b| b.map_err(LeRobotError::arrow(path)))
        .collect()
}

/// `meta/tasks.parquet`: task index to text (empty when absent).
pub(super) fn read_tasks(root: &Path) -> Result<BTreeMap<i64, String>, LeRobotError> {
    let path = root.join(TASKS_FILE);
    if !path.exists() {
        return Ok(BTreeMap::new());
    }
    let mut out = BTreeMap::new();
    for batch in read_batches(&path)? {
        let index = int_column(&batch, "task_index", &path)?;
        let text = ["task", "__index_level_0__"]
            .iter()
            .find_map(|n| batch.column_by_name(n))
            .and_then(|c| strings(c.as_ref()))
            .ok_or_else(|| LeRobotError::field(&path, "task", "a string column of task texts"))?;
        for (i, t) in index.iter().zip(text) {
            if let Some(t) = t {
                out.insert(*i, t.to_string());
            }
        }
    }
    Ok(out)
}

/// kata's columns (and the first task) of `meta/episodes`, by episode index.
pub(super) fn read_extras(root: &Path) -> Result<BTreeMap<i64, EpisodeExtras>, LeRobotError> {
    let mut out = BTreeMap::new();
    let files = parquet_files(&root.join("meta/episodes"))?;
    for path in files {
        for batch in read_batches(&path)? {
            let index = int_column(&batch, "episode_index", &path)?;
            let text = |name: &str| batch.column_by_name(name).and_then(|c| strings(c.as_ref()));
            let ids = text(KATA_ID_COLUMN);
            let labels = text(KATA_LABELS_COLUMN);
            let outcomes = text(KATA_OUTCOME_COLUMN);
            let episode_tasks = batch
                .column_by_name("tasks")
                .and_then(|c| c.as_list_opt::<i32>().cloned());
            for (r, ep) in index.iter().enumerate() {
                let mut e = EpisodeExtras::default();
                if let Some(ids) = &ids {
                    e.id = ids[r].clone();
                }
                if let Some(labels) = &labels {
                    if let Some(text) = &labels[r] {
                        e.labels = serde_json::from_str(text).map_err(|err| {
                            LeRobotError::field(
                                &path,
                                KATA_LABELS_COLUMN,
                                format!("a JSON object of strings at row {r}: {err}"),
                            )
                        })?;
                    }
                }
                if let Some(o) = &outcomes {
                    e.outcome = o[r].as_deref().and_then(|o| o.parse().ok());
                }
                if let Some(t) = &episode_tasks {
                    if t.is_valid(r) {
                        e.task = strings(t.value(r).as_ref())
                            .and_then(|v| v.into_iter().flatten().next());
                    }
                }
                out.insert(*ep, e);
            }
        }
    }
    Ok(out)
}

/// A string column (utf8, large utf8 or utf8 view) as its values.
fn strings(column: &dyn Array) -> Option<Vec<Option<String>>> {
    let owned = |v: Option<&str>| v.map(str::to_string);
    match column.data_type() {
        DataType::Utf8 => Some(column.as_string::<i32>().iter().map(owned).collect()),
        DataType::LargeUtf8 => Some(column.as_string::<i64>().iter().map(owned).collect()),
        DataType::Utf8View => Some(column.as_string_view().iter().map(owned).collect()),
        _ => None,
    }
}

/// An int64 column (int32 accepted) as values; nulls are an error.
pub(super) fn int_column(
    batch: &RecordBatch,
    name: &str,
    path: &Path,
) -> Result<Vec<i64>, LeRobotError> {
    let column = batch
        .column_by_name(name)
        .ok_or_else(|| LeRobotError::field(path, name, "an integer column (it is missing)"))?;
    if column.null_count() > 0 {
        return Err(LeRobotError::field(path, name, "no missing values"));
    }
    if let Some(a) = column.as_primitive_opt::<Int64Type>() {
        return Ok(a.values().to_vec());
    }
    if let Some(a) = column.as_primitive_opt::<arrow_array::types::Int32Type>() {
        return Ok(a.values().iter().map(|v| *v as i64).collect());
    }
    Err(LeRobotError::field(
        path,
        name,
        format!("int64, found {}", column.data_type()),
    ))
}

/// A float column (scalar per row) as values.
pub(super) fn float_column(
    batch: &RecordBatch,
    name: &str,
    path: &Path,
) -> Result<Option<Vec<Option<f64>>>, LeRobotError> {
    let Some(column) = batch.column_by_name(name) else {
        return Ok(None);
    };
    if let Some(a) = column.as_primitive_opt::<Float32Type>() {
        return Ok(Some(a.iter().map(|v| v.map(f64::from)).collect()));
    }
    if let Some(a) = column.as_primitive_opt::<Float64Type>() {
        return Ok(Some(a.iter().collect()));
    }
    Err(LeRobotError::field(
        path,
        name,
        format!("float32 or float64, found {}", column.data_type()),
    ))
}

/// A vector column (fixed-size or variable list of float32/float64) as
/// rows of `width` values.
pub(super) fn vector_column(
    batch: &RecordBatch,
    name: &str,
    width: usize,
    path: &Path,
) -> Result<Vec<Vec<f64>>, LeRobotError> {
    let column = batch.column_by_name(name).ok_or_else(|| {
        LeRobotError::field(path, name, "a column of that feature (it is missing)")
    })?;
    let rows: Vec<Option<std::sync::Arc<dyn Array>>> = match column.data_type() {
        DataType::FixedSizeList(..) => column.as_fixed_size_list().iter().collect(),
        DataType::List(_) => column.as_list::<i32>().iter().collect(),
        DataType::LargeList(_) => column.as_list::<i64>().iter().collect(),
        other => {
            return Err(LeRobotError::field(
                path,
                name,
                format!("a list of floats, found {other}"),
            ))
        }
    };
    rows.into_iter()
        .enumerate()
        .map(|(r, row)| {
            let row = row.ok_or_else(|| {
                LeRobotError::field(path, name, format!("a value at row {r} (it is null)"))
            })?;
            let values: Vec<f64> = if let Some(a) = row.as_primitive_opt::<Float32Type>() {
                a.iter().map(|v| v.map_or(f64::NAN, f64::from)).collect()
            } else if let Some(a) = row.as_primitive_opt::<Float64Type>() {
                a.iter().map(|v| v.unwrap_or(f64::NAN)).collect()
            } else {
                return Err(LeRobotError::field(
                    path,
                    name,
                    format!("float32 or float64 entries, found {}", row.data_type()),
                ));
            };
            if values.len() != width {
                return Err(LeRobotError::field(
                    path,
                    name,
                    format!(
                        "{width} entries (as info.json says) at row {r}, found {}",
                        values.len()
                    ),
                ));
            }
            Ok(values)
        })
        .collect()
}

/// An image column (`struct<bytes, path>`) as the encoded bytes of each row.
pub(super) fn image_column(
    batch: &RecordBatch,
    name: &str,
    path: &Path,
) -> Result<Vec<Vec<u8>>, LeRobotError> {
    let column = batch.column_by_name(name).ok_or_else(|| {
        LeRobotError::field(path, name, "a column of that image feature (it is missing)")
    })?;
    let s = column.as_struct_opt().ok_or_else(|| {
        LeRobotError::field(
            path,
            name,
            format!(
                "struct<bytes, path> (embedded images), found {}",
                column.data_type()
            ),
        )
    })?;
    let bytes = s.column_by_name("bytes").ok_or_else(|| {
        LeRobotError::field(
            path,
            format!("{name}.bytes"),
            "the embedded image bytes (images stored as separate files are not read)",
        )
    })?;
    let rows: Vec<Option<&[u8]>> = if let Some(b) = bytes.as_binary_opt::<i32>() {
        b.iter().collect()
    } else if let Some(b) = bytes.as_binary_opt::<i64>() {
        b.iter().collect()
    } else {
        return Err(LeRobotError::field(
            path,
            format!("{name}.bytes"),
            format!("binary, found {}", bytes.data_type()),
        ));
    };
    rows.into_iter()
        .enumerate()
        .map(|(r, b)| {
            b.map(<[u8]>::to_vec).ok_or_else(|| {
                LeRobotError::field(
                    path,
                    format!("{name}.bytes"),
                    format!("image bytes at row {r} (null)"),
                )
            })
        })
        .collect()
}
