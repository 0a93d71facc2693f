//! The registry entry of the paper's 1-DOF tendon arm: its simulator
//! (`sim::tendon`) and its demonstrators (`teleop::scripted`,
//! `teleop::keyboard`) behind [`SimKind`] and [`Simulated`].

use std::sync::Arc;

use super::{SimKind, SimOption, Simulated};
use crate::profile::{ProfileError, RobotProfile};
use crate::sim::tendon::{body_image, TendonArm, TendonParams, SIM_NAME};
use crate::sim::SimRobot;
use crate::teleop::keyboard::TendonJogSource;
use crate::teleop::scripted::{demo_params, TendonDemoSource};
use crate::teleop::{ParamSpec, Sources};

/// The tendon arm's entry in [`super::SIMULATORS`].
#[derive(Debug, Clone, Copy)]
pub struct Tendon;

const OPTIONS: &[SimOption] = &[SimOption {
    flag: "r",
    key: "r_m",
    help: "Pulley radius r [m] (the robot configuration)",
}];

impl SimKind for Tendon {
    fn name(&self) -> &'static str {
        SIM_NAME
    }

    fn about(&self) -> &'static str {
        "The paper's 1-DOF tendon arm (three muscles on a pulley)"
    }

    fn default_profile(&self) -> &'static str {
        "tendon-1dof"
    }

    fn options(&self) -> &'static [SimOption] {
        OPTIONS
    }

    fn source_params(&self) -> Vec<ParamSpec> {
        demo_params()
    }

    fn configure(&self, profile: &RobotProfile) -> Result<Arc<dyn Simulated>, ProfileError> {
        Ok(Arc::new(TendonSim {
            params: TendonParams::from_profile(profile)?,
        }))
    }
}

/// A configured tendon arm.
#[derive(Debug, Clone)]
pub struct TendonSim {
    /// Its constants.
    pub params: TendonParams,
}

impl Simulated for TendonSim {
    fn robot(&self, noise_seed: Option<u64>) -> Box<dyn SimRobot> {
        Box::new(TendonArm::new(self.params.clone(), noise_seed))
    }

    /// The body image of 0 rad at the demonstrator's starting force.
    fn home_command(&self) -> Vec<f64> {
        body_image(&self.params, 0.0, self.params.f_ref_start_n).to_vec()
    }

    fn home_s(&self) -> f64 {
        self.params.settle_s
    }

    /// `r`: the pulley radius [m], the configuration experiment 1 varies.
    fn labels(&self) -> Vec<(String, String)> {
        self.params.configuration_labels()
    }

    fn sources(&self) -> Sources {
        vec![
            Arc::new(TendonDemoSource::new(&self.params)),
            Arc::new(TendonJogSource::new(&self.params)),
        ]
    }
}
