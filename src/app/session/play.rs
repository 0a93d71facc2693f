//! Preparing a play run off the event loop: resolve the starting `p`, find
//! the command the robot starts from, and, when style terms ask for it with
//! the online update off, update `p` offline first, as the paper's offline
//! experiments do. Its data is by construction the run that ended last (the
//! rows the control loop fed the network, asked of the control thread after
//! every earlier command), else the demonstration nearest the starting `p`.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::Session;
use crate::app::control::{ControlMsg, PlayRequest, RunRows};
use crate::app::event::{ControlNotice, Event, Notice, PStart};
use crate::app::policy::{p_text, start_command, LoadedPolicy};
use crate::episode::align::load_episode;
use crate::episode::store::EpisodeStore;
use crate::model::pb::{update_offline, Channels, StyleTerm, MIN_WINDOW_TICKS};
use crate::robots::Robot;

/// How long the control thread may take to hand over the last run.
const LAST_RUN_TIMEOUT: Duration = Duration::from_secs(5);

/// What the station asked to play.
#[derive(Debug, Clone)]
pub(super) struct PlayAsk {
    pub p: PStart,
    pub online: bool,
    pub term_a: bool,
    pub style: Vec<StyleTerm>,
    pub ticks: Option<usize>,
    pub reference: Option<String>,
    pub horizon: Option<usize>,
}

/// Which play run is the one asked for: every run asked for and every stop
/// moves it on, and a preparation may hand its run to the control thread
/// (or refuse it) only while it is still current, under the same lock a
/// stop takes to send `Idle`. So a run stopped while it was being prepared
/// never starts, and a late refusal never touches a newer run.
#[derive(Debug, Clone, Default)]
pub(super) struct PlayGate(Arc<Mutex<u64>>);

impl PlayGate {
    /// A new run is asked for: its number.
    fn next(&self) -> u64 {
        let mut g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        *g += 1;
        *g
    }

    /// Stop: no run prepared so far may start; `then` runs under the lock.
    pub(super) fn cancel(&self, then: impl FnOnce()) {
        let mut g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        *g += 1;
        then();
    }

    /// Run `f` if run `mine` is still the one asked for.
    fn if_current(&self, mine: u64, f: impl FnOnce()) {
        let g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if *g == mine {
            f();
        }
    }
}

impl Session {
    pub(super) fn start_play(&mut self, ask: PlayAsk) {
        let refuse = |tx: &std::sync::mpsc::Sender<Event>, reason: String| {
            let _ = tx.send(Event::Control(ControlNotice::PlayRefused { reason }));
        };
        let mine = self.play_gate.next();
        let Some(policy) = self.policy.clone() else {
            refuse(&self.tx, "no policy: train one first".into());
            return;
        };
        let Some(control) = self.control.as_ref().map(|c| c.sender()) else {
            refuse(&self.tx, "the control loop has stopped".into());
            return;
        };
        let prep = Prep {
            kit: self.config.kit.clone(),
            store: self.store.clone(),
            policy,
            home_ticks: self.app.home_ticks,
            control,
            tx: self.tx.clone(),
            gate: self.play_gate.clone(),
            mine,
        };
        let tx = self.tx.clone();
        let spawned = std::thread::Builder::new()
            .name("kata-play".into())
            .spawn(move || {
                if let Err(reason) = prep.run(ask) {
                    prep.gate.if_current(prep.mine, || refuse(&prep.tx, reason));
                }
            });
        if let Err(e) = spawned {
            refuse(&tx, format!("cannot start the play run: {e}"));
        }
    }
}

/// What a run's preparation needs, moved to its thread.
struct Prep {
    kit: Robot,
    store: EpisodeStore,
    policy: Arc<LoadedPolicy>,
    home_ticks: usize,
    control: std::sync::mpsc::Sender<ControlMsg>,
    tx: std::sync::mpsc::Sender<Event>,
    gate: PlayGate,
    mine: u64,
}

impl Prep {
    fn run(&self, ask: PlayAsk) -> Result<(), String> {
        let policy = &self.policy;
        let mut p0 = match &ask.p {
            PStart::Origin => policy.origin(),
            PStart::Episode(id) => policy.p_of(id).map_err(|e| e.to_string())?,
            PStart::Values(v) => {
                policy.check_p(v).map_err(|e| e.to_string())?;
                v.clone()
            }
        };
        let start = start_command(&self.kit, policy, &self.store).map_err(|e| e.to_string())?;
        if !ask.style.is_empty() && !ask.online {
            match self.window(ask.reference.as_deref(), ask.horizon) {
                Some((rows, from)) => {
                    let mut settings = policy.pb_settings(ask.term_a, ask.style.clone());
                    settings.start_candidates = policy.pks();
                    let update = update_offline(
                        &policy.engine,
                        &policy.normalizer,
                        &Channels::from_profile(&self.kit.profile),
                        &rows,
                        p0.clone(),
                        &settings,
                        |_| {},
                    );
                    p0 = update.p;
                    let _ = self.tx.send(Event::Notice(Notice::info(format!(
                        "offline PB update over {from} ({} ticks, {} iterations): p = {}{}",
                        rows.len(),
                        update.iterations.len(),
                        p_text(&p0),
                        if update.kept_start {
                            ", the demonstrated style it started from (the model predicts too small a gain to leave it)"
                        } else {
                            ""
                        }
                    ))));
                }
                None => {
                    let _ = self.tx.send(Event::Notice(Notice::warn(
                        "no run or demonstration to update p over: the alphas act from the next run",
                    )));
                }
            }
        }
        let request = ControlMsg::Play(Box::new(PlayRequest {
            policy: policy.clone(),
            start_command: start,
            p0,
            online: ask.online,
            term_a: ask.term_a,
            style: ask.style,
            home_ticks: self.home_ticks,
            ticks: ask.ticks,
            // The run is recorded: wait for the recorder, homed.
            await_begin: true,
            keep_rows: ask.horizon,
        }));
        let mut sent = Ok(());
        self.gate.if_current(self.mine, || {
            sent = self
                .control
                .send(request)
                .map_err(|_| "the control loop has stopped".to_string());
        });
        sent
    }

    /// The offline update's data and where it came from: the first
    /// `horizon` ticks of the last play run (from the control thread), else
    /// of demonstration `reference` (from disk).
    fn window(&self, reference: Option<&str>, horizon: Option<usize>) -> Option<(RunRows, String)> {
        let cut = |mut rows: RunRows| {
            if let Some(h) = horizon {
                rows.truncate(h.max(MIN_WINDOW_TICKS));
            }
            rows
        };
        let (reply, answer) = std::sync::mpsc::channel();
        if self.control.send(ControlMsg::LastRun(reply)).is_ok() {
            if let Ok(Some(rows)) = answer.recv_timeout(LAST_RUN_TIMEOUT) {
                if rows.len() >= MIN_WINDOW_TICKS {
                    return Some((cut(rows), "the last run".into()));
                }
            }
        }
        let id = reference?;
        let l = load_episode(&self.store.file_path(id), &self.kit.profile).ok()?;
        let rows: RunRows = (0..l.episode.len()).map(|t| l.episode.x(t)).collect();
        (rows.len() >= MIN_WINDOW_TICKS).then(|| (cut(rows), format!("demonstration {id}")))
    }
}

#[cfg(test)]
mod tests {
    use super::PlayGate;

    #[test]
    fn a_run_stopped_or_superseded_while_prepared_is_dropped() {
        let gate = PlayGate::default();
        let first = gate.next();
        let mut started = Vec::new();
        gate.if_current(first, || started.push(first));
        assert_eq!(started, [first]);
        // A stop while the next run is prepared: it never starts.
        let second = gate.next();
        let mut stopped = false;
        gate.cancel(|| stopped = true);
        assert!(stopped);
        gate.if_current(second, || started.push(second));
        // A newer run supersedes an older preparation's late refusal.
        let third = gate.next();
        let fourth = gate.next();
        gate.if_current(third, || started.push(third));
        gate.if_current(fourth, || started.push(fourth));
        assert_eq!(started, [first, fourth]);
    }
}
