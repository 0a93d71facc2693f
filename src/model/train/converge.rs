//! Converged training with the paper's method unchanged (its network, loss
//! and Adam): a run keeps the weights of its best epoch rather than its last,
//! cuts the learning rate when the loss stops falling (reduce-on-plateau),
//! and stops once it has converged, with `epochs` only the upper bound.

/// The lowest finite loss of `loss_history` and its epoch (1-based), or
/// `None` without one: what a finished run's weights give, since a run ends
/// at its best epoch.
pub fn best_epoch(loss_history: &[f64]) -> Option<(f64, usize)> {
    loss_history
        .iter()
        .enumerate()
        .filter(|(_, l)| l.is_finite())
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(i, &l)| (l, i + 1))
}

/// Reduce-on-plateau: after `patience` epochs in which the best loss did not
/// fall by `min_rel_gain` (relative), the learning rate is multiplied by
/// `factor`; at the plateau after `max_cuts` cuts the run has converged and
/// stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plateau {
    /// Epochs without a real gain before a cut.
    pub patience: usize,
    /// What a cut multiplies the learning rate by.
    pub factor: f32,
    /// The relative fall of the best loss that counts as a gain.
    pub min_rel_gain: f64,
    /// Cuts before the run may stop at a plateau.
    pub max_cuts: usize,
}

impl Default for Plateau {
    /// 200 epochs of patience, halving, a 1% gain, four cuts (to 1/16 of the
    /// starting rate). Set a priori, not tuned on any seed: Adam at a
    /// constant 1e-3 oscillates by a factor of several over hundreds of
    /// epochs at the end of a run, and four halvings bring the step well
    /// under that.
    fn default() -> Self {
        Self {
            patience: 200,
            factor: 0.5,
            min_rel_gain: 0.01,
            max_cuts: 4,
        }
    }
}

/// What the schedule asks after an epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Schedule {
    /// Go on at the same rate.
    Continue,
    /// Multiply the learning rate by the plateau's factor and go on.
    Cut,
    /// Converged: stop.
    Stop,
}

/// Where a run stands on its way to convergence: its best epoch's loss and
/// weights, and the plateau bookkeeping.
#[derive(Debug, Clone)]
pub struct Convergence {
    /// The lowest loss seen (at the weights before that epoch's step).
    pub best_loss: f64,
    /// The epoch (1-based) of that loss; 0 before any.
    pub best_epoch: usize,
    /// Learning-rate cuts so far.
    pub cuts: usize,
    /// The run stopped because it converged.
    pub converged: bool,
    best_params: Vec<f32>,
    best_pb: Vec<f32>,
    reference: f64,
    since_gain: usize,
}

impl Default for Convergence {
    fn default() -> Self {
        Self {
            best_loss: f64::INFINITY,
            best_epoch: 0,
            cuts: 0,
            converged: false,
            best_params: Vec::new(),
            best_pb: Vec::new(),
            reference: f64::INFINITY,
            since_gain: 0,
        }
    }
}

impl Convergence {
    /// Epoch `epoch`'s `loss`, measured at `params` and `pb` (before its
    /// step): kept if it is the best so far.
    pub fn observe(&mut self, epoch: usize, loss: f64, params: &[f32], pb: &[f32]) {
        if loss.is_finite() && loss < self.best_loss {
            self.best_loss = loss;
            self.best_epoch = epoch;
            self.best_params.clear();
            self.best_params.extend_from_slice(params);
            self.best_pb.clear();
            self.best_pb.extend_from_slice(pb);
        }
    }

    /// What `plateau` asks after the epoch just observed.
    pub fn schedule(&mut self, plateau: &Plateau) -> Schedule {
        if self.best_loss < self.reference * (1.0 - plateau.min_rel_gain) {
            self.reference = self.best_loss;
            self.since_gain = 0;
            return Schedule::Continue;
        }
        self.since_gain += 1;
        if self.since_gain < plateau.patience.max(1) {
            return Schedule::Continue;
        }
        self.since_gain = 0;
        self.reference = self.best_loss;
        if self.cuts >= plateau.max_cuts {
            self.converged = true;
            return Schedule::Stop;
        }
        self.cuts += 1;
        Schedule::Cut
    }

    /// The best epoch's weights and `p_k`, if any epoch was observed.
    pub fn best(&self) -> Option<(&[f32], &[f32])> {
        (self.best_epoch > 0).then_some((&self.best_params[..], &self.best_pb[..]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_epoch_is_kept_not_the_last() {
        let mut c = Convergence::default();
        for (epoch, (loss, w)) in [(3.0, 1.0), (1.0, 2.0), (2.0, 3.0)].into_iter().enumerate() {
            c.observe(epoch + 1, loss, &[w as f32], &[w as f32 * 10.0]);
        }
        assert_eq!((c.best_loss, c.best_epoch), (1.0, 2));
        assert_eq!(c.best(), Some((&[2.0f32][..], &[20.0f32][..])));
        assert_eq!(Convergence::default().best(), None);
        // A NaN loss is never the best.
        c.observe(4, f64::NAN, &[9.0], &[9.0]);
        assert_eq!(c.best_epoch, 2);
    }

    #[test]
    fn a_plateau_cuts_then_stops() {
        let plateau = Plateau {
            patience: 3,
            factor: 0.5,
            min_rel_gain: 0.1,
            max_cuts: 1,
        };
        let mut c = Convergence::default();
        let mut asked = Vec::new();
        // Falling fast, then gains under 10% only.
        let losses = [10.0, 5.0, 2.0, 1.95, 1.9, 1.85, 1.84, 1.83, 1.82, 1.81];
        for (e, &l) in losses.iter().enumerate() {
            c.observe(e + 1, l, &[0.0], &[0.0]);
            asked.push(c.schedule(&plateau));
        }
        use Schedule::{Continue as C, Cut, Stop};
        assert_eq!(asked, [C, C, C, C, C, Cut, C, C, Stop, C]);
        assert!(c.converged);
        assert_eq!(c.cuts, 1);
        // A real gain resets the patience.
        let mut c = Convergence::default();
        for (e, l) in [4.0, 3.9, 3.85, 2.0, 1.99, 1.98].into_iter().enumerate() {
            c.observe(e + 1, l, &[0.0], &[0.0]);
            assert_eq!(c.schedule(&plateau), C, "epoch {}", e + 1);
        }
    }
}
