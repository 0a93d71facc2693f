//! The registry entry of the simulated PR2 of the box opening: its
//! simulator (`sim::pr2`) and its simulated persons at the leader arm
//! (`teleop::pr2_person`) behind [`SimKind`] and [`Simulated`]. The
//! mirrored-arm source itself comes from the profile's `[[mirror]]` map, for
//! a real PR2 as for this one (`Robot::sources`).

use std::sync::Arc;

use super::{SimKind, SimOption, Simulated};
use crate::profile::{ProfileError, RobotProfile};
use crate::sim::pr2::robot::{Pr2Setup, SIM_NAME};
use crate::sim::SimRobot;
use crate::teleop::mirror::MirrorMap;
use crate::teleop::pr2_person::{scripted_params, HandJogKind, PersonSetup, ScriptedPersonKind};
use crate::teleop::{ParamSpec, Sources};

/// The PR2's entry in [`super::SIMULATORS`].
#[derive(Debug, Clone, Copy)]
pub struct Pr2;

const OPTIONS: &[SimOption] = &[SimOption {
    flag: "box-yaw",
    key: "box_yaw_deg",
    help: "The box's yaw at start [deg]",
}];

impl SimKind for Pr2 {
    fn name(&self) -> &'static str {
        SIM_NAME
    }

    fn about(&self) -> &'static str {
        "PR2 opening a box with its left arm, mirrored from the right (a camera on its head)"
    }

    fn default_profile(&self) -> &'static str {
        "pr2"
    }

    fn options(&self) -> &'static [SimOption] {
        OPTIONS
    }

    fn source_params(&self) -> Vec<ParamSpec> {
        scripted_params()
    }

    fn configure(&self, profile: &RobotProfile) -> Result<Arc<dyn Simulated>, ProfileError> {
        let setup = Pr2Setup::from_profile(profile)?;
        let map = MirrorMap::from_profile(profile).ok_or_else(|| ProfileError::Invalid {
            path: profile.origin.clone(),
            field: "mirror".into(),
            expected: "expected a `[[mirror]]` map: the simulated PR2 is taught by mirroring"
                .into(),
        })?;
        let person = PersonSetup {
            arms: setup.arms.clone(),
            scene: setup.params.scene.clone(),
            map,
            home_left: setup.params.rest_left,
            period_s: profile.control_period_s(),
        };
        Ok(Arc::new(Pr2Simulated { setup, person }))
    }
}

/// A configured simulated PR2.
#[derive(Debug, Clone)]
pub struct Pr2Simulated {
    setup: Pr2Setup,
    person: PersonSetup,
}

impl Simulated for Pr2Simulated {
    fn robot(&self, noise_seed: Option<u64>) -> Box<dyn SimRobot> {
        Box::new(self.setup.robot(noise_seed))
    }

    /// The follower's rest posture, out of the camera's view of the box.
    fn home_command(&self) -> Vec<f64> {
        self.setup.params.rest_left.to_vec()
    }

    fn home_s(&self) -> f64 {
        self.setup.config.settle_s
    }

    /// None: the box's yaw is the person's to set, a label of its own.
    fn labels(&self) -> Vec<(String, String)> {
        Vec::new()
    }

    fn sources(&self) -> Sources {
        vec![
            Arc::new(ScriptedPersonKind::new(self.person.clone())),
            Arc::new(HandJogKind::new(self.person.clone())),
        ]
    }
}
