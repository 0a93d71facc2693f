//! `kata bench musashi`: the MusashiLarm capture path's speeds, as JSON. The
//! simulator (physics and a camera frame every tick: the real-time factor),
//! one warm-started IK solve of a hand target moving as a demonstrator's
//! hand does, one body-image evaluation, and the capture tick from a hand
//! target to the command leaving the safety filter.

use std::time::Instant;

use k::nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{percentiles, Percentiles};
use crate::link::safety::SafetyFilter;
use crate::model::body_image::BodyImage;
use crate::profile::RobotProfile;
use crate::robots::musashi::hand_jog_setup;
use crate::sim::musashi::robot::MusashiSetup;
use crate::sim::SimRobot;
use crate::teleop::ik::IkTarget;

/// Result of `kata bench musashi`.
#[derive(Debug, Clone, Serialize)]
pub struct MusashiBench {
    /// Simulated seconds per wall second, physics and a camera frame every tick.
    pub sim_real_time_factor: f64,
    /// The same, physics alone.
    pub sim_physics_real_time_factor: f64,
    /// One control period of physics [ms].
    pub physics_tick_ms: Percentiles,
    /// One 96x96 camera frame rendered [ms].
    pub render_ms: Percentiles,
    /// One warm-started IK solve, position and orientation [ms].
    pub ik_solve_ms: Percentiles,
    /// Share of those solves that reached the target [1].
    pub ik_reached_fraction: f64,
    /// One body-image evaluation, 18 lengths from 7 angles [us] (the
    /// nominal map).
    pub body_image_us: Percentiles,
    /// One learned body-image evaluation, 18 lengths from 7 angles and 18
    /// tensions through the correction network (16 hidden units; the cost
    /// does not depend on the weights) [us].
    pub learned_body_image_us: Percentiles,
    /// Hand target to command out of the safety filter: IK, the nominal and
    /// the learned body image, filter [ms].
    pub capture_tick_ms: Percentiles,
    /// Ticks measured.
    pub ticks: usize,
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Run the benchmark over `reps` simulated hand paths of 30 s each.
pub fn run(profile: &RobotProfile, reps: usize) -> Result<MusashiBench, String> {
    let setup = MusashiSetup::from_profile(profile).map_err(|e| e.to_string())?;
    let jog = hand_jog_setup(&setup);
    let period = profile.control_period_s();
    let ticks_per_rep = (30.0 / period).round() as usize;
    let mut filter = SafetyFilter::new(profile).map_err(|e| e.to_string())?;
    let (mut physics, mut render, mut ik, mut image, mut capture) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut reached = 0usize;
    let learned = BodyImage::untrained(&setup.params.body, 16, 0).map_err(|e| e.to_string())?;
    let mut learned_us = Vec::new();
    for rep in 0..reps.max(1) {
        let mut rng = ChaCha8Rng::seed_from_u64(rep as u64);
        let mut robot = setup.robot(Some(rep as u64));
        let home = jog.home_rad.clone();
        let start = jog.ik.hand_pose(&home);
        robot.apply(&jog.lengths_m(&home));
        robot.advance(setup.table.settle_s);
        let mut q = home.clone();
        let mut held = jog.lengths_m(&home);
        for tick in 0..ticks_per_rep {
            // A slow figure of eight in front of the body, with tremor.
            let t = tick as f64 * period;
            let path = Vector3::new(
                0.08 * (0.5 * t).sin(),
                0.06 * (1.0 * t).sin(),
                0.05 * (0.5 * t).cos() - 0.05,
            );
            let tremor = Vector3::from_fn(|_, _| rng.random_range(-0.002..0.002));
            let target = IkTarget::pose(start.position_m + path + tremor, &start.rotation);
            let t0 = Instant::now();
            let sol = jog.ik.solve(&target, &q);
            ik.push(ms_since(t0));
            reached += usize::from(sol.reached);
            let t1 = Instant::now();
            let lengths = jog.lengths_m(&sol.q_rad);
            image.push(t1.elapsed().as_secs_f64() * 1e6);
            let t4 = Instant::now();
            std::hint::black_box(
                learned
                    .lengths_at_tension_m(&sol.q_rad, jog.f_ref_n)
                    .map_err(|e| e.to_string())?,
            );
            learned_us.push(t4.elapsed().as_secs_f64() * 1e6);
            let sent = filter
                .filter(&lengths, Some(0.0))
                .map(|p| p.command)
                .unwrap_or_else(|_| held.clone());
            capture.push(ms_since(t0));
            q = sol.q_rad;
            held = sent.clone();
            let t2 = Instant::now();
            robot.apply(&sent);
            robot.advance(period);
            let _ = robot.measure();
            physics.push(ms_since(t2));
            let t3 = Instant::now();
            std::hint::black_box(robot.camera());
            render.push(ms_since(t3));
        }
    }
    let n = physics.len();
    let physics_s: f64 = physics.iter().sum::<f64>() / 1e3;
    let render_s: f64 = render.iter().sum::<f64>() / 1e3;
    let sim_s = n as f64 * period;
    Ok(MusashiBench {
        sim_real_time_factor: sim_s / (physics_s + render_s).max(1e-12),
        sim_physics_real_time_factor: sim_s / physics_s.max(1e-12),
        physics_tick_ms: percentiles(physics),
        render_ms: percentiles(render),
        ik_solve_ms: percentiles(ik),
        ik_reached_fraction: reached as f64 / n.max(1) as f64,
        body_image_us: percentiles(image),
        learned_body_image_us: percentiles(learned_us),
        capture_tick_ms: percentiles(capture),
        ticks: n,
    })
}
