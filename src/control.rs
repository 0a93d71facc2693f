//! The closed-loop runner: drive a [`RobotLink`] with the network. Each tick:
//! read `s_t`, feed `(s_t, u_t, p)` with the carried LSTM state, send the
//! predicted `u_{t+1}`, and optionally update `p` online.

use std::time::Duration;

use crate::episode::Episode;
use crate::link::safety::{SafetyCounts, SafetyFilter};
use crate::link::{LinkError, RobotLink, StateSample};
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;
use crate::model::pb::{OnlinePb, PbIteration};

pub mod perception;

pub use crate::model::rollout::Policy;
pub use perception::Perception;

/// How a closed-loop run starts and how long it lasts.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// Ticks to run (and record).
    pub steps: usize,
    /// Ticks to hold `start_command` before the run, unrecorded (settling).
    pub settle_ticks: usize,
    /// Command held while settling, and `u_0`.
    pub start_command: Vec<f64>,
    /// Longest wait for the next state before the run fails [s].
    pub state_timeout_s: f64,
}

/// What a closed-loop run did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// State and command of every tick.
    pub episode: Episode,
    /// `p` used at every tick.
    pub p_trail: Vec<Vec<f64>>,
    /// Every online PB iteration, in order.
    pub pb_iterations: Vec<PbIteration>,
    /// What the safety filter passed, clamped and refused during the run.
    pub safety: SafetyCounts,
    /// Robot time of the run's last state [s].
    pub last_stamp_s: Option<f64>,
}

/// The network driving a robot tick by tick: the [`Policy`], the command in
/// force `u_t`, the current `p` and, when on, the online PB update. Both
/// [`run_closed_loop`] and the station's control thread step it.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    policy: Policy,
    n_state: usize,
    /// The command the robot holds (`u_t` of the next step).
    pub held: Vec<f64>,
    /// The current `p`.
    pub p: Vec<f64>,
    /// The online PB update, when on.
    pub online: Option<OnlinePb>,
}

/// What one step of a [`ClosedLoop`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopStep {
    /// `x_t = (s_t, u_t)`, physical.
    pub x: Vec<f64>,
    /// The network's `u_{t+1}`, before the safety filter.
    pub proposed: Vec<f64>,
    /// `p` used for this step.
    pub p: Vec<f64>,
}

impl ClosedLoop {
    /// A loop starting from command `start_command` with `p0`.
    pub fn new(
        engine: &Engine,
        normalizer: &Normalizer,
        start_command: Vec<f64>,
        p0: Vec<f64>,
        online: Option<OnlinePb>,
    ) -> Self {
        Self {
            policy: Policy::new(engine, normalizer.clone()),
            n_state: normalizer.len() - start_command.len(),
            held: start_command,
            p: p0,
            online,
        }
    }

    /// Step on state `s_t`: the network's proposed `u_{t+1}`.
    pub fn propose(&mut self, engine: &Engine, s: &[f64]) -> LoopStep {
        let mut x = s.to_vec();
        x.extend_from_slice(&self.held);
        let next = self.policy.step(engine, &x, &self.p);
        LoopStep {
            proposed: next[self.n_state..].to_vec(),
            p: self.p.clone(),
            x,
        }
    }

    /// After the proposal went through the filter: `held` is what the robot
    /// now holds (the proposal as sent, or the previous command if it was
    /// refused). Runs the online PB update on `step.x` and returns its iterations.
    pub fn commit(
        &mut self,
        engine: &Engine,
        normalizer: &Normalizer,
        step: LoopStep,
        held: Vec<f64>,
    ) -> Vec<PbIteration> {
        self.held = held;
        match self.online.as_mut() {
            Some(online) => {
                let its = online.tick(engine, normalizer, step.x);
                self.p = online.p().to_vec();
                its
            }
            None => Vec::new(),
        }
    }

    /// Set `p` (and the online update's, when on).
    pub fn set_p(&mut self, p: Vec<f64>) {
        if let Some(online) = self.online.as_mut() {
            online.optimizer.reset_to(p.clone());
        }
        self.p = p;
    }
}

/// The next state newer than `after_seq`, or an error after `timeout`.
pub fn next_state(
    link: &mut dyn RobotLink,
    after_seq: Option<u64>,
    timeout: Duration,
) -> Result<StateSample, LinkError> {
    link.next_state(after_seq, timeout)?.ok_or_else(|| {
        LinkError::Down(format!(
            "no new state from the robot within {:.2} s",
            timeout.as_secs_f64()
        ))
    })
}

/// Send `command` through `filter`, computed on a state `state_age_s` old
/// [s]: the command the robot now holds, or `None` if the filter refused
/// it and nothing was sent. Every producer of commands sends through this.
pub fn send_filtered(
    link: &mut dyn RobotLink,
    filter: &mut SafetyFilter,
    command: &[f64],
    state_age_s: f64,
) -> Result<Option<Vec<f64>>, LinkError> {
    match filter.filter(command, Some(state_age_s)) {
        Ok(passed) => {
            link.send_command(&passed.command)?;
            Ok(Some(passed.command))
        }
        Err(_) => Ok(None),
    }
}

/// Run the network on `link` for `settings.steps` ticks with `p0`, updating `p`
/// online after each command when `online` is given. Every command, settling
/// included, goes through `filter`; a refused command is not sent (the robot
/// holds the last one), and the network's next input is what the robot got.
pub fn run_closed_loop(
    link: &mut dyn RobotLink,
    filter: &mut SafetyFilter,
    engine: &Engine,
    normalizer: &Normalizer,
    p0: &[f64],
    online: Option<&mut OnlinePb>,
    settings: &RunSettings,
) -> Result<RunRecord, LinkError> {
    run_closed_loop_seeing(link, filter, engine, normalizer, p0, online, settings, None)
}

/// [`run_closed_loop`] on a robot with a camera: each state's latents are
/// `perception`'s encoding of its frame.
#[allow(clippy::too_many_arguments)]
pub fn run_closed_loop_seeing(
    link: &mut dyn RobotLink,
    filter: &mut SafetyFilter,
    engine: &Engine,
    normalizer: &Normalizer,
    p0: &[f64],
    online: Option<&mut OnlinePb>,
    settings: &RunSettings,
    mut perception: Option<&mut Perception>,
) -> Result<RunRecord, LinkError> {
    let timeout = Duration::from_secs_f64(settings.state_timeout_s.max(0.0));
    let mut last_seq = None;
    let mut last_stamp_s = None;
    let mut next = |link: &mut dyn RobotLink| -> Result<(Vec<f64>, f64), LinkError> {
        let mut sample = next_state(link, last_seq, timeout)?;
        if let Some(p) = perception.as_deref_mut() {
            p.fill(&mut sample);
        }
        last_seq = Some(sample.seq);
        last_stamp_s = Some(sample.stamp_s);
        let age_s = sample.age_s(link.now_s());
        Ok((sample.values, age_s))
    };
    // The command that left the filter last: what the robot holds.
    let mut held = settings.start_command.clone();
    let mut send = |link: &mut dyn RobotLink,
                    filter: &mut SafetyFilter,
                    command: &[f64],
                    age_s: f64|
     -> Result<Vec<f64>, LinkError> {
        if let Some(sent) = send_filtered(link, filter, command, age_s)? {
            held = sent;
        }
        Ok(held.clone())
    };
    for _ in 0..settings.settle_ticks {
        let (_, age_s) = next(link)?;
        send(link, filter, &settings.start_command, age_s)?;
    }
    let online_owned = online.as_ref().map(|o| (*o).clone());
    let mut cl = ClosedLoop::new(
        engine,
        normalizer,
        settings.start_command.clone(),
        p0.to_vec(),
        online_owned,
    );
    let mut record = RunRecord {
        episode: Episode {
            id: String::new(),
            labels: Default::default(),
            state: Vec::new(),
            command: Vec::new(),
        },
        p_trail: Vec::new(),
        pb_iterations: Vec::new(),
        safety: SafetyCounts::default(),
        last_stamp_s: None,
    };
    for _ in 0..settings.steps {
        let (s, age_s) = next(link)?;
        let step = cl.propose(engine, &s);
        let u_next = send(link, filter, &step.proposed, age_s)?;
        record.episode.state.push(s);
        record.episode.command.push(cl.held.clone());
        record.p_trail.push(step.p.clone());
        record
            .pb_iterations
            .extend(cl.commit(engine, normalizer, step, u_next));
    }
    if let (Some(online), Some(done)) = (online, cl.online) {
        *online = done;
    }
    record.safety = filter.counts().clone();
    record.last_stamp_s = last_stamp_s;
    Ok(record)
}

#[cfg(test)]
mod tests;
