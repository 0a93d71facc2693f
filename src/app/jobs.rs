//! Disk work off the drawing thread, after gitui's `AsyncJob`: the session
//! hands [`Job`]s to one worker thread, which does them in order and reports
//! each result back as [`Event`]s on the session's channel. The worker owns
//! the episode store and the recording in progress, so a recording that is
//! started, ended and then relabelled is written in that order, and the
//! event loop never waits on a disk.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

use super::event::{Event, Notice, PolicyInfo, Preview, RecordingNotice, StoreListing};
use super::policy::LoadedPolicy;
use super::settings::StationSettingsV2;
use super::take::{Ending, Take, TakeEnd};
use crate::episode::align::load_episode;
use crate::episode::meta::EpisodeMeta;
use crate::episode::reading::verify;
use crate::episode::store::{EpisodeStore, MetaEdit};
use crate::link::zenoh::store as store_sync;
use crate::profile::RobotProfile;
use crate::wire::topics::Topic;

/// One piece of disk work.
#[derive(Debug, Clone)]
pub enum Job {
    /// Create an episode and start capturing into it.
    StartRecording {
        /// Episode id.
        id: String,
        /// Its metadata.
        meta: Box<EpisodeMeta>,
        /// The topics to capture.
        topics: Vec<Topic>,
    },
    /// End the recording in progress.
    FinishRecording {
        /// Keep, discard or abort.
        ending: Ending,
        /// Flush up to the state with this stamp [s of robot time].
        until_stamp_s: Option<f64>,
    },
    /// Remove an episode.
    Delete(String),
    /// Change an episode's labels, outcome or notes.
    Relabel {
        /// Episode id.
        id: String,
        /// The change.
        edit: MetaEdit,
    },
    /// Read an episode through and report.
    Verify(String),
    /// Load an episode's aligned ticks for a plot.
    Preview(String),
    /// Read the index and report it.
    List,
    /// Write the station's settings.
    SaveSettings(Box<StationSettingsV2>),
    /// Load the current policy's checkpoint.
    LoadPolicy,
    /// Ask the episode store with this name for its index.
    ListStore(String),
    /// Copy episodes from a store into the episode directory, then list
    /// both again.
    PullFromStore {
        /// The store's name.
        store: String,
        /// The episodes' ids.
        ids: Vec<String>,
    },
}

/// What the worker works on.
pub struct WorkerContext {
    /// The episode directory.
    pub store: EpisodeStore,
    /// The Zenoh session recordings capture from.
    pub zenoh: zenoh::Session,
    /// The robot's profile.
    pub profile: Arc<RobotProfile>,
    /// `station.toml`.
    pub settings_path: PathBuf,
    /// The current policy's checkpoint.
    pub checkpoint: PathBuf,
    /// Where results go.
    pub events: Sender<Event>,
}

/// The running worker.
pub struct Worker {
    tx: Option<Sender<Job>>,
    handle: Option<JoinHandle<()>>,
}

impl Worker {
    /// Start the worker on `ctx`.
    pub fn spawn(ctx: WorkerContext) -> std::io::Result<Worker> {
        let (tx, rx) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("kata-jobs".into())
            .spawn(move || run(ctx, rx))?;
        Ok(Worker {
            tx: Some(tx),
            handle: Some(handle),
        })
    }

    /// Queue `job` (ignored once the worker has ended).
    pub fn submit(&self, job: Job) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(job);
        }
    }

    /// Do every queued job, then stop.
    pub fn finish(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.finish();
    }
}

fn run(ctx: WorkerContext, rx: Receiver<Job>) {
    let mut take: Option<Take> = None;
    let send = |e: Event| {
        let _ = ctx.events.send(e);
    };
    let notice = |n: Notice| send(Event::Notice(n));
    let list = || match ctx.store.list() {
        Ok(l) => send(Event::Episodes(l)),
        Err(e) => notice(Notice::error(e.to_string())),
    };
    for job in rx {
        match job {
            Job::StartRecording { id, meta, topics } => {
                if take.is_some() {
                    notice(Notice::warn("already recording"));
                    continue;
                }
                let events = ctx.events.clone();
                let started =
                    Take::begin(&ctx.zenoh, ctx.store.dir(), &id, *meta, &topics, move |s| {
                        let _ = events.send(Event::Recording(RecordingNotice::Synced {
                            messages: s.messages,
                        }));
                    });
                match started {
                    Ok(t) => {
                        take = Some(t);
                        send(Event::Recording(RecordingNotice::Started { id }));
                    }
                    Err(e) => send(Event::Recording(RecordingNotice::Failed {
                        reason: e.to_string(),
                    })),
                }
                list();
            }
            Job::FinishRecording {
                ending,
                until_stamp_s,
            } => {
                let Some(t) = take.take() else {
                    continue;
                };
                let event = match t.end(ending, until_stamp_s) {
                    Ok(TakeEnd::Kept(info, flushed)) => {
                        if !flushed.reached {
                            notice(Notice::warn(format!(
                                "{}: the last states did not reach the recorder in time",
                                info.id
                            )));
                        }
                        RecordingNotice::Kept {
                            id: info.id,
                            messages: info.message_count,
                            duration_s: info.duration_s,
                        }
                    }
                    Ok(TakeEnd::Discarded(id)) => RecordingNotice::Discarded { id },
                    Err(e) => RecordingNotice::Failed {
                        reason: e.to_string(),
                    },
                };
                send(Event::Recording(event));
                list();
            }
            Job::Delete(id) => {
                if let Err(e) = ctx.store.remove(&id) {
                    notice(Notice::error(e.to_string()));
                }
                list();
            }
            Job::Relabel { id, edit } => {
                if let Err(e) = ctx.store.relabel(&id, &edit) {
                    notice(Notice::error(e.to_string()));
                }
                list();
            }
            Job::Verify(id) => {
                let path = ctx.store.file_path(&id);
                notice(match verify(&path) {
                    Ok(r) if r.ok() => Notice::info(format!("{id}: ok, {} messages", r.messages)),
                    Ok(r) => Notice::error(format!(
                        "{id}: FAILED: {}",
                        r.error.unwrap_or_else(|| "counts differ".into())
                    )),
                    Err(e) => Notice::error(format!("{id}: FAILED: {e}")),
                });
            }
            Job::Preview(id) => {
                let path = ctx.store.file_path(&id);
                match load_episode(&path, &ctx.profile) {
                    Ok(l) => send(Event::Preview(Box::new(Preview {
                        id,
                        state: l.episode.state,
                        command: l.episode.command,
                        frames: Preview::sample_frames(l.frames),
                    }))),
                    Err(e) => tracing::debug!("no preview of {id}: {e}"),
                }
            }
            Job::List => list(),
            Job::SaveSettings(s) => {
                if let Err(e) = s.save(&ctx.settings_path) {
                    notice(Notice::warn(e.to_string()));
                }
            }
            Job::LoadPolicy => send(Event::PolicyLoaded(load_policy(&ctx, &notice))),
            Job::ListStore(name) => send(Event::Store(list_store(&ctx, &name))),
            Job::PullFromStore { store, ids } => {
                notice(pull_from_store(&ctx, &store, ids));
                list();
                send(Event::Store(list_store(&ctx, &store)));
            }
        }
    }
    if let Some(t) = take {
        // The session ended without closing the recording.
        let _ = t.end(
            Ending::Aborted {
                notes: "station closed while recording".into(),
            },
            None,
        );
    }
}

fn list_store(ctx: &WorkerContext, name: &str) -> StoreListing {
    StoreListing {
        store: name.to_string(),
        entries: store_sync::fetch_index(&ctx.zenoh, name)
            .map(|index| index.episodes)
            .map_err(|e| e.to_string()),
    }
}

/// Pull `ids` from store `name`; what it did, in words.
fn pull_from_store(ctx: &WorkerContext, name: &str, ids: Vec<String>) -> Notice {
    let select = store_sync::Selection {
        ids,
        labels: Default::default(),
    };
    match store_sync::pull(&ctx.zenoh, name, ctx.store.dir(), &select, &mut |_, _| {}) {
        Ok(r) if r.is_clean() => {
            Notice::info(format!("store {name}: {}", r.describe("pulled", name)))
        }
        Ok(r) => Notice::warn(format!("store {name}: {}", r.describe("pulled", name))),
        Err(e) => Notice::error(format!("pulling from store {name}: {e}")),
    }
}

fn load_policy(ctx: &WorkerContext, notice: &dyn Fn(Notice)) -> Option<Arc<LoadedPolicy>> {
    if !ctx.checkpoint.exists() {
        return None;
    }
    match LoadedPolicy::load(&ctx.checkpoint, &ctx.profile) {
        Ok(p) => Some(Arc::new(p)),
        Err(e) => {
            notice(Notice::error(format!("the current policy: {e}")));
            None
        }
    }
}

/// What the UI shows of a loaded policy.
pub fn policy_info(p: &LoadedPolicy) -> PolicyInfo {
    PolicyInfo {
        path: p.path.clone(),
        pks: p
            .pb
            .iter()
            .map(|e| (e.episode_id.clone(), e.labels.clone(), e.p.clone()))
            .collect(),
        final_loss: p.final_loss,
    }
}
