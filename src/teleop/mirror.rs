//! Leader-follower mirroring from the profile's `[[mirror]]` map: each
//! follower command is a signed copy of a leader signal the robot reports
//! (a state or an observed signal). The station's mirrored-arm capture and
//! the PR2 experiment's demonstrations both turn readings into commands here.

use crate::profile::RobotProfile;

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
    /// sign, the others (and any whose reading is missing) as in `held`.
    pub fn follower_command(&self, state: &[f64], observed: &[f64], held: &[f64]) -> Vec<f64> {
        let mut out = held.to_vec();
        for &(leader, follower, sign) in &self.pairs {
            let value = match leader {
                Leader::State(i) => state.get(i),
                Leader::Observed(i) => observed.get(i),
            };
            if let (Some(v), Some(slot)) = (value, out.get_mut(follower)) {
                *slot = sign * v;
            }
        }
        out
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
}
