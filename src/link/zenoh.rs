//! The Zenoh adapter: a robot over the network, speaking CDR-encoded ROS 2
//! messages on the keys `zenoh-bridge-ros2dds` uses (`NAME/TOPIC`). The
//! station side is [`ZenohLink`] (a [`RobotLink`]); the robot side, used by
//! kata's simulators and benchmarks, is [`robot::ZenohRobotPort`]. All of
//! kata's network I/O lives under this module.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::{Sample, SampleKind};
use zenoh::Wait;

use super::{LinkError, RobotLink, StateSample};
use crate::clock::Clock;
use crate::profile::RobotProfile;
use crate::wire::codec::{CommandCodec, StateAssembler, StateCodec};
use crate::wire::image::{decode_camera, Frame};
use crate::wire::msg::{self, Bool, JointState, RosMessage};
use crate::wire::topics::key_expr;

pub mod pose;
pub mod robot;
pub mod store;
pub mod tap;
pub mod trainer;

/// A simulator's scene commands (`std_msgs/msg/String`), relative to the
/// robot name; its probes are on `sim/NAME` (`std_msgs/msg/Float64`).
pub const SCENE_COMMAND_TOPIC: &str = "sim/command";

/// The topic of a simulator's probe `name` (e.g. `sim/lid`), relative to the
/// robot name.
pub fn probe_topic(name: &str) -> String {
    format!("sim/{name}")
}

/// The TCP port robots listen on by default (Zenoh's own default).
pub const DEFAULT_PORT: u16 = 7447;

/// Which end of the link a session is for; it decides the embedded defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A robot (or its simulator): listens on `tcp/127.0.0.1:7447`.
    Robot,
    /// The station: connects to `tcp/127.0.0.1:7447`.
    Station,
}

/// How to reach the Zenoh network: the command line's `--connect`,
/// `--listen` and `--zenoh-config`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohOptions {
    /// Endpoints to connect to, e.g. `tcp/192.168.1.20:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// A Zenoh configuration file (Zenoh's JSON5 format); `connect` and
    /// `listen`, when given, replace its endpoints.
    pub config_file: Option<PathBuf>,
}

impl ZenohOptions {
    /// The Zenoh configuration for `role`. Without a file: peer mode,
    /// multicast scouting off, loopback only (the robot listens on
    /// `tcp/127.0.0.1:7447`, the station connects there and listens on a free
    /// loopback port), so nothing leaves the machine unless asked.
    pub fn to_config(&self, role: Role) -> Result<zenoh::Config, LinkError> {
        let mut config = match &self.config_file {
            Some(path) => zenoh::Config::from_file(path).map_err(|e| {
                LinkError::Setup(format!("{}: invalid Zenoh config: {e}", path.display()))
            })?,
            None => {
                let mut c = zenoh::Config::default();
                let loopback = format!("tcp/127.0.0.1:{DEFAULT_PORT}");
                let (connect, listen) = match role {
                    Role::Robot => (vec![], vec![loopback]),
                    Role::Station => (vec![loopback], vec!["tcp/127.0.0.1:0".to_string()]),
                };
                insert(&mut c, "mode", "\"peer\"")?;
                insert(&mut c, "scouting/multicast/enabled", "false")?;
                insert(&mut c, "connect/endpoints", &json_list(&connect))?;
                insert(&mut c, "listen/endpoints", &json_list(&listen))?;
                c
            }
        };
        // Reconnect quickly to a robot that restarts, and never fail to start
        // because it is not up yet.
        insert(&mut config, "connect/exit_on_failure", "false")?;
        // A non-zero timeout with exit_on_failure off makes Zenoh connect
        // in the background and keep retrying (0 would try exactly once).
        insert(&mut config, "connect/timeout_ms", "-1")?;
        insert(
            &mut config,
            "connect/retry",
            "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}",
        )?;
        insert(&mut config, "timestamping/enabled", "true")?;
        if !self.connect.is_empty() {
            insert(&mut config, "connect/endpoints", &json_list(&self.connect))?;
        }
        if !self.listen.is_empty() {
            insert(&mut config, "listen/endpoints", &json_list(&self.listen))?;
        }
        Ok(config)
    }

    /// Options for two sessions in one process that only talk to each
    /// other (a training server and its client in tests): the first listens
    /// on a Unix socket of its own, a fresh path in the temporary directory,
    /// and the second connects to it. No TCP port is taken, so nothing races
    /// for one. Returns `(listening, connecting)`.
    pub fn private_pair() -> (ZenohOptions, ZenohOptions) {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let name = format!(
            "kata-{}-{}-{}.sock",
            std::process::id(),
            NEXT.fetch_add(1, Ordering::Relaxed),
            crate::clock::unix_time_ns() % 1_000_000_000
        );
        // A Unix socket path must stay short (108 bytes on Linux).
        let dir = std::env::temp_dir();
        let dir = if dir.as_os_str().len() + name.len() < 100 {
            dir
        } else {
            PathBuf::from("/tmp")
        };
        let endpoint = format!("unixsock-stream/{}", dir.join(name).display());
        (
            ZenohOptions {
                listen: vec![endpoint.clone()],
                ..ZenohOptions::default()
            },
            ZenohOptions {
                connect: vec![endpoint],
                ..ZenohOptions::default()
            },
        )
    }

    /// A TCP endpoint on the loopback interface whose port was free a moment
    /// ago, for a benchmark that needs TCP between two processes (another
    /// process may take the port in between; use [`Self::private_pair`]
    /// where TCP is not the point).
    pub fn free_loopback_tcp() -> Result<String, LinkError> {
        std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| format!("tcp/127.0.0.1:{}", a.port()))
            .map_err(|e| LinkError::Setup(format!("no free loopback port: {e}")))
    }

    /// A session that reaches no one else: no endpoints, no scouting. The
    /// station and its embedded simulator share one, so a state the
    /// simulator publishes reaches the station's subscriber in the
    /// simulator's own thread (Zenoh calls a session's local subscribers
    /// from `put`), with no transport between them. Keys, messages and
    /// codecs are those of a robot on the network.
    pub fn open_local() -> Result<zenoh::Session, LinkError> {
        let mut c = ZenohOptions::default().to_config(Role::Station)?;
        insert(&mut c, "connect/endpoints", "[]")?;
        insert(&mut c, "listen/endpoints", "[]")?;
        zenoh::open(c)
            .wait()
            .map_err(|e| LinkError::Setup(format!("cannot open a Zenoh session: {e}")))
    }

    /// Open a Zenoh session for `role`.
    pub fn open(&self, role: Role) -> Result<zenoh::Session, LinkError> {
        let config = self.to_config(role)?;
        zenoh::open(config)
            .wait()
            .map_err(|e| LinkError::Setup(format!("cannot open a Zenoh session: {e}")))
    }
}

fn insert(config: &mut zenoh::Config, key: &str, json5: &str) -> Result<(), LinkError> {
    config
        .insert_json5(key, json5)
        .map_err(|e| LinkError::Setup(format!("Zenoh config `{key}` = {json5}: {e}")))
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

fn setup<'a>(what: &'a str, key: &'a str) -> impl Fn(zenoh::Error) -> LinkError + 'a {
    move |e| LinkError::Setup(format!("cannot {what} `{key}`: {e}"))
}

/// A publisher tuned for control traffic: real-time priority, sent at once,
/// dropped rather than queued when the network is congested (a late command
/// is worse than none; the robot's watchdog holds the last one).
fn control_publisher(
    session: &zenoh::Session,
    key: String,
) -> Result<Publisher<'static>, LinkError> {
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(setup("publish on", &key))
}

/// Counters of what arrived on the link.
#[derive(Debug, Default)]
pub struct LinkCounters {
    /// Messages received on state topics.
    pub state_messages: AtomicU64,
    /// Messages that failed to decode or lacked a profile signal.
    pub decode_errors: AtomicU64,
    /// Commands sent.
    pub commands_sent: AtomicU64,
    /// Camera frames decoded.
    pub frames: AtomicU64,
}

/// The state topics' messages turned into [`StateSample`]s: the wire's
/// values and stamp, with the link's receive time and sequence number.
struct Assembly {
    assembler: StateAssembler,
    /// Station time each state topic last arrived [s].
    received_s: Vec<f64>,
    latest: Option<StateSample>,
    /// The latest camera frame.
    frame: Option<Arc<Frame>>,
    seq: u64,
    /// The last decode error, for display.
    last_error: Option<String>,
}

impl Assembly {
    fn new(codec: StateCodec) -> Self {
        Self {
            received_s: vec![0.0; codec.n_topics()],
            assembler: StateAssembler::new(codec),
            latest: None,
            frame: None,
            seq: 0,
            last_error: None,
        }
    }

    /// Take one message of state topic `i`, received at `now_s`; `true` when
    /// it completed a new state.
    fn on_message(
        &mut self,
        i: usize,
        msg: &JointState,
        now_s: f64,
    ) -> Result<bool, crate::wire::codec::CodecError> {
        let state = self.assembler.on_message(i, msg)?;
        if let Some(r) = self.received_s.get_mut(i) {
            *r = now_s;
        }
        let Some(state) = state else {
            return Ok(false);
        };
        self.seq += 1;
        self.latest = Some(StateSample {
            values: state.values,
            observed: state.observed,
            frame: self.frame.clone(),
            stamp_s: state.stamp_s,
            received_s: self
                .received_s
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min),
            seq: self.seq,
        });
        Ok(true)
    }

    fn latest(&self) -> Option<&StateSample> {
        self.latest.as_ref()
    }

    /// Note a failure to decode a message; `true` when it is a new one.
    fn note_error(&mut self, e: String) -> bool {
        let new = self.last_error.as_ref() != Some(&e);
        self.last_error = Some(e);
        new
    }
}

struct Shared {
    assembler: Mutex<Assembly>,
    fresh: Condvar,
    token_alive: AtomicBool,
    counters: LinkCounters,
    status: Mutex<Option<String>>,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Assembly> {
        // A panic in a callback while holding the lock leaves plain data
        // behind; keep using it.
        self.assembler.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The station's link to a robot over Zenoh.
pub struct ZenohLink {
    session: zenoh::Session,
    robot: String,
    shared: Arc<Shared>,
    commands: CommandCodec,
    command_pubs: Vec<Publisher<'static>>,
    estop_pub: Option<Publisher<'static>>,
    scene_pub: Option<Publisher<'static>>,
    uses_token: bool,
    state_timeout_s: f64,
    clock: Arc<dyn Clock>,
    _subscribers: Vec<Subscriber<()>>,
}

impl ZenohLink {
    /// Connect to robot `robot` (its name, the key prefix) laid out as
    /// `profile` says, timing states on `clock`.
    pub fn open(
        profile: &RobotProfile,
        robot: &str,
        options: &ZenohOptions,
        clock: Arc<dyn Clock>,
    ) -> Result<Self, LinkError> {
        let session = options.open(Role::Station)?;
        Self::with_session(session, profile, robot, clock)
    }

    /// As [`Self::open`], on an existing session.
    pub fn with_session(
        session: zenoh::Session,
        profile: &RobotProfile,
        robot: &str,
        clock: Arc<dyn Clock>,
    ) -> Result<Self, LinkError> {
        let codec = StateCodec::new(profile);
        let topics: Vec<String> = codec.topics().map(str::to_string).collect();
        let shared = Arc::new(Shared {
            assembler: Mutex::new(Assembly::new(codec)),
            fresh: Condvar::new(),
            token_alive: AtomicBool::new(false),
            counters: LinkCounters::default(),
            status: Mutex::new(None),
        });
        let mut subscribers = Vec::new();
        for (i, topic) in topics.iter().enumerate() {
            let key = key_expr(robot, topic);
            let (shared, clock) = (shared.clone(), clock.clone());
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    let now_s = clock.now_s();
                    shared
                        .counters
                        .state_messages
                        .fetch_add(1, Ordering::Relaxed);
                    let decoded = msg::decode::<JointState>(&sample.payload().to_bytes())
                        .map_err(|e| e.to_string());
                    let mut asm = shared.lock();
                    match decoded
                        .and_then(|m| asm.on_message(i, &m, now_s).map_err(|e| e.to_string()))
                    {
                        Ok(true) => shared.fresh.notify_all(),
                        Ok(false) => {}
                        Err(e) => {
                            shared
                                .counters
                                .decode_errors
                                .fetch_add(1, Ordering::Relaxed);
                            if asm.note_error(e.clone()) {
                                tracing::warn!(key = %sample.key_expr(), "bad state message: {e}");
                            }
                        }
                    }
                })
                .wait()
                .map_err(setup("subscribe to", &key))?;
            subscribers.push(sub);
        }
        if let Some(camera) = profile.camera.clone() {
            let key = key_expr(robot, &camera.topic);
            let shared = shared.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    // Decoded outside the lock: a frame takes a while.
                    match decode_camera(&sample.payload().to_bytes(), &camera) {
                        Ok((_, frame)) => {
                            shared.counters.frames.fetch_add(1, Ordering::Relaxed);
                            shared.lock().frame = Some(Arc::new(frame));
                        }
                        Err(e) => {
                            shared
                                .counters
                                .decode_errors
                                .fetch_add(1, Ordering::Relaxed);
                            let e = e.to_string();
                            if shared.lock().note_error(e.clone()) {
                                tracing::warn!(key = %sample.key_expr(), "bad camera frame: {e}");
                            }
                        }
                    }
                })
                .wait()
                .map_err(setup("subscribe to", &key))?;
            subscribers.push(sub);
        }
        if let Some(status) = &profile.link.status {
            let key = key_expr(robot, status);
            let shared = shared.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample: Sample| {
                    if let Ok(m) = msg::decode::<msg::StringMsg>(&sample.payload().to_bytes()) {
                        *shared.status.lock().unwrap_or_else(|e| e.into_inner()) = Some(m.data);
                    }
                })
                .wait()
                .map_err(setup("subscribe to", &key))?;
            subscribers.push(sub);
        }
        if let Some(token) = &profile.link.liveliness {
            let key = key_expr(robot, token);
            let shared = shared.clone();
            let sub = session
                .liveliness()
                .declare_subscriber(key.clone())
                .history(true)
                .callback(move |sample: Sample| {
                    let alive = sample.kind() == SampleKind::Put;
                    shared.token_alive.store(alive, Ordering::SeqCst);
                })
                .wait()
                .map_err(setup("watch the liveliness of", &key))?;
            subscribers.push(sub);
        }
        if let Some(topic) = &profile.link.ros2dds_publisher {
            // The bridge declares one token per routed DDS publisher, the
            // zenoh key with its slashes escaped as `§`.
            let routed = key_expr(robot, topic).replace('/', "§");
            let key = format!("@/*/@ros2_lv/MP/{routed}/**");
            let shared = shared.clone();
            let present = Mutex::new(std::collections::HashSet::<String>::new());
            let sub = session
                .liveliness()
                .declare_subscriber(key.clone())
                .history(true)
                .callback(move |sample: Sample| {
                    let mut present = present.lock().unwrap_or_else(|e| e.into_inner());
                    let token = sample.key_expr().as_str().to_string();
                    if sample.kind() == SampleKind::Put {
                        present.insert(token);
                    } else {
                        present.remove(&token);
                    }
                    shared
                        .token_alive
                        .store(!present.is_empty(), Ordering::SeqCst);
                })
                .wait()
                .map_err(setup("watch the bridge's liveliness tokens", &key))?;
            subscribers.push(sub);
        }
        let commands = CommandCodec::new(profile);
        let command_pubs = commands
            .topics()
            .map(|t| control_publisher(&session, key_expr(robot, t)))
            .collect::<Result<Vec<_>, _>>()?;
        let estop_pub = match &profile.link.estop {
            Some(t) => Some(control_publisher(&session, key_expr(robot, t))?),
            None => None,
        };
        let scene_pub = match &profile.sim {
            Some(_) => Some(control_publisher(
                &session,
                key_expr(robot, SCENE_COMMAND_TOPIC),
            )?),
            None => None,
        };
        Ok(Self {
            scene_pub,
            session,
            robot: robot.to_string(),
            shared,
            commands,
            command_pubs,
            estop_pub,
            uses_token: profile.link.liveliness.is_some()
                || profile.link.ros2dds_publisher.is_some(),
            state_timeout_s: profile.state_timeout_s,
            clock,
            _subscribers: subscribers,
        })
    }

    /// Count the robot alive (when it declares no liveliness token) while
    /// its state is younger than `state_timeout_s` [s], instead of the
    /// profile's own timeout: the robot's effective
    /// [`crate::profile::Timing`].
    pub fn with_state_timeout_s(mut self, state_timeout_s: f64) -> Self {
        if state_timeout_s.is_finite() && state_timeout_s > 0.0 {
            self.state_timeout_s = state_timeout_s;
        }
        self
    }

    /// The Zenoh session (to record from the same session, say).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// The robot's name (key prefix).
    pub fn robot(&self) -> &str {
        &self.robot
    }

    /// What arrived and left so far.
    pub fn counters(&self) -> &LinkCounters {
        &self.shared.counters
    }

    /// The robot's last status message (JSON), if its profile has a status topic.
    pub fn status(&self) -> Option<String> {
        self.shared
            .status
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// The last decoding problem, for display.
    pub fn last_error(&self) -> Option<String> {
        self.shared.lock().last_error.clone()
    }
}

impl RobotLink for ZenohLink {
    fn latest_state(&mut self) -> Result<Option<StateSample>, LinkError> {
        Ok(self.shared.lock().latest().cloned())
    }

    fn next_state(
        &mut self,
        after_seq: Option<u64>,
        timeout: Duration,
    ) -> Result<Option<StateSample>, LinkError> {
        let deadline = Instant::now() + timeout;
        let mut asm = self.shared.lock();
        loop {
            if let Some(s) = asm.latest() {
                if after_seq.is_none_or(|after| s.seq > after) {
                    return Ok(Some(s.clone()));
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            asm = self
                .shared
                .fresh
                .wait_timeout(asm, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    fn send_command(&mut self, command: &[f64]) -> Result<(), LinkError> {
        if command.len() != self.commands.n_command() {
            return Err(LinkError::CommandWidth {
                expected: self.commands.n_command(),
                got: command.len(),
            });
        }
        for ((topic, message), publisher) in self
            .commands
            .encode(command)
            .into_iter()
            .zip(&self.command_pubs)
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
        self.shared
            .counters
            .commands_sent
            .fetch_add(1, Ordering::Relaxed);
        Ok(())
    }

    fn is_alive(&self) -> bool {
        if self.uses_token {
            return self.shared.token_alive.load(Ordering::SeqCst);
        }
        let now = self.clock.now_s();
        self.shared
            .lock()
            .latest()
            .is_some_and(|s| s.age_s(now) <= self.state_timeout_s)
    }

    fn now_s(&self) -> f64 {
        self.clock.now_s()
    }

    fn estop(&mut self, engaged: bool) -> Result<(), LinkError> {
        if let Some(p) = &self.estop_pub {
            p.put(
                msg::encode(&Bool { data: engaged }).map_err(|e| LinkError::Down(e.to_string()))?,
            )
            .wait()
            .map_err(|e| LinkError::Down(format!("cannot send the e-stop: {e}")))?;
        }
        Ok(())
    }

    fn scene_command(&mut self, text: &str) -> Result<(), LinkError> {
        if let Some(p) = &self.scene_pub {
            let bytes = msg::encode(&msg::StringMsg {
                data: text.to_string(),
            })
            .map_err(|e| LinkError::Down(e.to_string()))?;
            p.put(bytes)
                .wait()
                .map_err(|e| LinkError::Down(format!("cannot send a scene command: {e}")))?;
        }
        Ok(())
    }
}

/// The ROS 2 type name and schema of a message type, for recorders.
pub fn type_of<M: RosMessage>() -> (&'static str, &'static str) {
    (M::TYPE_NAME, M::SCHEMA)
}

#[cfg(test)]
mod tests;
