//! Warm-started retraining: when episodes are added to (or removed from) the
//! data set a checkpoint was trained on, training goes on from the
//! checkpoint's weights and `p_k` instead of starting over.
//!
//! - Kept episodes keep their `p_k`; removed episodes' `p_k` are dropped.
//! - A new episode's `p_k` starts at whichever of the kept `p_k` (or the
//!   origin) predicts it best under the checkpoint's weights (teacher-forced
//!   loss), then the new `p_k` are fitted for [`PB_FIT_STEPS`] Adam steps,
//!   together as one batch, with the weights frozen, so the joint run starts
//!   near its optimum.
//! - The normaliser is kept, unless a new episode lies more than [`FAR_Z`]
//!   standard deviations outside it: then it is refitted to the whole data
//!   set, and the first and last layers are rewritten ([`renormalize`]) so
//!   that the network computes exactly what it did, in the new z-scores; the
//!   run goes on warm ([`WarmStart::refit`] says where the data lay).
//! - The joint run keeps the checkpoint's Adam moments for the weights, runs
//!   at [`WARM_LR_SCALE`] of a fresh run's rate, and has converged once its
//!   loss is back at the checkpoint's best (the level the model had reached
//!   on the earlier data), or at the shorter [`Plateau::warm`], whichever
//!   comes first.

use super::{Adam, Plateau, Shard, TrainConfig, Trainer};
use crate::episode::Episode;
use crate::model::checkpoint::Checkpoint;
use crate::model::dataset::{fit_normalizer, Batch};
use crate::model::engine::{Engine, Params};
use crate::model::norm::Normalizer;
use crate::model::rnnpb::RnnpbConfig;

/// How far a new episode's value may lie from the checkpoint's channel mean,
/// in the checkpoint's standard deviations, before the normaliser is
/// refitted (and the weights rewritten to match).
pub const FAR_Z: f64 = 6.0;

/// Adam steps that fit a new episode's `p_k` alone before the joint run.
pub const PB_FIT_STEPS: usize = 300;

/// Learning rate of that fit (`p` is of order one).
pub const PB_FIT_LR: f32 = 1e-2;

/// The joint run's learning rate, as a share of a fresh run's. A warm run
/// starts at a minimum, and Adam at the fresh rate knocked it out of it
/// (after one added episode, a best loss 12 times the checkpoint's when the
/// plateau stopped the run, and a replay 51 N off its demonstration); at
/// half the rate 11 of 12 measured warm runs replayed as well or better
/// (`kata bench retrain`; README, "warm rate", has the figures).
pub const WARM_LR_SCALE: f32 = 0.5;

/// How a training run started.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStart {
    /// From scratch: seeded weights, every `p_k = 0`.
    Fresh,
    /// Resumed: the same data set, from an intermediate checkpoint.
    Resumed,
    /// Warm: from a checkpoint of an earlier data set.
    Warm(WarmStart),
    /// From scratch although a checkpoint was there, for this reason.
    Cold(ColdStart),
}

impl std::fmt::Display for RunStart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunStart::Fresh => write!(f, "from scratch"),
            RunStart::Resumed => write!(f, "resumed"),
            RunStart::Warm(w) => write!(f, "{w}"),
            RunStart::Cold(why) => write!(f, "from scratch: {why}"),
        }
    }
}

/// Where a new episode's `p_k` started, before its fit.
#[derive(Debug, Clone, PartialEq)]
pub enum PbStart {
    /// At this kept episode's `p_k` (the one that predicted it best).
    Neighbour(String),
    /// At the origin.
    Origin,
}

/// What a warm start kept, added and dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct WarmStart {
    /// Episodes that kept their `p_k`.
    pub kept: Vec<String>,
    /// New episodes, with where each one's `p_k` started.
    pub added: Vec<(String, PbStart)>,
    /// The checkpoint's episodes no longer in the data set (`p_k` dropped).
    pub dropped: Vec<String>,
    /// Why the normaliser was refitted, when it was.
    pub refit: Option<Refit>,
}

/// New data far outside the checkpoint's normaliser: the first value found
/// more than [`FAR_Z`] standard deviations from a channel's mean.
#[derive(Debug, Clone, PartialEq)]
pub struct Refit {
    /// The episode.
    pub episode: String,
    /// The channel (state then command, profile order).
    pub channel: usize,
    /// How far, in the checkpoint's standard deviations.
    pub z: f64,
}

impl std::fmt::Display for WarmStart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "warm: {} p_k kept, {} new, {} dropped",
            self.kept.len(),
            self.added.len(),
            self.dropped.len()
        )?;
        for (id, from) in &self.added {
            match from {
                PbStart::Neighbour(n) => write!(f, "; {id} from {n}'s p")?,
                PbStart::Origin => write!(f, "; {id} from p = 0")?,
            }
        }
        if let Some(r) = &self.refit {
            write!(
                f,
                "; normaliser refitted ({} has channel {} at {:.1} standard deviations), \
                 the weights rewritten to compute the same",
                r.episode, r.channel, r.z
            )?;
        }
        Ok(())
    }
}

/// Why a retrain starts from scratch although a checkpoint is there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ColdStart {
    /// The checkpoint was trained for another profile (or another version of it).
    #[error("the checkpoint was trained for profile `{trained}` ({trained_hash}), not this one")]
    OtherProfile {
        /// Its profile's name.
        trained: String,
        /// That profile's hash.
        trained_hash: String,
    },
    /// The checkpoint's network does not fit the data (channels or `N_p`).
    #[error("the checkpoint's network takes {saved}, the data needs {now}")]
    Network {
        /// What the checkpoint's network takes.
        saved: String,
        /// What the data and settings need.
        now: String,
    },
    /// None of the checkpoint's episodes is in the data set.
    #[error("none of the checkpoint's episodes is in the data set")]
    NothingKept,
    /// The checkpoint came with an autoencoder, which retrains on the new
    /// frames (so every latent changes).
    #[error("the autoencoder retrains on the new frames, so every latent changes")]
    Camera,
}

impl Plateau {
    /// The plateau of a warm run: 50 epochs of patience, halving, a 1% gain,
    /// two cuts. A warm run starts near a minimum, so it needs the full
    /// run's long patience no more than its four cuts.
    pub fn warm() -> Self {
        Self {
            patience: 50,
            factor: 0.5,
            min_rel_gain: 0.01,
            max_cuts: 2,
        }
    }
}

fn describe(c: &RnnpbConfig) -> String {
    format!(
        "{} state + {} command channels and N_p = {}",
        c.n_state, c.n_command, c.n_pb
    )
}

/// Mean squared error of a few episodes under `engine` with their `p` (flat,
/// episode-major), and its `p` gradient: one shard, the weights frozen.
struct EpisodeSet {
    shard: Shard,
    count: f32,
    pb_dim: usize,
}

impl EpisodeSet {
    fn new(
        engine: &Engine,
        episodes: &[Episode],
        norm: &crate::model::norm::Normalizer,
        pb_dim: usize,
    ) -> Self {
        let batch = Batch::new(episodes, norm);
        let count = batch.n_valid_entries().max(1) as f32;
        Self {
            shard: Shard {
                first: 0,
                ws: engine.workspace(batch.batch, batch.steps),
                batch,
                grads: vec![0.0; engine.params.data.len()],
            },
            count,
            pb_dim,
        }
    }

    fn loss_and_grad(&mut self, engine: &Engine, pb: &[f32]) -> (f64, Vec<f32>) {
        self.shard
            .loss_and_grads(engine, pb, self.pb_dim, self.count, None, None)
    }
}

/// The new `episodes`' starting `p`: for each, the best of `candidates`
/// (named) on its own loss; then all of them fitted together as one batch,
/// the weights frozen (a step on one episode alone costs most of what a step
/// on several does: the recurrence over the ticks dominates); each ends at
/// whichever of its start and its fitted `p` predicts it better. Returns
/// each `p` and where it began, in order.
fn fit_new_pbs(
    engine: &Engine,
    episodes: &[Episode],
    norm: &crate::model::norm::Normalizer,
    candidates: &[(PbStart, Vec<f32>)],
    pb_dim: usize,
) -> Vec<(Vec<f32>, PbStart)> {
    if episodes.is_empty() {
        return Vec::new();
    }
    let mut singles: Vec<EpisodeSet> = episodes
        .iter()
        .map(|e| EpisodeSet::new(engine, std::slice::from_ref(e), norm, pb_dim))
        .collect();
    let starts: Vec<(f64, Vec<f32>, PbStart)> = singles
        .iter_mut()
        .map(|one| {
            let mut best = (f64::INFINITY, vec![0.0; pb_dim], PbStart::Origin);
            for (name, p) in candidates {
                let (loss, _) = one.loss_and_grad(engine, p);
                if loss < best.0 {
                    best = (loss, p.clone(), name.clone());
                }
            }
            best
        })
        .collect();
    let mut all = EpisodeSet::new(engine, episodes, norm, pb_dim);
    let mut p: Vec<f32> = starts.iter().flat_map(|(_, s, _)| s.clone()).collect();
    let (mut best_loss, mut best_p) = (f64::INFINITY, p.clone());
    let mut adam = Adam::new(p.len(), PB_FIT_LR);
    for _ in 0..PB_FIT_STEPS {
        let (loss, g) = all.loss_and_grad(engine, &p);
        if loss.is_finite() && loss < best_loss {
            best_loss = loss;
            best_p.copy_from_slice(&p);
        }
        adam.update(&mut p, &g);
    }
    starts
        .into_iter()
        .zip(singles.iter_mut())
        .zip(best_p.chunks(pb_dim.max(1)))
        .map(|(((start_loss, start, from), one), fitted)| {
            let (loss, _) = one.loss_and_grad(engine, fitted);
            let p = if loss.is_finite() && loss < start_loss {
                fitted.to_vec()
            } else {
                start
            };
            (p, from)
        })
        .collect()
}

impl Trainer {
    /// A warm run on `episodes` (each of `n_state` + command channels) from
    /// `ckpt`, trained on an earlier data set for the profile whose hash is
    /// `profile_hash`; see the module's notes. The run's `start` says what it
    /// kept, added and dropped. `config.lr` is a fresh run's rate (the run
    /// takes [`WARM_LR_SCALE`] of it);
    /// `config.plateau`, when set, becomes [`Plateau::warm`].
    pub fn warm(
        ckpt: &Checkpoint,
        profile_hash: &str,
        episodes: &[Episode],
        n_state: usize,
        config: TrainConfig,
    ) -> Result<Self, ColdStart> {
        if ckpt.meta.profile_hash != profile_hash {
            return Err(ColdStart::OtherProfile {
                trained: ckpt.meta.profile_name.clone(),
                trained_hash: ckpt.meta.profile_hash.clone(),
            });
        }
        if ckpt.vision.is_some() {
            return Err(ColdStart::Camera);
        }
        let norm = &ckpt.meta.normalizer;
        let n_x = episodes
            .iter()
            .find(|e| !e.is_empty())
            .map_or(norm.len(), |e| e.x(0).len());
        let want = RnnpbConfig::paper(n_state, n_x.saturating_sub(n_state), config.pb_dim);
        let saved = &ckpt.params.config;
        if *saved != want || norm.len() != n_x {
            return Err(ColdStart::Network {
                saved: describe(saved),
                now: describe(&want),
            });
        }
        let old: Vec<(&str, Vec<f32>)> = ckpt
            .meta
            .pb
            .iter()
            .map(|e| {
                (
                    e.episode_id.as_str(),
                    e.p.iter().map(|&v| v as f32).collect(),
                )
            })
            .collect();
        let old_p = |id: &str| old.iter().find(|(o, _)| *o == id).map(|(_, p)| p);
        let kept: Vec<String> = episodes
            .iter()
            .filter(|e| old_p(&e.id).is_some())
            .map(|e| e.id.clone())
            .collect();
        if kept.is_empty() {
            return Err(ColdStart::NothingKept);
        }
        let refit = far_off(episodes.iter().filter(|e| old_p(&e.id).is_none()), norm);
        let (params, norm) = match &refit {
            None => (ckpt.params.clone(), norm.clone()),
            Some(_) => {
                let new = fit_normalizer(episodes);
                let mut params = ckpt.params.clone();
                renormalize(&mut params, norm, &new);
                (params, new)
            }
        };
        let norm = &norm;
        let engine = Engine::new(params.clone());
        let mut candidates: Vec<(PbStart, Vec<f32>)> = kept
            .iter()
            .filter_map(|id| Some((PbStart::Neighbour(id.clone()), old_p(id)?.clone())))
            .collect();
        candidates.push((PbStart::Origin, vec![0.0; config.pb_dim]));
        let new_episodes: Vec<Episode> = episodes
            .iter()
            .filter(|e| old_p(&e.id).is_none())
            .cloned()
            .collect();
        let mut fitted =
            fit_new_pbs(&engine, &new_episodes, norm, &candidates, config.pb_dim).into_iter();
        let mut pb = Vec::with_capacity(episodes.len() * config.pb_dim);
        let mut added = Vec::new();
        for e in episodes {
            match old_p(&e.id) {
                Some(p) => pb.extend_from_slice(p),
                None => {
                    let (p, from) = fitted
                        .next()
                        .unwrap_or_else(|| (vec![0.0; config.pb_dim], PbStart::Origin));
                    pb.extend_from_slice(&p);
                    added.push((e.id.clone(), from));
                }
            }
        }
        let dropped = old
            .iter()
            .filter(|(id, _)| !episodes.iter().any(|e| e.id == *id))
            .map(|(id, _)| id.to_string())
            .collect();
        let config = TrainConfig {
            plateau: config.plateau.map(|_| Plateau::warm()),
            lr: config.lr * WARM_LR_SCALE,
            ..config
        };
        // The level the model had reached on the earlier data, in this
        // run's z-scores: the kept episodes' loss when the normaliser changed.
        let target_loss = match &refit {
            None => ckpt.meta.best_loss().map(|(loss, _)| loss),
            Some(_) => {
                let kept_episodes: Vec<Episode> = episodes
                    .iter()
                    .filter(|e| old_p(&e.id).is_some())
                    .cloned()
                    .collect();
                let kept_pb: Vec<f32> = kept_episodes
                    .iter()
                    .filter_map(|e| old_p(&e.id))
                    .flatten()
                    .copied()
                    .collect();
                let mut probe = Self::with_state(
                    &kept_episodes,
                    params.clone(),
                    kept_pb,
                    norm.clone(),
                    config.clone(),
                );
                Some(probe.loss()).filter(|l| l.is_finite())
            }
        };
        let mut t = Self::with_state(episodes, params, pb, norm.clone(), config.clone());
        t.target_loss = target_loss;
        // Adam's moments belong to the weights as they were written; a
        // rewritten first and last layer starts them over.
        if let Some(a) = ckpt
            .adam
            .as_ref()
            .filter(|a| a.m.len() == t.adam.m.len() && refit.is_none())
        {
            (t.adam.step, t.adam.m, t.adam.v) = (a.step, a.m.clone(), a.v.clone());
        }
        t.start = RunStart::Warm(WarmStart {
            kept,
            added,
            dropped,
            refit,
        });
        Ok(t)
    }

    /// [`Self::warm`] where the checkpoint fits, else a fresh run whose
    /// `start` says why not: what `kata train` and the station do.
    pub fn warm_or_fresh(
        ckpt: &Checkpoint,
        profile_hash: &str,
        episodes: &[Episode],
        n_state: usize,
        config: TrainConfig,
    ) -> Self {
        Self::warm(ckpt, profile_hash, episodes, n_state, config.clone()).unwrap_or_else(|why| {
            let mut t = Self::new(episodes, n_state, config);
            t.start = RunStart::Cold(why);
            t
        })
    }
}

/// The first value of `new` episodes more than [`FAR_Z`] standard
/// deviations from `norm`'s channel mean, if any.
fn far_off<'a>(new: impl Iterator<Item = &'a Episode>, norm: &Normalizer) -> Option<Refit> {
    for e in new {
        for t in 0..e.len() {
            for (c, x) in e.x(t).iter().enumerate() {
                let z = (x - norm.mean[c]) / norm.std[c];
                if z.abs() > FAR_Z {
                    return Some(Refit {
                        episode: e.id.clone(),
                        channel: c,
                        z,
                    });
                }
            }
        }
    }
    None
}

/// Rewrite `params`, trained on z-scores of `old`, to compute the same
/// physical predictions on z-scores of `new`. The input `z_old = a z_new +
/// c` (per channel, `a = std_new / std_old`, `c = (mean_new - mean_old) /
/// std_old`) folds into the first layer's `x` columns and bias; the output
/// `z_new = (std_old z_old + mean_old - mean_new) / std_new` folds into the
/// last (linear) layer's rows and bias. The `p` columns are untouched.
pub fn renormalize(params: &mut Params, old: &Normalizer, new: &Normalizer) {
    let cfg = params.config.clone();
    let n_x = cfg.n_x();
    let n_in = cfg.n_in();
    let (w_in, b_in) = if cfg.pre.is_empty() {
        (
            "lstm.0.weight_ih_l0".to_string(),
            "lstm.0.bias_ih_l0".to_string(),
        )
    } else {
        ("pre.0.weight".to_string(), "pre.0.bias".to_string())
    };
    let a: Vec<f64> = (0..n_x).map(|i| new.std[i] / old.std[i]).collect();
    let c: Vec<f64> = (0..n_x)
        .map(|i| (new.mean[i] - old.mean[i]) / old.std[i])
        .collect();
    let mut shift = Vec::new();
    if let Some(w) = params.tensor_mut(&w_in) {
        for row in w.chunks_mut(n_in) {
            let mut s = 0.0;
            for i in 0..n_x {
                s += row[i] as f64 * c[i];
                row[i] = (row[i] as f64 * a[i]) as f32;
            }
            shift.push(s);
        }
    }
    if let Some(b) = params.tensor_mut(&b_in) {
        for (v, s) in b.iter_mut().zip(&shift) {
            *v = (*v as f64 + s) as f32;
        }
    }
    let last = cfg.post.len();
    let scale: Vec<f64> = (0..n_x).map(|i| old.std[i] / new.std[i]).collect();
    if let Some(w) = params.tensor_mut(&format!("post.{last}.weight")) {
        let width = w.len() / n_x.max(1);
        for (i, row) in w.chunks_mut(width.max(1)).enumerate() {
            for v in row {
                *v = (*v as f64 * scale[i]) as f32;
            }
        }
    }
    if let Some(b) = params.tensor_mut(&format!("post.{last}.bias")) {
        for (i, v) in b.iter_mut().enumerate() {
            *v = ((*v as f64 * old.std[i] + old.mean[i] - new.mean[i]) / new.std[i]) as f32;
        }
    }
}

#[cfg(test)]
mod tests;
