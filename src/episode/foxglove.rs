//! A Foxglove layout for a robot's episodes: one plot per kind of signal
//! (joint angles, tensions, lengths, commands, observed joints, the leader
//! arm's joints where the profile mirrors one) and the camera, with message
//! paths into the topics an episode records.
//!
//! A path names an array element by index (`/arm/joint_states.position[0]`):
//! Foxglove cannot pick a `JointState` entry by its name. The index is where
//! kata's own encoder ([`StateCodec::encode`], which kata's simulators and
//! the robot bridges' tests publish with) puts the joint; a robot that orders
//! its joints otherwise needs its layout edited.

use serde_json::{json, Map, Value};

use crate::profile::{JointField, RobotProfile, Signal, SignalKind, SignalRole, Wire};
use crate::wire::codec::StateCodec;
use crate::wire::topics::Topic;

/// Foxglove's plot panel type (the part of a panel id before `!`).
const PLOT_PANEL: &str = "Plot";
/// Foxglove's image panel type.
const IMAGE_PANEL: &str = "Image";
/// The config key of a panel's own title in Foxglove.
const FOXGLOVE_TITLE: &str = "foxglovePanelTitle";
/// The same in Lichtblick, Foxglove Studio's open-source continuation,
/// which reads the same layouts.
const LICHTBLICK_TITLE: &str = "lichtblickPanelTitle";

/// The message path of `signal` in an episode of robot `robot`, with
/// `state_index(topic, joint)` giving a joint's place in its topic's
/// messages; `None` for a signal not on the wire.
fn signal_path(
    robot: &str,
    signal: &Signal,
    state_index: &dyn Fn(&str, &str) -> Option<usize>,
) -> Option<String> {
    match &signal.wire {
        Wire::JointState {
            topic,
            field,
            joint,
        } => {
            let array = match field {
                JointField::Position => "position",
                JointField::Velocity => "velocity",
                JointField::Effort => "effort",
            };
            let i = state_index(topic, joint)?;
            Some(format!("/{robot}/{topic}.{array}[{i}]"))
        }
        Wire::ArrayElement { topic, index } => Some(format!("/{robot}/{topic}.data[{index}]")),
        Wire::Derived => None,
    }
}

/// The plot group a signal belongs to, as its panel's title; `leader`:
/// the signal drives a follower through the profile's mirror map.
fn group_title(signal: &Signal, leader: bool) -> String {
    let what = match (signal.role, signal.kind) {
        (SignalRole::Command, _) => "commands",
        (SignalRole::Observed, SignalKind::JointAngle) if leader => "leader joint angles",
        (SignalRole::Observed, SignalKind::JointAngle) => "observed joint angles",
        (SignalRole::Observed, _) => "observed",
        (_, SignalKind::JointAngle) => "joint angles",
        (_, SignalKind::JointVelocity) => "joint velocities",
        (_, SignalKind::MuscleTension) => "muscle tensions",
        (_, SignalKind::MuscleLength) => "muscle lengths",
        (_, SignalKind::ImageLatent) => "image latent",
    };
    format!("{what} [{}]", signal.unit)
}

/// Split `panels` (ids) into a balanced tree of `direction` splits.
fn split(panels: &[String], direction: &str) -> Value {
    match panels {
        [] => Value::Null,
        [one] => json!(one),
        _ => {
            let (a, b) = panels.split_at(panels.len() / 2);
            json!({
                "first": split(a, direction),
                "second": split(b, direction),
                "direction": direction,
                "splitPercentage": 100.0 * a.len() as f64 / panels.len() as f64,
            })
        }
    }
}

/// A Foxglove layout (JSON, for Foxglove's "Import layout") that shows the
/// episodes of robot `robot` with profile `profile`.
pub fn layout(profile: &RobotProfile, robot: &str) -> Value {
    let codec = StateCodec::new(profile);
    let zeros_state = vec![0.0; codec.n_state()];
    let zeros_observed = vec![0.0; codec.n_observed()];
    let encoded = codec.encode(&zeros_state, &zeros_observed, 0.0);
    let state_index = |topic: &str, joint: &str| {
        encoded
            .iter()
            .find(|(t, _)| *t == topic)
            .and_then(|(_, msg)| msg.name.iter().position(|n| n == joint))
    };
    // Plot panels in the profile's order of first appearance.
    let mut groups: Vec<(String, Vec<Value>)> = Vec::new();
    for signal in profile.signals.iter().chain(&profile.observed) {
        let Some(path) = signal_path(robot, signal, &state_index) else {
            continue;
        };
        let leader = profile.mirror.iter().any(|m| m.leader == signal.name);
        let title = group_title(signal, leader);
        let line = json!({
            "value": path,
            "enabled": true,
            "timestampMethod": "receiveTime",
            "label": format!("{} [{}]", signal.name, signal.unit),
        });
        match groups.iter_mut().find(|(t, _)| *t == title) {
            Some((_, lines)) => lines.push(line),
            None => groups.push((title, vec![line])),
        }
    }
    let mut config = Map::new();
    let mut plots = Vec::new();
    for (k, (title, paths)) in groups.into_iter().enumerate() {
        let id = format!("{PLOT_PANEL}!kata{k}");
        config.insert(
            id.clone(),
            json!({
                "title": title,
                FOXGLOVE_TITLE: title,
                LICHTBLICK_TITLE: title,
                "paths": paths,
                "showXAxisLabels": true,
                "showYAxisLabels": true,
                "showLegend": true,
                "legendDisplay": "left",
                "sidebarDimension": 220,
                "isSynced": true,
                "xAxisVal": "timestamp",
            }),
        );
        plots.push(id);
    }
    let plots_tree = split(&plots, "column");
    let tree = match &profile.camera {
        Some(camera) => {
            let topic = Topic::of::<crate::wire::msg::Image>(robot, &camera.topic).ros_topic;
            let id = format!("{IMAGE_PANEL}!kata");
            config.insert(
                id.clone(),
                json!({
                    FOXGLOVE_TITLE: "camera",
                    LICHTBLICK_TITLE: "camera",
                    "imageMode": { "imageTopic": topic },
                    "cameraState": {},
                }),
            );
            json!({
                "first": plots_tree,
                "second": id,
                "direction": "row",
                "splitPercentage": 60.0,
            })
        }
        None => plots_tree,
    };
    json!({
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": { "speed": 1.0 },
        "layout": tree,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robots::Robot;

    /// Every message path of a layout: (panel title, path).
    fn paths(layout: &Value) -> Vec<(String, String)> {
        let mut out = Vec::new();
        for panel in layout["configById"].as_object().unwrap().values() {
            for p in panel["paths"].as_array().into_iter().flatten() {
                out.push((
                    panel["title"].as_str().unwrap().to_string(),
                    p["value"].as_str().unwrap().to_string(),
                ));
            }
        }
        out
    }

    #[test]
    fn the_tendon_layout_plots_every_signal_on_its_topic() {
        let kit = Robot::resolve("tendon-1dof").unwrap();
        let l = layout(&kit.profile, "tendon-1dof");
        let all = paths(&l);
        assert_eq!(all.len(), kit.profile.signals.len(), "{all:?}");
        assert!(all.contains(&(
            "joint angles [rad]".into(),
            "/tendon-1dof/joint_states.position[0]".into()
        )));
        assert!(all.contains(&(
            "muscle tensions [N]".into(),
            "/tendon-1dof/muscle_states.effort[2]".into()
        )));
        assert!(all.contains(&(
            "commands [m]".into(),
            "/tendon-1dof/muscle_controller/commands.data[1]".into()
        )));
        // Every panel of the tree has its config, and no camera panel.
        let tree = l["layout"].to_string();
        for id in l["configById"].as_object().unwrap().keys() {
            assert!(tree.contains(id.as_str()), "{id} not in {tree}");
        }
        assert!(!tree.contains(IMAGE_PANEL));
    }

    #[test]
    fn the_pr2_layout_shows_the_camera_and_both_arms() {
        let kit = Robot::resolve("pr2").unwrap();
        let l = layout(&kit.profile, "pr2");
        let camera = kit.profile.camera.as_ref().unwrap();
        assert_eq!(
            l["configById"]["Image!kata"]["imageMode"]["imageTopic"],
            format!("/pr2/{}", camera.topic)
        );
        let all = paths(&l);
        // The latent is computed by kata, not recorded: no path.
        let on_wire = kit
            .profile
            .signals
            .iter()
            .chain(&kit.profile.observed)
            .filter(|s| s.wire != Wire::Derived)
            .count();
        assert_eq!(all.len(), on_wire, "{all:?}");
        // Two joints never share an index on one topic and array.
        let mut seen = std::collections::BTreeSet::new();
        for (_, p) in &all {
            assert!(seen.insert(p.clone()), "{p} twice");
        }
        // The leader arm (the mirror map's leaders) has a plot of its own,
        // beside the follower's measured joints.
        let titled = |t: &str| all.iter().filter(|(title, _)| title == t).count();
        assert_eq!(
            titled("leader joint angles [rad]"),
            kit.profile.mirror.len()
        );
        assert_eq!(titled("observed joint angles [rad]"), 7);
    }

    #[test]
    fn the_layouts_in_assets_are_the_profiles_layouts() {
        for robot in ["tendon-1dof", "pr2"] {
            let kit = Robot::resolve(robot).unwrap();
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("assets/foxglove")
                .join(format!("{robot}.json"));
            let text = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let committed: Value = serde_json::from_str(&text).unwrap();
            assert_eq!(
                committed,
                layout(&kit.profile, robot),
                "{} is stale: rewrite it with `kata episodes --robot {robot} layout --out {}`",
                path.display(),
                path.display()
            );
        }
    }
}
