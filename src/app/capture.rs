//! Recording a robot's topics into an episode: a thread drains a raw Zenoh
//! tap into the crash-safe [`Recorder`], so the bytes on disk are the bytes
//! that came over the wire. Stopping flushes up to a given state (by its
//! stamp), so the file holds every state the controller saw, without
//! guessing how long to wait.

use std::sync::mpsc::{Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::episode::recording::{ChannelId, RecordError, Recorder, SyncReport};
use crate::link::zenoh::tap::{Tap, TapMessage};
use crate::link::LinkError;
use crate::wire::msg::{self, JointState};
use crate::wire::topics::Topic;

/// Longest wait for the state a stop flushes up to [s].
pub const FLUSH_TIMEOUT_S: f64 = 2.0;

/// How a capture is going.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CaptureProgress {
    /// Messages written.
    pub messages: u64,
    /// The last sync: everything up to it is on disk.
    pub last_sync: Option<SyncReport>,
    /// Messages the tap dropped because the writer fell behind.
    pub dropped: u64,
}

/// Why a capture failed.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// Subscribing failed.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// Writing the episode failed (the file is closed as far as it got).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The writer thread panicked.
    #[error("the recording thread stopped unexpectedly")]
    Thread,
}

/// A capture that failed, with the recorder (when there still is one) so
/// the caller can close the file as far as it got.
pub struct CaptureFailure {
    /// The recorder, to finish or discard.
    pub recorder: Option<Recorder>,
    /// What went wrong.
    pub error: CaptureError,
}

/// How a stopped capture ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flushed {
    /// Every state topic reached the stamp asked for (or none was asked).
    pub reached: bool,
}

type WriterResult = Result<(Recorder, Flushed), Box<(Recorder, RecordError)>>;

/// A running capture.
pub struct Capture {
    stop: Sender<Option<f64>>,
    progress: Arc<Mutex<CaptureProgress>>,
    handle: JoinHandle<WriterResult>,
}

/// The newest stamp written on each state topic.
struct Stamps {
    /// Per topic of the capture: `Some` for a state topic.
    newest_s: Vec<Option<f64>>,
}

impl Stamps {
    fn new(topics: &[Topic]) -> Self {
        Self {
            newest_s: topics
                .iter()
                .map(|t| t.is_state().then_some(f64::NEG_INFINITY))
                .collect(),
        }
    }

    fn saw(&mut self, m: &TapMessage) {
        if let Some(Some(newest)) = self.newest_s.get_mut(m.topic) {
            if let Ok(js) = msg::decode::<JointState>(&m.bytes) {
                *newest = newest.max(js.header.stamp.as_secs_f64());
            }
        }
    }

    fn reached(&self, until_s: f64) -> bool {
        self.newest_s.iter().flatten().all(|&s| s >= until_s)
    }
}

impl Capture {
    /// Subscribe to `topics` on `session` and write everything that arrives
    /// into `recorder`. `on_sync` is called after every sync, on the writer
    /// thread. If it cannot start, the recorder comes back with the error.
    pub fn start(
        session: &zenoh::Session,
        topics: &[Topic],
        mut recorder: Recorder,
        on_sync: impl Fn(&SyncReport) + Send + 'static,
    ) -> Result<Capture, Box<CaptureFailure>> {
        let mut channels: Vec<ChannelId> = Vec::with_capacity(topics.len());
        let give_back = |recorder: Recorder, error: CaptureError| {
            Box::new(CaptureFailure {
                recorder: Some(recorder),
                error,
            })
        };
        for t in topics {
            match recorder.add_channel(&t.ros_topic, t.type_name, t.schema) {
                Ok(ch) => channels.push(ch),
                Err(e) => return Err(give_back(recorder, e.into())),
            }
        }
        let keys: Vec<String> = topics.iter().map(|t| t.key.clone()).collect();
        let tap = match Tap::open(session, &keys, 1 << 16) {
            Ok(tap) => tap,
            Err(e) => return Err(give_back(recorder, e.into())),
        };
        let mut stamps = Stamps::new(topics);
        let (stop, stop_rx) = std::sync::mpsc::channel();
        let progress = Arc::new(Mutex::new(CaptureProgress::default()));
        let progress_w = progress.clone();
        let handle = std::thread::Builder::new()
            .name("kata-capture".into())
            .spawn(move || {
                let mut writer = Writer {
                    recorder,
                    channels,
                    tap,
                    progress: progress_w,
                    on_sync,
                };
                let result = writer.run(&stop_rx, &mut stamps);
                match result {
                    Ok(flushed) => Ok((writer.recorder, flushed)),
                    Err(e) => Err(Box::new((writer.recorder, e))),
                }
            })
            .map_err(|e| {
                Box::new(CaptureFailure {
                    recorder: None,
                    error: CaptureError::Link(LinkError::Setup(e.to_string())),
                })
            })?;
        Ok(Capture {
            stop,
            progress,
            handle,
        })
    }

    /// How it is going.
    pub fn progress(&self) -> CaptureProgress {
        *self.progress.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether the writer thread has stopped on its own (after an error).
    pub fn has_failed(&self) -> bool {
        self.handle.is_finished()
    }

    /// Stop capturing once every state topic has written a state stamped
    /// `until_stamp_s` or later (at most [`FLUSH_TIMEOUT_S`]; at once when
    /// `None`), write what is queued, and hand the recorder back to be
    /// finished or discarded. On a write error, the recorder (if any) is
    /// handed back with it so the caller can still close it.
    pub fn stop(
        self,
        until_stamp_s: Option<f64>,
    ) -> Result<(Recorder, Flushed), Box<CaptureFailure>> {
        let _ = self.stop.send(until_stamp_s);
        match self.handle.join() {
            Ok(Ok(done)) => Ok(done),
            Ok(Err(failed)) => {
                let (recorder, e) = *failed;
                Err(Box::new(CaptureFailure {
                    recorder: Some(recorder),
                    error: CaptureError::Record(e),
                }))
            }
            Err(_) => Err(Box::new(CaptureFailure {
                recorder: None,
                error: CaptureError::Thread,
            })),
        }
    }
}

/// The capture thread's state.
struct Writer<F> {
    recorder: Recorder,
    channels: Vec<ChannelId>,
    tap: Tap,
    progress: Arc<Mutex<CaptureProgress>>,
    on_sync: F,
}

impl<F: Fn(&SyncReport)> Writer<F> {
    fn synced(&self, s: SyncReport) {
        self.progress
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .last_sync = Some(s);
        (self.on_sync)(&s);
    }

    fn write(&mut self, m: TapMessage) -> Result<(), RecordError> {
        let ch = self.channels[m.topic];
        let synced = self
            .recorder
            .write(ch, m.log_time_ns, m.publish_time_ns, &m.bytes)?;
        {
            let mut p = self.progress.lock().unwrap_or_else(|e| e.into_inner());
            p.messages = self.recorder.messages();
            p.dropped = self.tap.dropped();
        }
        if let Some(s) = synced {
            self.synced(s);
        }
        Ok(())
    }

    /// Write until stopped and flushed; what the flush reached.
    fn run(
        &mut self,
        stop: &Receiver<Option<f64>>,
        stamps: &mut Stamps,
    ) -> Result<Flushed, RecordError> {
        let mut until: Option<(Option<f64>, Instant)> = None;
        loop {
            if until.is_none() {
                if let Ok(target) = stop.try_recv() {
                    let deadline = Instant::now() + Duration::from_secs_f64(FLUSH_TIMEOUT_S);
                    until = Some((target, deadline));
                }
            }
            if let Some((target, deadline)) = until {
                let reached = target.is_none_or(|t| stamps.reached(t));
                if reached || Instant::now() >= deadline {
                    while let Ok(m) = self.tap.receiver().try_recv() {
                        stamps.saw(&m);
                        self.write(m)?;
                    }
                    return Ok(Flushed {
                        reached: target.is_none_or(|t| stamps.reached(t)),
                    });
                }
            }
            match self.tap.receiver().recv_timeout(Duration::from_millis(20)) {
                Ok(m) => {
                    stamps.saw(&m);
                    self.write(m)?;
                }
                Err(_) => {
                    if let Some(s) = self.recorder.sync_if_due()? {
                        self.synced(s);
                    }
                }
            }
        }
    }
}
