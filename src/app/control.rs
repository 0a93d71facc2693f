//! The control thread: one tick per robot state, at the robot's rate. It
//! owns the link and the safety filter, runs the current mode (idle, homing,
//! teleoperation, the policy), and reports every tick to the UI over a
//! channel it never waits on. Drawing and training run elsewhere.

use std::sync::mpsc::{Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::event::{ControlCmd, ControlNotice, Event, ModeKind, RobotTick, SourceSpec};
use super::policy::LoadedPolicy;
use crate::control::{send_filtered, ClosedLoop};
use crate::link::safety::SafetyFilter;
use crate::link::{RobotLink, StateSample};
use crate::model::pb::{Channels, OnlinePb, StyleTerm};
use crate::profile::RobotProfile;
use crate::teleop::keyboard::TendonJog;
use crate::teleop::scripted::TendonDemonstrator;
use crate::teleop::CommandSource;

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
}

/// What the control thread is told.
pub enum ControlMsg {
    /// A command from the UI.
    Cmd(ControlCmd),
    /// Play a policy.
    Play(Box<PlayRequest>),
}

/// The nominal period and the timeouts of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopTiming {
    /// Expected time between states [s] (the profile's period over the
    /// robot's rate scale); jitter is measured against it.
    pub period_s: f64,
    /// A state older than this is a dead link [s].
    pub state_timeout_s: f64,
}

enum Source {
    Scripted(TendonDemonstrator),
    Jog(TendonJog),
}

impl Source {
    fn as_dyn(&mut self) -> &mut dyn CommandSource {
        match self {
            Source::Scripted(s) => s,
            Source::Jog(j) => j,
        }
    }
}

struct PlayState {
    policy: Arc<LoadedPolicy>,
    cl: ClosedLoop,
}

enum Mode {
    Idle,
    Homing {
        command: Vec<f64>,
        left: usize,
        then: Box<Mode>,
    },
    Teleop {
        source: Box<Source>,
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
            Mode::Homing { .. } => ModeKind::Homing,
            Mode::Teleop { .. } => ModeKind::Teleop,
            Mode::Play { .. } => ModeKind::Play,
        }
    }
}

/// The running control thread.
pub struct ControlThread {
    tx: Sender<ControlMsg>,
    handle: Option<JoinHandle<()>>,
}

impl ControlThread {
    /// Start the loop on `link` for `profile`, reporting to `events`.
    pub fn spawn(
        link: Box<dyn RobotLink + Send>,
        profile: Arc<RobotProfile>,
        timing: LoopTiming,
        events: Sender<Event>,
    ) -> Result<Self, crate::link::safety::SafetyError> {
        let filter = SafetyFilter::new(&profile)?;
        let (tx, rx) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("kata-control".into())
            .spawn(move || run(link, profile, filter, timing, rx, events))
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
        let _ = self.tx.send(ControlMsg::Cmd(ControlCmd::Quit));
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

impl Drop for ControlThread {
    fn drop(&mut self) {
        let _ = self.tx.send(ControlMsg::Cmd(ControlCmd::Quit));
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn source_for(spec: SourceSpec, profile: &RobotProfile) -> Result<Source, String> {
    let params = profile.tendon_params().ok_or_else(|| {
        format!(
            "profile `{}` has no scripted demonstrator or keyboard jog yet (they drive the tendon arm)",
            profile.name
        )
    })?;
    Ok(match spec {
        SourceSpec::Scripted { f_style_n, beta } => {
            Source::Scripted(TendonDemonstrator::new(params, f_style_n, beta))
        }
        SourceSpec::Jog => Source::Jog(TendonJog::new(params)),
    })
}

fn run(
    mut link: Box<dyn RobotLink + Send>,
    profile: Arc<RobotProfile>,
    mut filter: SafetyFilter,
    timing: LoopTiming,
    rx: Receiver<ControlMsg>,
    events: Sender<Event>,
) {
    let mut mode = Mode::Idle;
    let mut paused = false;
    let mut last_seq: Option<u64> = None;
    let mut last_tick: Option<Instant> = None;
    let mut last_state_at = Instant::now();
    let mut down = false;
    let mut held: Option<Vec<f64>> = None;
    let poll = Duration::from_secs_f64((timing.period_s / 4.0).clamp(0.002, 0.05));
    let emit = |e: Event| {
        let _ = events.send(e);
    };
    loop {
        // Commands first, without waiting.
        while let Ok(msg) = rx.try_recv() {
            match msg {
                ControlMsg::Cmd(ControlCmd::Quit) => return,
                ControlMsg::Cmd(cmd) => {
                    if let Err(reason) = apply(
                        cmd,
                        &mut mode,
                        &mut paused,
                        &mut filter,
                        &mut *link,
                        &profile,
                    ) {
                        emit(Event::Control(ControlNotice::Failed { reason }));
                    }
                }
                ControlMsg::Play(req) => {
                    let req = *req;
                    let online = req.online.then(|| {
                        OnlinePb::new(
                            req.p0.clone(),
                            req.policy.pb_settings(req.term_a, req.style.clone()),
                            Channels::from_profile(&profile),
                        )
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
                        }),
                        ticks: req.ticks,
                        done: 0,
                    };
                    paused = false;
                    mode = Mode::Homing {
                        command: req.start_command,
                        left: req.home_ticks.max(1),
                        then: Box::new(play),
                    };
                }
            }
        }
        let sample: StateSample = match link.next_state(last_seq, poll) {
            Ok(Some(s)) => s,
            Ok(None) => {
                if !down && last_state_at.elapsed().as_secs_f64() > timing.state_timeout_s {
                    down = true;
                    emit(Event::Control(ControlNotice::LinkDown {
                        reason: format!(
                            "no state for {:.1} s",
                            last_state_at.elapsed().as_secs_f64()
                        ),
                    }));
                }
                continue;
            }
            Err(e) => {
                if !down {
                    down = true;
                    emit(Event::Control(ControlNotice::LinkDown {
                        reason: e.to_string(),
                    }));
                }
                std::thread::sleep(poll);
                continue;
            }
        };
        let now = Instant::now();
        let jitter_s = last_tick.map_or(0.0, |t| {
            (now.duration_since(t).as_secs_f64() - timing.period_s).abs()
        });
        last_tick = Some(now);
        last_state_at = now;
        last_seq = Some(sample.seq);
        if down {
            down = false;
            emit(Event::Control(ControlNotice::LinkUp));
        }
        let age_s = sample.age_s(link.now_s());
        // A refused command, or one the link could not send, leaves the
        // robot holding what it had.
        let send = |link: &mut dyn RobotLink, filter: &mut SafetyFilter, u: &[f64]| {
            send_filtered(link, filter, u, age_s).ok().flatten()
        };
        let mut p = None;
        let mut pb_terms = None;
        let mut ticks_in_mode = 0;
        let kind = mode.kind();
        if !paused {
            let mut next_mode = None;
            match &mut mode {
                Mode::Idle => {}
                Mode::Homing {
                    command,
                    left,
                    then,
                } => {
                    if let Some(h) = send(&mut *link, &mut filter, command) {
                        held = Some(h);
                    }
                    *left = left.saturating_sub(1);
                    if *left == 0 {
                        let then = std::mem::replace(then.as_mut(), Mode::Idle);
                        emit(Event::Control(ControlNotice::Homed { mode: then.kind() }));
                        next_mode = Some(then);
                    }
                }
                Mode::Teleop {
                    source,
                    ticks,
                    done,
                } => {
                    let src = source.as_dyn();
                    let u = if *done == 0 {
                        // u_0: the command in force when s_0 is measured.
                        src.start_command()
                    } else {
                        src.next_command(&sample.values)
                    };
                    if let Some(h) = send(&mut *link, &mut filter, &u) {
                        held = Some(h);
                    }
                    *done += 1;
                    ticks_in_mode = *done;
                    if ticks.is_some_and(|n| *done > n) {
                        emit(Event::Control(ControlNotice::Done {
                            mode: ModeKind::Teleop,
                            ticks: *done - 1,
                        }));
                        next_mode = Some(Mode::Idle);
                    }
                }
                Mode::Play { state, ticks, done } => {
                    let PlayState { policy, cl } = state.as_mut();
                    if *done == 0 {
                        let start = cl.held.clone();
                        if let Some(h) = send(&mut *link, &mut filter, &start) {
                            held = Some(h);
                        }
                    } else {
                        let step = cl.propose(&policy.engine, &sample.values);
                        p = Some(step.p.clone());
                        let sent = send(&mut *link, &mut filter, &step.proposed)
                            .unwrap_or_else(|| cl.held.clone());
                        held = Some(sent.clone());
                        let its = cl.commit(&policy.engine, &policy.normalizer, step, sent);
                        pb_terms = its.last().map(|i| i.terms.clone());
                    }
                    *done += 1;
                    ticks_in_mode = *done;
                    if ticks.is_some_and(|n| *done > n) {
                        emit(Event::Control(ControlNotice::Done {
                            mode: ModeKind::Play,
                            ticks: *done - 1,
                        }));
                        next_mode = Some(Mode::Idle);
                    }
                }
            }
            if let Some(m) = next_mode {
                mode = m;
            }
        }
        emit(Event::Robot(Box::new(RobotTick {
            seq: sample.seq,
            stamp_s: sample.stamp_s,
            state: sample.values,
            command: held.clone(),
            mode: kind,
            paused,
            ticks_in_mode,
            p,
            pb_terms,
            safety: filter.counts().clone(),
            estopped: filter.is_estopped(),
            state_age_s: age_s,
            jitter_s,
        })));
    }
}

fn apply(
    cmd: ControlCmd,
    mode: &mut Mode,
    paused: &mut bool,
    filter: &mut SafetyFilter,
    link: &mut dyn RobotLink,
    profile: &RobotProfile,
) -> Result<(), String> {
    match cmd {
        ControlCmd::Idle => *mode = Mode::Idle,
        ControlCmd::Teleop {
            source,
            home_ticks,
            ticks,
        } => {
            let mut src = source_for(source, profile)?;
            src.as_dyn().reset();
            let command = src.as_dyn().start_command();
            *paused = false;
            *mode = Mode::Homing {
                command,
                left: home_ticks.max(1),
                then: Box::new(Mode::Teleop {
                    source: Box::new(src),
                    ticks,
                    done: 0,
                }),
            };
        }
        ControlCmd::Pause(p) => *paused = p,
        ControlCmd::SetStyle(style) => with_online(mode, |o| o.optimizer.set_style(style)),
        ControlCmd::SetTermA(on) => with_online(mode, |o| o.optimizer.set_term_a(on)),
        ControlCmd::SetOnline(on) => {
            if let Some(state) = play_state(mode) {
                match (on, state.cl.online.is_some()) {
                    (true, false) => {
                        state.cl.online = Some(OnlinePb::new(
                            state.cl.p.clone(),
                            state.policy.pb_settings(true, Vec::new()),
                            Channels::from_profile(profile),
                        ));
                    }
                    (false, true) => state.cl.online = None,
                    _ => {}
                }
            }
        }
        ControlCmd::SetP(p) => {
            if let Some(state) = play_state(mode) {
                state.cl.set_p(p);
            }
        }
        ControlCmd::SetSourceStyle { f_style_n, beta } => {
            if let Some(Source::Scripted(d)) = teleop_source(mode) {
                d.f_style_n = f_style_n;
                d.beta = beta;
            }
        }
        ControlCmd::Jog { theta_deg, force_n } => {
            if let Some(Source::Jog(j)) = teleop_source(mode) {
                j.jog(theta_deg, force_n);
            }
        }
        ControlCmd::EStop(on) => {
            if on {
                filter.estop();
                *mode = Mode::Idle;
            } else {
                filter.reset_estop();
            }
            link.estop(on).map_err(|e| e.to_string())?;
        }
        ControlCmd::Quit => {}
    }
    Ok(())
}

fn play_state(mode: &mut Mode) -> Option<&mut PlayState> {
    match mode {
        Mode::Play { state, .. } => Some(state.as_mut()),
        Mode::Homing { then, .. } => match then.as_mut() {
            Mode::Play { state, .. } => Some(state.as_mut()),
            _ => None,
        },
        _ => None,
    }
}

fn teleop_source(mode: &mut Mode) -> Option<&mut Source> {
    match mode {
        Mode::Teleop { source, .. } => Some(source.as_mut()),
        Mode::Homing { then, .. } => match then.as_mut() {
            Mode::Teleop { source, .. } => Some(source.as_mut()),
            _ => None,
        },
        _ => None,
    }
}

fn with_online(mode: &mut Mode, f: impl FnOnce(&mut OnlinePb)) {
    if let Some(o) = play_state(mode).and_then(|s| s.cl.online.as_mut()) {
        f(o);
    }
}
