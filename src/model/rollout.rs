//! The network stepped tick by tick, carrying its LSTM state: the
//! controller of a closed loop ([`Policy`]) and the network's own rollout
//! ([`rollout`]), where each prediction is the next input.

use super::engine::{Engine, Workspace};
use super::norm::Normalizer;

/// The network as a controller: one step per tick, LSTM state carried.
#[derive(Debug, Clone)]
pub struct Policy {
    ws: Workspace,
    ticks: usize,
    normalizer: Normalizer,
}

impl Policy {
    /// A controller over `engine`'s network with the model's normaliser.
    pub fn new(engine: &Engine, normalizer: Normalizer) -> Self {
        Self {
            ws: engine.workspace(1, 2),
            ticks: 0,
            normalizer,
        }
    }

    /// Forget the recurrent state (a new episode).
    pub fn reset(&mut self) {
        self.ticks = 0;
    }

    /// Predict `x_{t+1}` (physical) from `x_t = (s_t, u_t)` (physical) and `p`.
    pub fn step(&mut self, engine: &Engine, x_t: &[f64], p: &[f64]) -> Vec<f64> {
        let t = self.ticks.min(1);
        if self.ticks >= 2 {
            self.ws.roll_state();
        }
        let (n_x, n_in) = (self.ws.n_x(), self.ws.n_in());
        let row = &mut self.ws.x0[t * n_in..(t + 1) * n_in];
        self.normalizer.to_z(x_t, &mut row[..n_x]);
        for (dst, &v) in row[n_x..].iter_mut().zip(p) {
            *dst = v as f32;
        }
        engine.forward_step(&mut self.ws, t);
        self.ticks += 1;
        self.normalizer
            .from_z(&self.ws.output()[t * n_x..(t + 1) * n_x])
    }
}

/// The network's own rollout from `x0` (physical) under `p`: `steps`
/// predictions, each fed back as the next input, so the model imagines a
/// whole run with no robot. Returns `x_1 .. x_steps`.
pub fn rollout(
    engine: &Engine,
    normalizer: &Normalizer,
    x0: &[f64],
    p: &[f64],
    steps: usize,
) -> Vec<Vec<f64>> {
    let mut policy = Policy::new(engine, normalizer.clone());
    let mut x = x0.to_vec();
    (0..steps)
        .map(|_| {
            x = policy.step(engine, &x, p);
            x.clone()
        })
        .collect()
}
