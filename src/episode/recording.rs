//! Recording one episode as an MCAP file (ROS 2 profile), crash-safe.
//!
//! [`Recorder::create`] writes `DIR/ID.mcap.part`: the MCAP header (profile
//! `ros2`), the start metadata record ([`super::meta::START_RECORD`]), then
//! chunks of messages. Schemas are `ros2msg`, messages `cdr`; every message's
//! bytes are written as they came, with its log (receive) and publish time.
//!
//! Durability: the recorder closes the open chunk and fdatasyncs the file at
//! least every [`RecordOptions::sync_interval`] while messages arrive (checked
//! in [`Recorder::write`]; call [`Recorder::sync_if_due`] when idle), and on
//! [`Recorder::sync`]. Chunks are also closed every
//! [`RecordOptions::chunk_size`] bytes. After a crash, everything up to the
//! last complete chunk can be salvaged by [`super::recover::recover_dir`];
//! everything up to the last sync survives a power cut too.
//!
//! [`Recorder::finish`] writes the final metadata record and the summary,
//! fsyncs, renames the file to `ID.mcap`, fsyncs the directory and updates the
//! index. On a write error (a full disk), the file is cut back to the last
//! complete chunk and closed there (a data-end record, footer and magic: 50
//! bytes, written where the cut freed space), renamed to `ID.mcap` with status
//! `truncated`, and the error names the file and what was kept.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime};

use mcap::records::{MessageHeader, Metadata};
use mcap::{McapError, WriteOptions};

use super::meta::{self, EpisodeInfo, EpisodeMeta, Outcome, Status};
use super::store::{sync_dir, upsert, EpisodeStore, StoreError};

mod report;

pub use report::{RecordError, Salvage, SyncReport, SyncStats};

/// MCAP profile of kata's episodes.
pub const PROFILE: &str = "ros2";
/// Schema encoding of ROS 2 message definitions.
pub const SCHEMA_ENCODING: &str = "ros2msg";
/// Message encoding of ROS 2 messages.
pub const MESSAGE_ENCODING: &str = "cdr";

/// Where a recording's bytes go: a [`File`], or a test double that fails on purpose.
pub trait Sink: io::Write + io::Seek + Send + 'static {
    /// Make everything written so far durable (`fdatasync` for a file).
    fn sync_data(&mut self) -> io::Result<()>;
    /// Cut (or extend) to `len` bytes.
    fn set_len(&mut self, len: u64) -> io::Result<()>;
}

impl Sink for File {
    fn sync_data(&mut self) -> io::Result<()> {
        File::sync_data(self)
    }
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        File::set_len(self, len)
    }
}

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChunkCompression {
    /// Chunks stored as they are.
    None,
    /// zstd at this level (1 fastest .. 19; 0 means zstd's default, 3).
    Zstd(u32),
}

/// How a recording is written.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordOptions {
    /// Longest time between two syncs while messages arrive [s as a `Duration`]. Default 1 s.
    pub sync_interval: Duration,
    /// Target uncompressed chunk size [bytes]; a chunk is closed once it exceeds it. Default 1 MiB.
    pub chunk_size: u64,
    /// Chunk compression. Default zstd level 1.
    pub compression: ChunkCompression,
    /// zstd worker threads (0: compress on the writing thread). Default 0.
    pub compression_threads: u32,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            sync_interval: Duration::from_secs(1),
            chunk_size: 1 << 20,
            compression: ChunkCompression::Zstd(1),
            compression_threads: 0,
        }
    }
}

/// A channel (topic) of a recording, from [`Recorder::add_channel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(pub u16);

/// The sink with its position and length, shared by the MCAP writer and the recorder.
struct Shared<S> {
    sink: S,
    pos: u64,
    len: u64,
}

struct Handle<S>(Arc<Mutex<Shared<S>>>);

impl<S> Handle<S> {
    fn lock(&self) -> MutexGuard<'_, Shared<S>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl<S: Sink> Write for Handle<S> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let mut s = self.lock();
        let n = s.sink.write(buf)?;
        s.pos += n as u64;
        s.len = s.len.max(s.pos);
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.lock().sink.flush()
    }
}

impl<S: Sink> Seek for Handle<S> {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let mut s = self.lock();
        let p = s.sink.seek(to)?;
        s.pos = p;
        Ok(p)
    }
    fn stream_position(&mut self) -> io::Result<u64> {
        Ok(self.lock().pos)
    }
}

/// A point in the file where a chunk ended.
#[derive(Debug, Clone, Copy, Default)]
struct Boundary {
    offset: u64,
    messages: u64,
    log_range: Option<(u64, u64)>,
}

type McapWriter<S> = mcap::Writer<BufWriter<Handle<S>>>;

/// Records one episode. See the module docs.
pub struct Recorder<S: Sink = File> {
    store: EpisodeStore,
    info: EpisodeInfo,
    part: PathBuf,
    writer: Option<McapWriter<S>>,
    shared: Arc<Mutex<Shared<S>>>,
    options: RecordOptions,
    /// Topic -> (channel, schema name).
    topics: BTreeMap<String, (u16, String)>,
    /// Next sequence number per channel id (`None`: no such channel).
    sequences: Vec<Option<u32>>,
    messages: u64,
    log_range: Option<(u64, u64)>,
    chunk_bytes: u64,
    flushed: Boundary,
    synced: Boundary,
    last_sync: Instant,
    sync_stats: SyncStats,
}

/// Bytes that close an MCAP data section: DataEnd (CRC 0: not computed),
/// Footer without a summary, end magic.
pub(crate) fn closing_tail() -> Vec<u8> {
    let mut t = Vec::with_capacity(50);
    t.push(mcap::records::op::DATA_END);
    t.extend_from_slice(&4u64.to_le_bytes());
    t.extend_from_slice(&0u32.to_le_bytes());
    t.push(mcap::records::op::FOOTER);
    t.extend_from_slice(&20u64.to_le_bytes());
    t.extend_from_slice(&0u64.to_le_bytes()); // summary start: none
    t.extend_from_slice(&0u64.to_le_bytes()); // summary offset start: none
    t.extend_from_slice(&0u32.to_le_bytes()); // summary CRC: none
    t.extend_from_slice(mcap::MAGIC);
    t
}

/// MCAP writer options for `options`.
pub(crate) fn write_options(options: &RecordOptions, profile: &str) -> WriteOptions {
    let w = WriteOptions::new()
        .profile(profile)
        .library(format!("kata {}", env!("CARGO_PKG_VERSION")))
        .chunk_size(None)
        .compression_threads(options.compression_threads);
    match options.compression {
        ChunkCompression::None => w.compression(None),
        ChunkCompression::Zstd(level) => w
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(level),
    }
}

fn io_of(e: McapError) -> io::Error {
    match e {
        McapError::Io(e) => e,
        other => io::Error::other(other),
    }
}

fn span(range: Option<(u64, u64)>) -> Option<f64> {
    range.map(|(a, b)| b.saturating_sub(a) as f64 / 1e9)
}

impl Recorder<File> {
    /// Start recording episode `id` into `dir` (created if missing): writes
    /// `DIR/ID.mcap.part` with the header and the start metadata record, syncs
    /// it and adds the episode to the index with status `recording`. Fails if
    /// the id is taken (in the index, as a file or as a part file).
    pub fn create(
        dir: &Path,
        id: &str,
        meta: EpisodeMeta,
        options: RecordOptions,
    ) -> Result<Self, RecordError> {
        Self::create_with_sink(dir, id, meta, options, |f| f)
    }
}

impl<S: Sink> Recorder<S> {
    /// [`Recorder::create`] with the part file wrapped by `wrap` (for sinks
    /// that inject faults in tests, or add their own buffering).
    pub fn create_with_sink(
        dir: &Path,
        id: &str,
        meta: EpisodeMeta,
        options: RecordOptions,
        wrap: impl FnOnce(File) -> S,
    ) -> Result<Self, RecordError> {
        meta::validate_id(id)?;
        meta::validate_labels(&meta.labels)?;
        fs::create_dir_all(dir).map_err(|source| RecordError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let store = EpisodeStore::new(dir);
        let info = EpisodeInfo::starting(id, meta, SystemTime::now());
        let part = store.part_path(id);
        let exists = || {
            RecordError::from(StoreError::Exists {
                dir: dir.to_path_buf(),
                id: id.to_string(),
            })
        };
        // The part file reserves the id: it is created (create_new) under the
        // index lock after checking that the id is free, and every creator checks it.
        let file = {
            let _lock = store.lock()?;
            let taken = store.load_index()?.iter().any(|e| e.id == id)
                || store.file_path(id).exists()
                || store.tmp_path(id).exists();
            if taken {
                return Err(exists());
            }
            match File::options()
                .read(true)
                .write(true)
                .create_new(true)
                .open(&part)
            {
                Ok(f) => f,
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => return Err(exists()),
                Err(source) => {
                    return Err(RecordError::Io {
                        path: part.clone(),
                        source,
                    })
                }
            }
        };
        // Held while the recorder lives; recovery skips parts that are locked.
        if let Err(source) = file.try_lock().map_err(io::Error::from) {
            let _ = fs::remove_file(&part);
            return Err(RecordError::Io { path: part, source });
        }
        let started = Self::start(
            store.clone(),
            info.clone(),
            part.clone(),
            wrap(file),
            options,
        )
        .and_then(|rec| {
            sync_dir(dir)?;
            store.update_index(|entries| {
                if entries.iter().any(|e| e.id == id) {
                    return Err(StoreError::Exists {
                        dir: dir.to_path_buf(),
                        id: id.to_string(),
                    });
                }
                upsert(entries, info);
                Ok(())
            })?;
            Ok(rec)
        });
        match started {
            Ok(rec) => Ok(rec),
            Err(e) => {
                let _ = fs::remove_file(&part);
                Err(e)
            }
        }
    }

    /// Write the header and the start record and sync them. Errors here are
    /// plain errors (the caller removes the part file), not the truncating
    /// failure path.
    fn start(
        store: EpisodeStore,
        info: EpisodeInfo,
        part: PathBuf,
        sink: S,
        options: RecordOptions,
    ) -> Result<Self, RecordError> {
        let shared = Arc::new(Mutex::new(Shared {
            sink,
            pos: 0,
            len: 0,
        }));
        let buf = BufWriter::with_capacity(256 << 10, Handle(shared.clone()));
        let mcap_err = |e| RecordError::Io {
            path: part.clone(),
            source: io_of(e),
        };
        let mut writer = write_options(&options, PROFILE)
            .create(buf)
            .map_err(mcap_err)?;
        writer
            .write_metadata(&Metadata {
                name: meta::START_RECORD.to_string(),
                metadata: info.start_record(),
            })
            .map_err(mcap_err)?;
        let mut rec = Self {
            store,
            info,
            part,
            writer: Some(writer),
            shared,
            options,
            topics: BTreeMap::new(),
            sequences: Vec::new(),
            messages: 0,
            log_range: None,
            chunk_bytes: 0,
            flushed: Boundary::default(),
            synced: Boundary::default(),
            last_sync: Instant::now(),
            sync_stats: SyncStats::default(),
        };
        let path = rec.part.clone();
        let synced = match rec.writer.as_mut().map(|w| w.flush()) {
            Some(Ok(())) => rec.shared().sink.sync_data(),
            Some(Err(e)) => Err(io_of(e)),
            None => Err(io::Error::other("no writer")),
        };
        if let Err(source) = synced {
            rec.abandon();
            return Err(RecordError::Io { path, source });
        }
        let end = rec.shared().len;
        rec.flushed.offset = end;
        rec.synced.offset = end;
        Ok(rec)
    }

    fn shared(&self) -> MutexGuard<'_, Shared<S>> {
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The part file being written.
    pub fn path(&self) -> &Path {
        &self.part
    }

    /// The episode's index entry as it stands.
    pub fn info(&self) -> &EpisodeInfo {
        &self.info
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// What the last sync made durable (messages, bytes, its time).
    pub fn last_synced(&self) -> SyncReport {
        SyncReport {
            messages: self.synced.messages,
            bytes: self.synced.offset,
            took: self.sync_stats.last,
        }
    }

    /// Times of the syncs so far.
    pub fn sync_stats(&self) -> SyncStats {
        self.sync_stats
    }

    fn closed(&self) -> RecordError {
        RecordError::Closed {
            path: self.part.clone(),
        }
    }

    /// Add a topic with its ROS 2 message type `schema_name` (e.g.
    /// `sensor_msgs/msg/JointState`) and definition `schema_text` (`ros2msg`).
    /// A schema is written once per type; adding a topic again with the same
    /// type returns its channel.
    pub fn add_channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema_text: &str,
    ) -> Result<ChannelId, RecordError> {
        if let Some((id, existing)) = self.topics.get(topic) {
            if existing == schema_name {
                return Ok(ChannelId(*id));
            }
            return Err(RecordError::TopicSchema {
                path: self.part.clone(),
                topic: topic.to_string(),
                existing: existing.clone(),
                new: schema_name.to_string(),
            });
        }
        let writer = self.writer.as_mut().ok_or_else(|| RecordError::Closed {
            path: self.part.clone(),
        })?;
        let added = writer
            .add_schema(schema_name, SCHEMA_ENCODING, schema_text.as_bytes())
            .and_then(|schema| {
                writer.add_channel(schema, topic, MESSAGE_ENCODING, &BTreeMap::new())
            });
        match added {
            Ok(id) => {
                self.topics
                    .insert(topic.to_string(), (id, schema_name.to_string()));
                let idx = usize::from(id);
                if self.sequences.len() <= idx {
                    self.sequences.resize(idx + 1, None);
                }
                self.sequences[idx] = Some(0);
                self.chunk_bytes += (topic.len() + schema_name.len() + schema_text.len()) as u64;
                Ok(ChannelId(id))
            }
            Err(e @ (McapError::TooManyChannels | McapError::TooManySchemas)) => {
                Err(RecordError::Mcap {
                    path: self.part.clone(),
                    source: e,
                })
            }
            Err(e) => Err(self.fail(io_of(e))),
        }
    }

    /// Write one message: its CDR bytes as received, with log (receive) time and
    /// publish time [ns since the UNIX epoch]. Returns the sync report when
    /// this write triggered a periodic sync.
    pub fn write(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<Option<SyncReport>, RecordError> {
        let idx = usize::from(channel.0);
        let Some(Some(seq)) = self.sequences.get_mut(idx) else {
            return Err(RecordError::UnknownChannel {
                path: self.part.clone(),
                id: channel.0,
            });
        };
        let sequence = *seq;
        *seq = seq.wrapping_add(1);
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.closed());
        };
        let header = MessageHeader {
            channel_id: channel.0,
            sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        if let Err(e) = writer.write_to_known_channel(&header, data) {
            return Err(self.fail(io_of(e)));
        }
        self.messages += 1;
        self.log_range = Some(match self.log_range {
            None => (log_time_ns, log_time_ns),
            Some((a, b)) => (a.min(log_time_ns), b.max(log_time_ns)),
        });
        // opcode, length, channel id, sequence, two times, data
        self.chunk_bytes += 31 + data.len() as u64;
        if self.chunk_bytes >= self.options.chunk_size {
            self.close_chunk()?;
        }
        self.sync_if_due()
    }

    /// Sync if [`RecordOptions::sync_interval`] has passed since the last sync
    /// and messages were written since. Call it when no messages arrive for a while.
    pub fn sync_if_due(&mut self) -> Result<Option<SyncReport>, RecordError> {
        if self.messages > self.synced.messages
            && self.last_sync.elapsed() >= self.options.sync_interval
        {
            self.sync().map(Some)
        } else {
            Ok(None)
        }
    }

    /// Close the open chunk and write it through to the sink.
    fn close_chunk(&mut self) -> Result<(), RecordError> {
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.closed());
        };
        if let Err(e) = writer.flush() {
            return Err(self.fail(io_of(e)));
        }
        self.chunk_bytes = 0;
        let offset = self.shared().len;
        self.flushed = Boundary {
            offset,
            messages: self.messages,
            log_range: self.log_range,
        };
        Ok(())
    }

    /// Close the open chunk and fdatasync now. Returns what is durable and how long it took.
    pub fn sync(&mut self) -> Result<SyncReport, RecordError> {
        let t0 = Instant::now();
        self.close_chunk()?;
        let synced = self.shared().sink.sync_data();
        if let Err(e) = synced {
            return Err(self.fail(e));
        }
        self.synced = self.flushed;
        let took = t0.elapsed();
        self.sync_stats.record(took);
        self.last_sync = Instant::now();
        Ok(SyncReport {
            messages: self.synced.messages,
            bytes: self.synced.offset,
            took,
        })
    }

    /// Add `labels` (replacing those with the same keys) to the episode's
    /// metadata: they go into the final record and the index on
    /// [`Self::finish`].
    pub fn add_labels(&mut self, labels: &BTreeMap<String, String>) -> Result<(), RecordError> {
        meta::validate_labels(labels)?;
        self.info
            .meta
            .labels
            .extend(labels.iter().map(|(k, v)| (k.clone(), v.clone())));
        Ok(())
    }

    /// Finish: write the final metadata record (status `complete`, `outcome`,
    /// `notes`) and the summary, fsync, rename to `ID.mcap`, fsync the
    /// directory, update the index. Returns the index entry.
    pub fn finish(mut self, outcome: Outcome, notes: &str) -> Result<EpisodeInfo, RecordError> {
        self.close_chunk()?;
        let mut info = self.info.clone();
        info.status = Status::Complete;
        info.outcome = outcome;
        info.notes = notes.to_string();
        info.end_time = Some(SystemTime::now());
        info.message_count = self.messages;
        info.duration_s = span(self.log_range);
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.closed());
        };
        let closed = writer
            .write_metadata(&Metadata {
                name: meta::FINAL_RECORD.to_string(),
                metadata: info.final_record(),
            })
            .and_then(|()| writer.finish().map(|_| ()));
        if let Err(e) = closed {
            return Err(self.fail(io_of(e)));
        }
        let Some(writer) = self.writer.take() else {
            return Err(self.closed());
        };
        if let Err(e) = writer.into_inner().into_inner() {
            return Err(self.fail(e.into_error()));
        }
        let synced = self.shared().sink.sync_data();
        if let Err(e) = synced {
            return Err(self.fail(e));
        }
        info.size_bytes = self.shared().len;
        let dst = self.store.file_path(&info.id);
        fs::rename(&self.part, &dst).map_err(|source| RecordError::Io {
            path: dst.clone(),
            source,
        })?;
        sync_dir(self.store.dir())?;
        self.store.put(&info)?;
        self.info = info.clone();
        Ok(info)
    }

    /// Stop and delete the recording: the part file and its index entry.
    pub fn discard(mut self) -> Result<(), RecordError> {
        self.abandon();
        match fs::remove_file(&self.part) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(RecordError::Io {
                    path: self.part.clone(),
                    source,
                })
            }
        }
        sync_dir(self.store.dir())?;
        let id = self.info.id.clone();
        self.store.update_index(|entries| {
            entries.retain(|e| e.id != id);
            Ok(())
        })?;
        Ok(())
    }

    /// Drop the MCAP writer without writing anything more.
    fn abandon(&mut self) {
        if let Some(w) = self.writer.take() {
            // `into_inner` writes no summary; the buffered bytes are dropped.
            let _ = w.into_inner().into_parts();
        }
    }

    /// After a write error: drop the writer, cut the file back to the last
    /// complete chunk and close it there, rename it into place, mark it truncated.
    fn fail(&mut self, source: io::Error) -> RecordError {
        self.abandon();
        let path = self.part.clone();
        let tail = closing_tail();
        let mut attempts = vec![self.flushed];
        if self.synced.offset != self.flushed.offset {
            attempts.push(self.synced);
        }
        let mut closed = Err(String::from("no boundary to close at"));
        for b in attempts {
            let mut s = self.shared();
            let r = (|| -> io::Result<()> {
                s.sink.set_len(b.offset)?;
                s.sink.seek(SeekFrom::Start(b.offset))?;
                s.sink.write_all(&tail)?;
                s.sink.flush()?;
                s.sink.sync_data()
            })();
            match r {
                Ok(()) => {
                    closed = Ok(b);
                    break;
                }
                Err(e) => closed = Err(e.to_string()),
            }
        }
        let salvage = match closed {
            Err(error) => Salvage::LeftPart {
                path: path.clone(),
                error,
            },
            Ok(b) => {
                let dst = self.store.file_path(&self.info.id);
                let bytes = b.offset + tail.len() as u64;
                let moved = fs::rename(&path, &dst)
                    .map_err(|e| e.to_string())
                    .and_then(|()| sync_dir(self.store.dir()).map_err(|e| e.to_string()));
                match moved {
                    Err(error) => Salvage::LeftPart {
                        path: path.clone(),
                        error,
                    },
                    Ok(()) => {
                        let mut info = self.info.clone();
                        info.status = Status::Truncated;
                        info.message_count = b.messages;
                        info.duration_s = span(b.log_range);
                        info.end_time = Some(SystemTime::now());
                        info.size_bytes = bytes;
                        // The file is closed and valid even if the index cannot be
                        // written now; recovery adds it to the index later.
                        let _ = self.store.put(&info);
                        self.info = info;
                        Salvage::Closed {
                            path: dst,
                            messages: b.messages,
                            bytes,
                        }
                    }
                }
            }
        };
        RecordError::WriteFailed {
            path,
            source,
            salvage,
        }
    }
}

impl<S: Sink> Drop for Recorder<S> {
    /// A recorder dropped without [`Recorder::finish`] or [`Recorder::discard`]
    /// syncs what it has and leaves the part file for recovery, as a crash would.
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = self.sync();
            self.abandon();
        }
    }
}

#[cfg(test)]
mod tests;
