//! The lab-wide episode store over Zenoh: a directory of episodes served
//! by `kata episodes serve` (its index and its files, through a queryable),
//! and the copies `kata episodes pull` and `push` make between it and a
//! station's directory, verified by SHA-256, resumable after a broken
//! connection, and never overwriting an episode that has other content
//! under the same id.
//!
//! Keys, under `kata/store/NAME/`: `index` (JSON [`StoreIndexV1`]),
//! `file/ID?offset=N;len=M` (that range of the episode's file), and
//! `pull?from=OTHER;ids=A,B` (the store pulls those episodes from the
//! store `OTHER`, which is how a station pushes: it serves its directory
//! under a name of its own for the time of the push). A liveliness token
//! `kata/store/NAME` says the store is up. Several stations and stores meet
//! through a Zenoh router (`zenohd` or `kata router`).

use std::collections::{BTreeMap, HashMap};
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use zenoh::Wait;

use crate::episode::meta::{EpisodeInfo, IndexEntryV1, Status};
use crate::episode::store::{sync_dir, EpisodeStore, StoreError};
use crate::link::LinkError;

/// The key prefix of every store.
pub const STORE_PREFIX: &str = "kata/store";
/// Bytes asked for in one query of a file.
pub const CHUNK_BYTES: u64 = 1 << 20;
/// The store index format this build writes and reads.
pub const STORE_FORMAT_VERSION: u32 = 1;
/// How long a query waits for its answer.
const QUERY_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a push waits for the store to pull everything.
const PUSH_TIMEOUT: Duration = Duration::from_secs(3600);

/// One episode a store offers: its index entry and its content hash.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoreEntryV1 {
    /// The entry as in the store's `episodes.json`.
    pub entry: IndexEntryV1,
    /// Hex SHA-256 of the episode file.
    pub sha256: String,
}

/// A store's index as it answers `kata/store/NAME/index`, format version 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoreIndexV1 {
    /// Always [`STORE_FORMAT_VERSION`].
    pub format_version: u32,
    /// The store's name.
    pub store: String,
    /// Its closed episodes (complete, recovered or truncated).
    pub episodes: Vec<StoreEntryV1>,
}

/// Why a copy between stores failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreSyncError {
    /// Zenoh could not be set up or a query could not be sent.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The local episode directory could not be read or written.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A local file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// No store of that name answered.
    #[error("no episode store `{0}` answered within {1:?} (is `kata episodes serve --name {0}` running and reachable?)")]
    NoAnswer(String, Duration),
    /// The store answered with an error.
    #[error("store `{store}`: {message}")]
    Remote {
        /// The store.
        store: String,
        /// Its message.
        message: String,
    },
    /// A downloaded file's hash is not the one the store announced.
    #[error("{id}: the copy's SHA-256 {got} is not the store's {expected}; the partial copy was removed, pull again")]
    Hash {
        /// Episode id.
        id: String,
        /// What the store announced.
        expected: String,
        /// What arrived.
        got: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreSyncError + '_ {
    move |source| StoreSyncError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Hex SHA-256 of the file at `path`.
pub fn file_sha256(path: &Path) -> Result<String, StoreSyncError> {
    let mut file = File::open(path).map_err(io(path))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf).map_err(io(path))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(format!("{:x}", hasher.finalize()))
}

/// The hashes of a directory's files, recomputed only when a file's size
/// or modification time changes.
#[derive(Default)]
struct HashCache(HashMap<String, (u64, SystemTime, String)>);

impl HashCache {
    fn get(&mut self, id: &str, path: &Path) -> Result<String, StoreSyncError> {
        let meta = fs::metadata(path).map_err(io(path))?;
        let key = (meta.len(), meta.modified().map_err(io(path))?);
        if let Some((len, time, sha)) = self.0.get(id) {
            if (*len, *time) == key {
                return Ok(sha.clone());
            }
        }
        let sha = file_sha256(path)?;
        self.0.insert(id.to_string(), (key.0, key.1, sha.clone()));
        Ok(sha)
    }
}

/// The index of the closed episodes in `store`.
fn index_of(
    name: &str,
    store: &EpisodeStore,
    hashes: &mut HashCache,
) -> Result<StoreIndexV1, StoreSyncError> {
    let mut episodes = Vec::new();
    for info in store.list()? {
        if !matches!(
            info.status,
            Status::Complete | Status::Recovered | Status::Truncated
        ) {
            continue;
        }
        let sha256 = hashes.get(&info.id, &store.file_path(&info.id))?;
        episodes.push(StoreEntryV1 {
            entry: info.to_disk(),
            sha256,
        });
    }
    Ok(StoreIndexV1 {
        format_version: STORE_FORMAT_VERSION,
        store: name.to_string(),
        episodes,
    })
}

/// A directory of episodes served as store `name` until dropped.
pub struct StoreServer {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl StoreServer {
    /// Serve `dir` as store `name` on `session`: declares the queryable
    /// and the liveliness token, and answers queries on a thread of its own.
    pub fn start(
        session: &zenoh::Session,
        name: &str,
        dir: &Path,
    ) -> Result<StoreServer, StoreSyncError> {
        crate::episode::meta::validate_id(name)
            .map_err(|e| LinkError::Setup(format!("store name `{name}`: {e}")))?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let (answering, owner) = (session.clone(), name.to_string());
        let store = EpisodeStore::new(dir);
        let mut hashes = HashCache::default();
        let thread = serve_queries(
            session,
            STORE_PREFIX,
            name,
            move || flag.load(Ordering::Relaxed),
            move |query| answer(&answering, &owner, &store, &mut hashes, query),
        )?;
        Ok(StoreServer {
            stop,
            thread: Some(thread),
        })
    }
}

/// Serve the queries to `PREFIX/NAME/**` on a thread of its own, with the
/// liveliness token `PREFIX/NAME` declared while it runs, until `stopped`
/// says so: the loop of the episode store and of the training server.
pub(crate) fn serve_queries(
    session: &zenoh::Session,
    prefix: &str,
    name: &str,
    stopped: impl Fn() -> bool + Send + 'static,
    mut answer: impl FnMut(&zenoh::query::Query) + Send + 'static,
) -> Result<JoinHandle<()>, LinkError> {
    let key = format!("{prefix}/{name}/**");
    let queryable = session
        .declare_queryable(&key)
        .wait()
        .map_err(|e| LinkError::Setup(format!("cannot declare the queryable `{key}`: {e}")))?;
    let token_key = format!("{prefix}/{name}");
    let token = session
        .liveliness()
        .declare_token(&token_key)
        .wait()
        .map_err(|e| {
            LinkError::Setup(format!(
                "cannot declare the liveliness token `{token_key}`: {e}"
            ))
        })?;
    std::thread::Builder::new()
        .name(format!(
            "{}-{name}",
            prefix.rsplit('/').next().unwrap_or(prefix)
        ))
        .spawn(move || {
            let _token = token;
            while !stopped() {
                match queryable.recv_timeout(Duration::from_millis(100)) {
                    Ok(Some(query)) => answer(&query),
                    Ok(None) => {}
                    Err(_) => break,
                }
            }
        })
        .map_err(|e| LinkError::Setup(format!("cannot start the thread for `{key}`: {e}")))
}

impl Drop for StoreServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Answer one query to store `name`.
fn answer(
    session: &zenoh::Session,
    name: &str,
    store: &EpisodeStore,
    hashes: &mut HashCache,
    query: &zenoh::query::Query,
) {
    let key = query.key_expr().as_str().to_string();
    let rest = key
        .strip_prefix(&format!("{STORE_PREFIX}/{name}/"))
        .unwrap_or("");
    let params = query.parameters();
    let result: Result<Vec<u8>, String> = match rest {
        "index" => index_of(name, store, hashes)
            .map_err(|e| e.to_string())
            .and_then(|i| serde_json::to_vec(&i).map_err(|e| e.to_string())),
        "pull" => {
            let from = params.get("from").unwrap_or("").to_string();
            let ids: Vec<String> = params
                .get("ids")
                .unwrap_or("")
                .split(',')
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect();
            let select = Selection {
                ids,
                labels: BTreeMap::new(),
            };
            pull(session, &from, store.dir(), &select, &mut |_, _| {})
                .map_err(|e| e.to_string())
                .and_then(|r| serde_json::to_vec(&r).map_err(|e| e.to_string()))
        }
        file if file.starts_with("file/") => {
            let id = &file["file/".len()..];
            let num = |k: &str| params.get(k).and_then(|v| v.parse::<u64>().ok());
            match (num("offset"), num("len")) {
                (Some(offset), Some(len)) => read_range(store, id, offset, len.min(CHUNK_BYTES)),
                _ => Err("a file query needs offset and len".into()),
            }
        }
        other => Err(format!("unknown request `{other}`")),
    };
    let sent = match result {
        Ok(bytes) => query.reply(query.key_expr().clone(), bytes).wait(),
        Err(message) => query.reply_err(message).wait(),
    };
    if let Err(e) = sent {
        tracing::warn!("store {name}: cannot answer `{key}`: {e}");
    }
}

/// Bytes `offset..offset + len` of episode `id`'s file (a closed episode).
fn read_range(store: &EpisodeStore, id: &str, offset: u64, len: u64) -> Result<Vec<u8>, String> {
    let info = store.get(id).map_err(|e| e.to_string())?;
    if info.status == Status::Recording {
        return Err(format!("{id} is still recording"));
    }
    read_file_range(&store.file_path(id), offset, len)
}

/// Bytes `offset..offset + len` of the file at `path` (fewer at its end),
/// for a ranged-file queryable; the error names the file.
pub(crate) fn read_file_range(path: &Path, offset: u64, len: u64) -> Result<Vec<u8>, String> {
    let mut file = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    file.seek(SeekFrom::Start(offset))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Vec::with_capacity(len as usize);
    file.take(len)
        .read_to_end(&mut out)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(out)
}

/// Which of a store's episodes to copy: these ids (none: all), and of
/// those, the ones with every one of these labels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Selection {
    /// Episode ids; empty for every episode.
    pub ids: Vec<String>,
    /// Labels an episode must have (key and value).
    pub labels: BTreeMap<String, String>,
}

impl Selection {
    fn wants(&self, e: &IndexEntryV1) -> bool {
        (self.ids.is_empty() || self.ids.contains(&e.id))
            && self.labels.iter().all(|(k, v)| e.labels.get(k) == Some(v))
    }
}

/// What a pull did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PullReport {
    /// Episodes copied.
    pub copied: Vec<String>,
    /// Episodes already here with the same content.
    pub already: Vec<String>,
    /// Episodes here under the same id with other content: left alone.
    pub conflicts: Vec<String>,
    /// Ids asked for that the store does not have.
    pub missing: Vec<String>,
    /// Bytes received.
    pub bytes: u64,
    /// Bytes a partial copy from an earlier, broken pull already held.
    pub resumed_bytes: u64,
    /// Wall time [s].
    pub seconds: f64,
}

impl PullReport {
    /// Whether every episode asked for is here with the store's content (no
    /// conflict, nothing missing).
    pub fn is_clean(&self) -> bool {
        self.conflicts.is_empty() && self.missing.is_empty()
    }

    /// What the copy did, in words, after `verb` (`pulled`, `pushed`), with
    /// `store` named where the store lacked an episode.
    pub fn describe(&self, verb: &str, store: &str) -> String {
        let mut text = format!(
            "{verb} {} episodes ({:.2} MB in {:.2} s, {:.1} MB/s",
            self.copied.len(),
            self.bytes as f64 / 1e6,
            self.seconds,
            self.bytes as f64 / 1e6 / self.seconds.max(1e-9),
        );
        if self.resumed_bytes > 0 {
            text += &format!(", resumed after {} bytes", self.resumed_bytes);
        }
        text += &format!("); {} already there", self.already.len());
        if !self.missing.is_empty() {
            text += &format!("; not in `{store}`: {}", self.missing.join(", "));
        }
        if !self.conflicts.is_empty() {
            text += &format!(
                "; other content under the same id, left alone: {}",
                self.conflicts.join(", ")
            );
        }
        text
    }
}

/// Why a query that expects one answer got none.
#[derive(Debug)]
pub(crate) enum AskError {
    /// The query could not be sent.
    Setup(String),
    /// Nothing answered in time.
    NoAnswer,
    /// The answer was an error; its text.
    Remote(String),
}

/// One query to `selector` (with `payload`, if any) that expects a single
/// answer: its payload.
pub(crate) fn ask(
    session: &zenoh::Session,
    selector: &str,
    payload: Option<Vec<u8>>,
    timeout: Duration,
) -> Result<Vec<u8>, AskError> {
    let mut get = session.get(selector).timeout(timeout);
    if let Some(bytes) = payload {
        get = get.payload(bytes);
    }
    let replies = get
        .wait()
        .map_err(|e| AskError::Setup(format!("cannot query `{selector}`: {e}")))?;
    match replies.recv() {
        Ok(reply) => match reply.into_result() {
            Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
            Err(err) => Err(AskError::Remote(
                String::from_utf8_lossy(&err.payload().to_bytes()).into_owned(),
            )),
        },
        Err(_) => Err(AskError::NoAnswer),
    }
}

/// [`ask`], asking again for [`FIRST_ANSWER_PATIENCE`] while nothing
/// answers: what a first query to a store or a training server does.
pub(crate) fn ask_patiently(
    session: &zenoh::Session,
    selector: &str,
    payload: Option<Vec<u8>>,
    timeout: Duration,
) -> Result<Vec<u8>, AskError> {
    let start = Instant::now();
    loop {
        match ask(session, selector, payload.clone(), timeout) {
            Err(AskError::NoAnswer) if start.elapsed() < FIRST_ANSWER_PATIENCE => {
                std::thread::sleep(Duration::from_millis(100));
            }
            other => return other,
        }
    }
}

/// A failed query to store `store` as a [`StoreSyncError`].
fn store_error(store: &str, timeout: Duration) -> impl FnOnce(AskError) -> StoreSyncError + '_ {
    move |e| match e {
        AskError::Setup(m) => LinkError::Setup(m).into(),
        AskError::NoAnswer => StoreSyncError::NoAnswer(store.to_string(), timeout),
        AskError::Remote(message) => StoreSyncError::Remote {
            store: store.to_string(),
            message,
        },
    }
}

/// One query to store `store` that expects a single answer: its payload.
fn query_one(
    session: &zenoh::Session,
    store: &str,
    selector: &str,
    timeout: Duration,
) -> Result<Vec<u8>, StoreSyncError> {
    ask(session, selector, None, timeout).map_err(store_error(store, timeout))
}

/// How long a first query keeps asking while nothing answers: a session
/// connects to its router in the background, and a store just declared
/// takes a moment to be known through it.
const FIRST_ANSWER_PATIENCE: Duration = Duration::from_secs(5);

/// The index of store `store` (asking again for a few seconds while no
/// store of that name answers).
pub fn fetch_index(session: &zenoh::Session, store: &str) -> Result<StoreIndexV1, StoreSyncError> {
    let selector = format!("{STORE_PREFIX}/{store}/index");
    let bytes = ask_patiently(session, &selector, None, QUERY_TIMEOUT)
        .map_err(store_error(store, QUERY_TIMEOUT))?;
    let index: StoreIndexV1 =
        serde_json::from_slice(&bytes).map_err(|e| StoreSyncError::Remote {
            store: store.to_string(),
            message: format!("an index kata cannot read: {e}"),
        })?;
    if index.format_version != STORE_FORMAT_VERSION {
        return Err(StoreSyncError::Remote {
            store: store.to_string(),
            message: format!(
                "index format_version {} (this build reads {STORE_FORMAT_VERSION})",
                index.format_version
            ),
        });
    }
    Ok(index)
}

/// The partial copy of episode `id` a pull writes before it is verified.
pub fn download_path(store: &EpisodeStore, id: &str) -> PathBuf {
    store.dir().join(format!("{id}.mcap.download"))
}

/// Copy the episodes `select` picks from store `from` into the episode
/// directory `dir`. `progress(bytes_done, bytes_total)` is called after
/// each chunk. An episode already here with the same hash is skipped;
/// with another hash it is left alone and reported as a conflict.
pub fn pull(
    session: &zenoh::Session,
    from: &str,
    dir: &Path,
    select: &Selection,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<PullReport, StoreSyncError> {
    let start = Instant::now();
    let index = fetch_index(session, from)?;
    fs::create_dir_all(dir).map_err(io(dir))?;
    let local = EpisodeStore::new(dir);
    let have: BTreeMap<String, EpisodeInfo> = local
        .list()?
        .into_iter()
        .map(|i| (i.id.clone(), i))
        .collect();
    let mut report = PullReport {
        missing: select
            .ids
            .iter()
            .filter(|id| !index.episodes.iter().any(|e| &e.entry.id == *id))
            .cloned()
            .collect(),
        ..PullReport::default()
    };
    let wanted: Vec<&StoreEntryV1> = index
        .episodes
        .iter()
        .filter(|e| select.wants(&e.entry))
        .collect();
    let total: u64 = wanted.iter().map(|e| e.entry.size_bytes).sum();
    let mut done = 0;
    for e in wanted {
        let id = &e.entry.id;
        if have.contains_key(id) || local.file_path(id).exists() {
            let sha = file_sha256(&local.file_path(id))?;
            if sha == e.sha256 {
                report.already.push(id.clone());
            } else {
                report.conflicts.push(id.clone());
            }
            done += e.entry.size_bytes;
            continue;
        }
        let (got, resumed) =
            download(session, from, &local, e, &mut |n| progress(done + n, total))?;
        done += e.entry.size_bytes;
        report.bytes += got;
        report.resumed_bytes += resumed;
        report.copied.push(id.clone());
    }
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// Download one episode, continuing a partial copy; verify, then commit it
/// to the directory and its index. Returns (bytes received, bytes resumed).
fn download(
    session: &zenoh::Session,
    from: &str,
    local: &EpisodeStore,
    e: &StoreEntryV1,
    progress: &mut dyn FnMut(u64),
) -> Result<(u64, u64), StoreSyncError> {
    let id = &e.entry.id;
    crate::episode::meta::validate_id(id).map_err(|err| StoreSyncError::Remote {
        store: from.to_string(),
        message: err.to_string(),
    })?;
    let size = e.entry.size_bytes;
    let part = download_path(local, id);
    let mut have = fs::metadata(&part).map(|m| m.len()).unwrap_or(0);
    if have > size {
        have = 0;
    }
    let resumed = have;
    let mut file = OpenOptions::new()
        .create(true)
        .write(true)
        .truncate(false)
        .open(&part)
        .map_err(io(&part))?;
    file.set_len(have).map_err(io(&part))?;
    file.seek(SeekFrom::Start(have)).map_err(io(&part))?;
    let mut got = 0;
    while have < size {
        let len = CHUNK_BYTES.min(size - have);
        let selector = format!("{STORE_PREFIX}/{from}/file/{id}?offset={have};len={len}");
        let bytes = query_one(session, from, &selector, QUERY_TIMEOUT)?;
        if bytes.is_empty() {
            return Err(StoreSyncError::Remote {
                store: from.to_string(),
                message: format!("{id}: no bytes at offset {have} of {size}"),
            });
        }
        file.write_all(&bytes).map_err(io(&part))?;
        have += bytes.len() as u64;
        got += bytes.len() as u64;
        progress(have);
    }
    file.sync_data().map_err(io(&part))?;
    drop(file);
    let sha = file_sha256(&part)?;
    if sha != e.sha256 {
        let _ = fs::remove_file(&part);
        return Err(StoreSyncError::Hash {
            id: id.clone(),
            expected: e.sha256.clone(),
            got: sha,
        });
    }
    let info = EpisodeInfo::from_disk(&e.entry).map_err(|err| StoreSyncError::Remote {
        store: from.to_string(),
        message: format!("{id}: {err}"),
    })?;
    let dst = local.file_path(id);
    fs::rename(&part, &dst).map_err(io(&dst))?;
    sync_dir(local.dir())?;
    local.put(&info)?;
    Ok((got, resumed))
}

/// Copy the episodes `select` picks from the directory `dir` to store
/// `to`: `dir` is served as store `station` for the time of the push, and
/// `to` is asked to pull from it. Returns the store's report.
pub fn push(
    session: &zenoh::Session,
    to: &str,
    station: &str,
    dir: &Path,
    select: &Selection,
) -> Result<PullReport, StoreSyncError> {
    let local = EpisodeStore::new(dir);
    let ids: Vec<String> = local
        .list()?
        .into_iter()
        .filter(|i| select.wants(&i.to_disk()))
        .map(|i| i.id)
        .collect();
    if ids.is_empty() {
        return Ok(PullReport::default());
    }
    // The store answers (and this session reaches it) before it is asked.
    fetch_index(session, to)?;
    let _server = StoreServer::start(session, station, dir)?;
    let selector = format!(
        "{STORE_PREFIX}/{to}/pull?from={station};ids={}",
        ids.join(",")
    );
    let bytes = query_one(session, to, &selector, PUSH_TIMEOUT)?;
    serde_json::from_slice(&bytes).map_err(|e| StoreSyncError::Remote {
        store: to.to_string(),
        message: format!("a report kata cannot read: {e}"),
    })
}
