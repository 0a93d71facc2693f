//! Topic naming: a robot's topics are relative to its name (topic
//! `joint_states` of robot `arm` is the Zenoh key `arm/joint_states`), as
//! `zenoh-bridge-ros2dds` lays out the ROS 2 topic `/arm/joint_states`.

use super::msg::{
    Bool, CompressedImage, Float64MultiArray, Image, JointState, RosMessage, StringMsg,
};
use crate::profile::{ImageFormat, RobotProfile};

/// The Zenoh key of `topic` on robot `robot`: `robot/topic`.
pub fn key_expr(robot: &str, topic: &str) -> String {
    format!("{robot}/{topic}")
}

/// `/NAME/joint_states` -> `joint_states` for robot `NAME` (the ROS 2 topic
/// name as recorded, back to the profile's relative topic).
pub fn relative_topic<'a>(topic: &'a str, robot: &str) -> &'a str {
    let t = topic.strip_prefix('/').unwrap_or(topic);
    t.strip_prefix(robot)
        .and_then(|r| r.strip_prefix('/'))
        .unwrap_or(t)
}

/// One topic of a robot, with its message type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topic {
    /// Zenoh key, e.g. `arm/joint_states`.
    pub key: String,
    /// ROS 2 topic name as recorded, e.g. `/arm/joint_states`.
    pub ros_topic: String,
    /// ROS 2 type name, e.g. `sensor_msgs/msg/JointState`.
    pub type_name: &'static str,
    /// Its `ros2msg` schema.
    pub schema: &'static str,
}

impl Topic {
    /// Topic `relative` of robot `robot`, carrying messages of type `M`.
    pub fn of<M: RosMessage>(robot: &str, relative: &str) -> Self {
        let key = key_expr(robot, relative);
        Topic {
            ros_topic: format!("/{key}"),
            key,
            type_name: M::TYPE_NAME,
            schema: M::SCHEMA,
        }
    }

    /// Topic `key` (a full Zenoh key, not under a robot's name, e.g. a
    /// tracker's `vive/controller/pose`), carrying messages of type `M`.
    pub fn absolute<M: RosMessage>(key: &str) -> Self {
        Topic {
            ros_topic: format!("/{key}"),
            key: key.to_string(),
            type_name: M::TYPE_NAME,
            schema: M::SCHEMA,
        }
    }

    /// Whether it carries states (`sensor_msgs/msg/JointState`).
    pub fn is_state(&self) -> bool {
        self.type_name == JointState::TYPE_NAME
    }
}

/// Every topic of robot `robot` laid out as `profile` says: state (and
/// observed signals), commands, the camera, status and e-stop (what an
/// episode records).
pub fn robot_topics(profile: &RobotProfile, robot: &str) -> Vec<Topic> {
    let mut topics: Vec<Topic> = profile
        .state_topics()
        .into_iter()
        .map(|t| Topic::of::<JointState>(robot, t))
        .collect();
    topics.extend(
        profile
            .command_topics()
            .into_iter()
            .map(|(t, _)| Topic::of::<Float64MultiArray>(robot, t)),
    );
    if let Some(c) = &profile.camera {
        topics.push(match c.format {
            ImageFormat::Raw => Topic::of::<Image>(robot, &c.topic),
            ImageFormat::Compressed => Topic::of::<CompressedImage>(robot, &c.topic),
        });
    }
    if let Some(t) = &profile.link.status {
        topics.push(Topic::of::<StringMsg>(robot, t));
    }
    if let Some(t) = &profile.link.estop {
        topics.push(Topic::of::<Bool>(robot, t));
    }
    topics
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_are_relative_to_the_robot_name() {
        assert_eq!(key_expr("arm", "joint_states"), "arm/joint_states");
        assert_eq!(relative_topic("/arm/joint_states", "arm"), "joint_states");
        assert_eq!(relative_topic("joint_states", "arm"), "joint_states");
        let t = Topic::of::<JointState>("arm", "joint_states");
        assert_eq!(t.ros_topic, "/arm/joint_states");
        assert!(t.is_state());
        assert!(!Topic::of::<Bool>("arm", "estop").is_state());
    }
}
