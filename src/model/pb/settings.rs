//! The settings of a PB update: the paper's literal ones and kata's robust
//! ones, with the alphas chosen for them.

use super::reach::{task_channels, Travel, REACH_SLACK};
use super::{PbRegion, ReachGuard, StyleCost, StyleTerm};
use crate::episode::Episode;
use crate::profile::RobotProfile;

/// Settings of a PB update.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PbSettings {
    /// Learning rate of momentum SGD.
    pub lr: f64,
    /// Momentum `mu`.
    pub momentum: f64,
    /// Iterations of an offline update.
    pub iterations: usize,
    /// Whether term A (match the robot's dynamics) is on.
    pub term_a: bool,
    /// Term B's weighted style costs.
    pub style: Vec<StyleTerm>,
    /// Weight of `||p||_2`.
    pub lambda_p: f64,
    /// Divide term A by its value at the first iteration.
    pub scale_match: bool,
    /// Divide every style term by its value at the first iteration, so that
    /// an alpha is a weight on the relative change of its cost and means the
    /// same on every robot.
    pub scale_style: bool,
    /// Clip the gradient to this norm.
    pub max_grad_norm: Option<f64>,
    /// Keep `p` inside this region.
    pub region: Option<PbRegion>,
    /// Offline only: start from whichever of `p0` and these (normally the
    /// trained `p_k`) has the lowest loss.
    #[serde(default)]
    pub start_candidates: Vec<Vec<f64>>,
    /// Offline only: the least relative fall of the loss, from the start to
    /// the end of the iterations, for which `p` leaves its start; below it
    /// `p` stays at the start (a demonstrated style, with start candidates).
    /// A gain that small is within the model's error, and walking for it can
    /// carry `p` over a cliff of the PB space that the model's rollout only
    /// sees later than the robot does. `None`: always take the end.
    #[serde(default)]
    pub min_gain: Option<f64>,
    /// Refuse a `p` whose rollout moves the task's channels less far than
    /// the demonstrations did ([`ReachGuard`]): the offline update rolls out
    /// from the window's first row and then keeps its start; the online one
    /// from the run's first row, for [`PbSettings::task_ticks`] (or the
    /// window), and then keeps the `p` before the step. `None`: no such
    /// check.
    #[serde(default)]
    pub reach: Option<ReachGuard>,
    /// Offline only: end at the iterate with the lowest loss (the start, each
    /// step's `p`, the last) rather than at the last. Momentum SGD with the
    /// paper's rate can keep a velocity of up to `lr * max_grad_norm / (1 -
    /// momentum)` per iteration, as wide as the whole PB space of a trained
    /// model, so where the last iterate lands is close to chance.
    #[serde(default)]
    pub keep_best_iterate: bool,
    /// Term A leaves out the state channels that a style term with a
    /// non-zero alpha targets, when every channel the style terms target is
    /// a state channel. A style cost is there to move its signals away from
    /// how the window's style moved them, so matching those signals to the
    /// window mistakes a change of style for a change of the robot: with a
    /// window recorded at a medium force style, term A over every state
    /// channel ranked the p_k by force style rather than by the robot's
    /// configuration, which the joint angle alone told apart (README, "Seed
    /// sweep"). A cost on a command (a length or joint velocity) moves every
    /// state through the robot, so then no state channel is free of the
    /// style and term A keeps them all, as it does when nothing would be
    /// left.
    #[serde(default)]
    pub match_unstyled: bool,
    /// The length of a whole task [ticks], a demonstration's (0: unknown,
    /// the window alone). A style cost on a state signal (tension) is then
    /// taken over the network's rollout from the window's first row to this
    /// length, not over the window alone: a posture costs tension for as
    /// long as it is held, so over a window at the start of a run a slow
    /// style, its arm still low, costs the less, and over the whole task
    /// the more (a tension-min update walked to the slow styles this way;
    /// README's PB update section). A velocity cost stays on the
    /// window: over a whole task every style that finishes it covers the
    /// same distance, and the rate during the motion is what tells them
    /// apart. The online update's reach guard rolls out this far as well.
    #[serde(default)]
    pub task_ticks: usize,
}

impl PbSettings {
    /// The paper's literal settings: lr 0.01, momentum 0.9, 30 iterations, raw terms.
    pub fn paper(term_a: bool, style: Vec<StyleTerm>) -> Self {
        Self {
            lr: 0.01,
            momentum: 0.9,
            iterations: 30,
            term_a,
            style,
            lambda_p: 0.0,
            scale_match: false,
            scale_style: false,
            max_grad_norm: None,
            region: None,
            start_candidates: Vec::new(),
            min_gain: None,
            reach: None,
            keep_best_iterate: false,
            match_unstyled: false,
            task_ticks: 0,
        }
    }
}

/// The magnitude of a style term's alpha under [`PbSettings::robust`]. With
/// every term scaled by its starting value, an alpha weighs the relative
/// change of its cost against the relative change of term A's mismatch: 6
/// for tension, 3 for the velocities. Chosen over seeds 0-2 of both of the
/// paper's simulated experiments (`examples/pb_sweep.rs`), when term A was
/// still raw; the same values serve both. Term A is scaled too since models
/// trained with input noise put its raw value on another scale, and the
/// experiment 1 checks fell from 8 to 3 of 10 seeds with it raw.
pub fn robust_alpha(cost: StyleCost) -> f64 {
    match cost {
        StyleCost::Tension => 6.0,
        StyleCost::Lvelocity | StyleCost::Jvelocity => 3.0,
    }
}

impl PbSettings {
    /// kata's robust settings: the paper's momentum SGD (lr 0.01, mu 0.9, 30
    /// iterations), every term, term A's mismatch and each style cost,
    /// divided by its value at the start (so an alpha weighs relative changes
    /// and means the same on every robot and every trained model), the
    /// gradient norm clipped to 10, the lowest-loss iterate kept, term A on
    /// the state channels no style term targets
    /// ([`PbSettings::match_unstyled`]), and `p` kept in `region` (normally
    /// [`PbRegion::hull`] of the trained `p_k` with no margin), where the
    /// network interpolates between demonstrated styles instead of
    /// extrapolating.
    pub fn robust(term_a: bool, style: Vec<StyleTerm>, region: Option<PbRegion>) -> Self {
        Self {
            scale_match: true,
            scale_style: true,
            max_grad_norm: Some(10.0),
            region,
            keep_best_iterate: true,
            match_unstyled: true,
            ..Self::paper(term_a, style)
        }
    }
}

impl PbSettings {
    /// kata's settings for an online update on `profile` after training on
    /// `demos`: [`Self::robust`] with term A, told a whole task's length
    /// (the demonstrations' mean, [`Self::task_ticks`]) and guarded by their
    /// reach ([`ReachGuard`] on [`task_channels`], the farthest travel, less
    /// [`REACH_SLACK`]). The experiments' online updates use it; the
    /// station's take the same two from the checkpoint.
    pub fn robust_online(
        style: Vec<StyleTerm>,
        region: Option<PbRegion>,
        demos: &[Episode],
        profile: &RobotProfile,
    ) -> Self {
        let task_ticks = demos.iter().map(Episode::len).sum::<usize>() / demos.len().max(1);
        let reach = ReachGuard::from_demos(
            demos,
            &task_channels(profile),
            REACH_SLACK,
            Travel::Farthest,
        );
        Self {
            task_ticks,
            reach,
            ..Self::robust(true, style, region)
        }
    }
}
