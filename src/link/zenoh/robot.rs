//! The robot's end of the Zenoh link: publishes state, takes commands and
//! e-stops, declares the liveliness token and publishes status. kata's
//! simulated robots run on it, so the station cannot tell them from a real
//! robot behind `zenoh-bridge-ros2dds`.

use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Instant;

use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::Sample;
use zenoh::Wait;

use zenoh::qos::{CongestionControl, Priority};

use super::{control_publisher, probe_topic, setup, Role, ZenohOptions, SCENE_COMMAND_TOPIC};
use crate::link::LinkError;
use crate::profile::RobotProfile;
use crate::wire::codec::{CommandCodec, StateCodec};
use crate::wire::image::Frame;
use crate::wire::msg::{self, Bool, Float64, Float64MultiArray, Header, StringMsg, Time};
use crate::wire::topics::key_expr;

/// Commands as they arrive, assembled across the command topics.
#[derive(Debug)]
struct Inbox {
    codec: CommandCodec,
    command: Vec<f64>,
    seen: Vec<bool>,
    seq: u64,
    received: u64,
    rejected: u64,
    estop: Option<bool>,
    /// Scene commands not yet taken, oldest first.
    scene: std::collections::VecDeque<String>,
}

struct Shared {
    inbox: Mutex<Inbox>,
    arrived: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Inbox> {
        self.inbox.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// What the robot got so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InboxCounts {
    /// Command messages that decoded and fit the profile.
    pub received: u64,
    /// Command messages that did not.
    pub rejected: u64,
}

/// The robot side of the link for robot `robot` laid out as a profile says.
pub struct ZenohRobotPort {
    session: zenoh::Session,
    robot: String,
    state: StateCodec,
    state_pubs: Vec<Publisher<'static>>,
    camera_pub: Option<Publisher<'static>>,
    probe_pubs: Vec<(&'static str, Publisher<'static>)>,
    status_pub: Option<Publisher<'static>>,
    shared: Arc<Shared>,
    _token: Option<LivelinessToken>,
    _subscribers: Vec<Subscriber<()>>,
}

impl ZenohRobotPort {
    /// Open the robot's session and declare its topics and token.
    pub fn open(
        profile: &RobotProfile,
        robot: &str,
        options: &ZenohOptions,
    ) -> Result<Self, LinkError> {
        Self::with_session(options.open(Role::Robot)?, profile, robot)
    }

    /// As [`Self::open`], on an existing session (the station's own, for
    /// its embedded simulator: [`ZenohOptions::open_local`]).
    pub fn with_session(
        session: zenoh::Session,
        profile: &RobotProfile,
        robot: &str,
    ) -> Result<Self, LinkError> {
        let state = StateCodec::new(profile);
        let state_pubs = state
            .topics()
            .map(|t| control_publisher(&session, key_expr(robot, t)))
            .collect::<Result<Vec<_>, _>>()?;
        let status_pub = match &profile.link.status {
            Some(t) => Some(control_publisher(&session, key_expr(robot, t))?),
            None => None,
        };
        // Frames are big: sent in order, never dropped half-way, but not
        // ahead of the control traffic.
        let camera_pub = match &profile.camera {
            Some(c) => {
                let key = key_expr(robot, &c.topic);
                Some(
                    session
                        .declare_publisher(key.clone())
                        .congestion_control(CongestionControl::Drop)
                        .priority(Priority::DataHigh)
                        .wait()
                        .map_err(setup("publish on", &key))?,
                )
            }
            None => None,
        };
        let codec = CommandCodec::new(profile);
        let topics: Vec<String> = codec.topics().map(str::to_string).collect();
        let shared = Arc::new(Shared {
            inbox: Mutex::new(Inbox {
                command: vec![f64::NAN; codec.n_command()],
                seen: vec![false; topics.len()],
                codec,
                seq: 0,
                received: 0,
                rejected: 0,
                estop: None,
                scene: Default::default(),
            }),
            arrived: Condvar::new(),
        });
        let mut subscribers = Vec::new();
        for (i, topic) in topics.iter().enumerate() {
            let key = key_expr(robot, topic);
            let shared = shared.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    let decoded = msg::decode::<Float64MultiArray>(&sample.payload().to_bytes());
                    let mut inbox = shared.lock();
                    let inbox = &mut *inbox;
                    let ok = match decoded {
                        Ok(m) => inbox.codec.decode_into(i, &m, &mut inbox.command).is_ok(),
                        Err(_) => false,
                    };
                    if !ok {
                        inbox.rejected += 1;
                        return;
                    }
                    inbox.received += 1;
                    inbox.seen[i] = true;
                    if inbox.seen.iter().all(|s| *s) {
                        inbox.seq += 1;
                        shared.arrived.notify_all();
                    }
                })
                .wait()
                .map_err(setup("subscribe to", &key))?;
            subscribers.push(sub);
        }
        if profile.sim.is_some() {
            let key = key_expr(robot, SCENE_COMMAND_TOPIC);
            let shared = shared.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    if let Ok(m) = msg::decode::<StringMsg>(&sample.payload().to_bytes()) {
                        shared.lock().scene.push_back(m.data);
                    }
                })
                .wait()
                .map_err(setup("subscribe to", &key))?;
            subscribers.push(sub);
        }
        if let Some(t) = &profile.link.estop {
            let key = key_expr(robot, t);
            let shared = shared.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    if let Ok(m) = msg::decode::<Bool>(&sample.payload().to_bytes()) {
                        shared.lock().estop = Some(m.data);
                        shared.arrived.notify_all();
                    }
                })
                .wait()
                .map_err(setup("subscribe to", &key))?;
            subscribers.push(sub);
        }
        let token = match &profile.link.liveliness {
            Some(t) => {
                let key = key_expr(robot, t);
                Some(
                    session
                        .liveliness()
                        .declare_token(key.clone())
                        .wait()
                        .map_err(setup("declare the liveliness token", &key))?,
                )
            }
            None => None,
        };
        Ok(Self {
            session,
            robot: robot.to_string(),
            state,
            state_pubs,
            camera_pub,
            probe_pubs: Vec::new(),
            status_pub,
            shared,
            _token: token,
            _subscribers: subscribers,
        })
    }

    /// Publish state `s` and the observed signals measured at robot time
    /// `stamp_s` [s].
    pub fn publish_state(
        &self,
        state: &[f64],
        observed: &[f64],
        stamp_s: f64,
    ) -> Result<(), LinkError> {
        for ((topic, message), publisher) in self
            .state
            .encode(state, observed, stamp_s)
            .into_iter()
            .zip(&self.state_pubs)
        {
            publisher
                .put(
                    msg::encode(&message).map_err(|e| {
                        LinkError::Down(format!("cannot encode for `{topic}`: {e}"))
                    })?,
                )
                .wait()
                .map_err(|e| LinkError::Down(format!("cannot publish on `{topic}`: {e}")))?;
        }
        Ok(())
    }

    /// Wait until `deadline` for a command newer than `after_seq`; returns
    /// `(seq, command)` of the latest one, or `None` if none came. Returns
    /// early, with `None`, when an e-stop message is waiting.
    pub fn wait_command(&self, after_seq: u64, deadline: Instant) -> Option<(u64, Vec<f64>)> {
        let mut inbox = self.shared.lock();
        loop {
            if inbox.seq > after_seq {
                return Some((inbox.seq, inbox.command.clone()));
            }
            let now = Instant::now();
            if now >= deadline || inbox.estop.is_some() {
                return None;
            }
            inbox = self
                .shared
                .arrived
                .wait_timeout(inbox, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// The e-stop message received since the last call, if any (`true`: stop).
    pub fn take_estop(&self) -> Option<bool> {
        self.shared.lock().estop.take()
    }

    /// Command messages received and rejected so far.
    pub fn counts(&self) -> InboxCounts {
        let inbox = self.shared.lock();
        InboxCounts {
            received: inbox.received,
            rejected: inbox.rejected,
        }
    }

    /// Publish a status text (JSON) on the profile's status topic, if it has one.
    pub fn publish_status(&self, json: &str) -> Result<(), LinkError> {
        if let Some(p) = &self.status_pub {
            let bytes = msg::encode(&StringMsg {
                data: json.to_string(),
            })
            .map_err(|e| LinkError::Down(e.to_string()))?;
            p.put(bytes)
                .wait()
                .map_err(|e| LinkError::Down(format!("cannot publish the status: {e}")))?;
        }
        Ok(())
    }
}

impl crate::link::RobotPort for ZenohRobotPort {
    fn publish_state(
        &mut self,
        state: &[f64],
        observed: &[f64],
        stamp_s: f64,
    ) -> Result<(), LinkError> {
        ZenohRobotPort::publish_state(self, state, observed, stamp_s)
    }
    fn publish_frame(&mut self, frame: &Frame, stamp_s: f64) -> Result<(), LinkError> {
        let Some(p) = &self.camera_pub else {
            return Ok(());
        };
        let msg = frame.to_image_msg(Header {
            stamp: Time::from_secs_f64(stamp_s),
            frame_id: "head_camera".into(),
        });
        let bytes = msg::encode(&msg).map_err(|e| LinkError::Down(e.to_string()))?;
        p.put(bytes)
            .wait()
            .map_err(|e| LinkError::Down(format!("cannot publish a frame: {e}")))
    }
    fn publish_probes(&mut self, probes: &[(&'static str, f64)]) -> Result<(), LinkError> {
        for &(name, value) in probes {
            let i = match self.probe_pubs.iter().position(|(n, _)| *n == name) {
                Some(i) => i,
                None => {
                    let key = key_expr(&self.robot, &probe_topic(name));
                    let p = self
                        .session
                        .declare_publisher(key.clone())
                        .wait()
                        .map_err(setup("publish on", &key))?;
                    self.probe_pubs.push((name, p));
                    self.probe_pubs.len() - 1
                }
            };
            let bytes = msg::encode(&Float64 { data: value })
                .map_err(|e| LinkError::Down(e.to_string()))?;
            self.probe_pubs[i]
                .1
                .put(bytes)
                .wait()
                .map_err(|e| LinkError::Down(format!("cannot publish `{name}`: {e}")))?;
        }
        Ok(())
    }
    fn take_scene_command(&mut self) -> Option<String> {
        self.shared.lock().scene.pop_front()
    }
    fn wait_command(&mut self, after_seq: u64, deadline: Instant) -> Option<(u64, Vec<f64>)> {
        ZenohRobotPort::wait_command(self, after_seq, deadline)
    }
    fn take_estop(&mut self) -> Option<bool> {
        ZenohRobotPort::take_estop(self)
    }
    fn publish_status(&mut self, json: &str) -> Result<(), LinkError> {
        ZenohRobotPort::publish_status(self, json)
    }
}
