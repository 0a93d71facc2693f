//! One recording lifecycle, for `kata record`, `kata play` and the station:
//! [`Take::begin`] creates the crash-safe episode file and starts capturing
//! the robot's topics into it; [`Take::end`] flushes up to the last state the
//! controller saw and keeps the episode (with its final labels, outcome and
//! notes), discards it, or closes it as aborted. A capture that failed is
//! closed as far as it got and reported the same way everywhere.

use std::collections::BTreeMap;
use std::path::Path;

use super::capture::{Capture, CaptureError, CaptureFailure, Flushed};
use crate::episode::meta::{EpisodeInfo, EpisodeMeta, Outcome};
use crate::episode::recording::{RecordError, RecordOptions, Recorder, SyncReport};
use crate::wire::topics::Topic;

/// How a take ends.
#[derive(Debug, Clone, PartialEq)]
pub enum Ending {
    /// Keep it.
    Keep {
        /// Labels to add (the label form's, say).
        labels: BTreeMap<String, String>,
        /// Outcome.
        outcome: Outcome,
        /// Notes.
        notes: String,
    },
    /// Throw it away.
    Discard,
    /// Keep what was written, marked aborted (a failure, a quit).
    Aborted {
        /// Why, in words.
        notes: String,
    },
}

/// A take that ended as asked.
#[derive(Debug, Clone, PartialEq)]
pub enum TakeEnd {
    /// Kept (or kept as aborted): its index entry, and how the flush went.
    Kept(Box<EpisodeInfo>, Flushed),
    /// Thrown away.
    Discarded(String),
}

/// Why a take could not start or end.
#[derive(Debug, thiserror::Error)]
pub enum TakeError {
    /// The episode file could not be created.
    #[error("cannot start recording {id}: {source}")]
    Create {
        /// Episode id.
        id: String,
        /// Why.
        source: Box<RecordError>,
    },
    /// The capture could not start (the file is removed again).
    #[error("cannot start recording {id}: {source}")]
    Start {
        /// Episode id.
        id: String,
        /// Why.
        source: Box<CaptureError>,
    },
    /// Capturing or closing failed; `closed` says what became of the file.
    #[error("recording {id} failed: {reason}{closed}")]
    Failed {
        /// Episode id.
        id: String,
        /// What went wrong.
        reason: String,
        /// `; kept what was written as ID (status)`, or why closing failed too.
        closed: String,
    },
}

/// A recording in progress.
pub struct Take {
    capture: Capture,
    id: String,
}

impl Take {
    /// Create episode `id` in episode directory `dir` with `meta`, and
    /// capture `topics` of `session` into it; `on_sync` is called (on the
    /// capture thread) after every sync.
    pub fn begin(
        session: &zenoh::Session,
        dir: &Path,
        id: &str,
        meta: EpisodeMeta,
        topics: &[Topic],
        on_sync: impl Fn(&SyncReport) + Send + 'static,
    ) -> Result<Take, TakeError> {
        let recorder =
            Recorder::create(dir, id, meta, RecordOptions::default()).map_err(|source| {
                TakeError::Create {
                    id: id.to_string(),
                    source: Box::new(source),
                }
            })?;
        match Capture::start(session, topics, recorder, on_sync) {
            Ok(capture) => Ok(Take {
                capture,
                id: id.to_string(),
            }),
            Err(failure) => {
                let CaptureFailure { recorder, error } = *failure;
                if let Some(r) = recorder {
                    if let Err(e) = r.discard() {
                        tracing::warn!("{id}: removing the unstarted recording: {e}");
                    }
                }
                Err(TakeError::Start {
                    id: id.to_string(),
                    source: Box::new(error),
                })
            }
        }
    }

    /// Whether capturing has stopped on its own (a write error).
    pub fn has_failed(&self) -> bool {
        self.capture.has_failed()
    }

    /// End the take as `ending` says, once every state stamped up to
    /// `until_stamp_s` [s of robot time] is written (see [`Capture::stop`]).
    pub fn end(self, ending: Ending, until_stamp_s: Option<f64>) -> Result<TakeEnd, TakeError> {
        let id = self.id;
        let failed = |reason: String, closed: String| TakeError::Failed {
            id: id.clone(),
            reason,
            closed,
        };
        let (mut recorder, flushed) = match self.capture.stop(until_stamp_s) {
            Ok(done) => done,
            Err(failure) => {
                let CaptureFailure { recorder, error } = *failure;
                let closed = match recorder.map(|r| r.finish(Outcome::Aborted, "capture failed")) {
                    Some(Ok(i)) => format!("; kept what was written as {} ({})", i.id, i.status),
                    Some(Err(e2)) => format!("; closing it failed too: {e2}"),
                    None => String::new(),
                };
                return Err(failed(error.to_string(), closed));
            }
        };
        let finish = |r: Recorder, outcome: Outcome, notes: &str| {
            r.finish(outcome, notes)
                .map(|info| TakeEnd::Kept(Box::new(info), flushed))
                .map_err(|e| failed(e.to_string(), String::new()))
        };
        match ending {
            Ending::Keep {
                labels,
                outcome,
                notes,
            } => {
                if let Err(e) = recorder.add_labels(&labels) {
                    let closed = finish(recorder, outcome, &notes).map_or_else(
                        |e2| format!("; closing it failed too: {e2}"),
                        |_| format!("; kept {id} without the new labels"),
                    );
                    return Err(failed(format!("labels: {e}"), closed));
                }
                finish(recorder, outcome, &notes)
            }
            Ending::Aborted { notes } => finish(recorder, Outcome::Aborted, &notes),
            Ending::Discard => recorder
                .discard()
                .map(|()| TakeEnd::Discarded(id.clone()))
                .map_err(|e| failed(e.to_string(), String::new())),
        }
    }
}
