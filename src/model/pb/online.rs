//! The paper's online PB update: a moving window of the latest steps, a few
//! iterations of the offline update's optimiser per control tick.

use std::collections::VecDeque;

use super::{Channels, PbIteration, PbObjective, PbOptimizer, PbSettings, MIN_WINDOW_TICKS};
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;

/// The paper's online update: a ring buffer of the latest `n_max` steps; once
/// `n_thre` are there, a few iterations per control tick from the current `p`.
#[derive(Debug, Clone)]
pub struct OnlinePb {
    /// The optimiser (its `p` is the current `p`).
    pub optimizer: PbOptimizer,
    /// Most steps kept (the paper: 20).
    pub n_max: usize,
    /// Fewest steps before updating (the paper: 10).
    pub n_thre: usize,
    /// Iterations per tick.
    pub iterations_per_tick: usize,
    /// Update only in the first this many ticks of a run, then hold `p`
    /// (`None`: to the end). A run that goes on after its task is done (the
    /// arm back at rest) feeds the update windows in which a slow style
    /// still moves and a fast one has stopped, and maximising the joint
    /// velocity there walks `p` towards the slow styles.
    pub update_ticks: Option<usize>,
    /// Steps the reach guard refused ([`PbSettings::reach`]): each left `p`
    /// where it was.
    pub refused_steps: usize,
    ticks: usize,
    /// The run's first row (physical), where the reach guard's rollouts
    /// start: the task from its beginning, whatever the window holds now.
    first_row: Option<Vec<f64>>,
    buffer: VecDeque<Vec<f64>>,
    channels: Channels,
    objective: Option<PbObjective>,
}

impl OnlinePb {
    /// The paper's defaults: `N_max = 20`, `N_thre = 10`, one iteration per tick.
    pub fn new(p0: Vec<f64>, settings: PbSettings, channels: Channels) -> Self {
        Self {
            optimizer: PbOptimizer::new(p0, settings),
            n_max: 20,
            n_thre: 10,
            iterations_per_tick: 1,
            update_ticks: None,
            refused_steps: 0,
            ticks: 0,
            first_row: None,
            buffer: VecDeque::new(),
            channels,
            objective: None,
        }
    }

    /// Steps in the buffer.
    pub fn buffered(&self) -> usize {
        self.buffer.len()
    }

    /// The current `p`.
    pub fn p(&self) -> &[f64] {
        &self.optimizer.p
    }

    /// Add the step `x_t` (physical) and, once enough are there, update `p`.
    /// Returns the iterations run this tick (empty while filling).
    pub fn tick(&mut self, engine: &Engine, norm: &Normalizer, x_t: Vec<f64>) -> Vec<PbIteration> {
        if self.first_row.is_none() {
            self.first_row = Some(x_t.clone());
        }
        self.buffer.push_back(x_t);
        self.ticks += 1;
        while self.buffer.len() > self.n_max {
            self.buffer.pop_front();
        }
        if self.buffer.len() < self.n_thre.max(MIN_WINDOW_TICKS)
            || self.update_ticks.is_some_and(|n| self.ticks > n)
        {
            return Vec::new();
        }
        let window: Vec<Vec<f64>> = self.buffer.iter().cloned().collect();
        let objective = match &mut self.objective {
            Some(o) => {
                o.set_window(engine, norm, &window);
                o
            }
            none => none.insert(PbObjective::new(
                engine,
                norm,
                self.channels.clone(),
                &window,
            )),
        };
        // The window moves every tick, so term scales are measured afresh.
        self.optimizer.scales = None;
        let optimizer = &mut self.optimizer;
        let (first_row, refused) = (&self.first_row, &mut self.refused_steps);
        let steps = optimizer
            .settings
            .task_ticks
            .max(window.len())
            .saturating_sub(1);
        (0..self.iterations_per_tick)
            .map(|_| {
                let before = optimizer.p.clone();
                let mut it = optimizer.iterate(engine, objective);
                let guard = optimizer.settings.reach.as_ref().zip(first_row.as_ref());
                if let Some((guard, x0)) = guard {
                    if !guard.admits(engine, norm, x0, &optimizer.p, steps.max(1)) {
                        *refused += 1;
                        optimizer.velocity.iter_mut().for_each(|v| *v = 0.0);
                        optimizer.p.clone_from(&before);
                        it.p = before;
                    }
                }
                it
            })
            .collect()
    }
}
