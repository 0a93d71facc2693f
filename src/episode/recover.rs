//! Crash recovery: turn `ID.mcap.part` files left by a crash into valid `ID.mcap` files.
//!
//! [`recover_dir`] takes the index lock and, for every part file that no live
//! recorder holds (a recorder keeps an exclusive `flock` on its part file,
//! which the kernel drops when the process dies), copies every complete record
//! and every complete chunk whose CRC checks out, in order, into
//! `.ID.mcap.tmp`, up to the first record that is cut off or damaged. The copy
//! gets the part's start record, a final record with status `recovered` and a
//! summary; it is fsynced and renamed to `ID.mcap`, then the part is removed
//! and the index updated. A part with no complete message is reported and
//! left in place.
//!
//! It also tidies the directory: it removes stale `.ID.mcap.tmp` files, adds
//! closed files the index does not know (or still lists as recording), and
//! rewrites files whose final metadata record lags the index (an interrupted
//! relabelling, or a file closed early on a full disk).

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{self, BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use mcap::records::{Metadata, Record};
use mcap::{Attachment, McapError};

use super::meta::{self, EpisodeInfo, EpisodeMeta, Status};
use super::reading::{describe, EpisodeFile, ScanEnd, Scanner};
use super::recording::{write_options, RecordOptions, PROFILE};
use super::store::{io_err, sync_dir, upsert, EpisodeStore, StoreError};

/// A part file turned into an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// Episode id.
    pub id: String,
    /// The new file (`ID.mcap`).
    pub path: PathBuf,
    /// Messages salvaged.
    pub messages: u64,
    /// Complete chunks salvaged.
    pub chunks: u64,
    /// Size of the part file [bytes].
    pub part_bytes: u64,
    /// Where and why reading the part stopped.
    pub stopped: String,
}

/// A part file that could not be turned into an episode (it is left in place).
#[derive(Debug, Clone, PartialEq)]
pub struct Unsalvageable {
    /// Episode id.
    pub id: String,
    /// The part file.
    pub part: PathBuf,
    /// Why.
    pub reason: String,
}

impl Recovered {
    /// One line for whoever opened the directory after the crash.
    pub fn describe(&self) -> String {
        format!(
            "recovered episode {} ({} messages) left by an earlier crash",
            self.id, self.messages
        )
    }
}

impl Unsalvageable {
    /// One line saying what was not salvaged and what to do about it: the
    /// same wherever it is reported (`kata episodes recover`, `kata
    /// record`, the station).
    pub fn describe(&self) -> String {
        format!(
            "NOT recovered {}: {}: {} (left in place; `kata episodes rm {}` removes it)",
            self.id,
            self.part.display(),
            self.reason,
            self.id
        )
    }
}

/// What [`recover_dir`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecoverReport {
    /// Part files turned into episodes.
    pub recovered: Vec<Recovered>,
    /// Part files with nothing to salvage, or that failed.
    pub unsalvageable: Vec<Unsalvageable>,
    /// Part files skipped because a live recorder holds them.
    pub busy: Vec<String>,
    /// Closed files added to (or corrected in) the index from their own metadata.
    pub reindexed: Vec<String>,
    /// Files rewritten because their metadata lagged the index.
    pub refreshed: Vec<String>,
    /// Leftovers removed: stale temporary files, and part files next to their complete file.
    pub removed_leftovers: Vec<PathBuf>,
    /// Other problems (a file that cannot be read, an index entry without a file, ...).
    pub problems: Vec<String>,
}

/// Recover every crashed recording in `dir` and tidy its index. See the module docs.
pub fn recover_dir(dir: &Path) -> Result<RecoverReport, StoreError> {
    let store = EpisodeStore::new(dir);
    let _lock = store.lock()?;
    let mut entries = store.load_index()?;
    let loaded = entries.clone();
    let mut report = RecoverReport::default();

    let (parts, temps) = {
        let mut parts = Vec::new();
        let mut temps = Vec::new();
        for name in list_names(dir)? {
            if let Some(id) = name.strip_suffix(".mcap.part") {
                parts.push(id.to_string());
            } else if name.starts_with('.') && name.ends_with(".mcap.tmp") {
                temps.push(dir.join(&name));
            }
        }
        (parts, temps)
    };
    for t in temps {
        match fs::remove_file(&t) {
            Ok(()) => report.removed_leftovers.push(t),
            Err(e) => report.problems.push(format!("{}: {e}", t.display())),
        }
    }

    for id in parts {
        let part = store.part_path(&id);
        if let Err(e) = meta::validate_id(&id) {
            report.unsalvageable.push(Unsalvageable {
                id,
                part,
                reason: e.to_string(),
            });
            continue;
        }
        match recover_part(&store, &id, &mut entries) {
            // The index is saved once at the end: after a crash before that, the
            // next run finds the closed file and indexes it from its metadata.
            Ok(PartOutcome::Recovered(r)) => report.recovered.push(r),
            Ok(PartOutcome::Busy) => report.busy.push(id),
            Ok(PartOutcome::AlreadyClosed) => report.removed_leftovers.push(part),
            Err(reason) => report
                .unsalvageable
                .push(Unsalvageable { id, part, reason }),
        }
    }

    // Closed files the index does not know, or still lists as recording.
    for name in list_names(dir)? {
        let Some(id) = name.strip_suffix(".mcap") else {
            continue;
        };
        if meta::validate_id(id).is_err() {
            continue;
        }
        let known = entries
            .iter()
            .find(|e| e.id == id)
            .map(|e| e.status != Status::Recording);
        if known == Some(true) {
            continue;
        }
        let path = dir.join(&name);
        match EpisodeFile::open(&path).and_then(|f| f.info()) {
            Ok(mut info) if info.id == id => {
                if info.status == Status::Recording {
                    info.status = Status::Truncated;
                }
                upsert(&mut entries, info);
                report.reindexed.push(id.to_string());
            }
            Ok(info) => report.problems.push(format!(
                "{}: its metadata names episode `{}`; not indexed",
                path.display(),
                info.id
            )),
            Err(e) => report.problems.push(e.to_string()),
        }
    }

    // Files whose final record lags the index.
    for entry in entries.iter_mut() {
        let info = entry.clone();
        let path = store.file_path(&info.id);
        if info.status == Status::Recording {
            if !path.exists() && !store.part_path(&info.id).exists() {
                report.problems.push(format!(
                    "{}: index lists episode `{}` as recording, but it has no file",
                    dir.display(),
                    info.id
                ));
            }
            continue;
        }
        if !path.exists() {
            report.problems.push(format!(
                "{}: index lists episode `{}`, but its file is missing",
                dir.display(),
                info.id
            ));
            continue;
        }
        let file = match EpisodeFile::open(&path) {
            Ok(f) => f,
            Err(e) => {
                report.problems.push(e.to_string());
                continue;
            }
        };
        if file.final_record() == Some(&info.final_record()) {
            continue;
        }
        let tmp = store.tmp_path(&info.id);
        match rewrite_closed(&path, &tmp, &info) {
            Ok(size) => {
                fs::rename(&tmp, &path).map_err(io_err(&path))?;
                sync_dir(dir)?;
                entry.size_bytes = size;
                report.refreshed.push(info.id.clone());
            }
            Err(e) => {
                let _ = fs::remove_file(&tmp);
                report.problems.push(e.to_string());
            }
        }
    }
    if entries != loaded {
        store.save_index(&mut entries)?;
    }
    Ok(report)
}

fn list_names(dir: &Path) -> Result<Vec<String>, StoreError> {
    let mut names = Vec::new();
    for entry in fs::read_dir(dir).map_err(io_err(dir))? {
        let entry = entry.map_err(io_err(dir))?;
        if let Some(name) = entry.file_name().to_str() {
            names.push(name.to_string());
        }
    }
    names.sort();
    Ok(names)
}

enum PartOutcome {
    Recovered(Recovered),
    Busy,
    AlreadyClosed,
}

fn recover_part(
    store: &EpisodeStore,
    id: &str,
    entries: &mut Vec<EpisodeInfo>,
) -> Result<PartOutcome, String> {
    let part = store.part_path(id);
    let dst = store.file_path(id);
    let held = File::open(&part).map_err(|e| format!("{}: {e}", part.display()))?;
    match held.try_lock() {
        Ok(()) => {}
        Err(fs::TryLockError::WouldBlock) => return Ok(PartOutcome::Busy),
        Err(fs::TryLockError::Error(e)) => return Err(format!("{}: {e}", part.display())),
    }
    let part_bytes = held
        .metadata()
        .map_err(|e| format!("{}: {e}", part.display()))?
        .len();
    if dst.exists() {
        // A rename into place happened but the part was not removed yet.
        let closed = EpisodeFile::open(&dst).map_err(|e| {
            format!(
                "both the part and {} exist, and the latter cannot be read: {e}",
                dst.display()
            )
        })?;
        let info = closed.info().map_err(|e| e.to_string())?;
        fs::remove_file(&part).map_err(|e| format!("{}: {e}", part.display()))?;
        sync_dir(store.dir()).map_err(|e| e.to_string())?;
        if entries
            .iter()
            .all(|e| e.id != id || e.status == Status::Recording)
        {
            upsert(entries, info);
        }
        return Ok(PartOutcome::AlreadyClosed);
    }
    let known = entries.iter().find(|e| e.id == id).cloned();
    let tmp = store.tmp_path(id);
    let copied = copy_episode(&part, &tmp, Mode::Salvage, |copy| {
        let mut info = match copy.start_record.as_ref().map(EpisodeInfo::from_record) {
            Some(Ok(info)) if info.id == id => info,
            _ => known.clone().unwrap_or_else(|| {
                EpisodeInfo::starting(
                    id,
                    EpisodeMeta::default(),
                    meta::ns_to_time(copy.log_range.map_or(0, |r| r.0)),
                )
            }),
        };
        info.status = Status::Recovered;
        info.end_time = None;
        info.message_count = copy.messages;
        info.duration_s = copy
            .log_range
            .map(|(a, b)| b.saturating_sub(a) as f64 / 1e9);
        (copy.messages > 0).then_some(info)
    });
    let (copy, info) = match copied {
        Ok(Some(done)) => done,
        Ok(None) => {
            return Err(String::from(
                "no complete chunk with messages to salvage (the recording stopped before its first sync)",
            ))
        }
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let mut info = info;
    info.size_bytes = copy.size_bytes;
    fs::rename(&tmp, &dst).map_err(|e| format!("{}: {e}", dst.display()))?;
    sync_dir(store.dir()).map_err(|e| e.to_string())?;
    fs::remove_file(&part).map_err(|e| format!("{}: {e}", part.display()))?;
    sync_dir(store.dir()).map_err(|e| e.to_string())?;
    upsert(entries, info);
    Ok(PartOutcome::Recovered(Recovered {
        id: id.to_string(),
        path: dst,
        messages: copy.messages,
        chunks: copy.chunks,
        part_bytes,
        stopped: copy.end.to_string(),
    }))
}

/// Rewrite the closed episode `src` to `dst` with `info`'s final record
/// (every record copied, the old final records dropped), fsynced. Returns the
/// new file's size [bytes]. The caller renames it into place.
pub(crate) fn rewrite_closed(
    src: &Path,
    dst: &Path,
    info: &EpisodeInfo,
) -> Result<u64, StoreError> {
    let copied = copy_episode(src, dst, Mode::Strict, |_| Some(info.clone()));
    match copied {
        Ok(Some((copy, _))) => Ok(copy.size_bytes),
        Ok(None) => Err(StoreError::Rewrite {
            path: dst.to_path_buf(),
            message: "nothing to write".into(),
        }),
        Err(message) => {
            let _ = fs::remove_file(dst);
            Err(StoreError::Rewrite {
                path: dst.to_path_buf(),
                message,
            })
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Keep everything up to the first problem.
    Salvage,
    /// Any problem is an error; the source must be complete.
    Strict,
}

/// What a copy read.
pub(crate) struct Copy {
    /// Messages copied.
    pub messages: u64,
    /// Complete chunks read.
    pub chunks: u64,
    /// First and last log time [ns].
    pub log_range: Option<(u64, u64)>,
    /// The source's start record.
    pub start_record: Option<BTreeMap<String, String>>,
    /// Why reading stopped.
    pub end: ScanEnd,
    /// Size of the written file [bytes].
    pub size_bytes: u64,
}

/// Copy `src` into a new MCAP file `dst` record by record (schema and channel
/// ids, sequences, times and bytes preserved; old final records dropped),
/// then ask `finish` for the final record. `finish` returning `None` abandons
/// the copy (and removes `dst`). Errors are messages naming the file.
fn copy_episode(
    src: &Path,
    dst: &Path,
    mode: Mode,
    finish: impl FnOnce(&Copy) -> Option<EpisodeInfo>,
) -> Result<Option<(Copy, EpisodeInfo)>, String> {
    let mut scan = Scanner::open(src).map_err(|e| e.to_string())?;
    let profile = match scan.next() {
        Some(Record::Header(h)) => h.profile,
        _ => match mode {
            Mode::Strict => return Err(format!("{}: {}", src.display(), scan.end())),
            Mode::Salvage => PROFILE.to_string(),
        },
    };
    let out = File::options()
        .write(true)
        .create(true)
        .truncate(true)
        .open(dst)
        .map_err(|e| format!("{}: {e}", dst.display()))?;
    let out_err = |e: McapError| format!("{}: {}", dst.display(), describe(&e));
    let mut writer = write_options(&RecordOptions::default(), &profile)
        .chunk_size(Some(RecordOptions::default().chunk_size))
        .create(BufWriter::with_capacity(1 << 18, out))
        .map_err(out_err)?;
    let mut copy = Copy {
        messages: 0,
        chunks: 0,
        log_range: None,
        start_record: None,
        end: ScanEnd::Running,
        size_bytes: 0,
    };
    let mut input_problem: Option<String> = None;
    for rec in scan.by_ref() {
        let written = match rec {
            Record::Schema { header, data } => writer
                .add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                .map(|_| ()),
            Record::Channel(c) => writer
                .add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                )
                .map(|_| ()),
            Record::Message { header, data } => {
                let w = writer.write_to_known_channel(&header, &data);
                if w.is_ok() {
                    copy.messages += 1;
                    let t = header.log_time;
                    copy.log_range =
                        Some(copy.log_range.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
                }
                w
            }
            Record::Metadata(m) if m.name == meta::FINAL_RECORD => Ok(()),
            Record::Metadata(m) => {
                if m.name == meta::START_RECORD && copy.start_record.is_none() {
                    copy.start_record = Some(m.metadata.clone());
                }
                writer.write_metadata(&m)
            }
            Record::Attachment { header, data, .. } => writer.attach(&Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data,
            }),
            _ => Ok(()),
        };
        match written {
            Ok(()) => {}
            Err(e @ McapError::Io(_)) => return Err(out_err(e)),
            Err(e) => {
                // The source is inconsistent (e.g. a message on a channel it never defined).
                input_problem = Some(format!("{}: {}", src.display(), describe(&e)));
                break;
            }
        }
    }
    copy.chunks = scan.chunks;
    copy.end = scan.end().clone();
    if mode == Mode::Strict {
        if let Some(p) = input_problem {
            return Err(p);
        }
        if copy.end != ScanEnd::DataEnd {
            return Err(format!("{}: {}", src.display(), copy.end));
        }
    } else if let Some(p) = input_problem {
        copy.end = ScanEnd::Corrupt {
            offset: 0,
            error: p,
        };
    }
    let Some(info) = finish(&copy) else {
        drop(writer.into_inner());
        let _ = fs::remove_file(dst);
        return Ok(None);
    };
    writer
        .write_metadata(&Metadata {
            name: meta::FINAL_RECORD.to_string(),
            metadata: info.final_record(),
        })
        .map_err(out_err)?;
    writer.finish().map_err(out_err)?;
    let mut file = writer
        .into_inner()
        .into_inner()
        .map_err(|e| format!("{}: {}", dst.display(), e.error()))?;
    let sized = file
        .stream_position()
        .and_then(|n| file.sync_all().map(|()| n));
    copy.size_bytes = sized.map_err(|e: io::Error| format!("{}: {e}", dst.display()))?;
    let _ = file.flush();
    Ok(Some((copy, info)))
}

#[cfg(test)]
mod tests;
