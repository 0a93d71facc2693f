//! The registry entry of the simulated MusashiLarm of the box closing: its
//! simulator (`sim::musashi`) and its demonstration sources (the scripted
//! box-closing demonstrator, `teleop::closing_demo`, and the hand-target jog
//! through inverse kinematics and the body image, `teleop::hand_jog`)
//! behind [`SimKind`] and [`Simulated`]. A body image learned by `kata
//! bodyimage train` is read from the robot's data directory.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::{SimKind, SimOption, Simulated};
use crate::model::body_image::BodyImage;
use crate::profile::{ProfileError, RobotProfile};
use crate::sim::musashi::robot::{MusashiSetup, SIM_NAME};
use crate::sim::musculo::layout::BodyLayout;
use crate::sim::SimRobot;
use crate::teleop::closing_demo::{closing_params, ClosingSetup, ScriptedClosingKind};
use crate::teleop::hand_jog::{HandJogKind, HandJogSetup};
use crate::teleop::ik::{ChainIk, IkSettings};
use crate::teleop::{ParamSpec, Sources};

/// MusashiLarm's entry in [`super::SIMULATORS`].
#[derive(Debug, Clone, Copy)]
pub struct Musashi;

const OPTIONS: &[SimOption] = &[SimOption {
    flag: "box-yaw",
    key: "box_yaw_deg",
    help: "The box's yaw at start [deg]",
}];

/// The inverse kinematics a demonstrator's hand target goes through:
/// position and orientation (0.1 m of weight per radian), 1 mm and about
/// 1 deg of tolerance, at most 0.2 rad of change per joint a tick, the null
/// space pulled toward the home posture.
pub fn ik_settings(home_rad: &[f64]) -> IkSettings {
    IkSettings {
        orientation_weight_m_per_rad: 0.1,
        damping_m: 0.01,
        max_iterations: 60,
        tolerance_m: 1e-3,
        tolerance_rad: 0.02,
        max_iteration_step_rad: 0.2,
        max_solve_step_rad: 0.2,
        nullspace_gain: 0.02,
        rest_rad: home_rad.to_vec(),
    }
}

/// The file a robot's learned body image is kept in:
/// `<data dir>/body_image.json` (`kata bodyimage train` writes it).
pub fn body_image_path(robot: &str) -> PathBuf {
    crate::app::paths::data_dir(robot).join("body_image.json")
}

/// The learned body image of `robot`, if one was trained; a file that does
/// not load is logged and left out (the nominal map stands in).
pub fn learned_body_image(robot: &str) -> Option<Arc<BodyImage>> {
    learned_body_image_at(&body_image_path(robot))
}

/// The body image in `path`, if there is one; a file that does not load
/// is logged and left out (the nominal map stands in).
pub fn learned_body_image_at(path: &Path) -> Option<Arc<BodyImage>> {
    if !path.exists() {
        return None;
    }
    match BodyImage::load(path) {
        Ok(h) => {
            tracing::info!("body image: {}", path.display());
            Some(Arc::new(h))
        }
        Err(e) => {
            tracing::warn!("body image not used, the nominal map stands in: {e:#}");
            None
        }
    }
}

/// The hand jog of a configured MusashiLarm: its design's chain and hand
/// point, its body image at 10 N (the paper's `f_ref`; the nominal map
/// until one is learned), from home.
pub fn hand_jog_setup(setup: &MusashiSetup) -> HandJogSetup {
    let body = setup.params.body.clone();
    let home = setup.home_rad();
    HandJogSetup {
        ik: ChainIk::new(
            body.chain.clone(),
            setup.params.hand_m,
            body.joint_limits_rad.clone(),
            ik_settings(&home),
        ),
        body,
        home_rad: home,
        f_ref_n: setup.table.home_tension_n,
        learned: None,
    }
}

/// The scripted demonstrator of a configured MusashiLarm: its capture path,
/// where its joints are in `profile`'s readings, its box.
pub fn closing_setup(
    setup: &MusashiSetup,
    profile: &RobotProfile,
) -> Result<ClosingSetup, ProfileError> {
    let layout =
        BodyLayout::new(profile, &setup.params.body).map_err(|e| ProfileError::Invalid {
            path: profile.origin.clone(),
            field: "signals".into(),
            expected: e,
        })?;
    Ok(ClosingSetup {
        jog: Arc::new(hand_jog_setup(setup)),
        layout,
        scene: setup.params.scene.clone(),
    })
}

impl SimKind for Musashi {
    fn name(&self) -> &'static str {
        SIM_NAME
    }

    fn about(&self) -> &'static str {
        "MusashiLarm closing a box lid (a designed 7-joint, 18-muscle arm; a camera on its head)"
    }

    fn default_profile(&self) -> &'static str {
        "musashilarm"
    }

    fn options(&self) -> &'static [SimOption] {
        OPTIONS
    }

    fn source_params(&self) -> Vec<ParamSpec> {
        closing_params()
    }

    fn configure(&self, profile: &RobotProfile) -> Result<Arc<dyn Simulated>, ProfileError> {
        Ok(Arc::new(MusashiSimulated::new(
            profile,
            learned_body_image(&profile.name),
        )?))
    }
}

/// A configured simulated MusashiLarm.
#[derive(Debug, Clone)]
pub struct MusashiSimulated {
    setup: MusashiSetup,
    jog: HandJogSetup,
    closing: ClosingSetup,
}

impl MusashiSimulated {
    /// The simulated arm of `profile`, its capture path and home through
    /// `learned` (a trained body image) where given, else the nominal map.
    pub fn new(
        profile: &RobotProfile,
        learned: Option<Arc<BodyImage>>,
    ) -> Result<Self, ProfileError> {
        let setup = MusashiSetup::from_profile(profile)?;
        let mut closing = closing_setup(&setup, profile)?;
        let mut jog = hand_jog_setup(&setup);
        jog.learned = learned;
        closing.jog = Arc::new(jog.clone());
        Ok(MusashiSimulated {
            setup,
            jog,
            closing,
        })
    }
}

impl Simulated for MusashiSimulated {
    fn robot(&self, noise_seed: Option<u64>) -> Box<dyn SimRobot> {
        Box::new(self.setup.robot(noise_seed))
    }

    /// The home posture through the body image the capture path uses (the
    /// learned one where trained): where the station homes the arm and
    /// where a play run, and so its PB update, starts.
    fn home_command(&self) -> Vec<f64> {
        self.jog.home_lengths_m()
    }

    fn home_s(&self) -> f64 {
        self.setup.table.settle_s
    }

    /// None: the box's yaw is the demonstrator's to set.
    fn labels(&self) -> Vec<(String, String)> {
        Vec::new()
    }

    fn sources(&self) -> Sources {
        vec![
            Arc::new(ScriptedClosingKind::new(self.closing.clone())),
            Arc::new(HandJogKind::new(self.jog.clone())),
        ]
    }

    fn tracked_hand(&self) -> Option<Arc<HandJogSetup>> {
        Some(self.closing.jog.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A body image found in the data directory is the one the capture
    /// path, the homing and a play run's start go through; a file that does
    /// not load leaves the nominal map in place.
    #[test]
    fn a_learned_body_image_drives_the_capture_path_and_the_home_command() {
        let profile = crate::robots::profile("musashilarm").unwrap();
        let nominal = MusashiSimulated::new(&profile, None).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("body_image.json");
        assert!(learned_body_image_at(&path).is_none());
        // The body image of an arm whose first muscle is 5 mm longer at rest.
        let mut body = nominal.setup.params.body.clone();
        body.muscles[0].l0_m += 0.005;
        BodyImage::untrained(&body, 8, 1)
            .unwrap()
            .save(&path)
            .unwrap();
        let learned = learned_body_image_at(&path).expect("the body image loads");
        let with = MusashiSimulated::new(&profile, Some(learned)).unwrap();
        let (a, b) = (nominal.home_command(), with.home_command());
        assert!((b[0] - a[0] - 0.005).abs() < 1e-6, "{} vs {}", b[0], a[0]);
        assert!(a[1..]
            .iter()
            .zip(&b[1..])
            .all(|(x, y)| (x - y).abs() < 1e-6));
        for source in with.sources() {
            let start = source.build(&source.info().defaults()).start_command();
            assert!((start[0] - b[0]).abs() < 1e-12, "{}", source.info().name);
        }
        std::fs::write(&path, "{ not a body image").unwrap();
        assert!(learned_body_image_at(&path).is_none());
    }
}
