//! Reading episode files: metadata, channels, messages, and verification.
//!
//! [`EpisodeFile::open`] reads a closed file's summary section (channels,
//! statistics, metadata) without touching its messages, and falls back to a
//! full scan for files without one (truncated or part files).
//! [`EpisodeFile::messages`] streams every message in file order, one chunk
//! in memory at a time. [`verify`] reads everything with the `mcap` crate's
//! own strict reader (chunk, data and summary CRCs) and checks the counts
//! against the summary.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{self, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::{op, Record};
use mcap::sans_io::{LinearReaderOptions, SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use mcap::McapError;

use super::meta::{self, EpisodeInfo, MetaError, Status};

/// Why an episode file could not be read. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: io::Error,
    },
    /// The file is not a valid MCAP file (or stops early).
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, with its byte offset when known.
        message: String,
    },
    /// Its kata metadata record is malformed.
    #[error("{}: metadata record `{record}`: {source}", path.display())]
    Meta {
        /// The file.
        path: PathBuf,
        /// Record name.
        record: String,
        /// What is wrong.
        source: MetaError,
    },
    /// It has no kata metadata record.
    #[error("{}: no `{}` or `{}` metadata record; not a kata episode", path.display(), meta::START_RECORD, meta::FINAL_RECORD)]
    NoMeta {
        /// The file.
        path: PathBuf,
    },
}

/// One channel (topic) of an episode file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// MCAP channel id.
    pub id: u16,
    /// Topic name.
    pub topic: String,
    /// Message encoding (`cdr`).
    pub message_encoding: String,
    /// Schema (message type) name, e.g. `sensor_msgs/msg/JointState`; empty without a schema.
    pub schema_name: String,
    /// Schema encoding (`ros2msg`).
    pub schema_encoding: String,
    /// Schema text (the message definition).
    pub schema_text: String,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
    /// Messages on this channel (from the summary or a full scan).
    pub message_count: u64,
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMessage {
    /// Its channel (topic, schema).
    pub channel: Arc<ChannelInfo>,
    /// Per-channel sequence number as written.
    pub sequence: u32,
    /// Log (receive) time [ns since the UNIX epoch].
    pub log_time_ns: u64,
    /// Publish time [ns since the UNIX epoch].
    pub publish_time_ns: u64,
    /// The message bytes (CDR) as received.
    pub data: Vec<u8>,
}

/// An episode file's header, metadata and channels.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeFile {
    /// The file.
    pub path: PathBuf,
    /// Its size [bytes].
    pub size_bytes: u64,
    /// MCAP profile from the header (`ros2`).
    pub profile: String,
    /// Writing library from the header.
    pub library: String,
    /// Channels by id.
    pub channels: Vec<ChannelInfo>,
    /// Every metadata record (name, map), in file order.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Messages in the file.
    pub message_count: u64,
    /// First and last log time [ns], when there are messages.
    pub log_range: Option<(u64, u64)>,
    /// Chunks in the file.
    pub chunk_count: u64,
    /// Whether the file has a summary section (normally closed files).
    pub has_summary: bool,
    /// Whether the file ends with a valid footer and magic.
    pub closed: bool,
}

/// An mcap error with its cause (the crate's I/O variant does not show it).
pub(crate) fn describe(e: &McapError) -> String {
    match e {
        McapError::Io(io) => format!("I/O error: {io}"),
        other => other.to_string(),
    }
}

fn format_err(path: &Path, message: impl Into<String>) -> ReadError {
    ReadError::Format {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> ReadError + '_ {
    move |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl EpisodeFile {
    /// Open `path` and read its header, channels, statistics and metadata.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let mut file = File::open(path).map_err(io_err(path))?;
        let size = file.metadata().map_err(io_err(path))?.len();
        let (profile, library) = read_header(&mut file, path)?;
        match read_summary(&mut file, size) {
            Ok(Some(summary)) if summary.stats.is_some() => {
                Self::from_summary(path, &mut file, size, profile, library, &summary)
            }
            Ok(_) => Self::from_scan(path, size, profile, library, true),
            Err(_) => Self::from_scan(path, size, profile, library, false),
        }
    }

    fn from_summary(
        path: &Path,
        file: &mut File,
        size: u64,
        profile: String,
        library: String,
        summary: &mcap::Summary,
    ) -> Result<Self, ReadError> {
        let stats = summary.stats.clone().unwrap_or_default();
        let mut channels: Vec<ChannelInfo> = summary
            .channels
            .values()
            .map(|c| channel_info(c, stats.channel_message_counts.get(&c.id).copied()))
            .collect();
        channels.sort_by_key(|c| c.id);
        let mut metadata = Vec::new();
        let mut indexes = summary.metadata_indexes.clone();
        indexes.sort_by_key(|i| i.offset);
        for index in &indexes {
            let len = usize::try_from(index.length)
                .ok()
                .filter(|&l| l >= 9 && index.offset.saturating_add(index.length) <= size)
                .ok_or_else(|| {
                    format_err(path, format!("bad metadata index at {}", index.offset))
                })?;
            let mut buf = vec![0; len];
            file.seek(SeekFrom::Start(index.offset))
                .and_then(|_| file.read_exact(&mut buf))
                .map_err(io_err(path))?;
            match mcap::parse_record(buf[0], &buf[9..]) {
                Ok(Record::Metadata(m)) => metadata.push((m.name, m.metadata)),
                _ => {
                    return Err(format_err(
                        path,
                        format!(
                            "metadata index points at no metadata record ({})",
                            index.offset
                        ),
                    ))
                }
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            size_bytes: size,
            profile,
            library,
            channels,
            metadata,
            message_count: stats.message_count,
            log_range: (stats.message_count > 0)
                .then_some((stats.message_start_time, stats.message_end_time)),
            chunk_count: u64::from(stats.chunk_count),
            has_summary: true,
            closed: true,
        })
    }

    fn from_scan(
        path: &Path,
        size: u64,
        profile: String,
        library: String,
        closed: bool,
    ) -> Result<Self, ReadError> {
        let mut scan = Scanner::open(path)?;
        let mut links = Links::default();
        let mut counts: HashMap<u16, u64> = HashMap::new();
        let mut metadata = Vec::new();
        let mut count = 0u64;
        let mut range: Option<(u64, u64)> = None;
        for rec in scan.by_ref() {
            match rec {
                Record::Message { header, .. } => {
                    count += 1;
                    *counts.entry(header.channel_id).or_default() += 1;
                    let t = header.log_time;
                    range = Some(range.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
                }
                Record::Metadata(m) => metadata.push((m.name, m.metadata)),
                other => links.add(&other),
            }
        }
        if closed && !matches!(scan.end(), ScanEnd::DataEnd) {
            return Err(format_err(path, scan.end().to_string()));
        }
        let mut channels: Vec<ChannelInfo> = links
            .channels
            .values()
            .map(|c| {
                let mut c = (**c).clone();
                c.message_count = counts.get(&c.id).copied().unwrap_or(0);
                c
            })
            .collect();
        channels.sort_by_key(|c| c.id);
        Ok(Self {
            path: path.to_path_buf(),
            size_bytes: size,
            profile,
            library,
            channels,
            metadata,
            message_count: count,
            log_range: range,
            chunk_count: scan.chunks,
            has_summary: false,
            closed,
        })
    }

    /// The start metadata record, if any.
    pub fn start_record(&self) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|(n, _)| n == meta::START_RECORD)
            .map(|(_, m)| m)
    }

    /// The last final metadata record, if any.
    pub fn final_record(&self) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .rev()
            .find(|(n, _)| n == meta::FINAL_RECORD)
            .map(|(_, m)| m)
    }

    /// The episode's entry as the file tells it: from the final record, else
    /// the start record (status `truncated` for a closed file, `recording`
    /// for a part), with counts and size from the file.
    pub fn info(&self) -> Result<EpisodeInfo, ReadError> {
        let (name, record) = match (self.final_record(), self.start_record()) {
            (Some(f), _) => (meta::FINAL_RECORD, f),
            (None, Some(s)) => (meta::START_RECORD, s),
            (None, None) => {
                return Err(ReadError::NoMeta {
                    path: self.path.clone(),
                })
            }
        };
        let mut info = EpisodeInfo::from_record(record).map_err(|source| ReadError::Meta {
            path: self.path.clone(),
            record: name.to_string(),
            source,
        })?;
        if name == meta::START_RECORD {
            info.status = if self.closed {
                Status::Truncated
            } else {
                Status::Recording
            };
        }
        info.message_count = self.message_count;
        info.duration_s = self
            .log_range
            .map(|(a, b)| b.saturating_sub(a) as f64 / 1e9);
        info.size_bytes = self.size_bytes;
        Ok(info)
    }

    /// Every message in file order. Only complete chunks are read; if the file
    /// stops early or is damaged, the last item is the error.
    pub fn messages(&self) -> Result<Messages, ReadError> {
        Ok(Messages {
            scan: Scanner::open(&self.path)?,
            links: Links::default(),
            done: false,
            require_end: self.closed,
        })
    }
}

/// Iterator over an episode's messages, from [`EpisodeFile::messages`].
pub struct Messages {
    scan: Scanner<BufReader<File>>,
    links: Links,
    done: bool,
    require_end: bool,
}

impl Iterator for Messages {
    type Item = Result<RecordedMessage, ReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        for rec in self.scan.by_ref() {
            match rec {
                Record::Message { header, data } => {
                    let Some(channel) = self.links.channels.get(&header.channel_id) else {
                        self.done = true;
                        return Some(Err(format_err(
                            &self.scan.path,
                            format!("message on unknown channel {}", header.channel_id),
                        )));
                    };
                    return Some(Ok(RecordedMessage {
                        channel: channel.clone(),
                        sequence: header.sequence,
                        log_time_ns: header.log_time,
                        publish_time_ns: header.publish_time,
                        data: data.into_owned(),
                    }));
                }
                other => self.links.add(&other),
            }
        }
        self.done = true;
        match self.scan.end() {
            ScanEnd::DataEnd => None,
            ScanEnd::Eof if !self.require_end => None,
            end => Some(Err(format_err(&self.scan.path, end.to_string()))),
        }
    }
}

/// Schemas and channels seen so far while scanning.
#[derive(Default)]
pub(crate) struct Links {
    schemas: HashMap<u16, (String, String, String)>,
    pub(crate) channels: HashMap<u16, Arc<ChannelInfo>>,
}

impl Links {
    pub(crate) fn add(&mut self, rec: &Record<'_>) {
        match rec {
            Record::Schema { header, data } => {
                self.schemas.insert(
                    header.id,
                    (
                        header.name.clone(),
                        header.encoding.clone(),
                        String::from_utf8_lossy(data).into_owned(),
                    ),
                );
            }
            Record::Channel(c) => {
                let (schema_name, schema_encoding, schema_text) =
                    self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                self.channels.insert(
                    c.id,
                    Arc::new(ChannelInfo {
                        id: c.id,
                        topic: c.topic.clone(),
                        message_encoding: c.message_encoding.clone(),
                        schema_name,
                        schema_encoding,
                        schema_text,
                        metadata: c.metadata.clone(),
                        message_count: 0,
                    }),
                );
            }
            _ => {}
        }
    }
}

fn channel_info(c: &mcap::Channel<'_>, count: Option<u64>) -> ChannelInfo {
    let (schema_name, schema_encoding, schema_text) = match &c.schema {
        Some(s) => (
            s.name.clone(),
            s.encoding.clone(),
            String::from_utf8_lossy(&s.data).into_owned(),
        ),
        None => Default::default(),
    };
    ChannelInfo {
        id: c.id,
        topic: c.topic.clone(),
        message_encoding: c.message_encoding.clone(),
        schema_name,
        schema_encoding,
        schema_text,
        metadata: c.metadata.clone(),
        message_count: count.unwrap_or(0),
    }
}

/// Read the magic and the header record: (profile, library).
fn read_header(file: &mut File, path: &Path) -> Result<(String, String), ReadError> {
    let mut head = [0u8; 17];
    file.read_exact(&mut head)
        .map_err(|_| format_err(path, "too short for an MCAP file"))?;
    if &head[..8] != mcap::MAGIC {
        return Err(format_err(path, "not an MCAP file (bad magic)"));
    }
    if head[8] != op::HEADER {
        return Err(format_err(path, "no header record after the magic"));
    }
    let len = u64::from_le_bytes(head[9..17].try_into().unwrap_or_default());
    let len = usize::try_from(len)
        .ok()
        .filter(|&l| l < (1 << 20))
        .ok_or_else(|| format_err(path, "header record too long"))?;
    let mut body = vec![0; len];
    file.read_exact(&mut body)
        .map_err(|_| format_err(path, "file ends inside the header record"))?;
    match mcap::parse_record(op::HEADER, &body) {
        Ok(Record::Header(h)) => Ok((h.profile, h.library)),
        _ => Err(format_err(path, "bad header record")),
    }
}

/// The summary section, if the file has a valid footer and one.
fn read_summary(file: &mut File, size: u64) -> Result<Option<mcap::Summary>, McapError> {
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(size));
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let got = file.read(reader.insert(n))?;
                reader.notify_read(got);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// Why a scan ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum ScanEnd {
    /// Still scanning.
    Running,
    /// At the data-end record: the data section is complete.
    DataEnd,
    /// The file ended between two records, without a data-end record.
    Eof,
    /// The record at `offset` runs past the end of the file.
    Truncated {
        /// Offset of the record.
        offset: u64,
        /// Which record.
        what: String,
    },
    /// The record at `offset` is damaged.
    Corrupt {
        /// Offset of the record.
        offset: u64,
        /// What is wrong.
        error: String,
    },
}

impl std::fmt::Display for ScanEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ScanEnd::Running => write!(f, "still reading"),
            ScanEnd::DataEnd => write!(f, "complete data section"),
            ScanEnd::Eof => write!(f, "file ends without a data-end record"),
            ScanEnd::Truncated { offset, what } => {
                write!(f, "byte {offset}: {what} is cut off by the end of the file")
            }
            ScanEnd::Corrupt { offset, error } => write!(f, "byte {offset}: {error}"),
        }
    }
}

/// Reads an MCAP file's data section record by record and yields the records
/// that matter for an episode (header, schemas, channels, messages, metadata,
/// attachments), chunks unpacked. A chunk is yielded only when it is complete
/// and decodes with a good CRC; index records are skipped. The scan stops at
/// the data-end record or at the first record that is cut off or damaged, and
/// [`Scanner::end`] says which.
pub(crate) struct Scanner<R> {
    reader: R,
    pub(crate) path: PathBuf,
    /// Offset of the next top-level record.
    pos: u64,
    len: u64,
    pending: std::vec::IntoIter<Record<'static>>,
    end: ScanEnd,
    /// Complete chunks read.
    pub(crate) chunks: u64,
    started: bool,
}

impl Scanner<BufReader<File>> {
    /// Scan the file at `path`.
    pub(crate) fn open(path: &Path) -> Result<Self, ReadError> {
        let file = File::open(path).map_err(io_err(path))?;
        let len = file.metadata().map_err(io_err(path))?.len();
        Ok(Self::new(
            BufReader::with_capacity(1 << 16, file),
            len,
            path,
        ))
    }
}

impl<R: Read> Scanner<R> {
    /// Scan `len` bytes from `reader` (`path` for messages).
    pub(crate) fn new(reader: R, len: u64, path: &Path) -> Self {
        Self {
            reader,
            path: path.to_path_buf(),
            pos: 0,
            len,
            pending: Vec::new().into_iter(),
            end: ScanEnd::Running,
            chunks: 0,
            started: false,
        }
    }

    /// Why the scan ended ([`ScanEnd::Running`] while it has not).
    pub(crate) fn end(&self) -> &ScanEnd {
        &self.end
    }

    fn stop(&mut self, end: ScanEnd) -> Option<Record<'static>> {
        self.end = end;
        None
    }

    fn corrupt(&mut self, offset: u64, error: impl Into<String>) -> Option<Record<'static>> {
        self.stop(ScanEnd::Corrupt {
            offset,
            error: error.into(),
        })
    }

    fn next_record(&mut self) -> Option<Record<'static>> {
        if !self.started {
            self.started = true;
            let mut magic = [0u8; 8];
            if self.len < 8 || self.reader.read_exact(&mut magic).is_err() {
                return self.stop(ScanEnd::Truncated {
                    offset: 0,
                    what: "the magic".into(),
                });
            }
            if magic != mcap::MAGIC {
                return self.corrupt(0, "not an MCAP file (bad magic)");
            }
            self.pos = 8;
        }
        loop {
            let offset = self.pos;
            let remaining = self.len - offset;
            if remaining == 0 {
                return self.stop(ScanEnd::Eof);
            }
            if remaining < 9 {
                return self.stop(ScanEnd::Truncated {
                    offset,
                    what: "a record's opcode and length".into(),
                });
            }
            let mut head = [0u8; 9];
            if let Err(e) = self.reader.read_exact(&mut head) {
                return self.corrupt(offset, e.to_string());
            }
            let opcode = head[0];
            let body_len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
            if body_len > remaining - 9 {
                return self.stop(ScanEnd::Truncated {
                    offset,
                    what: format!("record {opcode:#04x} of {body_len} bytes"),
                });
            }
            if offset == 8 && opcode != op::HEADER {
                return self.corrupt(offset, "no header record after the magic");
            }
            // body_len <= remaining, which is a file size: fits in memory terms
            // only if the file does; chunks are around RecordOptions::chunk_size.
            let Ok(n) = usize::try_from(body_len) else {
                return self.corrupt(offset, "record too large for this machine");
            };
            let mut body = vec![0u8; n];
            if let Err(e) = self.reader.read_exact(&mut body) {
                return self.corrupt(offset, e.to_string());
            }
            self.pos = offset + 9 + body_len;
            let rec = match mcap::parse_record(opcode, &body) {
                Ok(r) => r.into_owned(),
                Err(e) => {
                    return self.corrupt(offset, format!("record {opcode:#04x}: {}", describe(&e)))
                }
            };
            match rec {
                Record::Chunk { header, data } => {
                    let inner: Result<Vec<_>, _> = match mcap::read::ChunkReader::new(header, &data)
                    {
                        Ok(r) => r.map(|r| r.map(Record::into_owned)).collect(),
                        Err(e) => Err(e),
                    };
                    match inner {
                        Ok(records) => {
                            self.chunks += 1;
                            self.pending = records.into_iter();
                            if let Some(r) = self.pending.next() {
                                return Some(r);
                            }
                        }
                        Err(e) => return self.corrupt(offset, format!("chunk: {}", describe(&e))),
                    }
                }
                Record::DataEnd(_) => return self.stop(ScanEnd::DataEnd),
                Record::Footer(_) => return self.stop(ScanEnd::DataEnd),
                Record::MessageIndex(_)
                | Record::ChunkIndex(_)
                | Record::AttachmentIndex(_)
                | Record::MetadataIndex(_)
                | Record::Statistics(_)
                | Record::SummaryOffset(_) => {}
                other => return Some(other),
            }
        }
    }
}

impl<R: Read> Iterator for Scanner<R> {
    type Item = Record<'static>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(r) = self.pending.next() {
            return Some(r);
        }
        if self.end != ScanEnd::Running {
            return None;
        }
        self.next_record()
    }
}

/// What [`verify`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct VerifyReport {
    /// The file.
    pub path: PathBuf,
    /// Messages read.
    pub messages: u64,
    /// Messages read per topic.
    pub per_topic: BTreeMap<String, u64>,
    /// Messages the summary says the file has, when it has a summary.
    pub expected_messages: Option<u64>,
    /// The first problem, if any (reading stops there).
    pub error: Option<String>,
}

impl VerifyReport {
    /// No error, and the count matches the summary when there is one.
    pub fn ok(&self) -> bool {
        self.error.is_none() && self.expected_messages.is_none_or(|n| n == self.messages)
    }
}

/// Read every message of `path` with the `mcap` crate's strict reader (magic
/// at both ends, chunk, data-section and summary CRCs, no bytes after the end)
/// and compare the count with the summary's statistics. Problems with the
/// file's contents go into the report; only failing to open it is an error.
pub fn verify(path: &Path) -> Result<VerifyReport, ReadError> {
    let file = File::open(path).map_err(io_err(path))?;
    let expected = EpisodeFile::open(path)
        .ok()
        .filter(|f| f.has_summary)
        .map(|f| f.message_count);
    let options = LinearReaderOptions::default()
        .with_validate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true)
        .with_check_finishes_after_end_magic(true);
    let mut report = VerifyReport {
        path: path.to_path_buf(),
        messages: 0,
        per_topic: BTreeMap::new(),
        expected_messages: expected,
        error: None,
    };
    for m in mcap::io::MessageReader::new_with_options(BufReader::new(file), options) {
        match m {
            Ok(m) => {
                report.messages += 1;
                *report.per_topic.entry(m.channel.topic.clone()).or_default() += 1;
            }
            Err(e) => {
                report.error = Some(format!(
                    "after {} messages: {}",
                    report.messages,
                    describe(&e)
                ));
                break;
            }
        }
    }
    if report.error.is_none() {
        if let Some(n) = expected.filter(|&n| n != report.messages) {
            report.error = Some(format!(
                "summary says {n} messages, read {}",
                report.messages
            ));
        }
    }
    Ok(report)
}

#[cfg(test)]
mod tests;
