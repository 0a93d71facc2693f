//! The PB update: the weights are frozen and only `p` moves, by momentum SGD
//! (`v <- mu v + g; p <- p - lr v`), to match the robot's current dynamics
//! (term A) and to minimise or maximise style costs weighted by `alpha`
//! (term B), offline over a recorded window or online over a ring buffer.
//!
//! The gradient is taken with respect to `p` only: no weight gradients are
//! computed. Constraint terms find their channels through signal kinds.

mod online;
mod reach;
mod region;
mod settings;

pub use online::OnlinePb;
pub use reach::{episode_travel, task_channels, ReachGuard, Travel, REACH_SLACK};
pub use region::PbRegion;
pub use settings::{robust_alpha, PbSettings};

/// The fewest ticks a PB update's window may have: the velocity costs take
/// second differences, `l'_{3:T} - l'_{2:T-1}`.
pub const MIN_WINDOW_TICKS: usize = 3;

use super::engine::{Engine, Workspace};
use super::norm::Normalizer;
use crate::profile::{RobotProfile, SignalKind, SignalRole};

/// A style cost of term B.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StyleCost {
    /// `||f'_{2:T}||_2` over every muscle-tension channel, each in its
    /// z-score.
    Tension,
    /// `||l'_{3:T} - l'_{2:T-1}||_2` over every muscle-length channel, in
    /// metres per tick.
    Lvelocity,
    /// `||theta'_{3:T} - theta'_{2:T-1}||_2` over every joint-angle channel,
    /// in radians per tick.
    Jvelocity,
}

impl StyleCost {
    /// Every cost, in a fixed order.
    pub const ALL: [StyleCost; 3] = [
        StyleCost::Tension,
        StyleCost::Lvelocity,
        StyleCost::Jvelocity,
    ];

    /// The signal kind the cost is computed on.
    pub fn kind(self) -> SignalKind {
        match self {
            StyleCost::Tension => SignalKind::MuscleTension,
            StyleCost::Lvelocity => SignalKind::MuscleLength,
            StyleCost::Jvelocity => SignalKind::JointAngle,
        }
    }
    /// Short name, as used on the command line (`tension`, `lvelocity`, `jvelocity`).
    pub fn name(self) -> &'static str {
        match self {
            StyleCost::Tension => "tension",
            StyleCost::Lvelocity => "lvelocity",
            StyleCost::Jvelocity => "jvelocity",
        }
    }
    /// Parse a short name.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }
    /// Whether the cost is a difference over time (a velocity).
    fn is_velocity(self) -> bool {
        !matches!(self, StyleCost::Tension)
    }
}

/// One weighted style cost: positive `alpha` minimises, negative maximises.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StyleTerm {
    /// Which cost.
    pub cost: StyleCost,
    /// Weight (sign: + minimise, - maximise).
    pub alpha: f64,
}

/// Channel indices into `x = (s, u)` that the loss terms use.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channels {
    /// Indices of the state channels (term A).
    pub state: Vec<usize>,
    /// Indices of each style cost's channels, by [`StyleCost::ALL`] order.
    pub by_cost: [Vec<usize>; 3],
}

impl Channels {
    /// The channels of `profile`'s signals.
    pub fn from_profile(profile: &RobotProfile) -> Self {
        let state = profile
            .signals
            .iter()
            .enumerate()
            .filter(|(_, s)| s.role == SignalRole::State)
            .map(|(i, _)| i)
            .collect();
        Self {
            state,
            by_cost: StyleCost::ALL.map(|c| profile.x_indices_of_kind(c.kind())),
        }
    }
    /// Channels of `cost`.
    pub fn of(&self, cost: StyleCost) -> &[usize] {
        &self.by_cost[cost as usize]
    }
}

/// Add the `p` part of one input-gradient row to `grad`.
fn add_p_grad(grad: &mut [f64], dx_p: &[f32]) {
    for (g, &d) in grad.iter_mut().zip(dx_p) {
        *g += d as f64;
    }
}

fn norm2(a: &[f64]) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Value of every term at one `p` (raw, unscaled).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PbTerms {
    /// The loss that was minimised (weights and scaling applied).
    pub total: f64,
    /// Term A, `||s_data - s_pred||_2` in z-space, if on.
    pub match_a: Option<f64>,
    /// Each style cost's raw value, in settings order.
    pub style: Vec<(StyleCost, f64)>,
    /// `||p||_2`.
    pub p_norm: f64,
}

/// One iteration of the update, as reported to a UI.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PbIteration {
    /// Iteration number (1-based).
    pub iteration: usize,
    /// Terms at the `p` before the step.
    pub terms: PbTerms,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    /// `p` after the step.
    pub p: Vec<f64>,
}

/// The loss of a PB update over one window of data, and its gradient w.r.t. `p`.
#[derive(Debug, Clone)]
pub struct PbObjective {
    window_z: Vec<f32>,
    steps: usize,
    n_x: usize,
    /// Per channel, `mean / std`: `z + offset` is the physical value over `std`.
    offset: Vec<f64>,
    /// Per channel, the physical size of one z unit (the normaliser's
    /// `std`). The velocity costs are taken in the signals' physical units
    /// (rad or m per tick), so that a joint that hardly moved in the
    /// demonstrations does not dominate them: in z-scores a joint with a
    /// hundredth of another's spread counts a hundred times as much per
    /// radian, and the update chased that joint's prediction noise. Tension
    /// stays in each muscle's z-score, the scale its `alpha` was chosen on
    /// (in newtons, the muscle with the widest range dominates). README's PB
    /// update section has the figures.
    unit: Vec<f64>,
    channels: Channels,
    /// The state channels term A compares at the current settings.
    matched: Vec<usize>,
    ws_match: Workspace,
    ws_roll: Workspace,
}

impl PbObjective {
    /// The objective over `window` (rows of physical `x = (s, u)`, at least
    /// [`MIN_WINDOW_TICKS`]).
    pub fn new(
        engine: &Engine,
        norm: &Normalizer,
        channels: Channels,
        window: &[Vec<f64>],
    ) -> Self {
        let steps = window.len();
        let n_x = norm.len();
        let mut window_z = vec![0.0f32; steps * n_x];
        for (t, row) in window.iter().enumerate() {
            norm.to_z(row, &mut window_z[t * n_x..(t + 1) * n_x]);
        }
        let n_pred = steps.saturating_sub(1).max(1);
        Self {
            window_z,
            steps,
            n_x,
            offset: norm
                .mean
                .iter()
                .zip(&norm.std)
                .map(|(m, s)| m / s)
                .collect(),
            unit: norm.std.clone(),
            matched: channels.state.clone(),
            channels,
            ws_match: engine.workspace(1, n_pred),
            ws_roll: engine.workspace(1, n_pred),
        }
    }

    /// Replace the window (same model), reusing the workspaces while they
    /// are large enough: the online update does this every control tick.
    pub fn set_window(&mut self, engine: &Engine, norm: &Normalizer, window: &[Vec<f64>]) {
        let n_x = self.n_x;
        self.steps = window.len();
        self.window_z.resize(self.steps * n_x, 0.0);
        for (t, row) in window.iter().enumerate() {
            norm.to_z(row, &mut self.window_z[t * n_x..(t + 1) * n_x]);
        }
        let n_pred = self.steps.saturating_sub(1).max(1);
        if self.ws_match.steps() < n_pred {
            self.ws_match = engine.workspace(1, n_pred);
        }
        if self.ws_roll.steps() < n_pred {
            self.ws_roll = engine.workspace(1, n_pred);
        }
    }

    /// Ticks in the window.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Choose term A's channels for `settings` ([`PbSettings::match_unstyled`]),
    /// reusing the buffer.
    fn set_matched(&mut self, settings: &PbSettings) {
        let channels = &self.channels;
        let active = || settings.style.iter().filter(|t| t.alpha != 0.0);
        let styled = |c: usize| active().any(|t| channels.of(t.cost).contains(&c));
        let only_states = active()
            .flat_map(|t| channels.of(t.cost))
            .all(|c| channels.state.contains(c));
        self.matched.clear();
        if settings.match_unstyled && only_states {
            let kept = channels.state.iter().copied().filter(|&c| !styled(c));
            self.matched.extend(kept);
        }
        if self.matched.is_empty() {
            self.matched.extend_from_slice(&channels.state);
        }
    }

    /// Raw term values at `p` and the gradient of
    /// `w_a A + sum alpha_j w_j L_j + lambda ||p||` w.r.t. `p`,
    /// where `w_a`, `w_j` are the given term weights (1/scale when scaling).
    fn evaluate(
        &mut self,
        engine: &Engine,
        p: &[f64],
        settings: &PbSettings,
        scales: &[f64],
    ) -> (PbTerms, Vec<f64>) {
        let d = p.len();
        let mut grad = vec![0.0f64; d];
        let n_pred = self.steps - 1;
        let n_x = self.n_x;
        let n_in = n_x + d;
        let mut total = 0.0;
        let mut match_a = None;
        if settings.term_a {
            self.set_matched(settings);
            let ws = &mut self.ws_match;
            for t in 0..n_pred {
                let row = &mut ws.x0[t * n_in..(t + 1) * n_in];
                row[..n_x].copy_from_slice(&self.window_z[t * n_x..(t + 1) * n_x]);
                for j in 0..d {
                    row[n_x + j] = p[j] as f32;
                }
            }
            engine.forward_seq(ws, n_pred);
            let y = ws.output().to_vec();
            let mut sq = 0.0f64;
            for t in 0..n_pred {
                for &c in &self.matched {
                    let e = (y[t * n_x + c] - self.window_z[(t + 1) * n_x + c]) as f64;
                    sq += e * e;
                }
            }
            let value = sq.sqrt();
            match_a = Some(value);
            let w = scales[0];
            total += w * value;
            ws.zero_grads();
            if value > 0.0 {
                let dy = ws.d_output_mut();
                for t in 0..n_pred {
                    for &c in &self.matched {
                        let e = (y[t * n_x + c] - self.window_z[(t + 1) * n_x + c]) as f64;
                        dy[t * n_x + c] = (w * e / value) as f32;
                    }
                }
                engine.backward_seq(ws, n_pred, None);
                for t in 0..n_pred {
                    add_p_grad(&mut grad, &ws.dx0[t * n_in + n_x..(t + 1) * n_in]);
                }
            }
        }
        let mut style = Vec::new();
        if !settings.style.is_empty() {
            // A state cost is taken over a whole task when its length is
            // known ([`PbSettings::task_ticks`]), a velocity cost over the
            // window: the rollout runs as far as the longest of them needs.
            let active = || settings.style.iter().filter(|t| t.alpha != 0.0);
            let n_roll = if settings.task_ticks > 0 && active().any(|t| !t.cost.is_velocity()) {
                n_pred.max(settings.task_ticks - 1)
            } else {
                n_pred
            };
            if self.ws_roll.steps() < n_roll {
                self.ws_roll = engine.workspace(1, n_roll);
            }
            let ws = &mut self.ws_roll;
            // Autoregressive rollout from x_data_1: the whole output is the next input.
            ws.x0[..n_x].copy_from_slice(&self.window_z[..n_x]);
            for t in 0..n_roll {
                for (dst, &v) in ws.x0[t * n_in + n_x..(t + 1) * n_in].iter_mut().zip(p) {
                    *dst = v as f32;
                }
                engine.forward_step(ws, t);
                if t + 1 < n_roll {
                    ws.feed_back(t);
                }
            }
            let y = ws.output().to_vec();
            // dL/dy of the style terms, accumulated over terms.
            let mut dy = vec![0.0f64; n_roll * n_x];
            for (k, term) in settings.style.iter().enumerate() {
                let chans = self.channels.of(term.cost);
                let w = term.alpha * scales[1 + k];
                let mut sq = 0.0f64;
                if term.cost.is_velocity() {
                    for t in 1..n_pred {
                        for &c in chans {
                            let e = (y[t * n_x + c] - y[(t - 1) * n_x + c]) as f64 * self.unit[c];
                            sq += e * e;
                        }
                    }
                } else {
                    for t in 0..n_roll {
                        for &c in chans {
                            let q = y[t * n_x + c] as f64 + self.offset[c];
                            sq += q * q;
                        }
                    }
                }
                let value = sq.sqrt();
                style.push((term.cost, value));
                total += w * value;
                if value <= 0.0 || w == 0.0 {
                    continue;
                }
                let k_w = w / value;
                // d value / d y of a velocity cost in physical units: unit^2
                // times the z-space one.
                if term.cost.is_velocity() {
                    for t in 1..n_pred {
                        for &c in chans {
                            let u2 = self.unit[c] * self.unit[c];
                            let e = (y[t * n_x + c] - y[(t - 1) * n_x + c]) as f64 * u2;
                            dy[t * n_x + c] += k_w * e;
                            dy[(t - 1) * n_x + c] -= k_w * e;
                        }
                    }
                } else {
                    for t in 0..n_roll {
                        for &c in chans {
                            dy[t * n_x + c] += k_w * (y[t * n_x + c] as f64 + self.offset[c]);
                        }
                    }
                }
            }
            ws.zero_grads();
            for t in (0..n_roll).rev() {
                // Output gradient of tick t: the loss's, plus what flows back
                // through tick t + 1's input (the fed-back output).
                for c in 0..n_x {
                    let back = if t + 1 < n_roll {
                        ws.dx0[(t + 1) * n_in + c]
                    } else {
                        0.0
                    };
                    ws.d_output_mut()[t * n_x + c] = dy[t * n_x + c] as f32 + back;
                }
                engine.backward_step(ws, t);
                add_p_grad(&mut grad, &ws.dx0[t * n_in + n_x..(t + 1) * n_in]);
            }
        }
        let p_norm = norm2(p);
        if settings.lambda_p > 0.0 {
            total += settings.lambda_p * p_norm;
            if p_norm > 0.0 {
                for j in 0..d {
                    grad[j] += settings.lambda_p * p[j] / p_norm;
                }
            }
        }
        (
            PbTerms {
                total,
                match_a,
                style,
                p_norm,
            },
            grad,
        )
    }
}

/// Momentum SGD on `p`, with the settings' scaling, clipping and region.
#[derive(Debug, Clone, PartialEq)]
pub struct PbOptimizer {
    /// Current `p`.
    pub p: Vec<f64>,
    /// Momentum buffer.
    pub velocity: Vec<f64>,
    /// Settings.
    pub settings: PbSettings,
    /// Term weights (A first, then each style term): 1, or 1 / value at the first iteration.
    scales: Option<Vec<f64>>,
    iteration: usize,
}

impl PbOptimizer {
    /// Start from `p0`.
    pub fn new(p0: Vec<f64>, settings: PbSettings) -> Self {
        Self {
            velocity: vec![0.0; p0.len()],
            p: p0,
            settings,
            scales: None,
            iteration: 0,
        }
    }

    /// Change the style terms (e.g. a UI nudged an alpha); term scales are
    /// measured again at the next iteration.
    pub fn set_style(&mut self, style: Vec<StyleTerm>) {
        self.settings.style = style;
        self.scales = None;
    }

    /// Move to `p`, forgetting the momentum.
    pub fn reset_to(&mut self, p: Vec<f64>) {
        self.velocity = vec![0.0; p.len()];
        self.p = p;
        self.scales = None;
    }

    /// Turn term A on or off (term scales are measured again).
    pub fn set_term_a(&mut self, on: bool) {
        self.settings.term_a = on;
        self.scales = None;
    }

    /// Measure the term scales at the current `p`, if not done yet.
    fn ensure_scales(&mut self, engine: &Engine, objective: &mut PbObjective) {
        if self.scales.is_some() {
            return;
        }
        let n_terms = 1 + self.settings.style.len();
        let ones = vec![1.0; n_terms];
        if !(self.settings.scale_match || self.settings.scale_style) {
            self.scales = Some(ones);
            return;
        }
        let (terms, _) = objective.evaluate(engine, &self.p, &self.settings, &ones);
        let inv = |v: f64| if v > 1e-12 { 1.0 / v } else { 1.0 };
        let mut scales = vec![if self.settings.scale_match {
            terms.match_a.map_or(1.0, inv)
        } else {
            1.0
        }];
        scales.extend(terms.style.iter().map(|(_, v)| {
            if self.settings.scale_style {
                inv(*v)
            } else {
                1.0
            }
        }));
        self.scales = Some(scales);
    }

    /// Move to whichever of the current `p` and `candidates` has the lowest
    /// loss (terms scaled at the current `p`), before iterating: momentum SGD
    /// on this non-convex loss then refines from the best demonstrated style
    /// instead of from wherever it happened to start.
    pub fn start_from_best(
        &mut self,
        engine: &Engine,
        objective: &mut PbObjective,
        candidates: &[Vec<f64>],
    ) {
        self.ensure_scales(engine, objective);
        let scales = self.scales.clone().unwrap_or_default();
        let mut best = (
            objective
                .evaluate(engine, &self.p, &self.settings, &scales)
                .0
                .total,
            self.p.clone(),
        );
        for c in candidates {
            if c.len() != self.p.len() {
                continue;
            }
            let total = objective
                .evaluate(engine, c, &self.settings, &scales)
                .0
                .total;
            if total < best.0 {
                best = (total, c.clone());
            }
        }
        self.p = best.1;
    }

    /// The loss at the current `p`, with the term scales of the first
    /// iteration.
    pub fn loss(&mut self, engine: &Engine, objective: &mut PbObjective) -> f64 {
        self.ensure_scales(engine, objective);
        let scales = self.scales.clone().unwrap_or_default();
        objective
            .evaluate(engine, &self.p, &self.settings, &scales)
            .0
            .total
    }

    /// Iterations done.
    pub fn iterations_done(&self) -> usize {
        self.iteration
    }

    /// One step of momentum SGD on `objective`.
    pub fn iterate(&mut self, engine: &Engine, objective: &mut PbObjective) -> PbIteration {
        let n_terms = 1 + self.settings.style.len();
        self.ensure_scales(engine, objective);
        let scales = self.scales.clone().unwrap_or_else(|| vec![1.0; n_terms]);
        let (terms, mut grad) = objective.evaluate(engine, &self.p, &self.settings, &scales);
        let grad_norm = norm2(&grad);
        if let Some(max) = self.settings.max_grad_norm {
            if grad_norm > max && grad_norm.is_finite() {
                for g in &mut grad {
                    *g *= max / grad_norm;
                }
            }
        }
        if grad.iter().all(|g| g.is_finite()) {
            for ((p, v), g) in self.p.iter_mut().zip(&mut self.velocity).zip(&grad) {
                *v = self.settings.momentum * *v + g;
                *p -= self.settings.lr * *v;
            }
        }
        if let Some(region) = &self.settings.region {
            region.project(&mut self.p);
        }
        self.iteration += 1;
        PbIteration {
            iteration: self.iteration,
            terms,
            grad_norm,
            p: self.p.clone(),
        }
    }
}

/// What an offline PB update did.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineUpdate {
    /// Every iteration, in order.
    pub iterations: Vec<PbIteration>,
    /// Where `p` ends: the last iteration's (the lowest-loss iterate's with
    /// [`PbSettings::keep_best_iterate`]), or its start when
    /// [`PbSettings::min_gain`] or the reach guard kept it there.
    pub p: Vec<f64>,
    /// `p` stayed at its start: the gain was below `min_gain`.
    pub kept_start: bool,
    /// The end of the iterations fell short of the demonstrations' reach
    /// ([`PbSettings::reach`]), so `p` is the start.
    pub reach_fallback: bool,
}

/// Offline update over a recorded `window` of physical `x` rows: `settings.iterations`
/// iterations from `p0` (or from the best start candidate), calling
/// `on_iteration` after each.
pub fn update_offline(
    engine: &Engine,
    norm: &Normalizer,
    channels: &Channels,
    window: &[Vec<f64>],
    p0: Vec<f64>,
    settings: &PbSettings,
    mut on_iteration: impl FnMut(&PbIteration),
) -> OfflineUpdate {
    let mut objective = PbObjective::new(engine, norm, channels.clone(), window);
    let mut opt = PbOptimizer::new(p0, settings.clone());
    if !settings.start_candidates.is_empty() {
        opt.start_from_best(engine, &mut objective, &settings.start_candidates);
    }
    let start = opt.p.clone();
    let iterations: Vec<PbIteration> = (0..settings.iterations)
        .map(|_| {
            let it = opt.iterate(engine, &mut objective);
            on_iteration(&it);
            it
        })
        .collect();
    // The loss of where the iterations end, measured only where it decides.
    let end = if settings.keep_best_iterate || settings.min_gain.is_some() {
        let last_loss = opt.loss(engine, &mut objective);
        // Each iteration's terms are at the `p` before its step: the start,
        // then every step's `p` but the last, whose loss is `last_loss`.
        let visited = std::iter::once(&start).chain(iterations.iter().map(|it| &it.p));
        let losses = iterations.iter().map(|it| it.terms.total);
        let (p, loss) = if settings.keep_best_iterate {
            visited
                .zip(losses.chain(std::iter::once(last_loss)))
                .filter(|(_, loss)| loss.is_finite())
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or((&opt.p, last_loss))
        } else {
            (&opt.p, last_loss)
        };
        Some((p.clone(), loss))
    } else {
        None
    };
    let kept_start = match (settings.min_gain, iterations.first(), &end) {
        (Some(min_gain), Some(first), Some((_, end_loss))) => {
            let j0 = first.terms.total;
            j0 - end_loss < min_gain * j0.abs()
        }
        _ => false,
    };
    let mut p = match end {
        _ if kept_start => start.clone(),
        Some((p, _)) => p,
        None => opt.p.clone(),
    };
    let mut reach_fallback = false;
    if let (Some(guard), Some(x0), false) = (&settings.reach, window.first(), kept_start) {
        let steps = window.len().saturating_sub(1).max(1);
        if !guard.admits(engine, norm, x0, &p, steps) {
            reach_fallback = true;
            p = start;
        }
    }
    OfflineUpdate {
        iterations,
        p,
        kept_start,
        reach_fallback,
    }
}

#[cfg(test)]
mod tests;
