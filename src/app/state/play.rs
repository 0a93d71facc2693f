//! The Play tab: the state of policy runs (start `p`, alphas, online PB
//! update, the run's trail and terms) and its actions.

use std::collections::VecDeque;

use super::{App, PendingRecording, HISTORY_TICKS, TRAIL_POINTS};
use crate::app::event::{Change, ControlCmd, Effect, ModeKind, Notice, PStart, RobotTick};
use crate::app::policy::run_labels;
use crate::episode::meta::Outcome;
use crate::model::pb::{PbTerms, StyleCost, StyleTerm};
use crate::profile::{RobotProfile, SignalKind};

/// The Play tab's state.
#[derive(Debug, Clone, PartialEq)]
pub struct PlayView {
    /// Starting `p`: 0 the origin, k the k-th `p_k` of the policy, one past
    /// the last `p_k` the picked one.
    pub start: usize,
    /// Online PB update.
    pub online: bool,
    /// Term A on.
    pub term_a: bool,
    /// The force alpha (tension cost).
    pub alpha_force: f64,
    /// The speed alpha (velocity cost).
    pub alpha_speed: f64,
    /// The velocity cost the profile has (lvelocity or jvelocity).
    pub speed_cost: Option<StyleCost>,
    /// The force cost, if the profile has tensions.
    pub force_cost: Option<StyleCost>,
    /// Playing now.
    pub running: bool,
    /// `p` of every tick of this run.
    pub trail: VecDeque<Vec<f64>>,
    /// PB terms of every tick of this run.
    pub terms: VecDeque<PbTerms>,
    /// Total muscle tension per tick of this run [N].
    pub tension: VecDeque<f64>,
    /// Mean total tension of the last finished run [N].
    pub last_mean_tension_n: Option<f64>,
    /// A starting `p` picked in the PB plot.
    pub picked: Option<Vec<f64>>,
    /// Runs that have ended (a counter for front ends that report each).
    pub runs_ended: u64,
}

impl PlayView {
    /// Nothing played yet; the style costs `profile`'s signals allow.
    pub fn new(profile: &RobotProfile) -> Self {
        let has = |k: SignalKind| !profile.x_indices_of_kind(k).is_empty();
        let speed_cost = if has(SignalKind::MuscleLength) {
            Some(StyleCost::Lvelocity)
        } else if has(SignalKind::JointAngle) {
            Some(StyleCost::Jvelocity)
        } else {
            None
        };
        Self {
            start: 0,
            online: false,
            term_a: false,
            alpha_force: 0.0,
            alpha_speed: 0.0,
            speed_cost,
            force_cost: has(SignalKind::MuscleTension).then_some(StyleCost::Tension),
            running: false,
            trail: VecDeque::new(),
            terms: VecDeque::new(),
            tension: VecDeque::new(),
            last_mean_tension_n: None,
            picked: None,
            runs_ended: 0,
        }
    }

    /// The style terms the alphas make (zero alphas left out).
    pub fn style(&self) -> Vec<StyleTerm> {
        [
            (self.force_cost, self.alpha_force),
            (self.speed_cost, self.alpha_speed),
        ]
        .into_iter()
        .filter_map(|(cost, alpha)| {
            let cost = cost?;
            (alpha != 0.0).then_some(StyleTerm { cost, alpha })
        })
        .collect()
    }

    /// Take one tick of the running policy.
    pub(super) fn on_tick(&mut self, tick: &RobotTick, profile: &RobotProfile) {
        if let Some(p) = &tick.p {
            self.trail.push_back(p.clone());
        }
        if let Some(t) = &tick.pb_terms {
            self.terms.push_back(t.clone());
        }
        if let Some(total) = profile.total_tension_n(&tick.state) {
            self.tension.push_back(total);
        }
        while self.trail.len() > TRAIL_POINTS {
            self.trail.pop_front();
        }
        while self.terms.len() > HISTORY_TICKS {
            self.terms.pop_front();
        }
        while self.tension.len() > HISTORY_TICKS {
            self.tension.pop_front();
        }
    }
}

impl App {
    /// The starting `p` chosen on the Play tab, as a request.
    pub fn start_p(&self) -> PStart {
        let n = self.pk_count();
        if self.play.start == n + 1 {
            if let Some(v) = &self.play.picked {
                return PStart::Values(v.clone());
            }
        }
        match self
            .policy
            .as_ref()
            .and_then(|p| p.pks.get(self.play.start.checked_sub(1)?))
        {
            Some((id, _, _)) => PStart::Episode(id.clone()),
            None => PStart::Origin,
        }
    }

    /// How many `p_k` the current policy has (0 without one).
    pub(super) fn pk_count(&self) -> usize {
        self.policy.as_ref().map_or(0, |p| p.pks.len())
    }

    /// The values of starting `p` request `p`, when the policy is known.
    fn p_values(&self, p: &PStart) -> Option<Vec<f64>> {
        let policy = self.policy.as_ref()?;
        let origin = || vec![0.0; policy.p_dim()];
        Some(match p {
            PStart::Episode(id) => policy.p_of(id).map_or_else(origin, <[f64]>::to_vec),
            PStart::Values(v) => v.clone(),
            PStart::Origin => origin(),
        })
    }

    /// The starting `p`'s values, when the policy is known.
    pub fn start_p_values(&self) -> Option<Vec<f64>> {
        self.p_values(&self.start_p())
    }

    /// The training episode whose `p_k` is nearest the starting `p`.
    fn nearest_demo(&self, p: &PStart) -> Option<String> {
        let policy = self.policy.as_ref()?;
        if let PStart::Episode(id) = p {
            return Some(id.clone());
        }
        let p0 = self.p_values(p)?;
        let dist = |q: &[f64]| -> f64 { q.iter().zip(&p0).map(|(a, b)| (a - b) * (a - b)).sum() };
        policy
            .pks
            .iter()
            .min_by(|a, b| dist(&a.2).total_cmp(&dist(&b.2)))
            .map(|(id, _, _)| id.clone())
    }

    /// The run ended: its mean tension, and its recording kept.
    pub(super) fn finish_play(&mut self) -> Vec<Effect> {
        if !self.play.running {
            return Vec::new();
        }
        self.play.running = false;
        self.play.runs_ended += 1;
        let n = self.play.tension.len();
        self.play.last_mean_tension_n =
            (n > 0).then(|| self.play.tension.iter().sum::<f64>() / n as f64);
        let mut out = Vec::new();
        if let Some(t) = self.play.last_mean_tension_n {
            out.push(self.notice(Notice::info(format!(
                "play ended: {n} ticks, mean tension {t:.1} N"
            ))));
        }
        if self.recording.is_some() {
            out.push(self.finish_recording(
                true,
                Default::default(),
                Outcome::Unknown,
                String::new(),
            ));
        }
        self.pending = None;
        out
    }

    pub(super) fn play_start(&mut self, p: Option<PStart>, ticks: Option<usize>) -> Vec<Effect> {
        if let Some(busy) = self.busy_control() {
            return self.refuse(format!("already {busy}"));
        }
        let Some(policy) = self.policy.clone() else {
            return self.refuse("no policy yet: train one first (Train tab)");
        };
        if let Some(why) = self.cannot_drive() {
            return self.refuse(format!("cannot play: {why}"));
        }
        let p = p.unwrap_or_else(|| self.start_p());
        let dim = policy.p_dim();
        match &p {
            PStart::Episode(id) if policy.p_of(id).is_none() => {
                let known: Vec<&str> = policy.pks.iter().map(|(i, _, _)| i.as_str()).collect();
                return self.refuse(format!(
                    "episode `{id}` is not one the policy was trained on (it knows: {})",
                    known.join(", ")
                ));
            }
            PStart::Values(v) if v.len() != dim || v.iter().any(|x| !x.is_finite()) => {
                return self.refuse(format!("p needs {dim} finite values, got {}", v.len()));
            }
            _ => {}
        }
        let style = self.play.style();
        let p_from = match &p {
            PStart::Episode(id) => Some(id.as_str()),
            _ => None,
        };
        let labels = run_labels(
            &policy.path,
            &self.p_values(&p).unwrap_or_default(),
            self.play.online,
            self.play.term_a,
            &style,
            p_from,
        );
        self.pending = Some(PendingRecording {
            labels,
            device: "policy".into(),
            policy_run: true,
        });
        self.play.running = true;
        self.play.trail.clear();
        self.play.terms.clear();
        self.play.tension.clear();
        self.mode = ModeKind::Homing;
        let reference = self.nearest_demo(&p);
        let mut out = vec![Effect::StartPlay {
            p,
            online: self.play.online,
            term_a: self.play.term_a,
            style,
            ticks,
            reference: reference.clone(),
            horizon: (self.settings.episode_ticks > 0).then_some(self.settings.episode_ticks),
        }];
        if let Some(id) = reference {
            out.push(Effect::LoadPreview(id));
        }
        out
    }

    pub(super) fn play_stop(&mut self) -> Vec<Effect> {
        if !self.play.running {
            return self.refuse("not playing");
        }
        self.mode = ModeKind::Idle;
        let mut out = vec![Effect::Control(ControlCmd::Idle)];
        out.extend(self.finish_play());
        out
    }

    pub(super) fn toggle_online(&mut self) -> Vec<Effect> {
        self.play.online = !self.play.online;
        let mut out = vec![self.notice(Notice::info(format!(
            "online PB update {}",
            if self.play.online { "on" } else { "off" }
        )))];
        if self.play.running {
            out.push(Effect::Control(ControlCmd::SetOnline(self.play.online)));
            if self.play.online {
                out.push(Effect::Control(ControlCmd::SetStyle(self.play.style())));
                out.push(Effect::Control(ControlCmd::SetTermA(self.play.term_a)));
            }
        }
        out
    }

    pub(super) fn toggle_term_a(&mut self) -> Vec<Effect> {
        self.play.term_a = !self.play.term_a;
        let mut out = vec![self.notice(Notice::info(format!(
            "term A {}",
            if self.play.term_a { "on" } else { "off" }
        )))];
        if self.play.running {
            out.push(Effect::Control(ControlCmd::SetTermA(self.play.term_a)));
        }
        out
    }

    pub(super) fn reset_p(&mut self) -> Vec<Effect> {
        let Some(p) = self.start_p_values() else {
            return self.refuse("no policy yet");
        };
        self.play.trail.clear();
        if self.play.running {
            vec![Effect::Control(ControlCmd::SetP(p))]
        } else {
            Vec::new()
        }
    }

    pub(super) fn move_pick(&mut self, dx: f64, dy: f64) -> Vec<Effect> {
        let Some(mut p) = self.start_p_values() else {
            return self.refuse("no policy yet");
        };
        if let Some(v) = p.get_mut(0) {
            *v += dx;
        }
        if let Some(v) = p.get_mut(1) {
            *v += dy;
        }
        self.play.picked = Some(p);
        self.play.start = self.pk_count() + 1;
        Vec::new()
    }

    pub(super) fn cycle_start_p(&mut self, d: i32) -> Vec<Effect> {
        let n = self.pk_count() + 1 + usize::from(self.play.picked.is_some());
        self.play.start = (self.play.start as i64 + d as i64).rem_euclid(n as i64) as usize;
        Vec::new()
    }

    pub(super) fn alpha(&mut self, cost: StyleCost, change: Change) -> Vec<Effect> {
        let force = Some(cost) == self.play.force_cost;
        if !force && Some(cost) != self.play.speed_cost {
            return self.refuse(format!(
                "profile `{}` has no signals for the {} cost",
                self.profile.name,
                cost.name()
            ));
        }
        self.change_alpha(force, change)
    }

    pub(super) fn alpha_force(&mut self, change: Change) -> Vec<Effect> {
        if self.play.force_cost.is_none() {
            return self.refuse("this robot has no tension signals");
        }
        self.change_alpha(true, change)
    }

    pub(super) fn alpha_speed(&mut self, change: Change) -> Vec<Effect> {
        if self.play.speed_cost.is_none() {
            return self.refuse("this robot has no velocity cost");
        }
        self.change_alpha(false, change)
    }

    fn change_alpha(&mut self, force: bool, change: Change) -> Vec<Effect> {
        let step = self.settings.alpha_step;
        let slot = if force {
            &mut self.play.alpha_force
        } else {
            &mut self.play.alpha_speed
        };
        let v = match change {
            Change::By(d) => *slot + d,
            Change::To(v) => v,
            Change::StepUp => *slot + step,
            Change::StepDown => *slot - step,
        };
        // Round to the step's precision so repeated steps land on zero exactly.
        *slot = (v * 1e6).round() / 1e6;
        let text = format!(
            "alpha: force {:+.2}, speed {:+.2}",
            self.play.alpha_force, self.play.alpha_speed
        );
        let text = if self.play.running && !self.play.online {
            format!("{text} (applies from the next run; o turns the online update on)")
        } else {
            text
        };
        let mut out = vec![self.notice(Notice::info(text))];
        if self.play.running {
            out.push(Effect::Control(ControlCmd::SetStyle(self.play.style())));
        }
        out
    }
}
