//! musashi-box's demonstrations: the scripted person holding a tracker
//! closes the box through the whole capture path (the tracker's stream, its
//! calibration at the robot's hand, the tracked hand's IK and the learned
//! body image at the demonstrator's `f_ref`, the safety filter).

use std::collections::BTreeMap;
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{MusashiOptions, SHUT_RAD};
use crate::clock::{Clock, ManualClock};
use crate::experiment::ExperimentError;
use crate::link::safety::SafetyFilter;
use crate::profile::RobotProfile;
use crate::sim::musashi::robot::{MusashiRobot, MusashiSetup};
use crate::sim::musculo::layout::BodyLayout;
use crate::sim::SimRobot;
use crate::teleop::closing_demo::tracker::{room_frame, ScriptedTracker};
use crate::teleop::hand_jog::HandJogSetup;
use crate::teleop::scripted::episode_seed;
use crate::teleop::tracker::{Calibration, PoseSlot, TrackedHandKind};
use crate::teleop::{CommandSource, Reading};
use crate::wire::image::Frame;

/// One recorded demonstration.
#[derive(Debug, Clone)]
pub struct MusashiDemo {
    /// Camera frame of each tick.
    pub frames: Vec<Frame>,
    /// The profile's state of each tick (the latents NaN until encoded).
    pub state: Vec<Vec<f64>>,
    /// Muscle lengths sent at each tick [m].
    pub commands: Vec<Vec<f64>>,
    /// Lid angle at each tick [rad].
    pub lid_rad: Vec<f64>,
    /// Speed and box yaw.
    pub labels: BTreeMap<String, String>,
    /// From the first tick to the lid shut [s].
    pub time_to_close_s: Option<f64>,
    /// Ticks at which the IK could not reach the tracked target.
    pub unreachable_ticks: usize,
}

/// The arm at `yaw_deg`, settled at home holding `home_command`.
pub(super) fn robot_at(
    setup: &MusashiSetup,
    yaw_deg: f64,
    home_command: &[f64],
    noise_seed: u64,
) -> Result<MusashiRobot, ExperimentError> {
    let mut robot = setup.robot(Some(noise_seed));
    robot
        .scene_command(&format!("yaw {yaw_deg}"))
        .map_err(ExperimentError::Setup)?;
    robot.apply(home_command);
    robot.advance(setup.table.settle_s);
    Ok(robot)
}

/// Record `opts.demos` demonstrations through the whole capture path: the
/// person calibrates the tracker at the robot's hand once, then closes the
/// box at a yaw, a speed and an `f_ref` drawn per episode, through `jog`
/// (the arm's IK and body image at `f_ref = 10 N`, each episode's `f_ref`
/// put in a copy). Returns them and the calibration found.
pub fn record_demos(
    profile: &RobotProfile,
    setup: &MusashiSetup,
    jog: Arc<HandJogSetup>,
    opts: &MusashiOptions,
) -> Result<(Vec<MusashiDemo>, Calibration), ExperimentError> {
    let period = profile.control_period_s();
    let settle_s = setup.table.settle_s;
    let layout = BodyLayout::new(profile, &setup.params.body).map_err(ExperimentError::Setup)?;
    let clock = Arc::new(ManualClock::new());
    let slot = Arc::new(PoseSlot::new("scripted VIVE controller"));
    let kind = TrackedHandKind::new(jog.clone(), slot.clone(), None, clock.clone());
    let mut person = ScriptedTracker::new(
        &jog.home_pose(),
        slot,
        room_frame(),
        opts.seed ^ 0x5649_5645,
    );
    let home_command = jog.home_lengths_m();
    let hand_of = |robot: &mut MusashiRobot| {
        let (theta, _) = layout.read(&robot.measure(), &robot.observe());
        theta
            .iter()
            .all(|q| q.is_finite())
            .then(|| jog.ik.hand_pose(&theta))
    };

    // Calibration: the controller held at the robot's hand, at home.
    let mut robot = robot_at(setup, 0.0, &home_command, episode_seed(opts.seed, 999))?;
    clock.advance(settle_s);
    let at_hand = hand_of(&mut robot)
        .ok_or_else(|| ExperimentError::Setup("the arm's joint readings are not finite".into()))?;
    person.hold(&at_hand, 0.0, clock.now_s());
    let calibration = kind.calibrate().map_err(ExperimentError::Setup)?;

    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x4d55_5341);
    let mut demos = Vec::with_capacity(opts.demos);
    for k in 0..opts.demos {
        let yaw = rng.random_range(-opts.yaw_range_deg..=opts.yaw_range_deg);
        let [lo, hi] = opts.speed_range;
        let speed = rng.random_range(lo..=hi);
        let [lo, hi] = opts.f_ref_range_n;
        let f_ref_n = if hi > lo {
            rng.random_range(lo..=hi)
        } else {
            lo
        };
        // This demonstration's capture path: the same tracker, calibration
        // and IK, the body image at the demonstrator's co-contraction.
        let mut styled = (*jog).clone();
        styled.f_ref_n = f_ref_n;
        let styled = TrackedHandKind::new(
            Arc::new(styled),
            kind.tracker().clone(),
            Some(calibration),
            clock.clone(),
        );
        let mut source = styled.source();
        source.reset();
        let mut robot = robot_at(
            setup,
            yaw,
            &source.start_command(),
            episode_seed(opts.seed, k),
        )?;
        // Between recordings the person holds the controller at home.
        let from = clock.now_s();
        clock.advance(settle_s);
        person.hold(&jog.home_pose(), from, clock.now_s());
        let mut filter = SafetyFilter::new(profile)?;
        filter.set_reference(&source.start_command())?;
        let mut held = source.start_command();
        person.start(&setup.params.scene, yaw, speed);
        let mut rec = MusashiDemo {
            frames: Vec::with_capacity(opts.steps),
            state: Vec::with_capacity(opts.steps),
            commands: Vec::with_capacity(opts.steps),
            lid_rad: Vec::with_capacity(opts.steps),
            labels: [
                ("speed".to_string(), format!("{speed:.3}")),
                ("yaw_deg".to_string(), format!("{yaw:.2}")),
                ("f_ref_n".to_string(), format!("{f_ref_n:.2}")),
            ]
            .into_iter()
            .collect(),
            time_to_close_s: None,
            unreachable_ticks: 0,
        };
        for tick in 0..opts.steps {
            let (state, observed) = (robot.measure(), robot.observe());
            let frame = robot
                .camera()
                .ok_or_else(|| ExperimentError::Setup("the simulated arm has no camera".into()))?;
            rec.frames.push(frame);
            rec.lid_rad.push(robot.sim().scene().lid_rad());
            let (theta, _) = layout.read(&state, &observed);
            let seen = theta
                .iter()
                .all(|q| q.is_finite())
                .then(|| jog.ik.hand_pose(&theta).position_m);
            person.tick(seen, clock.now_s(), period);
            let wanted = source.next_command(&Reading {
                state: &state,
                observed: &observed,
            });
            if source
                .status()
                .is_some_and(|s| s.warning.is_some_and(|w| w.contains("reach")))
            {
                rec.unreachable_ticks += 1;
            }
            // A refused command is not sent: the arm holds the last one.
            if let Ok(passed) = filter.filter(&wanted, Some(0.0)) {
                held = passed.command;
            }
            rec.state.push(state);
            rec.commands.push(held.clone());
            robot.apply(&held);
            robot.advance(period);
            clock.advance(period);
            if rec.time_to_close_s.is_none() && robot.sim().scene().lid_rad() <= SHUT_RAD {
                // Whole ticks: robot time summed tick by tick drifts by
                // 1e-15 s, which a comparison of times must not see.
                rec.time_to_close_s = Some((tick + 1) as f64 * period);
            }
        }
        demos.push(rec);
    }
    Ok((demos, calibration))
}

/// Ticks of a closed-loop run for the online update: the demonstrations'
/// mean time to close the box, plus the run's two settling ticks (at least
/// the update's threshold, 10 ticks, plus one).
pub fn online_update_ticks(demos: &[MusashiDemo], period_s: f64) -> usize {
    let times: Vec<f64> = demos.iter().filter_map(|d| d.time_to_close_s).collect();
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    ((mean / period_s).round() as usize + 2).max(11)
}
