//! The task-progress guard of the PB update: a `p` whose own rollout (the
//! network imagining the run from its first row, see [`rollout`]) moves the
//! task's channels less far than the demonstrations did is refused. The
//! offline update then keeps its start (the best demonstrated `p_k`, or
//! `p = 0`), the online one the `p` before the step. Minimising a style cost
//! can walk `p` to where the arm stops short of the task: the slowest,
//! weakest corner of the style space, where the demonstrations themselves
//! only just arrive, or a `p` under which the arm hardly lifts (the least
//! tension of all).

use serde::{Deserialize, Serialize};

use crate::episode::Episode;
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;
use crate::model::rollout::rollout;
use crate::profile::{RobotProfile, SignalKind};

/// kata's default slack of the reach guard: a `p` must move the task's
/// channels at least 95% as far as the demonstration that moved them least.
pub const REACH_SLACK: f64 = 0.05;

/// The channels of `x` whose travel is a task's progress on `profile`: its
/// joint angles (states or commands), or, where `x` has none, its muscle
/// lengths (a state of camera latent and tensions leaves only the
/// commanded lengths).
pub fn task_channels(profile: &RobotProfile) -> Vec<usize> {
    let joints = profile.x_indices_of_kind(SignalKind::JointAngle);
    if joints.is_empty() {
        profile.x_indices_of_kind(SignalKind::MuscleLength)
    } else {
        joints
    }
}

/// How far `channels` travel in `episode`, measured as `travel` says, in
/// the channels' units (0 for an episode under two ticks).
pub fn episode_travel(episode: &Episode, channels: &[usize], travel: Travel) -> f64 {
    if episode.len() < 2 {
        return 0.0;
    }
    let first = episode.x(0);
    let rows = (1..episode.len()).map(|t| episode.x(t));
    travel_of_rows(channels, travel, &first, rows)
}

/// How far a run goes: how the guard measures travel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Travel {
    /// From the first row to the last: a reach that ends at its target.
    #[default]
    End,
    /// The farthest any row gets from the first: a task that goes out and
    /// comes back home (a hand that closes a lid and withdraws).
    Farthest,
}

/// How far the task's channels must travel under a candidate `p`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReachGuard {
    /// Indices in `x` of the channels whose travel is the task's progress:
    /// the joint angles, or the commands where the state has none
    /// (muscle target lengths).
    #[serde(alias = "joints")]
    pub channels: Vec<usize>,
    /// The least Euclidean distance the channels must travel, in their own
    /// units (rad for joints, m for muscle lengths).
    #[serde(alias = "min_travel_rad")]
    pub min_travel: f64,
    /// How the travel is measured.
    #[serde(default)]
    pub travel: Travel,
}

impl ReachGuard {
    /// The guard of `demos`: the shortest travel of `channels` in any
    /// demonstration, measured as `travel` says, less `slack` of it (0.05:
    /// 5%). `None` without channels or demonstrations, or when no
    /// demonstration moves.
    pub fn from_demos(
        demos: &[Episode],
        channels: &[usize],
        slack: f64,
        travel: Travel,
    ) -> Option<Self> {
        let travels = demos
            .iter()
            .filter(|d| d.len() >= 2)
            .map(|d| episode_travel(d, channels, travel));
        Self::from_travels(travels, channels, slack, travel)
    }

    /// The guard of demonstrations whose travels were measured already (as
    /// a checkpoint records them): the shortest, less `slack` of it. `None`
    /// without channels or travels, or when none is above zero.
    pub fn from_travels(
        travels: impl IntoIterator<Item = f64>,
        channels: &[usize],
        slack: f64,
        travel: Travel,
    ) -> Option<Self> {
        if channels.is_empty() {
            return None;
        }
        let least = travels.into_iter().fold(f64::INFINITY, f64::min);
        (least.is_finite() && least > 0.0).then(|| Self {
            channels: channels.to_vec(),
            min_travel: least * (1.0 - slack.clamp(0.0, 1.0)),
            travel,
        })
    }

    /// The travel of the network's rollout of `steps` ticks from `x0` under
    /// `p`, in the channels' units.
    pub fn travel_of(
        &self,
        engine: &Engine,
        norm: &Normalizer,
        x0: &[f64],
        p: &[f64],
        steps: usize,
    ) -> f64 {
        let rows = rollout(engine, norm, x0, p, steps);
        travel_of_rows(&self.channels, self.travel, x0, rows)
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
        self.travel_of(engine, norm, x0, p, steps) >= self.min_travel
    }
}

/// The travel of `rows` (the ticks after `first`) as `travel` measures it.
fn travel_of_rows<R: AsRef<[f64]>>(
    channels: &[usize],
    travel: Travel,
    first: &[f64],
    rows: impl IntoIterator<Item = R>,
) -> f64 {
    let distances = rows
        .into_iter()
        .map(|row| distance(channels, first, row.as_ref()));
    match travel {
        Travel::End => distances.last().unwrap_or(0.0),
        Travel::Farthest => distances.fold(0.0, f64::max),
    }
}

/// Distance between the channels of `a` and `b`.
fn distance(channels: &[usize], a: &[f64], b: &[f64]) -> f64 {
    channels
        .iter()
        .map(|&j| {
            let d = b.get(j).copied().unwrap_or(0.0) - a.get(j).copied().unwrap_or(0.0);
            d * d
        })
        .sum::<f64>()
        .sqrt()
}
