//! The robots kata knows, in one place: the built-in profiles, the default
//! robot, and the registry of simulators that a profile's `[sim.NAME]` table
//! names. Everything else (the station, the command line, the experiments)
//! asks here; a new robot is a profile, a simulator in `sim/`, its
//! demonstrators in `teleop/` and one entry in [`SIMULATORS`].

use std::fmt;
use std::sync::Arc;

use crate::profile::{ProfileError, RobotProfile};
use crate::sim::SimRobot;
use crate::teleop::hand_jog::HandJogSetup;
use crate::teleop::mirror::MirrorSourceKind;
use crate::teleop::{ParamSpec, Sources};

pub mod musashi;
pub mod pr2;
pub mod tendon;

/// The profile `kata` alone (and every `--profile` default) runs.
pub const DEFAULT_PROFILE: &str = "tendon-1dof";

/// The profiles embedded in the binary: `(name, TOML source)`.
pub const BUILTIN_PROFILES: &[(&str, &str)] = &[
    ("tendon-1dof", include_str!("../profiles/tendon-1dof.toml")),
    ("pr2", include_str!("../profiles/pr2.toml")),
    ("musashilarm", include_str!("../profiles/musashilarm.toml")),
];

/// Homing time of a robot without a simulator to say otherwise [s].
pub const DEFAULT_HOME_S: f64 = 2.0;

/// Every simulator kata has, by the name of its `[sim.NAME]` table.
pub static SIMULATORS: &[&dyn SimKind] = &[&tendon::Tendon, &pr2::Pr2, &musashi::Musashi];

/// A constant of a simulator that the command line may set
/// (`kata sim NAME serve --FLAG VALUE`), overriding the profile's table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOption {
    /// The flag, e.g. `r`.
    pub flag: &'static str,
    /// The field of `[sim.NAME]` it sets, e.g. `r_m`.
    pub key: &'static str,
    /// Help text, with the unit.
    pub help: &'static str,
}

/// A kind of simulated robot: what a profile's `[sim.NAME]` table names.
pub trait SimKind: Sync {
    /// The table's name, e.g. `tendon` (also `kata sim NAME`).
    fn name(&self) -> &'static str;
    /// One line about it, for `kata sim --help`.
    fn about(&self) -> &'static str;
    /// The profile `kata sim NAME` uses by default.
    fn default_profile(&self) -> &'static str;
    /// Constants the command line may override.
    fn options(&self) -> &'static [SimOption];
    /// The parameters of its demonstration sources, for command-line flags.
    fn source_params(&self) -> Vec<ParamSpec>;
    /// Parse and check `profile`'s `[sim.NAME]` table (errors name the file
    /// and the field) and the profile's signals against the simulator.
    fn configure(&self, profile: &RobotProfile) -> Result<Arc<dyn Simulated>, ProfileError>;
}

/// A configured simulated robot: what the station, `kata sim` and the
/// experiments need of it.
pub trait Simulated: Send + Sync + fmt::Debug {
    /// A new robot at rest; sensor noise seeded by `noise_seed` (`None`: off).
    fn robot(&self, noise_seed: Option<u64>) -> Box<dyn SimRobot>;
    /// The command that homes the robot and that it holds at start, profile
    /// order and units.
    fn home_command(&self) -> Vec<f64>;
    /// How long homing (settling before an episode) takes [s of robot time].
    fn home_s(&self) -> f64;
    /// Its demonstration sources: scripted demonstrators first, then jog.
    fn sources(&self) -> Sources;
    /// The labels an episode on it gets: its configuration (e.g. `r`).
    fn labels(&self) -> Vec<(String, String)>;
    /// Its hand as a tracker drives it (inverse kinematics and the body
    /// image), where it has one.
    fn tracked_hand(&self) -> Option<Arc<HandJogSetup>> {
        None
    }
}

/// The simulator called `name`, if kata has it.
pub fn sim_kind(name: &str) -> Option<&'static dyn SimKind> {
    SIMULATORS.iter().copied().find(|k| k.name() == name)
}

/// The names of every simulator, for messages.
pub fn sim_names() -> Vec<&'static str> {
    SIMULATORS.iter().map(|k| k.name()).collect()
}

/// The profile a command runs on: `profile` (`--profile`) when given, else
/// `robot` (`--robot`) when it names a built-in profile, else
/// [`DEFAULT_PROFILE`].
pub fn profile_for<'a>(profile: Option<&'a str>, robot: Option<&'a str>) -> &'a str {
    profile
        .or(robot.filter(|r| BUILTIN_PROFILES.iter().any(|(n, _)| n == r)))
        .unwrap_or(DEFAULT_PROFILE)
}

/// The profile `name_or_path` (a built-in name or a TOML file), with its
/// simulator's table checked too.
pub fn profile(name_or_path: &str) -> Result<RobotProfile, ProfileError> {
    Ok(Robot::resolve(name_or_path)?.profile.as_ref().clone())
}

/// A robot: its profile and, when it is simulated, its simulator.
#[derive(Debug, Clone)]
pub struct Robot {
    /// The validated profile.
    pub profile: Arc<RobotProfile>,
    /// The configured simulator of a `[sim.NAME]` profile.
    pub sim: Option<Arc<dyn Simulated>>,
}

impl Robot {
    /// The robot of profile `name_or_path` (a built-in name or a TOML file).
    pub fn resolve(name_or_path: &str) -> Result<Robot, ProfileError> {
        Robot::from_profile(RobotProfile::resolve_in(name_or_path, BUILTIN_PROFILES)?)
    }

    /// The robot of `profile`: its `[sim.NAME]` table configured by the
    /// simulator of that name.
    pub fn from_profile(profile: RobotProfile) -> Result<Robot, ProfileError> {
        let sim = match &profile.sim {
            None => None,
            Some(table) => {
                let kind = sim_kind(&table.name).ok_or_else(|| ProfileError::Invalid {
                    path: profile.origin.clone(),
                    field: format!("sim.{}", table.name),
                    expected: format!(
                        "expected a simulator kata has ({}), found `{}`",
                        sim_names().join(", "),
                        table.name
                    ),
                })?;
                Some(kind.configure(&profile)?)
            }
        };
        Ok(Robot {
            profile: Arc::new(profile),
            sim,
        })
    }

    /// The robot of `profile` with constants of its `[sim.NAME]` table set
    /// to `sets` (`(field, value)`, from the command line) before they are
    /// checked.
    pub fn with_sim_overrides(
        mut profile: RobotProfile,
        sets: &[(String, f64)],
    ) -> Result<Robot, ProfileError> {
        if !sets.is_empty() {
            let Some(sim) = profile.sim.as_mut() else {
                return Err(ProfileError::Invalid {
                    path: profile.origin.clone(),
                    field: "sim".into(),
                    expected: "expected a `[sim.NAME]` table to set constants of, found none"
                        .into(),
                });
            };
            for (key, value) in sets {
                sim.table.insert(key.clone(), toml::Value::Float(*value));
            }
        }
        Robot::from_profile(profile)
    }

    /// Its demonstration sources: its simulator's (scripted demonstrators
    /// first, then jog), then the mirrored leader arm where the profile has
    /// a `[[mirror]]` map (a real robot's too).
    pub fn sources(&self) -> Sources {
        let mut sources = self.sim.as_ref().map_or_else(Vec::new, |s| s.sources());
        if let Some(m) = MirrorSourceKind::from_profile(&self.profile, self.home_command()) {
            sources.push(Arc::new(m));
        }
        sources
    }

    /// Its hand as a tracker drives it, where it has one (its simulator's).
    pub fn tracked_hand(&self) -> Option<Arc<HandJogSetup>> {
        self.sim.as_ref().and_then(|s| s.tracked_hand())
    }

    /// The command that homes it, when kata knows one (its simulator's).
    pub fn home_command(&self) -> Option<Vec<f64>> {
        self.sim.as_ref().map(|s| s.home_command())
    }

    /// How long homing takes [s of robot time]: its simulator's settling
    /// time, else [`DEFAULT_HOME_S`].
    pub fn home_s(&self) -> f64 {
        self.sim.as_ref().map_or(DEFAULT_HOME_S, |s| s.home_s())
    }

    /// Homing in control ticks (at least one).
    pub fn home_ticks(&self) -> usize {
        (self.home_s() / self.profile.control_period_s())
            .round()
            .max(1.0) as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_profile_is_built_in_and_simulated() {
        let robot = Robot::resolve(DEFAULT_PROFILE).unwrap();
        assert_eq!(robot.profile.name, DEFAULT_PROFILE);
        assert!(robot.sim.is_some());
        assert_eq!(robot.home_ticks(), 10);
        let names: Vec<_> = robot.sources().iter().map(|s| s.info().name).collect();
        assert_eq!(names, ["scripted", "jog"]);
        assert!(sim_kind("tendon").is_some());
        assert!(sim_kind("nope").is_none());
    }

    #[test]
    fn the_profile_comes_from_profile_then_robot_then_the_default() {
        assert_eq!(profile_for(Some("x.toml"), Some("tendon-1dof")), "x.toml");
        assert_eq!(profile_for(None, Some("tendon-1dof")), "tendon-1dof");
        assert_eq!(profile_for(None, Some("arm-7")), DEFAULT_PROFILE);
        assert_eq!(profile_for(None, None), DEFAULT_PROFILE);
    }

    #[test]
    fn an_unknown_simulator_or_profile_is_named() {
        let text =
            include_str!("../profiles/tendon-1dof.toml").replace("[sim.tendon]", "[sim.arm]");
        let p = RobotProfile::from_toml_str(&text, std::path::Path::new("arm.toml")).unwrap();
        let err = Robot::from_profile(p).unwrap_err().to_string();
        assert!(
            err.contains("arm.toml") && err.contains("sim.arm") && err.contains("tendon"),
            "{err}"
        );
        let err = profile("no-such-robot").unwrap_err().to_string();
        assert!(
            err.contains("no-such-robot") && err.contains("tendon-1dof"),
            "{err}"
        );
    }
}
