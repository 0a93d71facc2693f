//! Training: all episodes in one padded, masked batch, teacher forcing, mean
//! squared error over valid (transition, channel) entries (inputs with a
//! little Gaussian noise, [`DEFAULT_INPUT_NOISE_Z`]), Adam on the
//! weights and on every episode's `p_k`.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::dataset::{fit_normalizer, Batch};
pub use super::engine::Precision;
use super::engine::{Engine, MixedWeights, Params, Threads, Workspace};
use super::norm::Normalizer;
use super::rnnpb::RnnpbConfig;
use crate::episode::Episode;

mod converge;
mod warm;

pub use converge::{best_epoch, Convergence, Plateau, Schedule};
pub use warm::{renormalize, ColdStart, PbStart, Refit, RunStart, WarmStart, FAR_Z, PB_FIT_STEPS};

/// Default number of training epochs (one epoch = one Adam step on the whole batch).
pub const DEFAULT_EPOCHS: usize = 3000;

/// Default input noise of training [z-units]. With clean inputs (the
/// paper's teacher forcing) a network can read a demonstration's style from
/// its states after the first few ticks and leave `p_k` weakly tied to it,
/// so replaying a `p_k` from the common start can go to another style.
/// Noise on the inputs makes `p_k` the reliable carrier of the style and
/// trains the network on states a little off the demonstrations, as its own
/// closed loop visits. 0.1 was the first value tried, not tuned; README's
/// "Seed sweep" has what it changed on the paper's experiments.
pub const DEFAULT_INPUT_NOISE_Z: f32 = 0.1;

/// One epoch's input noise: its standard deviation and what seeds its draws.
#[derive(Debug, Clone, Copy)]
struct InputNoise {
    sigma_z: f32,
    seed: u64,
    epoch: u64,
}

impl InputNoise {
    /// The draws for episode `k` this epoch: the same whatever the shards,
    /// so a run is reproducible on any number of cores.
    fn for_episode(self, k: usize) -> NoiseDraw {
        use rand::SeedableRng;
        let mix = splitmix64(splitmix64(splitmix64(self.seed) ^ self.epoch) ^ k as u64);
        NoiseDraw {
            sigma_z: self.sigma_z,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(mix),
        }
    }
}

/// Gaussian draws of one episode in one epoch.
struct NoiseDraw {
    sigma_z: f32,
    rng: rand_chacha::ChaCha8Rng,
}

impl NoiseDraw {
    fn add_to(&mut self, x: &mut [f32]) {
        use rand_distr::Distribution;
        for v in x {
            let n: f32 = rand_distr::StandardNormal.sample(&mut self.rng);
            *v += self.sigma_z * n;
        }
    }
}

/// SplitMix64's finaliser: a well-mixed 64-bit hash of `x`.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Adam (PyTorch's, no weight decay) over one flat buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator guard.
    pub eps: f32,
    /// Steps taken so far.
    pub step: u64,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
}

impl Adam {
    /// Adam for `len` parameters with learning rate `lr` and PyTorch's defaults.
    pub fn new(len: usize, lr: f32) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            m: vec![0.0; len],
            v: vec![0.0; len],
        }
    }

    /// One update of `params` by `grads`.
    pub fn update(&mut self, params: &mut [f32], grads: &[f32]) {
        self.step += 1;
        let bc1 = 1.0 - self.beta1.powi(self.step as i32);
        let bc2 = 1.0 - self.beta2.powi(self.step as i32);
        let step_size = self.lr / bc1;
        let bc2_sqrt = bc2.sqrt();
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(self.m.iter_mut())
            .zip(self.v.iter_mut())
        {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step_size * *m / (v.sqrt() / bc2_sqrt + eps);
        }
    }
}

/// Settings of one training run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainConfig {
    /// Epochs to train in all.
    pub epochs: usize,
    /// Adam learning rate (weights and `p_k`).
    pub lr: f32,
    /// Seed of the weight initialisation.
    pub seed: u64,
    /// Dimension of `p`.
    pub pb_dim: usize,
    /// Threads (episode shards) to train on; `None` for every core.
    pub threads: Option<usize>,
    /// Reduce-on-plateau and stopping at convergence; `None`: the paper's
    /// constant rate for exactly `epochs`. Either way the run ends at its
    /// best epoch's weights.
    pub plateau: Option<Plateau>,
    /// Standard deviation, in z-units, of the Gaussian noise added to every
    /// input `x_t` (state and command) in training; the targets stay clean.
    /// 0: the paper's plain teacher forcing. See [`DEFAULT_INPUT_NOISE_Z`].
    pub input_noise_z: f32,
    /// Arithmetic of the large products: [`Precision::F32`] (the default
    /// and the reference) or [`Precision::Bf16`] (bf16 operands, f32
    /// accumulation, where the CPU has AVX-512 BF16; f32 where it lacks it).
    pub precision: Precision,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            epochs: DEFAULT_EPOCHS,
            lr: 1e-3,
            seed: 0,
            pb_dim: 2,
            threads: None,
            plateau: Some(Plateau::default()),
            input_noise_z: DEFAULT_INPUT_NOISE_Z,
            precision: Precision::F32,
        }
    }
}

/// Progress of a training run, reported once per epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainProgress {
    /// Epochs done.
    pub epoch: usize,
    /// Epochs in all.
    pub epochs: usize,
    /// Loss of the epoch just done (mean squared error in z-space).
    pub loss: f64,
    /// Wall time of this run so far [s].
    pub elapsed_s: f64,
    /// Estimated wall time left [s] (at most: a converged run stops early).
    pub eta_s: f64,
    /// The lowest loss so far.
    pub best_loss: f64,
    /// The weights' learning rate now (cut at plateaus).
    pub lr: f32,
}

/// A training run in progress: the network, every `p_k`, the optimisers.
#[derive(Debug, Clone)]
pub struct Trainer {
    /// The network being trained.
    pub engine: Engine,
    /// `p_k` of every episode, `[batch, pb_dim]` row-major.
    pub pb: Vec<f32>,
    /// Adam over the weights.
    pub adam: Adam,
    /// Adam over the `p_k`.
    pub adam_pb: Adam,
    /// Normalisation of `x`.
    pub normalizer: Normalizer,
    /// Loss of every epoch done so far.
    pub loss_history: Vec<f64>,
    /// Settings.
    pub config: TrainConfig,
    /// Ids of the episodes, in batch order.
    pub episode_ids: Vec<String>,
    /// The best epoch so far and the plateau bookkeeping.
    pub convergence: Convergence,
    /// How the run started (fresh, resumed, warm from an earlier data set).
    pub start: RunStart,
    /// A loss at which the run has converged, whatever the plateau says (a
    /// warm run: its checkpoint's best loss, the level the model had
    /// reached on the earlier data set).
    pub target_loss: Option<f64>,
    shards: Vec<Shard>,
    n_valid: usize,
    grads: Vec<f32>,
    /// The weights packed for the bf16 products, repacked every step.
    mixed: MixedWeights,
}

/// A contiguous group of episodes with its own workspace and weight
/// gradient, so groups train on separate cores without sharing anything
/// mutable (sequences are independent; only the weight gradients are summed).
#[derive(Debug, Clone)]
struct Shard {
    first: usize,
    batch: Batch,
    ws: Workspace,
    grads: Vec<f32>,
}

impl Shard {
    /// Sum of squared errors / `count`, the weight gradient into `self.grads`,
    /// and the gradient of this shard's `p_k`.
    fn loss_and_grads(
        &mut self,
        engine: &Engine,
        pb: &[f32],
        d: usize,
        count: f32,
        noise: Option<InputNoise>,
        mixed: Option<&MixedWeights>,
    ) -> (f64, Vec<f32>) {
        let (bsz, steps, n_x) = (self.batch.batch, self.batch.steps, self.batch.n_x);
        let n_in = n_x + d;
        for b in 0..bsz {
            let k = self.first + b;
            let mut draw = noise.map(|n| n.for_episode(k));
            for t in 0..steps {
                let row = t * bsz + b;
                let dst = &mut self.ws.x0[row * n_in..(row + 1) * n_in];
                dst[..n_x].copy_from_slice(&self.batch.z[row * n_x..(row + 1) * n_x]);
                if let Some(draw) = draw.as_mut() {
                    draw.add_to(&mut dst[..n_x]);
                }
                dst[n_x..].copy_from_slice(&pb[k * d..(k + 1) * d]);
            }
        }
        engine.forward_seq_mixed(&mut self.ws, steps, mixed);
        self.ws.clear_output_grad();
        let mut sse = 0.0f64;
        let y = self.ws.output().to_vec();
        let dy = self.ws.d_output_mut();
        for b in 0..bsz {
            for t in 0..self.batch.lengths[b].saturating_sub(1) {
                let row = t * bsz + b;
                let next = (row + bsz) * n_x;
                for c in 0..n_x {
                    let e = y[row * n_x + c] - self.batch.z[next + c];
                    sse += (e as f64) * (e as f64);
                    dy[row * n_x + c] = 2.0 * e / count;
                }
            }
        }
        self.grads.fill(0.0);
        engine.backward_seq_mixed(&mut self.ws, steps, Some(&mut self.grads), mixed);
        let mut g_pb = vec![0.0f32; bsz * d];
        for t in 0..steps {
            for b in 0..bsz {
                let row = t * bsz + b;
                for j in 0..d {
                    g_pb[b * d + j] += self.ws.dx0[row * n_in + n_x + j];
                }
            }
        }
        (sse / count as f64, g_pb)
    }
}

impl Trainer {
    /// Every episode's current `p_k`, one `N_p`-vector per episode.
    pub fn pks(&self) -> Vec<Vec<f64>> {
        let dim = self.config.pb_dim.max(1);
        self.pb
            .chunks(dim)
            .map(|c| c.iter().map(|&v| v as f64).collect())
            .collect()
    }

    /// A fresh run on `episodes` (each of `n_state` + `n_command` channels):
    /// seeded PyTorch-style weights, every `p_k = 0`.
    pub fn new(episodes: &[Episode], n_state: usize, config: TrainConfig) -> Self {
        let normalizer = fit_normalizer(episodes);
        let n_command = normalizer.len() - n_state;
        let net = RnnpbConfig::paper(n_state, n_command, config.pb_dim);
        let params = Params::init_pytorch(&net, config.seed);
        let pb = vec![0.0; episodes.len() * config.pb_dim];
        Self::with_state(episodes, params, pb, normalizer, config)
    }

    /// A run over given weights, `p_k` and normaliser (resuming).
    pub fn with_state(
        episodes: &[Episode],
        params: Params,
        pb: Vec<f32>,
        normalizer: Normalizer,
        config: TrainConfig,
    ) -> Self {
        let mut engine = Engine::new(params);
        let cores = config
            .threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        let n_shards = cores.clamp(1, episodes.len().max(1));
        if n_shards > 1 || config.precision == Precision::Bf16 {
            // Parallel over shards; each shard's products stay on its thread
            // (the bf16 products run on one thread, even with one shard).
            engine.threads = Threads::Single;
        }
        let n = engine.params.data.len();
        let per = episodes.len().div_ceil(n_shards).max(1);
        let shards: Vec<Shard> = episodes
            .chunks(per)
            .enumerate()
            .map(|(i, chunk)| {
                let batch = Batch::new(chunk, &normalizer);
                Shard {
                    first: i * per,
                    ws: engine.workspace(batch.batch, batch.steps),
                    batch,
                    grads: vec![0.0; n],
                }
            })
            .collect();
        let n_valid = shards.iter().map(|s| s.batch.n_valid_entries()).sum();
        Self {
            adam: Adam::new(n, config.lr),
            adam_pb: Adam::new(pb.len(), config.lr),
            grads: vec![0.0; n],
            pb,
            engine,
            normalizer,
            loss_history: Vec::new(),
            config,
            episode_ids: episodes.iter().map(|e| e.id.clone()).collect(),
            convergence: Convergence::default(),
            start: RunStart::Fresh,
            target_loss: None,
            shards,
            n_valid,
            mixed: MixedWeights::default(),
        }
    }

    /// Epochs done so far.
    pub fn epoch(&self) -> usize {
        self.loss_history.len()
    }

    /// `p_k` of episode `k`.
    pub fn pb_of(&self, k: usize) -> &[f32] {
        let d = self.config.pb_dim;
        &self.pb[k * d..(k + 1) * d]
    }

    /// Loss and gradients (weights into `self.grads`, `p_k` returned) at the
    /// current state, one thread per shard.
    fn loss_and_grads(&mut self) -> (f64, Vec<f32>) {
        let count = self.n_valid.max(1) as f32;
        let noise = (self.config.input_noise_z > 0.0).then(|| InputNoise {
            sigma_z: self.config.input_noise_z,
            seed: self.config.seed,
            epoch: self.epoch() as u64,
        });
        // f32 where the CPU lacks AVX-512 BF16 (`MixedWeights::pack` checks).
        self.mixed.pack(
            &self.engine.params,
            self.config.precision == Precision::Bf16,
        );
        let mixed = Some(&self.mixed);
        let (engine, pb, d) = (&self.engine, &self.pb, self.config.pb_dim);
        let results: Vec<(f64, Vec<f32>)> = if self.shards.len() == 1 {
            self.shards
                .iter_mut()
                .map(|sh| sh.loss_and_grads(engine, pb, d, count, noise, mixed))
                .collect()
        } else {
            std::thread::scope(|scope| {
                let handles: Vec<_> = self
                    .shards
                    .iter_mut()
                    .map(|sh| {
                        scope.spawn(move || sh.loss_and_grads(engine, pb, d, count, noise, mixed))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| {
                        h.join()
                            .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
                    })
                    .collect()
            })
        };
        self.grads.fill(0.0);
        for sh in &self.shards {
            for (g, s) in self.grads.iter_mut().zip(&sh.grads) {
                *g += s;
            }
        }
        let loss = results.iter().map(|(l, _)| l).sum();
        (loss, results.into_iter().flat_map(|(_, g)| g).collect())
    }

    /// The loss at the current weights, without a step.
    pub fn loss(&mut self) -> f64 {
        self.loss_and_grads().0
    }

    /// One epoch: forward, backward, one Adam step. Returns the epoch's loss
    /// (at the weights before the step, which are kept if it is the best).
    pub fn step(&mut self) -> f64 {
        let (loss, g_pb) = self.loss_and_grads();
        self.convergence
            .observe(self.epoch() + 1, loss, &self.engine.params.data, &self.pb);
        self.adam.update(&mut self.engine.params.data, &self.grads);
        self.adam_pb.update(&mut self.pb, &g_pb);
        self.loss_history.push(loss);
        loss
    }

    /// Loss, weight gradient and `p_k` gradient at the current state (no step).
    pub fn gradients(&mut self) -> (f64, Vec<f32>, Vec<f32>) {
        let (loss, g_pb) = self.loss_and_grads();
        (loss, self.grads.clone(), g_pb)
    }

    /// Train until `config.epochs` epochs are done, the plateau rule finds
    /// the run converged, or `cancel` is set. Calls `on_progress` after every
    /// epoch; its `false` also stops the run. A finished run ends at its best
    /// epoch's weights and `p_k`. Returns whether the run finished (rather
    /// than being stopped).
    pub fn run(
        &mut self,
        cancel: &AtomicBool,
        mut on_progress: impl FnMut(&Trainer, &TrainProgress) -> bool,
    ) -> bool {
        let start = Instant::now();
        let first = self.epoch();
        while self.epoch() < self.config.epochs && !self.convergence.converged {
            if cancel.load(Ordering::Relaxed) {
                return false;
            }
            let loss = self.step();
            if let Some(plateau) = &self.config.plateau {
                match self.convergence.schedule(plateau) {
                    Schedule::Continue | Schedule::Stop => {}
                    Schedule::Cut => {
                        self.adam.lr *= plateau.factor;
                        self.adam_pb.lr *= plateau.factor;
                    }
                }
            }
            if self
                .target_loss
                .is_some_and(|target| self.convergence.best_loss <= target)
            {
                self.convergence.converged = true;
            }
            let done_here = (self.epoch() - first) as f64;
            let elapsed_s = start.elapsed().as_secs_f64();
            let left = (self.config.epochs - self.epoch()) as f64;
            let progress = TrainProgress {
                epoch: self.epoch(),
                epochs: self.config.epochs,
                loss,
                elapsed_s,
                eta_s: elapsed_s / done_here * left,
                best_loss: self.convergence.best_loss,
                lr: self.adam.lr,
            };
            if !on_progress(self, &progress) {
                return false;
            }
        }
        self.restore_best();
        true
    }

    /// Put the best epoch's weights and `p_k` back (a finished run ends there).
    pub fn restore_best(&mut self) {
        if let Some((params, pb)) = self.convergence.best() {
            if params.len() == self.engine.params.data.len() && pb.len() == self.pb.len() {
                self.engine.params.data.copy_from_slice(params);
                self.pb.copy_from_slice(pb);
            }
        }
    }

    /// The loss of the weights a finished run ends with: its best epoch's.
    pub fn final_loss(&self) -> f64 {
        best_epoch(&self.loss_history).map_or(f64::INFINITY, |(l, _)| l)
    }
}

/// How a training run keeps its checkpoints: what they record, where the
/// intermediate ones go (every `every` epochs, so a stopped or killed run
/// can resume) and where the final one goes.
#[derive(Debug, Clone, Copy)]
pub struct CheckpointPlan<'a> {
    /// The episodes trained on, in batch order (their ids and labels go
    /// with each `p_k`).
    pub episodes: &'a [Episode],
    /// The robot profile's name.
    pub profile_name: &'a str,
    /// The robot profile's hash.
    pub profile_hash: &'a str,
    /// The profile's task channels ([`crate::model::pb::task_channels`]):
    /// how far they travel in each episode goes with its `p_k`.
    pub task_channels: &'a [usize],
    /// Epochs between intermediate checkpoints.
    pub every: usize,
    /// Where intermediate checkpoints go.
    pub intermediate: &'a Path,
    /// Where the final checkpoint goes.
    pub last: &'a Path,
    /// Wall time of the run before this one, when resuming [s].
    pub wall_before_s: f64,
    /// The autoencoder every checkpoint of the run holds (for a robot whose
    /// state is the camera latent).
    pub vision: Option<&'a super::checkpoint::VisionPart>,
}

/// How a checkpointed run ended.
#[derive(Debug, Clone)]
pub enum TrainOutcome {
    /// Done: the final checkpoint is written.
    Finished {
        /// What was written.
        checkpoint: Box<super::checkpoint::Checkpoint>,
        /// Wall time of the whole run, resumed parts included [s].
        wall_s: f64,
        /// How the run started.
        start: RunStart,
    },
    /// Stopped early; the last intermediate checkpoint stays.
    Cancelled,
}

impl Trainer {
    /// Train as [`Self::run`] does, writing checkpoints as `plan` says. The
    /// one training run with checkpoints, for `kata train` and the station.
    pub fn run_checkpointed(
        &mut self,
        plan: &CheckpointPlan<'_>,
        cancel: &AtomicBool,
        mut on_progress: impl FnMut(&Trainer, &TrainProgress),
    ) -> Result<TrainOutcome, super::checkpoint::CheckpointError> {
        let start = Instant::now();
        let every = plan.every.max(1);
        let wall = |start: &Instant| plan.wall_before_s + start.elapsed().as_secs_f64();
        let mut save_error = None;
        let finished = self.run(cancel, |t, p| {
            on_progress(t, p);
            if p.epoch.is_multiple_of(every) && p.epoch < p.epochs {
                let mut ckpt = t.to_checkpoint(
                    plan.episodes,
                    plan.profile_name,
                    plan.profile_hash,
                    plan.task_channels,
                    wall(&start),
                );
                ckpt.vision = plan.vision.cloned();
                if let Err(e) = ckpt.save(plan.intermediate) {
                    save_error = Some(e);
                    return false;
                }
            }
            true
        });
        if let Some(e) = save_error {
            return Err(e);
        }
        if !finished {
            return Ok(TrainOutcome::Cancelled);
        }
        let wall_s = wall(&start);
        let mut checkpoint = self.to_checkpoint(
            plan.episodes,
            plan.profile_name,
            plan.profile_hash,
            plan.task_channels,
            wall_s,
        );
        checkpoint.vision = plan.vision.cloned();
        checkpoint.save(plan.last)?;
        Ok(TrainOutcome::Finished {
            checkpoint: Box::new(checkpoint),
            wall_s,
            start: self.start.clone(),
        })
    }

    /// A checkpoint of the run as it stands (weights, `p_k`, Adam state,
    /// history), each `p_k` with its episode's length and the travel of
    /// `task_channels` in it ([`PbEntry::of`](super::checkpoint::PbEntry::of)).
    pub fn to_checkpoint(
        &self,
        episodes: &[Episode],
        profile_name: &str,
        profile_hash: &str,
        task_channels: &[usize],
        wall_s: f64,
    ) -> super::checkpoint::Checkpoint {
        use super::checkpoint::{AdamMoments, Checkpoint, CheckpointMeta, PbEntry, FORMAT_VERSION};
        let pb = episodes
            .iter()
            .enumerate()
            .map(|(k, e)| {
                let p = self.pb_of(k).iter().map(|&v| v as f64).collect();
                PbEntry::of(e, p, task_channels)
            })
            .collect();
        Checkpoint {
            meta: CheckpointMeta {
                format_version: FORMAT_VERSION,
                config: self.engine.params.config.clone(),
                profile_name: profile_name.to_string(),
                profile_hash: profile_hash.to_string(),
                normalizer: self.normalizer.clone(),
                pb,
                loss_history: self.loss_history.clone(),
                seed: self.config.seed,
                epochs_done: self.epoch(),
                epochs_target: self.config.epochs,
                wall_s,
                input_noise_z: self.config.input_noise_z,
                precision: self.config.precision,
            },
            params: self.engine.params.clone(),
            adam: Some(AdamMoments {
                step: self.adam.step,
                m: self.adam.m.clone(),
                v: self.adam.v.clone(),
                pb_m: self.adam_pb.m.clone(),
                pb_v: self.adam_pb.v.clone(),
            }),
            vision: None,
        }
    }

    /// Resume the run saved in `ckpt` on `episodes` (the same episodes, in the
    /// same order as when it was saved), to `epochs` epochs in all.
    pub fn resume(
        ckpt: &super::checkpoint::Checkpoint,
        episodes: &[Episode],
        epochs: usize,
    ) -> Result<Self, ResumeError> {
        let ids: Vec<&str> = episodes.iter().map(|e| e.id.as_str()).collect();
        let saved: Vec<&str> = ckpt.meta.pb.iter().map(|e| e.episode_id.as_str()).collect();
        if ids != saved {
            return Err(ResumeError::Episodes {
                saved: saved.join(","),
                now: ids.join(","),
            });
        }
        let config = TrainConfig {
            epochs,
            seed: ckpt.meta.seed,
            pb_dim: ckpt.meta.config.n_pb,
            input_noise_z: ckpt.meta.input_noise_z,
            precision: ckpt.meta.precision,
            ..TrainConfig::default()
        };
        let pb = ckpt
            .meta
            .pb
            .iter()
            .flat_map(|e| e.p.iter().map(|&v| v as f32))
            .collect();
        let mut t = Self::with_state(
            episodes,
            ckpt.params.clone(),
            pb,
            ckpt.meta.normalizer.clone(),
            config,
        );
        t.loss_history = ckpt.meta.loss_history.clone();
        t.start = RunStart::Resumed;
        if let Some(a) = &ckpt.adam {
            t.adam.step = a.step;
            t.adam.m = a.m.clone();
            t.adam.v = a.v.clone();
            t.adam_pb.step = a.step;
            t.adam_pb.m = a.pb_m.clone();
            t.adam_pb.v = a.pb_v.clone();
        }
        Ok(t)
    }
}

/// Why a run could not resume.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    /// The episodes differ from those the checkpoint was trained on.
    #[error("the checkpoint was trained on episodes [{saved}], not [{now}]")]
    Episodes {
        /// Ids in the checkpoint.
        saved: String,
        /// Ids given now.
        now: String,
    },
}
