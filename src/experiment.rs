//! The paper's simulated experiments, end to end: generate the demonstrations,
//! train, run `p = 0` in closed loop, update `p` under each condition, run
//! each updated `p`, and measure.
//!
//! Both the paper's literal PB settings and kata's robust ones are run, so
//! the report shows them side by side.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde::Serialize;

use crate::control::{run_closed_loop, RunRecord, RunSettings};
use crate::episode::Episode;
use crate::link::safety::SafetyFilter;
use crate::model::checkpoint::Checkpoint;
use crate::model::dataset::fit_normalizer;
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;
use crate::model::pb::{
    robust_alpha, task_channels, update_offline, Channels, PbIteration, PbRegion, PbSettings,
    ReachGuard, StyleCost, StyleTerm, Travel,
};
use crate::model::train::{best_epoch, TrainConfig, TrainProgress, Trainer};
use crate::profile::{RobotProfile, SignalKind};
use crate::sim::lockstep::LockstepLink;
use crate::sim::tendon::{body_image, TendonArm, TendonParams, N_MUSCLES};
use crate::teleop::scripted::{episode_seed, exp1_demos, exp2_demos};

pub mod body_image;
pub mod metrics;
pub mod musashi;
pub mod pipeline;
pub mod pr2;
pub mod report;
pub mod retrain;
pub mod sweep;

use metrics::RunMetrics;

/// Which of the paper's experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
pub enum ExperimentKind {
    /// Experiment 1: configuration r and force style (15 episodes).
    #[value(name = "tendon-1")]
    #[serde(rename = "tendon-1")]
    Tendon1,
    /// Experiment 2: force style and speed style (9 episodes).
    #[value(name = "tendon-2")]
    #[serde(rename = "tendon-2")]
    Tendon2,
}

impl ExperimentKind {
    /// Name as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ExperimentKind::Tendon1 => "tendon-1",
            ExperimentKind::Tendon2 => "tendon-2",
        }
    }
    /// The labels whose embedding in `p` is measured (R^2).
    pub fn style_labels(self) -> [&'static str; 2] {
        match self {
            ExperimentKind::Tendon1 => ["r", "f_style"],
            ExperimentKind::Tendon2 => ["f_style", "beta"],
        }
    }
}

/// One PB-update condition of an experiment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Condition {
    /// Name in metrics.json (`A`, `B-min`, `Fmax-Vmin`, ...).
    pub name: String,
    /// Term A on.
    pub term_a: bool,
    /// Term B.
    pub style: Vec<StyleTerm>,
}

fn cond(name: &str, term_a: bool, style: &[(StyleCost, f64)]) -> Condition {
    Condition {
        name: name.into(),
        term_a,
        style: style
            .iter()
            .map(|&(cost, alpha)| StyleTerm { cost, alpha })
            .collect(),
    }
}

/// The paper's conditions with its alphas (Exp 1: 0.1 on tension; Exp 2:
/// 0.02 on tension, 0.3 on lvelocity), each scaled by `alpha_scale`.
pub fn paper_conditions(kind: ExperimentKind, alpha_scale: f64) -> Vec<Condition> {
    use StyleCost::{Lvelocity, Tension};
    let a = |v: f64| v * alpha_scale;
    match kind {
        ExperimentKind::Tendon1 => vec![
            cond("A", true, &[]),
            cond("B-min", false, &[(Tension, a(0.1))]),
            cond("B-max", false, &[(Tension, a(-0.1))]),
            cond("AB-min", true, &[(Tension, a(0.1))]),
            cond("AB-max", true, &[(Tension, a(-0.1))]),
        ],
        ExperimentKind::Tendon2 => vec![
            cond(
                "Fmin-Vmin",
                true,
                &[(Tension, a(0.02)), (Lvelocity, a(0.3))],
            ),
            cond(
                "Fmin-Vmax",
                true,
                &[(Tension, a(0.02)), (Lvelocity, a(-0.3))],
            ),
            cond(
                "Fmax-Vmin",
                true,
                &[(Tension, a(-0.02)), (Lvelocity, a(0.3))],
            ),
            cond(
                "Fmax-Vmax",
                true,
                &[(Tension, a(-0.02)), (Lvelocity, a(-0.3))],
            ),
        ],
    }
}

/// How `p` is updated: the paper's literal momentum SGD, or kata's robust one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PbMethod {
    /// Name in the report.
    pub name: String,
    /// Multiplier on the paper's alphas.
    pub alpha_scale: f64,
    /// Magnitudes that replace the paper's alpha of a cost (the sign, min or
    /// max, stays the condition's), applied before `alpha_scale`.
    pub alpha_magnitudes: Vec<(StyleCost, f64)>,
    /// Base settings (term A and style filled per condition).
    pub settings: PbSettings,
    /// The region around the `p_k` that `p` is kept in, if any.
    pub region: Option<RegionRule>,
    /// Start each offline update from the best of `p = 0` and the `p_k`.
    pub start_at_best_pk: bool,
    /// Refuse a `p` whose rollout falls short of the demonstrations' joint
    /// travel less this share of it ([`ReachGuard`]); `None`: no guard.
    pub reach_slack: Option<f64>,
}

impl PbMethod {
    /// A condition's style terms with this method's alpha magnitudes and scale.
    pub fn alphas_for(&self, style: &[StyleTerm]) -> Vec<StyleTerm> {
        style
            .iter()
            .map(|t| {
                let magnitude = self
                    .alpha_magnitudes
                    .iter()
                    .find(|(c, _)| *c == t.cost)
                    .map_or(t.alpha.abs(), |(_, m)| *m);
                StyleTerm {
                    cost: t.cost,
                    alpha: t.alpha.signum() * magnitude * self.alpha_scale,
                }
            })
            .collect()
    }

    /// The paper: lr 0.01, momentum 0.9, 30 iterations, raw terms, no safeguards.
    pub fn literal() -> Self {
        Self {
            name: "literal".into(),
            alpha_scale: 1.0,
            alpha_magnitudes: Vec::new(),
            settings: PbSettings::paper(false, Vec::new()),
            region: None,
            start_at_best_pk: false,
            reach_slack: None,
        }
    }

    /// kata's default ([`PbSettings::robust`]): style terms scaled by their
    /// starting value with |alpha| from [`robust_alpha`], gradient clipping,
    /// `p` kept in the convex hull of the trained `p_k`, and each update
    /// started from the best of `p = 0` and the `p_k`. The evidence is in
    /// README.md and each experiment's report.
    pub fn robust() -> Self {
        Self {
            name: "kata".into(),
            alpha_scale: 1.0,
            alpha_magnitudes: StyleCost::ALL
                .iter()
                .map(|&c| (c, robust_alpha(c)))
                .collect(),
            settings: PbSettings::robust(false, Vec::new(), None),
            region: Some(RegionRule::Hull(0.0)),
            start_at_best_pk: true,
            reach_slack: Some(REACH_SLACK),
        }
    }
}

pub use crate::model::pb::REACH_SLACK;

/// How the region `p` is kept in is built from the trained `p_k`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum RegionRule {
    /// [`PbRegion::around`] with this margin.
    Ball(f64),
    /// [`PbRegion::near_demos`] with this margin.
    NearDemos(f64),
    /// [`PbRegion::hull`] with this margin.
    Hull(f64),
}

impl RegionRule {
    /// The region for these `p_k`.
    pub fn build(self, pks: &[Vec<f64>]) -> Option<PbRegion> {
        match self {
            RegionRule::Ball(m) => PbRegion::around(pks, m),
            RegionRule::NearDemos(m) => PbRegion::near_demos(pks, m),
            RegionRule::Hull(m) => PbRegion::hull(pks, m),
        }
    }
}

/// Options of an experiment run.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentOptions {
    /// Which experiment.
    pub kind: ExperimentKind,
    /// Training epochs.
    pub epochs: usize,
    /// Seed of weights, noise and everything.
    pub seed: u64,
    /// Ticks per episode and per closed-loop run.
    pub steps: usize,
    /// PB methods to run; the first is the headline.
    pub methods: Vec<PbMethod>,
    /// Arithmetic of the training products.
    pub precision: crate::model::train::Precision,
}

impl ExperimentOptions {
    /// The defaults: kata's robust method first, the paper's literal one beside it.
    pub fn new(kind: ExperimentKind, epochs: usize, seed: u64) -> Self {
        Self {
            kind,
            epochs,
            seed,
            steps: 60,
            methods: vec![PbMethod::robust(), PbMethod::literal()],
            precision: crate::model::train::Precision::F32,
        }
    }
}

/// Training figures of metrics.json.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingMetrics {
    /// Loss of the weights kept: the best epoch's.
    pub final_loss: f64,
    /// Epochs the run took (the plateau rule stops a converged run before
    /// `epochs`).
    pub epochs_run: usize,
    /// Training wall time [s].
    pub wall_s: f64,
    /// R^2 of a quadratic fit from `p` to each style/configuration label.
    pub r2_quadratic: BTreeMap<String, f64>,
    /// Mean over episodes of |mean force of the replay with its own `p_k` at
    /// its own r - mean force of its demonstration| [N].
    pub replay_mean_force_abs_err_n: f64,
}

/// A condition's result.
#[derive(Debug, Clone, Serialize)]
pub struct ConditionResult {
    /// Metrics of the closed-loop run.
    #[serde(flatten)]
    pub metrics: RunMetrics,
    /// `p` after each iteration of the update.
    #[serde(skip)]
    pub trail: Vec<Vec<f64>>,
    /// Terms at the first and last iteration.
    #[serde(skip)]
    pub iterations: Vec<PbIteration>,
    /// The run itself.
    #[serde(skip)]
    pub run: Option<RunRecord>,
}

/// metrics.json.
#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    /// `tendon-1` or `tendon-2`.
    pub experiment: ExperimentKind,
    /// Seed.
    pub seed: u64,
    /// Training epochs.
    pub epochs: usize,
    /// Training figures.
    pub training: TrainingMetrics,
    /// `original` and every condition, with the headline method.
    pub conditions: BTreeMap<String, ConditionResult>,
    /// Every other method's conditions, by method name.
    pub other_methods: BTreeMap<String, BTreeMap<String, ConditionResult>>,
    /// The PB methods, headline first.
    pub methods: Vec<PbMethod>,
    /// Replay of every demonstration with its own p_k: (id, demo mean force, replay mean force).
    pub replays: Vec<(String, f64, f64)>,
}

impl Metrics {
    /// Every criterion of the issue, training first, then the headline
    /// method's conditions.
    pub fn checks(&self) -> Vec<metrics::Check> {
        let mut out = metrics::training_checks(
            &self.training.r2_quadratic,
            self.training.replay_mean_force_abs_err_n,
        );
        out.extend(condition_checks(self.experiment, &self.conditions));
        out
    }
}

/// `kind`'s per-condition acceptance checks on one method's `results`
/// (condition name -> result).
pub fn condition_checks(
    kind: ExperimentKind,
    results: &BTreeMap<String, ConditionResult>,
) -> Vec<metrics::Check> {
    let conditions = results
        .iter()
        .map(|(k, v)| (k.clone(), v.metrics.clone()))
        .collect();
    metrics::acceptance(kind, &conditions)
}

/// Everything an experiment produced.
#[derive(Debug, Clone)]
pub struct ExperimentOutcome {
    /// The figures.
    pub metrics: Metrics,
    /// The demonstrations.
    pub demos: Vec<Episode>,
    /// Trained `p_k`, in demo order.
    pub pks: Vec<Vec<f64>>,
    /// Loss per epoch.
    pub loss_history: Vec<f64>,
    /// The robot it ran on.
    pub profile: RobotProfile,
    /// The demonstrator's task angle [deg].
    pub theta_task_deg: f64,
}

/// A tendon arm to run policies on, rebuilt per run with its own noise seed.
struct TendonBench {
    params: TendonParams,
    steps: usize,
    filter: SafetyFilter,
}

impl TendonBench {
    fn run(
        &self,
        engine: &Engine,
        norm: &Normalizer,
        r_m: f64,
        p: &[f64],
        noise_seed: u64,
    ) -> Result<RunRecord, ExperimentError> {
        let mut params = self.params.clone();
        params.r_m = r_m;
        let arm = TendonArm::new(params.clone(), Some(noise_seed));
        let mut link = LockstepLink::new(arm, N_MUSCLES, params.control_period_s);
        let settings = RunSettings {
            steps: self.steps,
            settle_ticks: (params.settle_s / params.control_period_s).round() as usize,
            start_command: body_image(&params, 0.0, params.f_ref_start_n).to_vec(),
            state_timeout_s: 1.0,
        };
        let mut filter = self.filter.clone();
        run_closed_loop(&mut link, &mut filter, engine, norm, p, None, &settings)
            .map_err(ExperimentError::Link)
    }
}

/// A trained model of an experiment, with its data.
#[derive(Debug, Clone)]
pub struct TrainedModel {
    /// The demonstrations it was trained on.
    pub demos: Vec<Episode>,
    /// The network.
    pub engine: Engine,
    /// Normalisation of `x`.
    pub normalizer: Normalizer,
    /// Trained `p_k`, in demo order.
    pub pks: Vec<Vec<f64>>,
    /// Loss per epoch.
    pub loss_history: Vec<f64>,
    /// Training wall time [s].
    pub wall_s: f64,
}

impl TrainedModel {
    /// The model `ckpt` holds, trained on `demos`.
    pub fn from_checkpoint(demos: &[Episode], ckpt: &Checkpoint) -> Self {
        Self {
            demos: demos.to_vec(),
            engine: Engine::new(ckpt.params.clone()),
            normalizer: ckpt.meta.normalizer.clone(),
            pks: ckpt.meta.pb.iter().map(|e| e.p.clone()).collect(),
            loss_history: ckpt.meta.loss_history.clone(),
            wall_s: ckpt.meta.wall_s,
        }
    }
}

/// The demonstrations of an experiment.
pub fn demonstrations(params: &TendonParams, opts: &ExperimentOptions) -> Vec<Episode> {
    match opts.kind {
        ExperimentKind::Tendon1 => exp1_demos(params, opts.seed, opts.steps),
        ExperimentKind::Tendon2 => exp2_demos(params, opts.seed, opts.steps),
    }
}

fn tendon_params(profile: &RobotProfile) -> Result<TendonParams, ExperimentError> {
    TendonParams::from_profile(profile).map_err(|e| ExperimentError::NotTendon(e.to_string()))
}

/// The profile an experiment runs on by default (the built-in tendon arm).
pub const PROFILE: &str = "tendon-1dof";

/// Experiment `kind`'s demonstrations (noise seeded by `seed`, `steps` ticks
/// each) on its default profile, with that profile: the paper's data set,
/// e.g. for benchmarks.
pub fn data_set(
    kind: ExperimentKind,
    seed: u64,
    steps: usize,
) -> Result<(RobotProfile, Vec<Episode>), ExperimentError> {
    let profile =
        crate::robots::profile(PROFILE).map_err(|e| ExperimentError::NotTendon(e.to_string()))?;
    let params = tendon_params(&profile)?;
    let opts = ExperimentOptions {
        steps,
        ..ExperimentOptions::new(kind, 0, seed)
    };
    let demos = demonstrations(&params, &opts);
    Ok((profile, demos))
}

/// Generate the demonstrations and train, reporting progress to `on_progress`.
/// With `cache`, a checkpoint there of the same data, seed and epochs is used
/// instead of training, and a fresh one is written after training.
pub fn train(
    profile: &RobotProfile,
    opts: &ExperimentOptions,
    cache: Option<&Path>,
    cancel: &AtomicBool,
    mut on_progress: impl FnMut(&TrainProgress),
) -> Result<TrainedModel, ExperimentError> {
    let params = tendon_params(profile)?;
    let demos = demonstrations(&params, opts);
    let from_ckpt = |c: &Checkpoint| TrainedModel::from_checkpoint(&demos, c);
    let config = TrainConfig {
        epochs: opts.epochs,
        seed: opts.seed,
        pb_dim: profile.pb_dim,
        precision: opts.precision,
        ..TrainConfig::default()
    };
    if let Some(path) = cache {
        if let Ok(c) = Checkpoint::load(path) {
            let ids_match = c
                .meta
                .pb
                .iter()
                .map(|e| &e.episode_id)
                .eq(demos.iter().map(|d| &d.id));
            let same_data = ids_match && c.meta.normalizer == fit_normalizer(&demos);
            if same_data
                && c.meta.seed == config.seed
                && c.meta.epochs_target == config.epochs
                && c.meta.profile_hash == profile.source_hash
                && c.meta.input_noise_z == config.input_noise_z
                && c.meta.precision == config.precision
            {
                return Ok(from_ckpt(&c));
            }
        }
    }
    let start = Instant::now();
    let mut trainer = Trainer::new(&demos, profile.n_state(), config);
    let finished = trainer.run(cancel, |_, p| {
        on_progress(p);
        true
    });
    if !finished {
        return Err(ExperimentError::Cancelled);
    }
    let wall_s = start.elapsed().as_secs_f64();
    let ckpt = trainer.to_checkpoint(
        &demos,
        &profile.name,
        &profile.source_hash,
        &task_channels(profile),
        wall_s,
    );
    if let Some(path) = cache {
        ckpt.save(path).map_err(|e| ExperimentError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    }
    Ok(from_ckpt(&ckpt))
}

/// How well a trained model fits its demonstrations: each one replayed in
/// closed loop with its own `p_k` at its own r, and how well `p` encodes the
/// style labels.
#[derive(Debug, Clone, Serialize)]
pub struct FitFigures {
    /// Mean over episodes of |mean force of the replay - mean force of its
    /// demonstration| [N].
    pub replay_mean_force_abs_err_n: f64,
    /// R^2 of a quadratic fit from `p` to each style/configuration label.
    pub r2_quadratic: BTreeMap<String, f64>,
    /// Per demonstration: (id, demo mean force, replay mean force) [N].
    pub replays: Vec<(String, f64, f64)>,
}

/// [`FitFigures`] of `trained` on experiment `opts`.
pub fn fit_figures(
    profile: &RobotProfile,
    opts: &ExperimentOptions,
    trained: &TrainedModel,
) -> Result<FitFigures, ExperimentError> {
    let bench = TendonBench {
        params: tendon_params(profile)?,
        steps: opts.steps,
        filter: SafetyFilter::new(profile)?,
    };
    fit_of(&bench, profile, opts, trained)
}

fn fit_of(
    bench: &TendonBench,
    profile: &RobotProfile,
    opts: &ExperimentOptions,
    trained: &TrainedModel,
) -> Result<FitFigures, ExperimentError> {
    let (demos, pks) = (&trained.demos, &trained.pks);
    let run_seed = |i: usize| episode_seed(opts.seed.wrapping_add(1_000_003), i);
    let mut replays = Vec::new();
    let mut err_sum = 0.0;
    for (k, demo) in demos.iter().enumerate() {
        let r = demo.label_f64("r").unwrap_or(bench.params.r_m);
        let rec = bench.run(
            &trained.engine,
            &trained.normalizer,
            r,
            &pks[k],
            run_seed(100 + k),
        )?;
        let demo_f = metrics::mean_force_n(profile, demo);
        let run_f = metrics::mean_force_n(profile, &rec.episode);
        err_sum += (demo_f - run_f).abs();
        replays.push((demo.id.clone(), demo_f, run_f));
    }
    let mut r2_quadratic = BTreeMap::new();
    for label in opts.kind.style_labels() {
        let ys: Vec<f64> = demos
            .iter()
            .map(|d| d.label_f64(label).unwrap_or(f64::NAN))
            .collect();
        r2_quadratic.insert(label.to_string(), metrics::r2_quadratic(pks, &ys));
    }
    Ok(FitFigures {
        replay_mean_force_abs_err_n: err_sum / demos.len().max(1) as f64,
        r2_quadratic,
        replays,
    })
}

/// Run an experiment end to end (train, then [`evaluate`]).
pub fn run(
    profile: &RobotProfile,
    opts: &ExperimentOptions,
    cache: Option<&Path>,
    cancel: &AtomicBool,
    on_progress: impl FnMut(&TrainProgress),
) -> Result<ExperimentOutcome, ExperimentError> {
    let trained = train(profile, opts, cache, cancel, on_progress)?;
    evaluate(profile, opts, &trained)
}

/// Replay the demonstrations, run `p = 0`, update `p` under every condition
/// with every method, and measure.
pub fn evaluate(
    profile: &RobotProfile,
    opts: &ExperimentOptions,
    trained: &TrainedModel,
) -> Result<ExperimentOutcome, ExperimentError> {
    let params = tendon_params(profile)?;
    let demos = &trained.demos;
    let engine = &trained.engine;
    let norm = &trained.normalizer;
    let pks = &trained.pks;
    let bench = TendonBench {
        params: params.clone(),
        steps: opts.steps,
        filter: SafetyFilter::new(profile)?,
    };
    let theta_task_deg = params.theta_task_deg;
    let run_seed = |i: usize| episode_seed(opts.seed.wrapping_add(1_000_003), i);
    let fit = fit_of(&bench, profile, opts, trained)?;

    // The original run, p = 0 at r = 0.04: the data D of every offline update.
    let r_run = 0.04;
    let p0 = vec![0.0; profile.pb_dim];
    let original = bench.run(engine, norm, r_run, &p0, run_seed(0))?;
    let window: Vec<Vec<f64>> = (0..original.episode.len())
        .map(|t| original.episode.x(t))
        .collect();
    let channels = Channels::from_profile(profile);
    let joints = profile.x_indices_of_kind(SignalKind::JointAngle);
    let original_result = ConditionResult {
        metrics: RunMetrics::of(profile, &original.episode, &p0, theta_task_deg),
        trail: Vec::new(),
        iterations: Vec::new(),
        run: Some(original),
    };

    let mut by_method = Vec::new();
    for method in &opts.methods {
        let mut results = BTreeMap::new();
        results.insert("original".to_string(), original_result.clone());
        for (ci, c) in paper_conditions(opts.kind, 1.0).into_iter().enumerate() {
            let mut settings = method.settings.clone();
            settings.term_a = c.term_a;
            settings.style = method.alphas_for(&c.style);
            settings.region = method.region.and_then(|r| r.build(pks));
            if method.start_at_best_pk {
                settings.start_candidates = pks.clone();
            }
            settings.reach = method
                .reach_slack
                .and_then(|slack| ReachGuard::from_demos(demos, &joints, slack, Travel::End));
            let update = update_offline(
                engine,
                norm,
                &channels,
                &window,
                p0.clone(),
                &settings,
                |_| {},
            );
            let (p, its) = (update.p, update.iterations);
            let rec = bench.run(engine, norm, r_run, &p, run_seed(1 + ci))?;
            results.insert(
                c.name.clone(),
                ConditionResult {
                    metrics: RunMetrics::of(profile, &rec.episode, &p, theta_task_deg),
                    trail: its.iter().map(|i| i.p.clone()).collect(),
                    iterations: its,
                    run: Some(rec),
                },
            );
        }
        by_method.push((method.name.clone(), results));
    }
    let mut by_method = by_method.into_iter();
    let conditions = by_method.next().map(|(_, r)| r).unwrap_or_default();
    let other_methods = by_method.collect();
    let metrics = Metrics {
        experiment: opts.kind,
        seed: opts.seed,
        epochs: opts.epochs,
        training: TrainingMetrics {
            final_loss: best_epoch(&trained.loss_history).map_or(f64::INFINITY, |(l, _)| l),
            epochs_run: trained.loss_history.len(),
            wall_s: trained.wall_s,
            r2_quadratic: fit.r2_quadratic,
            replay_mean_force_abs_err_n: fit.replay_mean_force_abs_err_n,
        },
        conditions,
        other_methods,
        methods: opts.methods.clone(),
        replays: fit.replays,
    };
    Ok(ExperimentOutcome {
        metrics,
        demos: demos.clone(),
        pks: pks.clone(),
        loss_history: trained.loss_history.clone(),
        profile: profile.clone(),
        theta_task_deg,
    })
}

impl ExperimentError {
    /// Writing `path` failed with `e`.
    pub fn write(path: &Path, e: impl std::fmt::Display) -> Self {
        ExperimentError::Write {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The profile is not the tendon arm's (the reason, naming the file and field).
    #[error("the paper's experiments run on the simulated tendon arm: {0}")]
    NotTendon(String),
    /// An experiment's robot or vision could not be set up.
    #[error("{0}")]
    Setup(String),
    /// Training was cancelled.
    #[error("cancelled")]
    Cancelled,
    /// The simulated robot's link failed.
    #[error("robot link: {0}")]
    Link(#[from] crate::link::LinkError),
    /// The profile's command limits cannot be enforced.
    #[error("safety filter: {0}")]
    Safety(#[from] crate::link::safety::SafetyError),
    /// Writing the report failed.
    #[error("{path}: {message}")]
    Write {
        /// File.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}
