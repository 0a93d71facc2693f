//! Leader-follower mirroring from the profile's `[[mirror]]` map: each
//! follower command is a signed copy of a leader signal the robot reports
//! (a state or an observed signal). The station's mirrored-arm capture
//! ([`MirrorSourceKind`], any robot whose profile has a map), the simulated
//! persons of `teleop::pr2_person` and the PR2 experiment's demonstrations
//! all turn readings into commands here.

use super::{CommandSource, Reading, SourceInfo, SourceKind};
use crate::profile::RobotProfile;

/// The device a mirrored episode records.
pub const MIRROR_DEVICE: &str = "leader arm";

/// Where a leader signal is read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Leader {
    /// Index into the state `s`.
    State(usize),
    /// Index into the observed signals.
    Observed(usize),
}

/// A profile's mirror map, resolved to indices.
#[derive(Debug, Clone, PartialEq)]
pub struct MirrorMap {
    /// (leader, follower command index, sign).
    pairs: Vec<(Leader, usize, f64)>,
}

impl MirrorMap {
    /// The map of `profile`, `None` when it has no `[[mirror]]` entries.
    /// (Validation already checked every name; an entry whose names are not
    /// found is left out.)
    pub fn from_profile(profile: &RobotProfile) -> Option<MirrorMap> {
        let state = profile.state_signals();
        let commands = profile.command_signals();
        let pairs: Vec<(Leader, usize, f64)> = profile
            .mirror
            .iter()
            .filter_map(|m| {
                let leader = state
                    .iter()
                    .position(|s| s.name == m.leader)
                    .map(Leader::State)
                    .or_else(|| profile.observed_index(&m.leader).map(Leader::Observed))?;
                let follower = commands.iter().position(|s| s.name == m.follower)?;
                Some((leader, follower, m.sign))
            })
            .collect();
        (!pairs.is_empty()).then_some(MirrorMap { pairs })
    }

    /// The follower command for the leader readings `state` and `observed`
    /// (profile order): each mirrored channel its leader's value times its
    /// sign, the others (and any whose reading is missing or not finite) as
    /// in `held`.
    pub fn follower_command(&self, state: &[f64], observed: &[f64], held: &[f64]) -> Vec<f64> {
        let mut out = held.to_vec();
        for &(leader, follower, sign) in &self.pairs {
            let value = match leader {
                Leader::State(i) => state.get(i),
                Leader::Observed(i) => observed.get(i),
            };
            if let (Some(v), Some(slot)) = (value.filter(|v| v.is_finite()), out.get_mut(follower))
            {
                *slot = sign * v;
            }
        }
        out
    }
}

/// A follower that mirrors the leader tick by tick, holding its last
/// command where a reading is missing.
#[derive(Debug, Clone, PartialEq)]
pub struct MirrorFollower {
    map: MirrorMap,
    start: Vec<f64>,
    held: Vec<f64>,
}

impl MirrorFollower {
    /// A follower of `map` that starts (and homes) at `start`.
    pub fn new(map: MirrorMap, start: Vec<f64>) -> Self {
        MirrorFollower {
            map,
            held: start.clone(),
            start,
        }
    }

    /// The command it starts from.
    pub fn start(&self) -> &[f64] {
        &self.start
    }

    /// Back to the start command.
    pub fn reset(&mut self) {
        self.held = self.start.clone();
    }

    /// The follower command for `reading`.
    pub fn follow(&mut self, reading: &Reading<'_>) -> Vec<f64> {
        self.held = self
            .map
            .follower_command(reading.state, reading.observed, &self.held);
        self.held.clone()
    }
}

/// Mirrored-arm capture as a station source: a person moves the leader (a
/// real PR2's gravity-compensated right arm, say) and the follower is
/// commanded to the mirrored angles, through the safety filter like every
/// source. It starts from the robot's home command where kata knows one;
/// else it sends nothing (NaN, which the filter refuses) until the leader's
/// first reading.
#[derive(Debug, Clone)]
pub struct MirrorSourceKind {
    map: MirrorMap,
    start: Vec<f64>,
    info: SourceInfo,
}

impl MirrorSourceKind {
    /// The mirror source of `profile`, `None` when it has no map; `home`
    /// is the robot's home command, if known.
    pub fn from_profile(profile: &RobotProfile, home: Option<Vec<f64>>) -> Option<Self> {
        let map = MirrorMap::from_profile(profile)?;
        Some(MirrorSourceKind {
            map,
            start: home.unwrap_or_else(|| vec![f64::NAN; profile.n_command()]),
            info: SourceInfo {
                name: "mirror",
                title: "mirrored leader arm",
                device: MIRROR_DEVICE,
                params: Vec::new(),
                axes: Vec::new(),
                scripted: false,
            },
        })
    }
}

impl SourceKind for MirrorSourceKind {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn build(&self, _params: &[f64]) -> Box<dyn CommandSource> {
        Box::new(MirrorFollower::new(self.map.clone(), self.start.clone()))
    }
}

impl CommandSource for MirrorFollower {
    fn start_command(&self) -> Vec<f64> {
        self.start.clone()
    }

    fn reset(&mut self) {
        MirrorFollower::reset(self);
    }

    fn next_command(&mut self, reading: &Reading<'_>) -> Vec<f64> {
        self.follow(reading)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::pr2::{mirrored, ArmJoints};

    #[test]
    fn the_pr2_map_mirrors_the_right_arm_onto_the_left() {
        let p = RobotProfile::from_toml_str(
            include_str!("../../profiles/pr2.toml"),
            std::path::Path::new("pr2.toml"),
        )
        .unwrap();
        let map = MirrorMap::from_profile(&p).unwrap();
        let right: ArmJoints = [-0.4, 0.5, -0.7, -1.1, 0.6, -0.9, 0.3];
        let mut observed = vec![9.0; 7];
        observed.extend(right);
        let held = vec![0.0; 7];
        let cmd = map.follower_command(&[0.0; 12], &observed, &held);
        assert_eq!(cmd, mirrored(&right).to_vec());
        // A short reading leaves the unmirrored channels held.
        let cmd = map.follower_command(&[], &observed[..10], &[7.0; 7]);
        assert_eq!(&cmd[3..], &[7.0; 4]);
        assert_eq!(cmd[0], 0.4);
        let tendon = crate::robots::profile("tendon-1dof").unwrap();
        assert!(MirrorMap::from_profile(&tendon).is_none());
    }

    #[test]
    fn the_mirror_source_follows_the_leader_and_holds_without_it() {
        let p = crate::robots::profile("pr2").unwrap();
        let kind = MirrorSourceKind::from_profile(&p, None).unwrap();
        assert_eq!(kind.info().name, "mirror");
        let mut src = kind.build(&[]);
        // No home known: nothing to send until the leader is read.
        assert!(src.start_command().iter().all(|v| v.is_nan()));
        let right: ArmJoints = [-0.4, 0.5, -0.7, -1.1, 0.6, -0.9, 0.3];
        let mut observed = vec![0.0; 7];
        observed.extend(right);
        let u = src.next_command(&Reading {
            state: &[],
            observed: &observed,
        });
        assert_eq!(u, mirrored(&right).to_vec());
        // A lost reading (NaN) holds the last command.
        observed[7] = f64::NAN;
        let u2 = src.next_command(&Reading {
            state: &[],
            observed: &observed,
        });
        assert_eq!(u2[0], u[0]);
        let home = vec![0.1; 7];
        let kind = MirrorSourceKind::from_profile(&p, Some(home.clone())).unwrap();
        assert_eq!(kind.build(&[]).start_command(), home);
    }
}
