//! The task-progress guard of the offline update: a `p` whose own rollout
//! (the network imagining the run from the window's first row, see
//! [`rollout`]) moves the joints less far than the demonstrations did is
//! refused, and the update keeps its start (the best demonstrated `p_k`, or
//! `p = 0`). Minimising a style cost on a recorded window can
//! walk `p` to where the arm stops short of the task: the slowest, weakest
//! corner of the style space, where the demonstrations themselves only just
//! arrive.

use serde::{Deserialize, Serialize};

use crate::episode::Episode;
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;
use crate::model::rollout::rollout;

/// How far the joints must travel under a candidate `p`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReachGuard {
    /// Indices in `x` of the joint angles.
    pub joints: Vec<usize>,
    /// The least Euclidean distance [rad] from the first row's joint angles
    /// to the rollout's last ones.
    pub min_travel_rad: f64,
}

impl ReachGuard {
    /// The guard of `demos`: the shortest joint travel of any demonstration
    /// (first tick to last), less `slack` of it (0.05: 5%). `None` without
    /// joints or demonstrations, or when no demonstration moves.
    pub fn from_demos(demos: &[Episode], joints: &[usize], slack: f64) -> Option<Self> {
        if joints.is_empty() {
            return None;
        }
        let least = demos
            .iter()
            .filter(|d| d.len() >= 2)
            .map(|d| travel(joints, &d.x(0), &d.x(d.len() - 1)))
            .fold(f64::INFINITY, f64::min);
        (least.is_finite() && least > 0.0).then(|| Self {
            joints: joints.to_vec(),
            min_travel_rad: least * (1.0 - slack.clamp(0.0, 1.0)),
        })
    }

    /// The joint travel of the network's rollout of `steps` ticks from `x0`
    /// under `p` [rad].
    pub fn travel_of(
        &self,
        engine: &Engine,
        norm: &Normalizer,
        x0: &[f64],
        p: &[f64],
        steps: usize,
    ) -> f64 {
        rollout(engine, norm, x0, p, steps)
            .last()
            .map_or(0.0, |x_end| travel(&self.joints, x0, x_end))
    }

    /// Whether `p` goes the distance from `x0` in `steps` ticks.
    pub fn admits(
        &self,
        engine: &Engine,
        norm: &Normalizer,
        x0: &[f64],
        p: &[f64],
        steps: usize,
    ) -> bool {
        self.travel_of(engine, norm, x0, p, steps) >= self.min_travel_rad
    }
}

/// Distance between the joint angles of `a` and `b` [rad].
fn travel(joints: &[usize], a: &[f64], b: &[f64]) -> f64 {
    joints
        .iter()
        .map(|&j| {
            let d = b.get(j).copied().unwrap_or(0.0) - a.get(j).copied().unwrap_or(0.0);
            d * d
        })
        .sum::<f64>()
        .sqrt()
}
