//! Raw taps on a robot's topics: every message's bytes as they came, with
//! receive and publish times, for the episode recorder.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;

use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Wait;

use super::setup;
use crate::clock::unix_time_ns;
use crate::link::LinkError;

/// One message as it arrived.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TapMessage {
    /// Index of its topic in the list given to [`Tap::open`].
    pub topic: usize,
    /// Wall-clock receive time [ns since the Unix epoch].
    pub log_time_ns: u64,
    /// The sender's Zenoh timestamp [ns since the Unix epoch], else the receive time.
    pub publish_time_ns: u64,
    /// The payload, unchanged (CDR with its encapsulation header).
    pub bytes: Vec<u8>,
}

/// Subscriptions feeding one bounded queue. Messages are never waited for
/// inside Zenoh's threads: when the queue is full, they are dropped and counted.
pub struct Tap {
    receiver: Receiver<TapMessage>,
    dropped: Arc<AtomicU64>,
    _subscribers: Vec<Subscriber<()>>,
}

impl Tap {
    /// Subscribe to each full key in `keys` on `session`, queueing up to
    /// `capacity` messages.
    pub fn open(
        session: &zenoh::Session,
        keys: &[String],
        capacity: usize,
    ) -> Result<Self, LinkError> {
        let (sender, receiver) = sync_channel(capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let mut subscribers = Vec::new();
        for (topic, key) in keys.iter().enumerate() {
            let (sender, dropped): (SyncSender<TapMessage>, _) = (sender.clone(), dropped.clone());
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    let log_time_ns = unix_time_ns();
                    let publish_time_ns = sample
                        .timestamp()
                        .map(|t| t.get_time().as_nanos())
                        .unwrap_or(log_time_ns);
                    let message = TapMessage {
                        topic,
                        log_time_ns,
                        publish_time_ns,
                        bytes: sample.payload().to_bytes().into_owned(),
                    };
                    if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
                        sender.try_send(message)
                    {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                })
                .wait()
                .map_err(setup("subscribe to", key))?;
            subscribers.push(sub);
        }
        Ok(Self {
            receiver,
            dropped,
            _subscribers: subscribers,
        })
    }

    /// The queue of arrived messages.
    pub fn receiver(&self) -> &Receiver<TapMessage> {
        &self.receiver
    }

    /// Messages dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}
