//! Where a musculoskeletal body's joints and muscles are in a robot's
//! readings, by the JointState entry names of the profile's signals.

use crate::profile::{RobotProfile, Signal, SignalKind, Wire};

use super::BodyParams;

/// Where each of the body's joints and muscles is in the robot's readings:
/// joint `j`'s angle at `observed[joints[j]]` or `values[..]`, muscle `i`'s
/// tension at `values[tensions[i]]`, matched by the JointState entry names.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyLayout {
    joints: Vec<(bool, usize)>,
    tensions: Vec<usize>,
}

impl BodyLayout {
    /// The layout of `body` in `profile`'s signals; the error names what is
    /// missing.
    pub fn new(profile: &RobotProfile, body: &BodyParams) -> Result<BodyLayout, String> {
        let entry = |s: &Signal| match &s.wire {
            Wire::JointState { joint, .. } => Some(joint.clone()),
            _ => None,
        };
        let find = |signals: &[Signal], kind: SignalKind, name: &str| {
            signals
                .iter()
                .position(|s| s.kind == kind && entry(s).as_deref() == Some(name))
        };
        let state = profile.state_signals();
        let joints = body
            .chain
            .specs()
            .map(|j| {
                find(state, SignalKind::JointAngle, &j.name)
                    .map(|i| (false, i))
                    .or_else(|| {
                        find(&profile.observed, SignalKind::JointAngle, &j.name).map(|i| (true, i))
                    })
                    .ok_or_else(|| {
                        format!(
                            "profile `{}` does not read joint `{}`",
                            profile.name, j.name
                        )
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let tensions = body
            .muscles
            .iter()
            .map(|m| {
                find(state, SignalKind::MuscleTension, &m.name).ok_or_else(|| {
                    format!(
                        "profile `{}` has no tension state of muscle `{}`",
                        profile.name, m.name
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(BodyLayout { joints, tensions })
    }

    /// Angles [rad] and tensions [N] of one reading.
    pub fn read(&self, values: &[f64], observed: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let theta = self
            .joints
            .iter()
            .map(|&(obs, i)| {
                let from = if obs { observed } else { values };
                from.get(i).copied().unwrap_or(f64::NAN)
            })
            .collect();
        let f = self
            .tensions
            .iter()
            .map(|&i| values.get(i).copied().unwrap_or(f64::NAN))
            .collect();
        (theta, f)
    }
}
