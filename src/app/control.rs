//! The control thread: one tick per robot state, at the robot's rate. It
//! owns the link and the safety filter, runs the current mode (idle, homing,
//! teleoperation, the policy), and reports every tick to the UI over a
//! channel it never waits on. Drawing and training run elsewhere.
//!
//! It also keeps the inputs the network saw during the last play run (the
//! rows `x_t = (s_t, u_t)`), so that the next run's offline PB update works
//! on exactly the run that ended, whatever the recorder or the machine's
//! load: see [`ControlMsg::LastRun`].

use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::event::{ControlCmd, ControlNotice, Event, ModeKind, RobotTick, Seen};
use super::policy::LoadedPolicy;
use crate::control::{send_filtered, ClosedLoop, Perception};
use crate::link::safety::SafetyFilter;
use crate::link::{RobotLink, StateSample};
use crate::model::pb::{OnlinePb, StyleTerm};
use crate::model::vision::Vision;
use crate::priority::{CpuWake, RealtimeThread, CONTROL_PRIORITY};
use crate::profile::{RobotProfile, Timing};
use crate::teleop::{CommandSource, Reading, Sources};

/// A request to play, with what the runtime resolved for it.
#[derive(Clone)]
pub struct PlayRequest {
    /// The policy.
    pub policy: Arc<LoadedPolicy>,
    /// The command the robot starts from.
    pub start_command: Vec<f64>,
    /// Starting `p`.
    pub p0: Vec<f64>,
    /// Online PB update.
    pub online: bool,
    /// Term A.
    pub term_a: bool,
    /// Style terms.
    pub style: Vec<StyleTerm>,
    /// Homing ticks.
    pub home_ticks: usize,
    /// Ticks to run.
    pub ticks: Option<usize>,
    /// Once homed, wait for [`ControlCmd::Begin`] (the run's recording has
    /// started) before the first tick of the run.
    pub await_begin: bool,
    /// Rows of the run to keep for the next offline PB update (the first
    /// ones); `None`: up to [`MAX_KEPT_ROWS`].
    pub keep_rows: Option<usize>,
}

/// The most rows of a run the control thread keeps.
pub const MAX_KEPT_ROWS: usize = 10_000;

/// The rows `x_t = (s_t, u_t)` (physical) the network took during one play
/// run, in order.
pub type RunRows = Vec<Vec<f64>>;

/// What the control thread is told.
pub enum ControlMsg {
    /// A command from the UI.
    Cmd(ControlCmd),
    /// Play a policy.
    Play(Box<PlayRequest>),
    /// Reply with the rows of the last play run that has ended (`None` if
    /// none has). Messages are handled in order, so a run stopped by an
    /// earlier message has ended by the time this is answered.
    LastRun(Sender<Option<RunRows>>),
    /// The autoencoder of the current policy, for a camera profile (`None`:
    /// none yet): every frame is encoded to the state's latents with it.
    Vision(Option<Box<Vision>>),
}

/// How often the control thread reconstructs a frame for the station to
/// show [s of robot time].
pub const RECONSTRUCTION_EVERY_S: f64 = 0.4;

struct PlayState {
    policy: Arc<LoadedPolicy>,
    cl: ClosedLoop,
    rows: RunRows,
    keep_rows: usize,
}

enum Mode {
    Idle,
    Homing {
        command: Vec<f64>,
        left: usize,
        /// Wait in [`Mode::Armed`] for [`ControlCmd::Begin`] once homed.
        await_begin: bool,
        then: Box<Mode>,
    },
    /// Homed, waiting for the recorder to start: nothing is sent (the robot
    /// holds the home command), so the take's first recorded command is
    /// its own `u_0`.
    Armed {
        then: Box<Mode>,
    },
    Teleop {
        source: Box<dyn CommandSource>,
        ticks: Option<usize>,
        done: usize,
    },
    Play {
        state: Box<PlayState>,
        ticks: Option<usize>,
        done: usize,
    },
}

impl Mode {
    fn kind(&self) -> ModeKind {
        match self {
            Mode::Idle => ModeKind::Idle,
            Mode::Homing { .. } | Mode::Armed { .. } => ModeKind::Homing,
            Mode::Teleop { .. } => ModeKind::Teleop,
            Mode::Play { .. } => ModeKind::Play,
        }
    }

    fn play_state(&mut self) -> Option<&mut PlayState> {
        match self {
            Mode::Play { state, .. } => Some(state.as_mut()),
            Mode::Homing { then, .. } | Mode::Armed { then } => then.play_state(),
            _ => None,
        }
    }

    fn teleop_source(&mut self) -> Option<&mut dyn CommandSource> {
        match self {
            Mode::Teleop { source, .. } => Some(source.as_mut()),
            Mode::Homing { then, .. } | Mode::Armed { then } => then.teleop_source(),
            _ => None,
        }
    }
}

/// The running control thread.
pub struct ControlThread {
    tx: Sender<ControlMsg>,
    handle: Option<JoinHandle<()>>,
}

impl ControlThread {
    /// Start the loop on `link` for `profile` with its teleoperation
    /// `sources`, at `timing`, reporting to `events`.
    pub fn spawn(
        link: Box<dyn RobotLink + Send>,
        profile: Arc<RobotProfile>,
        sources: Sources,
        timing: Timing,
        events: Sender<Event>,
    ) -> Result<Self, crate::link::safety::SafetyError> {
        let filter = SafetyFilter::new(&profile)?.with_state_timeout_s(timing.state_timeout_s);
        let (tx, rx) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("kata-control".into())
            .spawn(move || {
                Loop {
                    link,
                    profile,
                    sources,
                    filter,
                    timing,
                    events,
                    mode: Mode::Idle,
                    paused: false,
                    last_run: None,
                    perception: None,
                }
                .run(rx)
            })
            .ok();
        Ok(Self { tx, handle })
    }

    /// A sender for messages from other threads.
    pub fn sender(&self) -> Sender<ControlMsg> {
        self.tx.clone()
    }

    /// Send a message (ignored once the thread has ended).
    pub fn send(&self, msg: ControlMsg) {
        let _ = self.tx.send(msg);
    }

    /// Stop the thread and wait for it.
    pub fn stop(mut self) {
        self.join();
    }

    fn join(&mut self) {
        let _ = self.tx.send(ControlMsg::Cmd(ControlCmd::Quit));
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for ControlThread {
    fn drop(&mut self) {
        self.join();
    }
}

/// The control loop's own state, on its thread.
struct Loop {
    link: Box<dyn RobotLink + Send>,
    profile: Arc<RobotProfile>,
    sources: Sources,
    filter: SafetyFilter,
    timing: Timing,
    events: Sender<Event>,
    mode: Mode,
    paused: bool,
    last_run: Option<RunRows>,
    perception: Option<Perception>,
}

impl Loop {
    fn emit(&self, e: Event) {
        let _ = self.events.send(e);
    }

    /// Change mode; a play run that ends keeps its rows as the last run.
    fn switch(&mut self, mode: Mode) {
        let old = std::mem::replace(&mut self.mode, mode);
        if let Mode::Play { state, done, .. } = old {
            if done > 0 {
                self.last_run = Some(state.rows);
            }
        }
    }

    fn run(mut self, rx: Receiver<ControlMsg>) {
        let mut realtime = RealtimeThread::promote(CONTROL_PRIORITY);
        self.emit(Event::Control(ControlNotice::Priority {
            promotion: realtime.promotion().clone(),
        }));
        // Held until the loop returns.
        let awake = CpuWake::for_period(self.timing.period_s);
        self.emit(Event::Control(ControlNotice::CpuWake {
            standing: awake.standing().clone(),
        }));
        let period = Duration::from_secs_f64(self.timing.period_s.max(0.0));
        let mut last_seq: Option<u64> = None;
        let mut last_tick: Option<Instant> = None;
        let mut last_state_at = Instant::now();
        let mut down = false;
        let mut held: Option<Vec<f64>> = None;
        let poll = Duration::from_secs_f64((self.timing.period_s / 4.0).clamp(0.002, 0.05));
        loop {
            // Commands first, without waiting.
            while let Ok(msg) = rx.try_recv() {
                match msg {
                    ControlMsg::Cmd(ControlCmd::Quit) => return,
                    ControlMsg::Cmd(cmd) => {
                        if let Err(reason) = self.apply(cmd) {
                            self.emit(Event::Control(ControlNotice::Failed { reason }));
                        }
                    }
                    ControlMsg::Play(req) => self.start_play(*req),
                    ControlMsg::LastRun(reply) => {
                        let _ = reply.send(self.last_run.clone());
                    }
                    ControlMsg::Vision(vision) => {
                        self.perception = vision.and_then(|v| Perception::new(*v, &self.profile));
                    }
                }
            }
            let mut sample: StateSample = match self.link.next_state(last_seq, poll) {
                Ok(Some(s)) => s,
                Ok(None) => {
                    let silent_s = last_state_at.elapsed().as_secs_f64();
                    if !down && silent_s > self.timing.state_timeout_s {
                        down = true;
                        self.emit(Event::Control(ControlNotice::LinkDown {
                            reason: format!("no state for {silent_s:.1} s"),
                        }));
                    }
                    continue;
                }
                Err(e) => {
                    if !down {
                        down = true;
                        self.emit(Event::Control(ControlNotice::LinkDown {
                            reason: e.to_string(),
                        }));
                    }
                    std::thread::sleep(poll);
                    continue;
                }
            };
            let now = Instant::now();
            let jitter_s = last_tick.map_or(0.0, |t| {
                (now.duration_since(t).as_secs_f64() - self.timing.period_s).abs()
            });
            last_tick = Some(now);
            last_state_at = now;
            last_seq = Some(sample.seq);
            if down {
                down = false;
                self.emit(Event::Control(ControlNotice::LinkUp));
            }
            let mut seen = Seen {
                observed: sample.observed.clone(),
                frame: sample.frame.clone(),
                reconstruction: None,
            };
            if let Some(p) = self.perception.as_mut() {
                p.fill(&mut sample);
                seen.reconstruction = p
                    .reconstruction(&sample, RECONSTRUCTION_EVERY_S)
                    .map(Arc::new);
            }
            let age_s = sample.age_s(self.link.now_s());
            let kind = self.mode.kind();
            let report = if self.paused {
                TickReport::default()
            } else {
                self.step(&sample, age_s)
            };
            if let Some(h) = report.held {
                held = Some(h);
            }
            self.emit(Event::Robot(Box::new(RobotTick {
                seq: sample.seq,
                stamp_s: sample.stamp_s,
                state: sample.values,
                command: held.clone(),
                mode: kind,
                paused: self.paused,
                ticks_in_mode: report.ticks_in_mode,
                p: report.p,
                pb_terms: report.pb_terms,
                safety: self.filter.counts().clone(),
                estopped: self.filter.is_estopped(),
                state_age_s: age_s,
                jitter_s,
                source_status: report.source_status,
                seen,
            })));
            if now.elapsed() > period {
                if let Some(p) = realtime.overran() {
                    self.emit(Event::Control(ControlNotice::Priority {
                        promotion: p.clone(),
                    }));
                }
            }
        }
    }

    /// Send `u` through the filter; what the robot now holds (`None` when
    /// the filter refused or the link could not send: the robot holds what
    /// it had).
    fn send(&mut self, u: &[f64], age_s: f64) -> Option<Vec<f64>> {
        send_filtered(&mut *self.link, &mut self.filter, u, age_s)
            .ok()
            .flatten()
    }

    /// One tick of the current mode on state `sample`.
    fn step(&mut self, sample: &StateSample, age_s: f64) -> TickReport {
        let mut report = TickReport::default();
        let mut mode = std::mem::replace(&mut self.mode, Mode::Idle);
        let mut next_mode = None;
        match &mut mode {
            Mode::Idle | Mode::Armed { .. } => {}
            Mode::Homing {
                command,
                left,
                await_begin,
                then,
            } => {
                report.held = self.send(command, age_s);
                *left = left.saturating_sub(1);
                if *left == 0 {
                    let then = std::mem::replace(then.as_mut(), Mode::Idle);
                    self.emit(Event::Control(ControlNotice::Homed { mode: then.kind() }));
                    next_mode = Some(if *await_begin {
                        Mode::Armed {
                            then: Box::new(then),
                        }
                    } else {
                        then
                    });
                }
            }
            Mode::Teleop {
                source,
                ticks,
                done,
            } => {
                let u = if *done == 0 {
                    // u_0: the command in force when s_0 is measured.
                    source.start_command()
                } else {
                    source.next_command(&Reading::from(sample))
                };
                for text in source.scene_commands() {
                    if let Err(e) = self.link.scene_command(&text) {
                        tracing::warn!("scene command `{text}` not sent: {e}");
                    }
                }
                report.held = self.send(&u, age_s);
                report.source_status = source.status();
                *done += 1;
                report.ticks_in_mode = *done;
                if ticks.is_some_and(|n| *done > n) {
                    self.emit(Event::Control(ControlNotice::Done {
                        mode: ModeKind::Teleop,
                        ticks: *done - 1,
                    }));
                    next_mode = Some(Mode::Idle);
                }
            }
            Mode::Play { state, ticks, done } => {
                if *done == 0 {
                    let start = state.cl.held.clone();
                    report.held = self.send(&start, age_s);
                } else {
                    let PlayState {
                        policy,
                        cl,
                        rows,
                        keep_rows,
                    } = state.as_mut();
                    let step = cl.propose(&policy.engine, &sample.values);
                    if rows.len() < *keep_rows {
                        rows.push(step.x.clone());
                    }
                    report.p = Some(step.p.clone());
                    let sent = self.send(&step.proposed, age_s);
                    let held = sent.unwrap_or_else(|| cl.held.clone());
                    report.held = Some(held.clone());
                    let its = cl.commit(&policy.engine, &policy.normalizer, step, held);
                    report.pb_terms = its.last().map(|i| i.terms.clone());
                }
                *done += 1;
                report.ticks_in_mode = *done;
                if ticks.is_some_and(|n| *done > n) {
                    self.emit(Event::Control(ControlNotice::Done {
                        mode: ModeKind::Play,
                        ticks: *done - 1,
                    }));
                    next_mode = Some(Mode::Idle);
                }
            }
        }
        self.mode = mode;
        if let Some(m) = next_mode {
            self.switch(m);
        }
        report
    }

    fn start_play(&mut self, req: PlayRequest) {
        let online = req.online.then(|| {
            req.policy
                .online_pb(&self.profile, req.p0.clone(), req.term_a, req.style.clone())
        });
        let cl = ClosedLoop::new(
            &req.policy.engine,
            &req.policy.normalizer,
            req.start_command.clone(),
            req.p0.clone(),
            online,
        );
        let play = Mode::Play {
            state: Box::new(PlayState {
                policy: req.policy,
                cl,
                rows: Vec::new(),
                keep_rows: req.keep_rows.unwrap_or(MAX_KEPT_ROWS).min(MAX_KEPT_ROWS),
            }),
            ticks: req.ticks,
            done: 0,
        };
        self.paused = false;
        self.switch(Mode::Homing {
            command: req.start_command,
            left: req.home_ticks.max(1),
            await_begin: req.await_begin,
            then: Box::new(play),
        });
    }

    fn apply(&mut self, cmd: ControlCmd) -> Result<(), String> {
        match cmd {
            ControlCmd::Idle => self.switch(Mode::Idle),
            ControlCmd::Teleop {
                source,
                params,
                home_ticks,
                ticks,
                await_begin,
            } => {
                let kind = self.sources.get(source).ok_or_else(|| {
                    format!(
                        "no teleoperation source {source} (robot `{}` has {})",
                        self.profile.name,
                        self.sources.len()
                    )
                })?;
                let mut src = kind.build(&params);
                src.reset();
                let command = src.start_command();
                self.paused = false;
                self.switch(Mode::Homing {
                    command,
                    left: home_ticks.max(1),
                    await_begin,
                    then: Box::new(Mode::Teleop {
                        source: src,
                        ticks,
                        done: 0,
                    }),
                });
            }
            ControlCmd::Begin => {
                let mode = std::mem::replace(&mut self.mode, Mode::Idle);
                self.mode = match mode {
                    Mode::Armed { then } => *then,
                    other => other,
                };
            }
            ControlCmd::Pause(p) => self.paused = p,
            ControlCmd::SetStyle(style) => self.with_online(|o| o.optimizer.set_style(style)),
            ControlCmd::SetTermA(on) => self.with_online(|o| o.optimizer.set_term_a(on)),
            ControlCmd::SetOnline(on) => {
                let profile = self.profile.clone();
                if let Some(state) = self.mode.play_state() {
                    match (on, state.cl.online.is_some()) {
                        (true, false) => {
                            state.cl.online = Some(state.policy.online_pb(
                                &profile,
                                state.cl.p.clone(),
                                true,
                                Vec::new(),
                            ));
                        }
                        (false, true) => state.cl.online = None,
                        _ => {}
                    }
                }
            }
            ControlCmd::SetP(p) => {
                if let Some(state) = self.mode.play_state() {
                    state.cl.set_p(p);
                }
            }
            ControlCmd::SourceParams(params) => {
                if let Some(src) = self.mode.teleop_source() {
                    src.set_params(&params);
                }
            }
            ControlCmd::Jog(deltas) => {
                if let Some(src) = self.mode.teleop_source() {
                    src.jog(&deltas);
                }
            }
            ControlCmd::EStop(on) => {
                if on {
                    self.filter.estop();
                    self.switch(Mode::Idle);
                } else {
                    self.filter.reset_estop();
                }
                self.link.estop(on).map_err(|e| e.to_string())?;
            }
            ControlCmd::Quit => {}
        }
        Ok(())
    }

    fn with_online(&mut self, f: impl FnOnce(&mut OnlinePb)) {
        if let Some(o) = self.mode.play_state().and_then(|s| s.cl.online.as_mut()) {
            f(o);
        }
    }
}

/// What one tick did, for its report.
#[derive(Default)]
struct TickReport {
    held: Option<Vec<f64>>,
    ticks_in_mode: usize,
    p: Option<Vec<f64>>,
    pb_terms: Option<crate::model::pb::PbTerms>,
    source_status: Option<crate::teleop::SourceStatus>,
}

#[cfg(test)]
mod tests;
