//! Learning a muscle-driven robot's body image from its own motion
//! (`kata bodyimage train`): the arm babbles through random postures and
//! co-contraction tensions, each command through the safety filter, every
//! tick's `(theta, f, l)` is a sample (the motors' lengths `l` and the
//! tensions they make hold at every instant, settled or not), and the
//! [`BodyImage`]'s correction is fitted on most of them and judged on the
//! rest against the nominal map.

use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::control::send_filtered;
use crate::link::safety::SafetyFilter;
use crate::link::RobotLink;
use crate::model::body_image::{BodyImage, BodyImageFit, BodySample};
use crate::profile::RobotProfile;
use crate::sim::musculo::layout::BodyLayout;
use crate::sim::musculo::BodyParams;

/// How to babble and fit.
#[derive(Debug, Clone, PartialEq)]
pub struct BabbleOptions {
    /// Samples to collect (ticks).
    pub samples: usize,
    /// Ticks spent going to and holding each random posture.
    pub ticks_per_posture: usize,
    /// Co-contraction tensions drawn per posture, `[min, max]` [N].
    pub tension_range_n: [f64; 2],
    /// Share of each joint's range kept clear at both ends [1].
    pub range_margin: f64,
    /// Share of the samples held out to judge the fit [1].
    pub held_out: f64,
    /// Adam steps and rate of the fit.
    pub fit_steps: usize,
    /// Adam learning rate.
    pub fit_lr: f64,
    /// Hidden units of the correction.
    pub hidden: usize,
    /// Seed of the postures, tensions, split and weights.
    pub seed: u64,
}

impl Default for BabbleOptions {
    fn default() -> Self {
        BabbleOptions {
            samples: 3000,
            ticks_per_posture: 10,
            tension_range_n: [10.0, 120.0],
            range_margin: 0.1,
            held_out: 0.2,
            fit_steps: 2000,
            fit_lr: 0.01,
            hidden: 16,
            seed: 0,
        }
    }
}

/// What `kata bodyimage train` reports.
#[derive(Debug, Clone, Serialize)]
pub struct BodyImageReport {
    /// Samples collected.
    pub samples: usize,
    /// Of them, held out.
    pub held_out: usize,
    /// Held-out RMS length error of the learned body image [mm].
    pub rms_mm: f64,
    /// Held-out RMS length error of the nominal map [mm].
    pub nominal_rms_mm: f64,
    /// The same on the training samples [mm].
    pub train_rms_mm: f64,
    /// The fit.
    pub fit: BodyImageFit,
    /// Robot time babbled [s].
    pub robot_s: f64,
    /// Wall time: babbling and fitting [s].
    pub wall_s: f64,
}

/// Babble `opts.samples` ticks on `link`: from `home_rad`, random postures
/// within the joints' ranges and random co-contractions, commanded by the
/// nominal body image of `design` through `filter`; every tick's reading
/// with the lengths the robot held is a sample (non-finite readings are
/// dropped).
pub fn babble(
    link: &mut dyn RobotLink,
    filter: &mut SafetyFilter,
    profile: &RobotProfile,
    design: &BodyParams,
    home_rad: &[f64],
    opts: &BabbleOptions,
) -> Result<Vec<BodySample>, String> {
    let layout = BodyLayout::new(profile, design)?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let timeout = Duration::from_secs_f64(profile.state_timeout_s);
    let mut held = design.nominal_lengths_m(home_rad, opts.tension_range_n[0]);
    let mut samples = Vec::with_capacity(opts.samples);
    let mut seq = None;
    let mut goal = held.clone();
    let mut tick = 0usize;
    while samples.len() < opts.samples {
        if tick.is_multiple_of(opts.ticks_per_posture.max(1)) {
            let q: Vec<f64> = design
                .joint_limits_rad
                .iter()
                .map(|[lo, hi]| {
                    let m = opts.range_margin * (hi - lo);
                    rng.random_range(lo + m..=hi - m)
                })
                .collect();
            let [f_lo, f_hi] = opts.tension_range_n;
            goal = design.nominal_lengths_m(&q, rng.random_range(f_lo..=f_hi));
        }
        tick += 1;
        let age = 0.0;
        if let Some(sent) = send_filtered(link, filter, &goal, age).map_err(|e| e.to_string())? {
            held = sent;
        }
        let Some(state) = link.next_state(seq, timeout).map_err(|e| e.to_string())? else {
            continue;
        };
        seq = Some(state.seq);
        let (theta, f) = layout.read(&state.values, &state.observed);
        if theta.iter().chain(&f).chain(&held).all(|v| v.is_finite()) {
            samples.push(BodySample {
                theta_rad: theta,
                tension_n: f,
                length_m: held.clone(),
            });
        }
        if tick > 10 * opts.samples.max(1) {
            return Err(format!(
                "only {} of {} samples in {tick} ticks: the robot's readings are not finite",
                samples.len(),
                opts.samples
            ));
        }
    }
    Ok(samples)
}

/// Fit a body image of `design` to `samples` (the last `held_out` share
/// judged), reporting both errors.
pub fn fit(
    design: &BodyParams,
    samples: &[BodySample],
    opts: &BabbleOptions,
) -> Result<(BodyImage, BodyImageReport), String> {
    let start = Instant::now();
    // Hold out whole postures, not ticks next to training ones.
    let n_held = ((samples.len() as f64 * opts.held_out).round() as usize).min(samples.len());
    let (train, test) = samples.split_at(samples.len() - n_held);
    let mut h = BodyImage::untrained(design, opts.hidden, opts.seed).map_err(|e| e.to_string())?;
    let fit = h
        .fit(train, opts.fit_steps, opts.fit_lr)
        .map_err(|e| e.to_string())?;
    let (rms, nominal) = h.rms_mm(test).map_err(|e| e.to_string())?;
    let (train_rms, _) = h.rms_mm(train).map_err(|e| e.to_string())?;
    Ok((
        h,
        BodyImageReport {
            samples: samples.len(),
            held_out: test.len(),
            rms_mm: rms,
            nominal_rms_mm: nominal,
            train_rms_mm: train_rms,
            fit,
            robot_s: 0.0,
            wall_s: start.elapsed().as_secs_f64(),
        },
    ))
}

/// Learn a body image on a simulated arm: babble `opts.samples` ticks on
/// `robot` in lockstep at `profile`'s control rate, every command through a
/// fresh safety filter, then [`fit`]; the report carries the robot time
/// babbled and the whole wall time.
pub fn learn_on_sim(
    robot: Box<dyn crate::sim::SimRobot>,
    profile: &RobotProfile,
    design: &BodyParams,
    home_rad: &[f64],
    opts: &BabbleOptions,
) -> Result<(BodyImage, BodyImageReport), String> {
    let start = Instant::now();
    let mut link = crate::sim::lockstep::LockstepLink::new(
        robot,
        profile.n_command(),
        profile.control_period_s(),
    );
    let mut filter = SafetyFilter::new(profile).map_err(|e| e.to_string())?;
    let samples = babble(&mut link, &mut filter, profile, design, home_rad, opts)?;
    let robot_s = link.into_robot().time_s();
    let (image, mut report) = fit(design, &samples, opts)?;
    report.robot_s = robot_s;
    report.wall_s = start.elapsed().as_secs_f64();
    Ok((image, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robots::Robot;
    use crate::sim::lockstep::LockstepLink;
    use crate::sim::musashi::robot::MusashiSetup;
    use crate::sim::SimRobot;

    #[test]
    fn babbling_on_the_simulated_arm_learns_a_body_image_within_1_mm_better_than_nominal() {
        let robot = Robot::resolve("musashilarm").unwrap();
        let profile = robot.profile.clone();
        let setup = MusashiSetup::from_profile(&profile).unwrap();
        let sim = robot.sim.clone().unwrap();
        let opts = BabbleOptions {
            samples: 1200,
            fit_steps: 800,
            seed: 11,
            ..BabbleOptions::default()
        };
        let mut link = LockstepLink::new(
            sim.robot(Some(11)),
            profile.n_command(),
            profile.control_period_s(),
        );
        let mut filter = SafetyFilter::new(&profile).unwrap();
        let body = &setup.params.body;
        let samples = babble(
            &mut link,
            &mut filter,
            &profile,
            body,
            &setup.home_rad(),
            &opts,
        )
        .unwrap();
        assert_eq!(samples.len(), 1200);
        // Every command went through the filter: lengths move 1 cm a tick at most.
        for w in samples.windows(2) {
            for (a, b) in w[0].length_m.iter().zip(&w[1].length_m) {
                assert!((a - b).abs() <= 0.01 + 1e-9);
            }
        }
        let (image, report) = fit(body, &samples, &opts).unwrap();
        assert!(report.rms_mm < 1.0, "{report:?}");
        assert!(report.rms_mm < 0.5 * report.nominal_rms_mm, "{report:?}");
        // The capture path's question, lengths at 10 N in a posture: the
        // learned ones hold the arm nearer it than the nominal map's.
        let posture = [0.5, 0.3, 0.1, 1.2, 0.2, 0.1, 0.0];
        let off = |lengths: Vec<f64>| -> f64 {
            let mut r = setup.robot(None);
            r.apply(&lengths);
            r.advance(3.0);
            let q = r.observe();
            q.iter()
                .zip(&posture)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let learned = off(image.lengths_at_tension_m(&posture, 40.0).unwrap());
        let nominal = off(body.nominal_lengths_m(&posture, 40.0));
        assert!(
            learned < 0.6 * nominal,
            "learned {learned} rad, nominal {nominal} rad off"
        );
    }

    #[test]
    fn a_profile_without_the_bodys_signals_is_named() {
        let tendon = crate::robots::profile("tendon-1dof").unwrap();
        let musashi =
            MusashiSetup::from_profile(&crate::robots::profile("musashilarm").unwrap()).unwrap();
        let err = crate::sim::musculo::layout::BodyLayout::new(&tendon, &musashi.params.body)
            .unwrap_err();
        assert!(
            err.contains("tendon-1dof") && err.contains("shoulder_flexion"),
            "{err}"
        );
    }
}
