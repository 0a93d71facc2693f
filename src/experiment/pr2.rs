//! The paper's PR2 box opening (`kata experiment pr2-box`), in lockstep on
//! the simulated PR2: demonstrations through the mirror (the scripted
//! demonstrator moves the leader, the follower gets the mirrored measured
//! angles through the safety filter), the image autoencoder trained on their
//! frames, the RNNPB on `s = z`, `u = theta_ref` with a 3-D `p`, and the
//! online PB update maximising and minimising joint velocity at two box yaws
//! not in the data, with a disturbance trial.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::metrics::distance;
use super::pipeline::{
    autoencode, train_rnnpb, Cache, CameraDemo, Encoded, RnnpbMetrics, TrainedRnnpb,
};
use super::ExperimentError;
use crate::control::{run_closed_loop, RunRecord, RunSettings};
use crate::episode::Episode;
use crate::link::safety::SafetyFilter;
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;
use crate::model::pb::{robust_alpha, Channels, OnlinePb, PbSettings, StyleCost, StyleTerm};
use crate::model::train::TrainProgress;
use crate::model::vision::Vision;
use crate::profile::RobotProfile;
use crate::sim::box_scene::SceneCommand;
use crate::sim::lockstep::LockstepLink;
use crate::sim::pr2::kinematics::{Pr2Arms, Side};
use crate::sim::pr2::{ArmJoints, Pr2Params, Pr2Sim, REST_LEFT};
use crate::sim::SimRobot;
use crate::teleop::mirror::MirrorMap;
use crate::teleop::pr2_demo::{BoxOpeningDemo, DemoStyle};
use crate::teleop::scripted::episode_seed;
use crate::wire::image::Frame;

pub mod report;

pub use super::pipeline::AeMetrics;

/// One yaw of one condition.
pub type YawResult = super::pipeline::YawResult<Trial>;

/// The built-in profile the experiment runs on.
pub const PROFILE_TEXT: &str = include_str!("../../profiles/pr2.toml");

/// Options of `kata experiment pr2-box`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pr2Options {
    /// Seed of everything.
    pub seed: u64,
    /// RNNPB training epochs (upper bound).
    pub epochs: usize,
    /// Autoencoder training epochs.
    pub ae_epochs: usize,
    /// Demonstrations.
    pub demos: usize,
    /// Box yaws of the demonstrations: uniform in +-this [deg].
    pub yaw_range_deg: f64,
    /// Ticks per demonstration and per closed-loop run.
    pub steps: usize,
    /// Box yaws of the closed-loop runs, not in the data [deg].
    pub eval_yaws_deg: Vec<f64>,
    /// Trials before and after each update.
    pub trials: usize,
    /// Keep the trained autoencoder and RNNPB here, and use them instead
    /// of training when they were trained on the same options.
    #[serde(skip)]
    pub cache_dir: Option<std::path::PathBuf>,
}

impl Pr2Options {
    /// The paper's scale: 42 demonstrations, two yaws, three trials each.
    pub fn paper(seed: u64, epochs: usize) -> Self {
        Pr2Options {
            seed,
            epochs,
            ae_epochs: 30,
            demos: 42,
            yaw_range_deg: 30.0,
            steps: 90,
            eval_yaws_deg: vec![-17.0, 23.0],
            trials: 3,
            cache_dir: None,
        }
    }
}

/// One recorded demonstration: the camera frames and the commands sent, per
/// tick, with the lid's angle (for metrics only) and the labels.
#[derive(Debug, Clone)]
pub struct Pr2Demo {
    /// Camera frame seen at each tick.
    pub frames: Vec<Frame>,
    /// Follower command sent at each tick [rad].
    pub commands: Vec<Vec<f64>>,
    /// Lid angle at each tick [rad].
    pub lid_rad: Vec<f64>,
    /// Style and box yaw.
    pub labels: BTreeMap<String, String>,
    /// Time from the start to the lid passing the vertical [s].
    pub time_to_open_s: Option<f64>,
}

/// Which demonstrations the cached models were trained on: bump it when the
/// scripted demonstrator or the recording changes, so that a rerun in the
/// same `--out` trains afresh.
pub const DEMONSTRATOR_VERSION: u32 = 2;

/// The disturbance: the lid is closed this long after it first opened [s].
pub const DISTURB_AFTER_OPEN_S: f64 = 1.0;

/// The share of demonstrations in which the lid is dropped shut
/// [`DISTURB_AFTER_OPEN_S`] after it opened and the demonstrator opens it
/// again.
pub const DEMO_DROP_PROBABILITY: f64 = 0.25;

/// A drop in a demonstration leaves at least this much of it for the
/// second opening [s].
pub const DEMO_REOPEN_TIME_S: f64 = 8.0;

/// How long the demonstrator takes to react to a dropped lid [s].
pub const DEMO_REACTION_S: f64 = 0.4;

fn sim_at(arms: &Arc<Pr2Arms>, yaw_deg: f64, noise_seed: u64) -> Pr2Sim {
    let mut sim = Pr2Sim::new(Pr2Params::default(), arms.clone(), Some(noise_seed));
    sim.scene_command(&SceneCommand::Yaw(yaw_deg));
    sim
}

/// Record `opts.demos` mirrored demonstrations in lockstep: box yaw and
/// style drawn per episode, the follower commanded through `filter`.
pub fn record_demos(
    profile: &RobotProfile,
    arms: &Arc<Pr2Arms>,
    opts: &Pr2Options,
) -> Result<Vec<Pr2Demo>, ExperimentError> {
    let period = profile.control_period_s();
    let mirror = MirrorMap::from_profile(profile).ok_or_else(|| {
        ExperimentError::Setup(format!("{}: no [[mirror]] map", profile.origin.display()))
    })?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x5052_3242);
    let mut demos = Vec::with_capacity(opts.demos);
    for k in 0..opts.demos {
        let yaw = rng.random_range(-opts.yaw_range_deg..=opts.yaw_range_deg);
        let style = DemoStyle::draw(&mut rng);
        let mut sim = sim_at(arms, yaw, episode_seed(opts.seed, k));
        let mut filter = SafetyFilter::new(profile)?;
        filter.set_reference(&REST_LEFT)?;
        let mut demo = BoxOpeningDemo::new(
            arms.clone(),
            sim.scene(),
            sim.joints(Side::Left),
            style.clone(),
        );
        let mut rec = Pr2Demo {
            frames: Vec::with_capacity(opts.steps),
            commands: Vec::with_capacity(opts.steps),
            lid_rad: Vec::with_capacity(opts.steps),
            labels: style.labels(yaw).into_iter().collect(),
            time_to_open_s: None,
        };
        let mut held: Vec<f64> = REST_LEFT.to_vec();
        // In some demonstrations the lid is dropped shut a while after it
        // opened, as in the disturbance trial, and the demonstrator opens it
        // again: only where there is time left for a second opening.
        let mut drop_rng = ChaCha8Rng::seed_from_u64(episode_seed(opts.seed ^ 0x4452_4f50, k));
        let drop_lid = drop_rng.random_bool(DEMO_DROP_PROBABILITY);
        let latest_drop_s = opts.steps as f64 * period - DEMO_REOPEN_TIME_S;
        let mut dropped = false;
        for t in 0..opts.steps {
            rec.frames.push(sim.render());
            rec.lid_rad.push(sim.scene().lid_rad());
            let leader = demo.step(period);
            sim.place_leader(&leader);
            let measured = sim.measure();
            let observed: Vec<f64> = measured
                .left
                .iter()
                .chain(&measured.right)
                .copied()
                .collect();
            let wanted = mirror.follower_command(&[], &observed, &held);
            // A refused command is not sent: the follower holds the last one.
            if let Ok(passed) = filter.filter(&wanted, Some(0.0)) {
                held = passed.command;
            }
            rec.commands.push(held.clone());
            sim.command_left(&to_arm(&held));
            sim.advance(period);
            let now_s = (t + 1) as f64 * period;
            if rec.time_to_open_s.is_none() && sim.scene().is_open() {
                rec.time_to_open_s = Some(now_s);
            }
            if let Some(opened) = rec.time_to_open_s {
                if drop_lid
                    && !dropped
                    && now_s - opened >= DISTURB_AFTER_OPEN_S
                    && now_s <= latest_drop_s
                {
                    sim.scene_command(&SceneCommand::Close);
                    demo.reopen(DEMO_REACTION_S);
                    dropped = true;
                }
            }
        }
        rec.labels
            .insert("lid_dropped".into(), u8::from(dropped).to_string());
        demos.push(rec);
    }
    Ok(demos)
}

/// Ticks of a closed-loop run for the online update: the demonstrations'
/// mean time to open the box, plus the run's two settling ticks (at least
/// the update's threshold, 10 ticks, plus one).
pub fn online_update_ticks(demos: &[Pr2Demo], period_s: f64) -> usize {
    let times: Vec<f64> = demos.iter().filter_map(|d| d.time_to_open_s).collect();
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    ((mean / period_s).round() as usize + 2).max(11)
}

fn to_arm(v: &[f64]) -> ArmJoints {
    std::array::from_fn(|i| v.get(i).copied().unwrap_or(f64::NAN))
}

/// The simulated PR2 as the network sees it: each measurement is the
/// camera frame encoded to `z`; commands move the follower. It logs the
/// lid and the follower's joints per tick, and can close the lid once
/// after it has been open for a while (the disturbance).
pub struct EncodedPr2 {
    sim: Pr2Sim,
    vision: Vision,
    /// Lid angle after each advance [rad], with robot time [s].
    pub lid_trace: Vec<(f64, f64)>,
    /// Follower joints after each advance [rad].
    pub joint_trace: Vec<ArmJoints>,
    /// Close the lid this long after it first opened [s] (`None`: never).
    pub disturb_after_open_s: Option<f64>,
    /// When the lid was closed by the disturbance [s of robot time].
    pub disturbed_at_s: Option<f64>,
    opened_at_s: Option<f64>,
}

impl EncodedPr2 {
    /// A run's robot: `sim` seen through `vision`.
    pub fn new(sim: Pr2Sim, vision: Vision) -> Self {
        EncodedPr2 {
            sim,
            vision,
            lid_trace: Vec::new(),
            joint_trace: Vec::new(),
            disturb_after_open_s: None,
            disturbed_at_s: None,
            opened_at_s: None,
        }
    }
}

impl SimRobot for EncodedPr2 {
    fn measure(&mut self) -> Vec<f64> {
        let frame = self.sim.render();
        self.vision.encode(&frame)
    }
    fn apply(&mut self, command: &[f64]) {
        self.sim.command_left(&to_arm(command));
    }
    fn advance(&mut self, duration_s: f64) {
        self.sim.advance(duration_s);
        let t = self.sim.time_s();
        if self.opened_at_s.is_none() && self.sim.scene().is_open() {
            self.opened_at_s = Some(t);
        }
        if let (Some(after), Some(opened), None) = (
            self.disturb_after_open_s,
            self.opened_at_s,
            self.disturbed_at_s,
        ) {
            if t - opened >= after {
                self.sim.scene_command(&SceneCommand::Close);
                self.disturbed_at_s = Some(t);
            }
        }
        self.lid_trace.push((t, self.sim.scene().lid_rad()));
        self.joint_trace.push(self.sim.joints(Side::Left));
    }
    fn time_s(&self) -> f64 {
        self.sim.time_s()
    }
}

/// One closed-loop trial's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trial {
    /// The lid passed the vertical during the run.
    pub opened: bool,
    /// From the run's start to the lid passing the vertical [s].
    pub time_to_open_s: Option<f64>,
    /// Mean follower joint speed `||theta'||_2` over the run [rad/s].
    pub mean_joint_speed_rad_s: f64,
    /// The lowest the tool came at the lid's edge before the lid moved,
    /// relative to the closed lid's plane [m] (< 0: under the lip).
    pub lowest_at_lip_m: Option<f64>,
    /// `||theta_t - theta_init||_2` per tick [rad].
    #[serde(skip)]
    pub theta_dist: Vec<f64>,
}

/// A run and its robot's traces.
struct Ran {
    record: RunRecord,
    robot: EncodedPr2,
}

/// What runs the policy: the network, the normaliser, the vision and the
/// profile's filter.
struct Bench<'a> {
    profile: &'a RobotProfile,
    arms: Arc<Pr2Arms>,
    engine: &'a Engine,
    norm: &'a Normalizer,
    vision: &'a Vision,
    steps: usize,
}

impl Bench<'_> {
    fn run(
        &self,
        yaw_deg: f64,
        p: &[f64],
        online: Option<&mut OnlinePb>,
        noise_seed: u64,
        disturb_after_open_s: Option<f64>,
    ) -> Result<Ran, ExperimentError> {
        let sim = sim_at(&self.arms, yaw_deg, noise_seed);
        let mut robot = EncodedPr2::new(sim, self.vision.clone());
        robot.disturb_after_open_s = disturb_after_open_s;
        let period = self.profile.control_period_s();
        let mut link = LockstepLink::new(robot, self.profile.n_command(), period);
        let settings = RunSettings {
            steps: self.steps,
            settle_ticks: 2,
            start_command: REST_LEFT.to_vec(),
            state_timeout_s: 1.0,
        };
        let mut filter = SafetyFilter::new(self.profile)?;
        let record = run_closed_loop(
            &mut link,
            &mut filter,
            self.engine,
            self.norm,
            p,
            online,
            &settings,
        )?;
        let robot = link.into_robot();
        Ok(Ran { record, robot })
    }
}

/// The lowest the tool frame came, relative to the closed lid's plane, while
/// radially within the contact band of the lid's edge and before the lid
/// first moved [m]: below 0 it got under the lip, above 0 it hovered over it
/// (the closed loop's typical miss). `None`: it never came near the edge.
fn lowest_at_lip_m(
    arms: &Pr2Arms,
    yaw_deg: f64,
    joints: &[ArmJoints],
    lid_trace: &[(f64, f64)],
) -> Option<f64> {
    let mut scene = crate::sim::box_scene::BoxScene::new(Default::default());
    scene.command(&SceneCommand::Yaw(yaw_deg));
    let (length, band) = (scene.lid_length_m(), scene.params().contact_band_m);
    joints
        .iter()
        .zip(lid_trace)
        .take_while(|(_, (_, lid))| *lid < 0.01)
        .map(|(q, _)| scene.lid_coordinates(arms.tool_pose(Side::Left, q).position))
        .filter(|c| (c.radius_m - length).abs() <= band)
        .map(|c| c.radius_m * c.angle_rad.sin())
        .reduce(f64::min)
}

fn trial_of(ran: &Ran, period_s: f64, settle_s: f64, arms: &Pr2Arms, yaw_deg: f64) -> Trial {
    let joints = &ran.robot.joint_trace;
    let open_at = ran
        .robot
        .lid_trace
        .iter()
        .find(|(_, lid)| *lid > std::f64::consts::FRAC_PI_2)
        .map(|(t, _)| (t - settle_s).max(0.0));
    let start = joints.first().copied().unwrap_or(REST_LEFT);
    let speeds: Vec<f64> = joints
        .windows(2)
        .map(|w| distance(&w[1], &w[0]) / period_s)
        .collect();
    Trial {
        opened: open_at.is_some(),
        time_to_open_s: open_at,
        mean_joint_speed_rad_s: speeds.iter().sum::<f64>() / speeds.len().max(1) as f64,
        lowest_at_lip_m: lowest_at_lip_m(arms, yaw_deg, joints, &ran.robot.lid_trace),
        theta_dist: joints.iter().map(|q| distance(q, &start)).collect(),
    }
}

/// The disturbance trial.
#[derive(Debug, Clone, Serialize)]
pub struct Disturbance {
    /// The lid was closed by the simulator after it opened.
    pub disturbed: bool,
    /// The policy opened it again.
    pub reopened: bool,
    /// From the disturbance to the lid passing the vertical again [s].
    pub time_to_reopen_s: Option<f64>,
}

/// metrics.json of `pr2-box`.
#[derive(Debug, Clone, Serialize)]
pub struct Pr2Metrics {
    /// `pr2-box`.
    pub experiment: &'static str,
    /// Seed.
    pub seed: u64,
    /// RNNPB epochs.
    pub epochs: usize,
    /// Options.
    pub options: Pr2Options,
    /// Autoencoder.
    pub autoencoder: AeMetrics,
    /// RNNPB.
    pub training: RnnpbMetrics,
    /// `jvelocity-max` and `jvelocity-min`, one entry per yaw.
    pub conditions: BTreeMap<String, Vec<YawResult>>,
    /// The disturbance trial.
    pub disturbance: Disturbance,
    /// Demonstrations that opened the box, of all.
    pub demos_opened: (usize, usize),
    /// Demonstrations in which the lid was dropped and opened again.
    pub demos_reopened: usize,
    /// Ticks of the online runs in which `p` was updated.
    pub online_update_ticks: usize,
}

/// Everything the experiment produced.
pub struct Pr2Outcome {
    /// The figures.
    pub metrics: Pr2Metrics,
    /// The trained `p_k`, demo order.
    pub pks: Vec<Vec<f64>>,
    /// Demo labels, demo order.
    pub labels: Vec<BTreeMap<String, String>>,
    /// A few held-out frames with their reconstructions.
    pub frames: Vec<(Frame, Frame)>,
    /// The control period the trials ran at [s].
    pub period_s: f64,
}

/// Run the experiment end to end.
pub fn run(
    opts: &Pr2Options,
    cancel: &AtomicBool,
    mut on_progress: impl FnMut(&str, &TrainProgress),
) -> Result<Pr2Outcome, ExperimentError> {
    let profile = RobotProfile::from_toml_str(PROFILE_TEXT, std::path::Path::new("builtin:pr2"))
        .map_err(|e| ExperimentError::Setup(e.to_string()))?;
    let arms = Arc::new(
        Pr2Arms::new().map_err(|e| ExperimentError::Setup(format!("PR2 kinematics: {e}")))?,
    );
    let demos = record_demos(&profile, &arms, opts)?;
    let period = profile.control_period_s();
    // The autoencoder depends on every option but the RNNPB's epochs, so
    // that a rerun with other `--epochs` keeps it; the RNNPB on them too.
    let ae_key = format!(
        "seed {} demos {} yaw {} steps {} ae_epochs {} profile {} demonstrator {}",
        opts.seed,
        opts.demos,
        opts.yaw_range_deg,
        opts.steps,
        opts.ae_epochs,
        profile.source_hash,
        DEMONSTRATOR_VERSION
    );
    let rnnpb_key = format!("{ae_key} epochs {}", opts.epochs);
    let ae_cache = opts.cache_dir.as_ref().map(|d| Cache::new(d, ae_key));
    let rnnpb_cache = opts.cache_dir.as_ref().map(|d| Cache::new(d, rnnpb_key));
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

    // RNNPB on s = z, u = theta_ref.
    let episodes: Vec<Episode> = demos
        .iter()
        .zip(&zs)
        .enumerate()
        .map(|(k, (d, z))| Episode {
            id: format!("pr2-demo-{k:02}"),
            labels: d.labels.clone(),
            state: z.clone(),
            command: d.commands.clone(),
        })
        .collect();
    let TrainedRnnpb {
        engine,
        normalizer: norm,
        pks,
        metrics: training,
    } = train_rnnpb(
        &episodes,
        &profile,
        opts.epochs,
        opts.seed,
        &["speed", "yaw_deg"],
        rnnpb_cache.as_ref(),
        cancel,
        &mut on_progress,
    )?;

    // Closed loop.
    let bench = Bench {
        profile: &profile,
        arms: arms.clone(),
        engine: &engine,
        norm: &norm,
        vision: &vision,
        steps: opts.steps,
    };
    let settle_s = 2.0 * period;
    let p0 = vec![0.0; profile.pb_dim];
    let channels = Channels::from_profile(&profile);
    let seed_of = |i: usize| episode_seed(opts.seed.wrapping_add(7_000_001), i);
    // The online update runs while the task is being done: for as long as
    // the demonstrations took on average to open the box (settling ticks
    // included); after that the arm withdraws and rests, where a slow style
    // is still moving when a fast one has stopped.
    let online_update_ticks = online_update_ticks(&demos, period);
    // The trials before any update, once per yaw: both conditions share them.
    let mut befores: Vec<Vec<Trial>> = Vec::new();
    for (yi, &yaw) in opts.eval_yaws_deg.iter().enumerate() {
        let mut trials = Vec::new();
        for k in 0..opts.trials {
            let ran = bench.run(yaw, &p0, None, seed_of(100 * yi + k), None)?;
            trials.push(trial_of(&ran, period, settle_s, &arms, yaw));
        }
        befores.push(trials);
    }
    // The task length and the reach guard, from the demonstrations once;
    // each condition adds its style term and region.
    let online_settings = PbSettings::robust_online(Vec::new(), None, &episodes, &profile);
    let mut conditions = BTreeMap::new();
    for (name, sign) in [("jvelocity-max", -1.0), ("jvelocity-min", 1.0)] {
        let mut per_yaw = Vec::new();
        for (yi, &yaw) in opts.eval_yaws_deg.iter().enumerate() {
            let style = vec![StyleTerm {
                cost: StyleCost::Jvelocity,
                alpha: sign * robust_alpha(StyleCost::Jvelocity),
            }];
            let region = crate::model::pb::PbRegion::hull(&pks, 0.0);
            let mut online = OnlinePb::new(
                p0.clone(),
                PbSettings {
                    style,
                    region,
                    ..online_settings.clone()
                },
                channels.clone(),
            );
            online.update_ticks = Some(online_update_ticks);
            let ran = bench.run(yaw, &p0, Some(&mut online), seed_of(100 * yi + 50), None)?;
            let p_after = online.p().to_vec();
            let online_trial = trial_of(&ran, period, settle_s, &arms, yaw);
            let mut after = Vec::new();
            for k in 0..opts.trials {
                let ran = bench.run(yaw, &p_after, None, seed_of(100 * yi + 60 + k), None)?;
                after.push(trial_of(&ran, period, settle_s, &arms, yaw));
            }
            per_yaw.push(YawResult {
                yaw_deg: yaw,
                before: befores[yi].clone(),
                after,
                p_after,
                online: online_trial,
                refused_steps: online.refused_steps,
                p_trail: ran.record.p_trail.clone(),
            });
        }
        conditions.insert(name.to_string(), per_yaw);
    }
    let yaw = opts.eval_yaws_deg.first().copied().unwrap_or(0.0);
    let ran = bench.run(yaw, &p0, None, seed_of(999), Some(DISTURB_AFTER_OPEN_S))?;
    let disturbance = match ran.robot.disturbed_at_s {
        None => Disturbance {
            disturbed: false,
            reopened: false,
            time_to_reopen_s: None,
        },
        Some(at) => {
            let again = ran
                .robot
                .lid_trace
                .iter()
                .find(|(t, lid)| *t > at && *lid > std::f64::consts::FRAC_PI_2)
                .map(|(t, _)| t - at);
            Disturbance {
                disturbed: true,
                reopened: again.is_some(),
                time_to_reopen_s: again,
            }
        }
    };
    let demos_opened = (
        demos.iter().filter(|d| d.time_to_open_s.is_some()).count(),
        demos.len(),
    );
    let demos_reopened = demos
        .iter()
        .filter(|d| {
            d.labels.get("lid_dropped").map(String::as_str) == Some("1")
                && d.lid_rad
                    .last()
                    .is_some_and(|l| *l > std::f64::consts::FRAC_PI_2)
        })
        .count();
    Ok(Pr2Outcome {
        metrics: Pr2Metrics {
            experiment: "pr2-box",
            seed: opts.seed,
            epochs: opts.epochs,
            options: opts.clone(),
            autoencoder,
            training,
            conditions,
            disturbance,
            demos_opened,
            demos_reopened,
            online_update_ticks,
        },
        pks,
        labels: episodes.iter().map(|e| e.labels.clone()).collect(),
        frames,
        period_s: period,
    })
}
