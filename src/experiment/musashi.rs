//! The paper's MusashiLarm box closing (`kata experiment musashi-box`), in
//! lockstep on the simulated arm: the body image learned by babbling, then
//! demonstrations through the whole capture path (a person's tracker
//! stream at 90 Hz with tremor, its calibration at the robot's hand, the
//! tracked hand's inverse kinematics and the learned body image at
//! `f_ref`, every command through the safety filter) at box yaws and
//! speeds drawn per episode; the autoencoder on their frames, the RNNPB on
//! `s = (z, f)`, `u = l_ref` with a 3-D `p`; and the online PB update
//! maximising muscle-length velocity (v1, v2) and minimising tension (f1,
//! f2) at two box yaws not in the data.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use serde::Serialize;

use super::body_image::{learn_on_sim, BabbleOptions, BodyImageReport};
use super::metrics::{distance, mean_force_n};
use super::pipeline::{
    autoencode, train_rnnpb, AeMetrics, Cache, CameraDemo, Encoded, RnnpbMetrics, TrainedRnnpb,
};
use super::ExperimentError;
use crate::control::perception::Perception;
use crate::control::{run_closed_loop_seeing, RunRecord, RunSettings};
use crate::episode::Episode;
use crate::link::safety::SafetyFilter;
use crate::model::body_image::BodyImage;
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;
use crate::model::pb::{
    robust_alpha, Channels, OnlinePb, PbRegion, PbSettings, StyleCost, StyleTerm,
};
use crate::model::train::TrainProgress;
use crate::model::vision::Vision;
use crate::profile::RobotProfile;
use crate::robots::musashi::hand_jog_setup;
use crate::sim::lockstep::LockstepLink;
use crate::sim::musashi::robot::{MusashiRobot, MusashiSetup};
use crate::sim::SimRobot;
use crate::teleop::closing_demo::tracker::room_frame;
use crate::teleop::scripted::episode_seed;
use crate::teleop::tracker::Calibration;
use crate::wire::image::Frame;

mod capture;
pub mod report;
pub mod styles;

use capture::robot_at;
pub use capture::{online_update_ticks, record_demos, MusashiDemo};
use styles::{StyleTrial, StyleYaw};

/// One yaw of one condition.
pub type YawResult = super::pipeline::YawResult<Trial>;

/// The built-in profile the experiment runs on.
pub const PROFILE_TEXT: &str = include_str!("../../profiles/musashilarm.toml");

/// Bump when the demonstrator or the recording changes, so that a rerun in
/// the same `--out` trains afresh.
pub const DEMONSTRATOR_VERSION: u32 = 1;

/// The lid counts as shut at or below this angle [rad].
pub const SHUT_RAD: f64 = 1e-3;

/// Options of `kata experiment musashi-box`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MusashiOptions {
    /// Seed of everything.
    pub seed: u64,
    /// RNNPB training epochs (upper bound).
    pub epochs: usize,
    /// Autoencoder training epochs.
    pub ae_epochs: usize,
    /// Demonstrations.
    pub demos: usize,
    /// The demonstrator's speed, uniform in this range [1].
    pub speed_range: [f64; 2],
    /// Box yaws of the demonstrations: uniform in +-this [deg].
    pub yaw_range_deg: f64,
    /// The target tension `f_ref` of each demonstration's body image, uniform
    /// in this range [N]: the demonstrator's co-contraction, as the paper's
    /// closing discussion proposes to take it from the person (myoelectricity).
    /// `[10, 10]` is the paper's literal, fixed `f_ref`.
    pub f_ref_range_n: [f64; 2],
    /// Ticks per demonstration and per closed-loop run.
    pub steps: usize,
    /// Box yaws of the closed-loop runs, not in the data [deg].
    pub eval_yaws_deg: Vec<f64>,
    /// Trials before and after each update.
    pub trials: usize,
    /// Ticks babbled to learn the body image.
    pub body_image_samples: usize,
    /// The online updates' alphas as a multiple of kata's robust ones
    /// ([`robust_alpha`]: 3 for muscle-length velocity, 6 for tension) [1].
    pub alpha_scale: f64,
    /// Keep the learned body image, autoencoder and RNNPB here, and use
    /// them instead of training when they were trained on the same options.
    #[serde(skip)]
    pub cache_dir: Option<std::path::PathBuf>,
}

impl MusashiOptions {
    /// The paper's scale: 40 demonstrations, two yaws, three trials each.
    pub fn paper(seed: u64, epochs: usize) -> Self {
        MusashiOptions {
            seed,
            epochs,
            ae_epochs: 30,
            demos: 40,
            speed_range: [0.6, 1.3],
            yaw_range_deg: 30.0,
            f_ref_range_n: [2.0, 20.0],
            steps: 70,
            eval_yaws_deg: vec![-17.0, 23.0],
            trials: 3,
            body_image_samples: 3000,
            alpha_scale: 1.0,
            cache_dir: None,
        }
    }

    /// The key of what the demonstrations and the autoencoder trained on
    /// their frames depend on: every option but the RNNPB's epochs, so that
    /// a rerun with other `--epochs` keeps the autoencoder.
    fn autoencoder_key(&self, profile_hash: &str) -> String {
        format!(
            "musashi-box seed {} demos {} speed {:?} yaw {} f_ref {:?} steps {} body_image {} ae_epochs {} profile {} demonstrator {}",
            self.seed,
            self.demos,
            self.speed_range,
            self.yaw_range_deg,
            self.f_ref_range_n,
            self.steps,
            self.body_image_samples,
            self.ae_epochs,
            profile_hash,
            DEMONSTRATOR_VERSION
        )
    }

    /// The RNNPB's key: the autoencoder's and the epochs.
    fn rnnpb_key(&self, profile_hash: &str) -> String {
        format!(
            "{} epochs {}",
            self.autoencoder_key(profile_hash),
            self.epochs
        )
    }
}

/// The simulated arm with what the metrics need of each tick: the lid, the
/// motors' muscle lengths and the tensions, after every advance.
struct TracedMusashi {
    robot: MusashiRobot,
    lid_trace: Vec<(f64, f64)>,
    lengths_m: Vec<Vec<f64>>,
    tensions_n: Vec<Vec<f64>>,
}

impl TracedMusashi {
    fn new(robot: MusashiRobot) -> Self {
        TracedMusashi {
            robot,
            lid_trace: Vec::new(),
            lengths_m: Vec::new(),
            tensions_n: Vec::new(),
        }
    }
}

impl SimRobot for TracedMusashi {
    fn measure(&mut self) -> Vec<f64> {
        self.robot.measure()
    }
    fn observe(&mut self) -> Vec<f64> {
        self.robot.observe()
    }
    fn camera(&mut self) -> Option<Frame> {
        self.robot.camera()
    }
    fn scene_command(&mut self, text: &str) -> Result<String, String> {
        self.robot.scene_command(text)
    }
    fn probes(&self) -> Vec<(&'static str, f64)> {
        self.robot.probes()
    }
    fn apply(&mut self, command: &[f64]) {
        self.robot.apply(command);
    }
    fn advance(&mut self, duration_s: f64) {
        self.robot.advance(duration_s);
        let sim = self.robot.sim();
        self.lid_trace.push((sim.time_s(), sim.scene().lid_rad()));
        self.lengths_m.push(sim.body().l_ref_m().to_vec());
        self.tensions_n.push(sim.body().tensions_n());
    }
    fn time_s(&self) -> f64 {
        self.robot.time_s()
    }
}

/// One closed-loop trial's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trial {
    /// The lid was shut during the run.
    pub closed: bool,
    /// From the run's start to the lid shut [s].
    pub time_to_close_s: Option<f64>,
    /// Mean `||f_t||_2` over the run [N].
    pub mean_tension_norm_n: f64,
    /// Mean `||l_{t+1} - l_t||_2 / dt` over the run [m/s].
    pub mean_lvelocity_m_s: f64,
    /// `||l_t - l_init||_2` per tick [m].
    #[serde(skip)]
    pub l_dist_m: Vec<f64>,
    /// `||f_t||_2` per tick [N].
    #[serde(skip)]
    pub f_norm_n: Vec<f64>,
}

impl Trial {
    /// `||l_t - l_init||_2` per tick [m].
    pub fn l_dist(&self) -> &[f64] {
        &self.l_dist_m
    }

    /// `||f_t||_2` per tick [N].
    pub fn f_norm(&self) -> &[f64] {
        &self.f_norm_n
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn trial_of(robot: &TracedMusashi, period_s: f64, settle_ticks: usize) -> Trial {
    // The settling ticks are not the run's.
    let skip = settle_ticks.min(robot.lengths_m.len());
    let lengths = &robot.lengths_m[skip..];
    let tensions = &robot.tensions_n[skip..];
    // In whole ticks (each trace entry is one tick's advance): robot time
    // summed tick by tick drifts by 1e-15 s, which the 20% check must not see.
    let closed_at = robot.lid_trace[skip..]
        .iter()
        .position(|(_, lid)| *lid <= SHUT_RAD)
        .map(|i| (i + 1) as f64 * period_s);
    let l_init = lengths.first().cloned().unwrap_or_default();
    let speeds: Vec<f64> = lengths
        .windows(2)
        .map(|w| distance(&w[1], &w[0]) / period_s)
        .collect();
    let f_norm: Vec<f64> = tensions.iter().map(|f| norm(f)).collect();
    Trial {
        closed: closed_at.is_some(),
        time_to_close_s: closed_at,
        mean_tension_norm_n: mean(&f_norm),
        mean_lvelocity_m_s: mean(&speeds),
        l_dist_m: lengths.iter().map(|l| distance(l, &l_init)).collect(),
        f_norm_n: f_norm,
    }
}

/// The body image's figures.
#[derive(Debug, Clone, Serialize)]
pub struct BodyImageMetrics {
    /// Held-out RMS length error of the learned body image [mm].
    pub rms_mm: f64,
    /// Held-out RMS length error of the nominal map [mm].
    pub nominal_rms_mm: f64,
    /// The whole report of the babbling and the fit.
    pub report: serde_json::Value,
}

/// One demonstration's style and figures.
#[derive(Debug, Clone, Serialize)]
pub struct DemoSummary {
    /// The demonstrator's speed [1].
    pub speed: f64,
    /// The body image's target tension [N].
    pub f_ref_n: f64,
    /// Box yaw [deg].
    pub yaw_deg: f64,
    /// From the first tick to the lid shut [s].
    pub time_to_close_s: Option<f64>,
    /// Mean `||f_t||_2` over the demonstration [N].
    pub mean_tension_norm_n: f64,
}

/// The capture path's figures over the demonstrations.
#[derive(Debug, Clone, Serialize)]
pub struct CaptureMetrics {
    /// Every demonstration, in order.
    pub demos: Vec<DemoSummary>,
    /// Demonstrations that shut the lid, of all.
    pub demos_closed: (usize, usize),
    /// Their mean time to shut it [s].
    pub mean_time_to_close_s: f64,
    /// Ticks the IK could not reach the tracked target, over all demonstrations.
    pub unreachable_ticks: usize,
    /// The tracker's calibration found at the robot's hand.
    pub calibration: Calibration,
    /// How far that calibration is off the tracker's true frame: the
    /// home hand's position through one and the other [mm].
    pub calibration_error_mm: f64,
}

/// metrics.json of `musashi-box`.
#[derive(Debug, Clone, Serialize)]
pub struct MusashiMetrics {
    /// `musashi-box`.
    pub experiment: &'static str,
    /// Seed.
    pub seed: u64,
    /// RNNPB epochs.
    pub epochs: usize,
    /// Options.
    pub options: MusashiOptions,
    /// The learned body image.
    pub body_image: BodyImageMetrics,
    /// The demonstrations.
    pub capture: CaptureMetrics,
    /// Autoencoder.
    pub autoencoder: AeMetrics,
    /// RNNPB.
    pub training: RnnpbMetrics,
    /// `lvelocity-max` (v1, v2) and `tension-min` (f1, f2), one entry per
    /// yaw, with [`PbSettings::robust_online`].
    pub conditions: BTreeMap<String, Vec<YawResult>>,
    /// The same with kata's robust PB settings alone, term B over the
    /// window and no reach guard (this experiment's settings until
    /// 2026-12-22), for comparison.
    pub conditions_window_only: BTreeMap<String, Vec<YawResult>>,
    /// Cosine of the displacements of `p` by the two `lvelocity-max` updates.
    pub pb_trail_cosine_v1_v2: f64,
    /// Ticks of the online runs in which `p` was updated.
    pub online_update_ticks: usize,
    /// A whole task's length [ticks] (the demonstrations' mean), over which
    /// the online updates take the tension cost ([`PbSettings::task_ticks`]).
    pub online_task_ticks: usize,
    /// The least distance [m] the muscle target lengths of the network's
    /// rollout must get from the run's start for the online update to take
    /// a step ([`crate::model::pb::ReachGuard`]; `None`: no guard).
    pub reach_min_travel_m: Option<f64>,
    /// Every trained `p_k`, held, in one trial at each yaw, summed up
    /// ([`styles`]): what the update could reach inside their hull, and
    /// whether the closed loop keeps the demonstrated styles.
    pub styles: Vec<StyleYaw>,
}

/// Everything the experiment produced.
pub struct MusashiOutcome {
    /// The figures.
    pub metrics: MusashiMetrics,
    /// The trained `p_k`, demo order.
    pub pks: Vec<Vec<f64>>,
    /// Demo labels, demo order.
    pub labels: Vec<BTreeMap<String, String>>,
    /// A few held-out frames with their reconstructions.
    pub frames: Vec<(Frame, Frame)>,
    /// The control period the trials ran at [s].
    pub period_s: f64,
    /// The trials of [`MusashiMetrics::styles`], yaw by yaw.
    pub style_trials: Vec<StyleTrial>,
}

/// What runs the policy on the simulated arm.
struct Bench<'a> {
    profile: &'a RobotProfile,
    setup: &'a MusashiSetup,
    home_command: Vec<f64>,
    engine: &'a Engine,
    norm: &'a Normalizer,
    vision: &'a Vision,
    steps: usize,
}

/// Settling ticks of a closed-loop run.
const SETTLE_TICKS: usize = 2;

impl Bench<'_> {
    fn run(
        &self,
        yaw_deg: f64,
        p: &[f64],
        online: Option<&mut OnlinePb>,
        noise_seed: u64,
    ) -> Result<(RunRecord, Trial), ExperimentError> {
        let robot = robot_at(self.setup, yaw_deg, &self.home_command, noise_seed)?;
        let period = self.profile.control_period_s();
        let mut link =
            LockstepLink::new(TracedMusashi::new(robot), self.profile.n_command(), period);
        let settings = RunSettings {
            steps: self.steps,
            settle_ticks: SETTLE_TICKS,
            start_command: self.home_command.clone(),
            state_timeout_s: 1.0,
        };
        let mut filter = SafetyFilter::new(self.profile)?;
        let mut perception = Perception::new(self.vision.clone(), self.profile)
            .ok_or_else(|| ExperimentError::Setup("the profile has no camera latents".into()))?;
        let record = run_closed_loop_seeing(
            &mut link,
            &mut filter,
            self.engine,
            self.norm,
            p,
            online,
            &settings,
            Some(&mut perception),
        )?;
        let robot = link.into_robot();
        let trial = trial_of(&robot, period, SETTLE_TICKS);
        Ok((record, trial))
    }
}

/// Cosine of the angle between two vectors (NaN when either is zero).
fn cosine(a: &[f64], b: &[f64]) -> f64 {
    let dot: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let n = norm(a) * norm(b);
    if n > 0.0 {
        dot / n
    } else {
        f64::NAN
    }
}

/// Run the experiment end to end.
pub fn run(
    opts: &MusashiOptions,
    cancel: &AtomicBool,
    mut on_stage: impl FnMut(&str),
    mut on_progress: impl FnMut(&str, &TrainProgress),
) -> Result<MusashiOutcome, ExperimentError> {
    let profile =
        RobotProfile::from_toml_str(PROFILE_TEXT, std::path::Path::new("builtin:musashilarm"))
            .map_err(|e| ExperimentError::Setup(e.to_string()))?;
    let setup =
        MusashiSetup::from_profile(&profile).map_err(|e| ExperimentError::Setup(e.to_string()))?;
    let period = profile.control_period_s();
    let ae_cache = opts
        .cache_dir
        .as_ref()
        .map(|d| Cache::new(d, opts.autoencoder_key(&profile.source_hash)));
    let rnnpb_cache = opts
        .cache_dir
        .as_ref()
        .map(|d| Cache::new(d, opts.rnnpb_key(&profile.source_hash)));

    // The body image, babbled on the arm: kept under a key of its own, since
    // it depends on none of the demonstrations' or the training's options.
    let body_cache = opts.cache_dir.as_ref().map(|d| {
        Cache::new(
            d,
            format!(
                "musashi-box body image seed {} samples {} profile {}",
                opts.seed, opts.body_image_samples, profile.source_hash
            ),
        )
    });
    let (image, bi_report) = match body_cache.as_ref().and_then(Cache::body_image) {
        Some(kept) => kept,
        None => {
            on_stage("body image: babbling and fitting");
            let babble = BabbleOptions {
                samples: opts.body_image_samples.max(10),
                seed: opts.seed,
                ..BabbleOptions::default()
            };
            let (image, report): (BodyImage, BodyImageReport) = learn_on_sim(
                Box::new(setup.robot(Some(opts.seed ^ 0x4249))),
                &profile,
                &setup.params.body,
                &setup.home_rad(),
                &babble,
            )
            .map_err(ExperimentError::Setup)?;
            if let Some(c) = &body_cache {
                c.keep_body_image(&image, &report)?;
            }
            let report =
                serde_json::to_value(&report).map_err(|e| ExperimentError::Setup(e.to_string()))?;
            (image, report)
        }
    };
    let body_image = BodyImageMetrics {
        rms_mm: bi_report["rms_mm"].as_f64().unwrap_or(f64::NAN),
        nominal_rms_mm: bi_report["nominal_rms_mm"].as_f64().unwrap_or(f64::NAN),
        report: bi_report,
    };
    let image = Arc::new(image);

    // Demonstrations through the capture path.
    on_stage("demonstrations through the tracker, IK and the body image");
    let mut jog = hand_jog_setup(&setup);
    jog.learned = Some(image);
    let jog = Arc::new(jog);
    let (demos, calibration) = record_demos(&profile, &setup, jog.clone(), opts)?;
    let home_command = jog.home_lengths_m();
    let home_pose = jog.home_pose();
    let through_true = room_frame().apply(&calibration.to_tracker(&home_pose));

    let camera: Vec<CameraDemo<'_>> = demos
        .iter()
        .map(|d| CameraDemo {
            frames: &d.frames,
            lid_rad: &d.lid_rad,
        })
        .collect();
    let Encoded {
        vision,
        metrics: autoencoder,
        zs,
        frames,
    } = autoencode(
        &camera,
        opts.ae_epochs,
        opts.seed,
        ae_cache.as_ref(),
        cancel,
        &mut on_progress,
    )?;

    // RNNPB on s = (z, f), u = l_ref.
    let latents = profile.state_indices_of_kind(crate::profile::SignalKind::ImageLatent);
    let episodes: Vec<Episode> = demos
        .iter()
        .zip(&zs)
        .enumerate()
        .map(|(k, (d, z))| {
            let state = d
                .state
                .iter()
                .zip(z)
                .map(|(s, z)| {
                    let mut s = s.clone();
                    for (&i, v) in latents.iter().zip(z) {
                        s[i] = *v;
                    }
                    s
                })
                .collect();
            Episode {
                id: format!("musashi-demo-{k:02}"),
                labels: d.labels.clone(),
                state,
                command: d.commands.clone(),
            }
        })
        .collect();
    let times: Vec<f64> = demos.iter().filter_map(|d| d.time_to_close_s).collect();
    let label = |e: &Episode, key: &str| e.label_f64(key).unwrap_or(f64::NAN);
    let capture = CaptureMetrics {
        demos: episodes
            .iter()
            .zip(&demos)
            .map(|(e, d)| DemoSummary {
                speed: label(e, "speed"),
                f_ref_n: label(e, "f_ref_n"),
                yaw_deg: label(e, "yaw_deg"),
                time_to_close_s: d.time_to_close_s,
                mean_tension_norm_n: mean_force_n(&profile, e),
            })
            .collect(),
        demos_closed: (times.len(), demos.len()),
        mean_time_to_close_s: mean(&times),
        unreachable_ticks: demos.iter().map(|d| d.unreachable_ticks).sum(),
        calibration,
        calibration_error_mm: (through_true.position_m - home_pose.position_m).norm() * 1000.0,
    };
    let TrainedRnnpb {
        engine,
        normalizer,
        pks,
        metrics: training,
    } = train_rnnpb(
        &episodes,
        &profile,
        opts.epochs,
        opts.seed,
        &["speed", "yaw_deg", "f_ref_n"],
        rnnpb_cache.as_ref(),
        cancel,
        &mut on_progress,
    )?;

    // Closed loop.
    on_stage("closed loop: trials and online updates");
    let bench = Bench {
        profile: &profile,
        setup: &setup,
        home_command,
        engine: &engine,
        norm: &normalizer,
        vision: &vision,
        steps: opts.steps,
    };
    let p0 = vec![0.0; profile.pb_dim];
    let channels = Channels::from_profile(&profile);
    let seed_of = |i: usize| episode_seed(opts.seed.wrapping_add(9_000_001), i);
    let update_ticks = online_update_ticks(&demos, period);
    let mut befores: Vec<Vec<Trial>> = Vec::new();
    for (yi, &yaw) in opts.eval_yaws_deg.iter().enumerate() {
        let mut trials = Vec::new();
        for k in 0..opts.trials {
            trials.push(bench.run(yaw, &p0, None, seed_of(100 * yi + k))?.1);
        }
        befores.push(trials);
    }
    let demo_label = |k: usize, key: &str| label(&episodes[k], key);
    let mut style_trials = Vec::new();
    let mut styles = Vec::new();
    for (yi, &yaw) in opts.eval_yaws_deg.iter().enumerate() {
        let mut at_yaw = Vec::new();
        let held =
            std::iter::once((None, &p0)).chain(pks.iter().enumerate().map(|(k, p)| (Some(k), p)));
        for (demo, p) in held {
            let (_, trial) = bench.run(yaw, p, None, seed_of(100 * yi + 90))?;
            at_yaw.push(StyleTrial {
                yaw_deg: yaw,
                demo,
                speed: demo.map_or(f64::NAN, |k| demo_label(k, "speed")),
                f_ref_n: demo.map_or(f64::NAN, |k| demo_label(k, "f_ref_n")),
                trial,
            });
        }
        styles.push(styles::summarize(yaw, &at_yaw));
        style_trials.extend(at_yaw);
    }
    type Settings<'a> = &'a dyn Fn(Vec<StyleTerm>, Option<PbRegion>) -> PbSettings;
    let run_conditions =
        |settings_of: Settings<'_>| -> Result<BTreeMap<String, Vec<YawResult>>, ExperimentError> {
            let mut conditions = BTreeMap::new();
            for (name, cost, sign) in [
                ("lvelocity-max", StyleCost::Lvelocity, -1.0),
                ("tension-min", StyleCost::Tension, 1.0),
            ] {
                let mut per_yaw = Vec::new();
                for (yi, &yaw) in opts.eval_yaws_deg.iter().enumerate() {
                    let style = vec![StyleTerm {
                        cost,
                        alpha: sign * robust_alpha(cost) * opts.alpha_scale,
                    }];
                    let settings = settings_of(style, PbRegion::hull(&pks, 0.0));
                    let mut online = OnlinePb::new(p0.clone(), settings, channels.clone());
                    online.update_ticks = Some(update_ticks);
                    let (record, online_trial) =
                        bench.run(yaw, &p0, Some(&mut online), seed_of(100 * yi + 50))?;
                    let p_after = online.p().to_vec();
                    let mut after = Vec::new();
                    for k in 0..opts.trials {
                        after.push(
                            bench
                                .run(yaw, &p_after, None, seed_of(100 * yi + 60 + k))?
                                .1,
                        );
                    }
                    per_yaw.push(YawResult {
                        yaw_deg: yaw,
                        before: befores[yi].clone(),
                        after,
                        p_after,
                        online: online_trial,
                        refused_steps: online.refused_steps,
                        p_trail: record.p_trail,
                    });
                }
                conditions.insert(name.to_string(), per_yaw);
            }
            Ok(conditions)
        };
    // The task length and the reach guard, from the demonstrations once;
    // each condition adds its style term and region.
    let online = PbSettings::robust_online(Vec::new(), None, &episodes, &profile);
    let conditions = run_conditions(&|style, region| PbSettings {
        style,
        region,
        ..online.clone()
    })?;
    let conditions_window_only =
        run_conditions(&|style, region| PbSettings::robust(true, style, region))?;
    let displacement =
        |y: &YawResult| -> Vec<f64> { y.p_after.iter().zip(&p0).map(|(a, b)| a - b).collect() };
    let v = conditions
        .get("lvelocity-max")
        .map(Vec::as_slice)
        .unwrap_or_default();
    let pb_trail_cosine_v1_v2 = match v {
        [v1, v2, ..] => cosine(&displacement(v1), &displacement(v2)),
        _ => f64::NAN,
    };
    Ok(MusashiOutcome {
        metrics: MusashiMetrics {
            experiment: "musashi-box",
            seed: opts.seed,
            epochs: opts.epochs,
            options: opts.clone(),
            body_image,
            capture,
            autoencoder,
            training,
            conditions,
            conditions_window_only,
            pb_trail_cosine_v1_v2,
            online_update_ticks: update_ticks,
            online_task_ticks: online.task_ticks,
            reach_min_travel_m: online.reach.as_ref().map(|g| g.min_travel),
            styles,
        },
        pks,
        labels: episodes.iter().map(|e| e.labels.clone()).collect(),
        frames,
        period_s: period,
        style_trials,
    })
}

#[cfg(test)]
mod tests;
