//! Recording a robot's topics into an episode: a thread drains a raw Zenoh
//! tap into the crash-safe [`Recorder`], so the bytes on disk are the bytes
//! that came over the wire.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::episode::recording::{ChannelId, RecordError, Recorder, SyncReport};
use crate::link::zenoh::tap::Tap;
use crate::link::LinkError;
use crate::wire::topics::Topic;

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

/// A running capture.
pub struct Capture {
    stop: Arc<AtomicBool>,
    progress: Arc<Mutex<CaptureProgress>>,
    handle: JoinHandle<Result<Recorder, Box<(Recorder, RecordError)>>>,
}

impl Capture {
    /// Subscribe to `topics` on `session` and write everything that arrives
    /// into `recorder`. `on_sync` is called after every sync, on the writer thread.
    pub fn start(
        session: &zenoh::Session,
        topics: &[Topic],
        mut recorder: Recorder,
        on_sync: impl Fn(&SyncReport) + Send + 'static,
    ) -> Result<Capture, CaptureError> {
        let mut channels: Vec<ChannelId> = Vec::with_capacity(topics.len());
        for t in topics {
            channels.push(recorder.add_channel(&t.ros_topic, t.type_name, t.schema)?);
        }
        let keys: Vec<String> = topics.iter().map(|t| t.key.clone()).collect();
        let tap = Tap::open(session, &keys, 1 << 16)?;
        let stop = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(Mutex::new(CaptureProgress::default()));
        let (stop_w, progress_w) = (stop.clone(), progress.clone());
        let handle = std::thread::Builder::new()
            .name("kata-capture".into())
            .spawn(move || {
                let write = |recorder: &mut Recorder, m: crate::link::zenoh::tap::TapMessage| {
                    let ch = channels[m.topic];
                    let synced = recorder.write(ch, m.log_time_ns, m.publish_time_ns, &m.bytes)?;
                    let mut p = progress_w.lock().unwrap_or_else(|e| e.into_inner());
                    p.messages = recorder.messages();
                    p.dropped = tap.dropped();
                    if let Some(s) = synced {
                        p.last_sync = Some(s);
                        on_sync(&s);
                    }
                    Ok::<(), RecordError>(())
                };
                let result = (|| {
                    while !stop_w.load(Ordering::Relaxed) {
                        match tap.receiver().recv_timeout(Duration::from_millis(50)) {
                            Ok(m) => write(&mut recorder, m)?,
                            Err(_) => {
                                if let Some(s) = recorder.sync_if_due()? {
                                    progress_w
                                        .lock()
                                        .unwrap_or_else(|e| e.into_inner())
                                        .last_sync = Some(s);
                                    on_sync(&s);
                                }
                            }
                        }
                    }
                    while let Ok(m) = tap.receiver().try_recv() {
                        write(&mut recorder, m)?;
                    }
                    Ok(())
                })();
                match result {
                    Ok(()) => Ok(recorder),
                    Err(e) => Err(Box::new((recorder, e))),
                }
            })
            .map_err(|e| CaptureError::Link(LinkError::Setup(e.to_string())))?;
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

    /// Stop capturing, write what is queued, and hand the recorder back to be
    /// finished or discarded. On a write error, the recorder (if any) is
    /// handed back with it so the caller can still close it.
    pub fn stop(self) -> Result<Recorder, Box<CaptureFailure>> {
        self.stop.store(true, Ordering::Relaxed);
        match self.handle.join() {
            Ok(Ok(recorder)) => Ok(recorder),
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
