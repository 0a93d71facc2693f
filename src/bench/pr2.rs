//! `kata bench pr2`: the PR2 path's speeds, as JSON. The simulator and its
//! camera (real-time factor), one IK solve, one frame encoded, the
//! autoencoder's training throughput, an RNNPB epoch on the experiment's
//! data shape, one online PB iteration, and the whole tick from a camera
//! frame to the command leaving the safety filter, with the online update on.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use super::{median_min, percentiles, MedianMin, Percentiles};
use crate::control::ClosedLoop;
use crate::episode::Episode;
use crate::experiment::pr2::{record_demos, Pr2Options};
use crate::link::safety::SafetyFilter;
use crate::model::ae_engine::{AeParams, Engine as AeEngine};
use crate::model::autoencoder::{hwc_u8_into_chw_f32, AutoencoderConfig};
use crate::model::pb::{robust_alpha, Channels, OnlinePb, PbSettings, StyleCost, StyleTerm};
use crate::model::train::{TrainConfig, Trainer};
use crate::model::vision::{Vision, AE_BATCH, AE_LR};
use crate::profile::RobotProfile;
use crate::sim::pr2::kinematics::{IkParams, Pr2Arms, Side};
use crate::sim::pr2::{Pr2Params, Pr2Sim, REST_LEFT};
use crate::teleop::pr2_demo::{BoxOpeningDemo, DemoStyle};

/// Result of `kata bench pr2`.
#[derive(Debug, Clone, Serialize)]
pub struct Pr2Bench {
    /// Simulated seconds per wall second, physics and a camera frame every tick.
    pub sim_real_time_factor: f64,
    /// One 96x96 camera frame rendered [ms].
    pub render_ms: Percentiles,
    /// One warm-started IK solve of the demonstrator's hand [us].
    pub ik_solve_us: Percentiles,
    /// One frame encoded to z, batch 1 [ms].
    pub encode_ms: Percentiles,
    /// Autoencoder training throughput, batch 64 [images/s].
    pub ae_train_images_per_s: MedianMin,
    /// One RNNPB training epoch on the experiment's data [ms].
    pub rnnpb_epoch_ms: MedianMin,
    /// One online PB iteration (N_max = 20, terms A and jvelocity) [ms].
    pub online_pb_iteration_ms: MedianMin,
    /// Frame in to command out, online update on [ms].
    pub whole_tick_ms: Percentiles,
    /// The whole tick's p99 as a share of the control period [%].
    pub whole_tick_p99_percent_of_period: f64,
    /// Episodes x ticks of the RNNPB data.
    pub batch: [usize; 2],
    /// Autoencoder parameters.
    pub ae_parameters: usize,
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Run the benchmark with `reps` repetitions of the slow parts.
pub fn run(profile: &RobotProfile, reps: usize) -> Result<Pr2Bench, String> {
    let reps = reps.max(3);
    let arms = Arc::new(Pr2Arms::new().map_err(|e| e.to_string())?);
    let period = profile.control_period_s();

    // Simulator + camera, and the IK of the demonstrator, over whole demos.
    let (mut render, mut ik, mut sim_wall, mut sim_time) = (Vec::new(), Vec::new(), 0.0, 0.0);
    let ik_params = IkParams {
        max_restarts: 0,
        max_iterations: 60,
        ..IkParams::default()
    };
    for k in 0..reps {
        let mut sim = Pr2Sim::new(Pr2Params::default(), arms.clone(), Some(k as u64));
        let mut demo = BoxOpeningDemo::new(
            arms.clone(),
            sim.scene(),
            sim.joints(Side::Left),
            DemoStyle::default(),
        );
        let mut seed = REST_LEFT;
        while !demo.is_done() {
            let leader = demo.step(period);
            let t = Instant::now();
            let solved = arms
                .solve_position_ik(Side::Left, demo.hand_m(), &seed, &ik_params)
                .map_err(|e| e.to_string())?;
            ik.push(t.elapsed().as_secs_f64() * 1e6);
            seed = solved.q;
            let t = Instant::now();
            sim.place_leader(&leader);
            sim.command_left(&crate::sim::pr2::mirrored(&leader));
            sim.advance(period);
            let _ = sim.measure();
            let r = Instant::now();
            std::hint::black_box(sim.render());
            render.push(ms_since(r));
            sim_wall += t.elapsed().as_secs_f64();
            sim_time += period;
        }
    }

    // The experiment's data shape: 42 mirrored demonstrations, z from an
    // untrained encoder (the cost does not depend on the weights).
    let cfg = AutoencoderConfig::paper();
    let params = AeParams::init_pytorch(&cfg, 1);
    let opts = Pr2Options::paper(1, 0);
    let demos = record_demos(profile, &arms, &opts).map_err(|e| e.to_string())?;
    let mut vision = Vision::from_params(params.clone()).map_err(|e| e.to_string())?;
    let mut encode = Vec::new();
    let episodes: Vec<Episode> = demos
        .iter()
        .enumerate()
        .map(|(k, d)| Episode {
            id: format!("bench-{k}"),
            labels: d.labels.clone(),
            state: d
                .frames
                .iter()
                .map(|f| {
                    let t = Instant::now();
                    let z = vision.encode(f);
                    encode.push(ms_since(t));
                    z
                })
                .collect(),
            command: d.commands.clone(),
        })
        .collect();

    // Autoencoder training throughput on the demos' frames.
    let len = cfg.image_len();
    let mut images = vec![0.0f32; AE_BATCH * len];
    for (f, out) in demos
        .iter()
        .flat_map(|d| d.frames.iter())
        .zip(images.chunks_exact_mut(len))
    {
        hwc_u8_into_chw_f32(&cfg, &f.rgb, out).map_err(|e| e.to_string())?;
    }
    let mut engine = AeEngine::new(params.clone(), AE_LR);
    let mut ws = engine.workspace(AE_BATCH);
    let _ = engine.train_step(&mut ws, &images);
    let ae_rate: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            let _ = engine.train_step(&mut ws, &images);
            AE_BATCH as f64 / t.elapsed().as_secs_f64()
        })
        .collect();

    // RNNPB epoch, online PB iteration, and the whole tick.
    let mut trainer = Trainer::new(
        &episodes,
        profile.n_state(),
        TrainConfig {
            pb_dim: profile.pb_dim,
            ..TrainConfig::default()
        },
    );
    trainer.step();
    let epoch: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            trainer.step();
            ms_since(t)
        })
        .collect();
    let channels = Channels::from_profile(profile);
    let style = vec![StyleTerm {
        cost: StyleCost::Jvelocity,
        alpha: -robust_alpha(StyleCost::Jvelocity),
    }];
    let online = OnlinePb::new(
        vec![0.0; profile.pb_dim],
        PbSettings::robust(true, style, None),
        channels,
    );
    let mut cl = ClosedLoop::new(
        &trainer.engine,
        &trainer.normalizer,
        REST_LEFT.to_vec(),
        vec![0.0; profile.pb_dim],
        Some(online),
    );
    let mut filter = SafetyFilter::new(profile).map_err(|e| e.to_string())?;
    let (mut tick, mut online_ms) = (Vec::new(), Vec::new());
    let frames: Vec<_> = demos.iter().take(4).flat_map(|d| d.frames.iter()).collect();
    for f in frames {
        let t = Instant::now();
        let z = vision.encode(f);
        let step = cl.propose(&trainer.engine, &z);
        let sent = filter
            .filter(&step.proposed, Some(0.0))
            .map(|p| p.command)
            .unwrap_or_else(|_| cl.held.clone());
        let o = Instant::now();
        let its = cl.commit(&trainer.engine, &trainer.normalizer, step, sent);
        if !its.is_empty() {
            online_ms.push(ms_since(o));
        }
        tick.push(ms_since(t));
    }
    let whole = percentiles(tick);
    Ok(Pr2Bench {
        sim_real_time_factor: sim_time / sim_wall.max(1e-12),
        render_ms: percentiles(render),
        ik_solve_us: percentiles(ik),
        encode_ms: percentiles(encode),
        ae_train_images_per_s: median_min(ae_rate),
        rnnpb_epoch_ms: median_min(epoch),
        online_pb_iteration_ms: median_min(online_ms),
        whole_tick_p99_percent_of_period: whole.p99 / (period * 1e3) * 100.0,
        whole_tick_ms: whole,
        batch: [
            episodes.len(),
            episodes.iter().map(Episode::len).max().unwrap_or(0),
        ],
        ae_parameters: cfg.n_params(),
    })
}
