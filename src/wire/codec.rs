//! Between the profile's signals and ROS 2 messages: which value sits in which
//! `JointState` entry or `Float64MultiArray` element (the profile's `wire`
//! tables). Pure data mapping, no I/O; the Zenoh adapter and the episode
//! reader both use it. What comes out is values and the robot's stamp; the
//! link adds its sequence numbers and receive times.

use super::msg::{Float64MultiArray, Header, JointState, MultiArrayLayout, Time};
use crate::profile::{JointField, RobotProfile, Wire};

/// A message that does not carry what the profile says it should.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodecError {
    /// A JointState lacks an entry the profile reads.
    #[error("`{topic}`: no joint `{joint}` in the message's name list")]
    MissingJoint {
        /// Topic.
        topic: String,
        /// Entry name.
        joint: String,
    },
    /// A JointState has the entry but not the field.
    #[error("`{topic}`: joint `{joint}` has no {field:?} (array has {len} of {names} entries)")]
    MissingField {
        /// Topic.
        topic: String,
        /// Entry name.
        joint: String,
        /// Field.
        field: JointField,
        /// Length of that array.
        len: usize,
        /// Length of `name`.
        names: usize,
    },
    /// A command array is shorter than the profile's width for its topic.
    #[error("`{topic}`: command has {got} values, the profile takes {expected}")]
    CommandWidth {
        /// Topic.
        topic: String,
        /// Width the profile gives the topic.
        expected: usize,
        /// Values in the message.
        got: usize,
    },
}

/// Where a JointState entry goes: the state `s` or the observed signals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    /// Index into the state.
    State(usize),
    /// Index into the observed signals.
    Observed(usize),
}

impl Slot {
    fn get(self, state: &[f64], observed: &[f64]) -> f64 {
        match self {
            Slot::State(i) => state.get(i),
            Slot::Observed(i) => observed.get(i),
        }
        .copied()
        .unwrap_or(f64::NAN)
    }

    fn get_mut<'a>(self, state: &'a mut [f64], observed: &'a mut [f64]) -> Option<&'a mut f64> {
        match self {
            Slot::State(i) => state.get_mut(i),
            Slot::Observed(i) => observed.get_mut(i),
        }
    }
}

/// One JointState topic's entries: `(slot, field, joint name)`.
#[derive(Debug, Clone)]
struct StateTopic {
    topic: String,
    entries: Vec<(Slot, JointField, String)>,
    /// Position of each entry's joint in the last message's `name` list, cached
    /// while the list stays the same.
    lookup: Option<(Vec<String>, Vec<Option<usize>>)>,
}

/// Reads state `s` and the observed signals out of JointState messages, and
/// writes them into them (for simulated robots), as the profile lays them
/// out.
#[derive(Debug, Clone)]
pub struct StateCodec {
    topics: Vec<StateTopic>,
    n_state: usize,
    n_observed: usize,
}

impl StateCodec {
    /// The state and observed layout of `profile`.
    pub fn new(profile: &RobotProfile) -> Self {
        let mut topics: Vec<StateTopic> = Vec::new();
        let slots = profile
            .state_signals()
            .iter()
            .enumerate()
            .map(|(i, s)| (Slot::State(i), s))
            .chain(
                profile
                    .observed
                    .iter()
                    .enumerate()
                    .map(|(i, s)| (Slot::Observed(i), s)),
            );
        for (slot, s) in slots {
            if let Wire::JointState {
                topic,
                field,
                joint,
            } = &s.wire
            {
                let entry = (slot, *field, joint.clone());
                match topics.iter_mut().find(|t| &t.topic == topic) {
                    Some(t) => t.entries.push(entry),
                    None => topics.push(StateTopic {
                        topic: topic.clone(),
                        entries: vec![entry],
                        lookup: None,
                    }),
                }
            }
        }
        Self {
            topics,
            n_state: profile.n_state(),
            n_observed: profile.observed.len(),
        }
    }

    /// The state topics, in the order of [`RobotProfile::state_topics`].
    pub fn topics(&self) -> impl Iterator<Item = &str> {
        self.topics.iter().map(|t| t.topic.as_str())
    }

    /// Number of state topics.
    pub fn n_topics(&self) -> usize {
        self.topics.len()
    }

    /// Index of `topic` among [`Self::topics`].
    pub fn topic_index(&self, topic: &str) -> Option<usize> {
        self.topics.iter().position(|t| t.topic == topic)
    }

    /// Write the signals carried by topic `topic_index` from `msg` into
    /// `state` (length `n_state`) and `observed` (length `n_observed`);
    /// other entries are left alone.
    pub fn decode_into(
        &mut self,
        topic_index: usize,
        msg: &JointState,
        state: &mut [f64],
        observed: &mut [f64],
    ) -> Result<(), CodecError> {
        let Some(t) = self.topics.get_mut(topic_index) else {
            return Ok(());
        };
        let stale = t
            .lookup
            .as_ref()
            .is_none_or(|(names, _)| names != &msg.name);
        if stale {
            let positions = t
                .entries
                .iter()
                .map(|(_, _, joint)| msg.name.iter().position(|n| n == joint))
                .collect();
            t.lookup = Some((msg.name.clone(), positions));
        }
        let Some((_, positions)) = &t.lookup else {
            return Ok(());
        };
        for ((slot, field, joint), pos) in t.entries.iter().zip(positions) {
            let Some(pos) = *pos else {
                return Err(CodecError::MissingJoint {
                    topic: t.topic.clone(),
                    joint: joint.clone(),
                });
            };
            let array = match field {
                JointField::Position => &msg.position,
                JointField::Velocity => &msg.velocity,
                JointField::Effort => &msg.effort,
            };
            let value = array.get(pos).ok_or_else(|| CodecError::MissingField {
                topic: t.topic.clone(),
                joint: joint.clone(),
                field: *field,
                len: array.len(),
                names: msg.name.len(),
            })?;
            if let Some(v) = slot.get_mut(state, observed) {
                *v = *value;
            }
        }
        Ok(())
    }

    /// The JointState messages that carry `state` and `observed` measured
    /// at robot time `stamp_s`, one per topic: `(topic, message)`. Fields the
    /// profile does not use are left empty, as ROS allows; a missing value
    /// is NaN.
    pub fn encode(&self, state: &[f64], observed: &[f64], stamp_s: f64) -> Vec<(&str, JointState)> {
        self.topics
            .iter()
            .map(|t| {
                let mut msg = JointState {
                    header: Header {
                        stamp: Time::from_secs_f64(stamp_s),
                        frame_id: String::new(),
                    },
                    name: Vec::new(),
                    position: Vec::new(),
                    velocity: Vec::new(),
                    effort: Vec::new(),
                };
                let uses = |f: JointField| t.entries.iter().any(|(_, g, _)| *g == f);
                for (_, _, joint) in &t.entries {
                    if !msg.name.contains(joint) {
                        msg.name.push(joint.clone());
                    }
                }
                let n = msg.name.len();
                for (field, array) in [
                    (JointField::Position, &mut msg.position),
                    (JointField::Velocity, &mut msg.velocity),
                    (JointField::Effort, &mut msg.effort),
                ] {
                    if uses(field) {
                        *array = vec![f64::NAN; n];
                    }
                }
                for (slot, field, joint) in &t.entries {
                    let pos = msg.name.iter().position(|n| n == joint).unwrap_or(0);
                    let array = match field {
                        JointField::Position => &mut msg.position,
                        JointField::Velocity => &mut msg.velocity,
                        JointField::Effort => &mut msg.effort,
                    };
                    array[pos] = slot.get(state, observed);
                }
                (t.topic.as_str(), msg)
            })
            .collect()
    }

    /// Number of state channels.
    pub fn n_state(&self) -> usize {
        self.n_state
    }

    /// Number of observed signals.
    pub fn n_observed(&self) -> usize {
        self.n_observed
    }
}

/// One command topic: `(topic, width, [(command index, element index)])`.
type CommandTopic = (String, usize, Vec<(usize, usize)>);

/// Writes command `u` into Float64MultiArray messages and reads it back.
#[derive(Debug, Clone)]
pub struct CommandCodec {
    topics: Vec<CommandTopic>,
    n_command: usize,
}

impl CommandCodec {
    /// The command layout of `profile`.
    pub fn new(profile: &RobotProfile) -> Self {
        let mut topics: Vec<CommandTopic> = Vec::new();
        for (i, s) in profile.command_signals().iter().enumerate() {
            if let Wire::ArrayElement { topic, index } = &s.wire {
                match topics.iter_mut().find(|(t, _, _)| t == topic) {
                    Some((_, width, entries)) => {
                        *width = (*width).max(index + 1);
                        entries.push((i, *index));
                    }
                    None => topics.push((topic.clone(), index + 1, vec![(i, *index)])),
                }
            }
        }
        Self {
            topics,
            n_command: profile.n_command(),
        }
    }

    /// The command topics.
    pub fn topics(&self) -> impl Iterator<Item = &str> {
        self.topics.iter().map(|(t, _, _)| t.as_str())
    }

    /// Index of `topic` among [`Self::topics`].
    pub fn topic_index(&self, topic: &str) -> Option<usize> {
        self.topics.iter().position(|(t, _, _)| t == topic)
    }

    /// Number of command channels.
    pub fn n_command(&self) -> usize {
        self.n_command
    }

    /// One message per topic carrying `command` (profile order).
    pub fn encode(&self, command: &[f64]) -> Vec<(&str, Float64MultiArray)> {
        self.topics
            .iter()
            .map(|(topic, width, entries)| {
                let mut data = vec![0.0; *width];
                for (ci, ei) in entries {
                    data[*ei] = command.get(*ci).copied().unwrap_or(f64::NAN);
                }
                (
                    topic.as_str(),
                    Float64MultiArray {
                        layout: MultiArrayLayout::default(),
                        data,
                    },
                )
            })
            .collect()
    }

    /// Write the channels carried on topic `topic_index` from `msg` into `command`.
    pub fn decode_into(
        &self,
        topic_index: usize,
        msg: &Float64MultiArray,
        command: &mut [f64],
    ) -> Result<(), CodecError> {
        let Some((topic, width, entries)) = self.topics.get(topic_index) else {
            return Ok(());
        };
        if msg.data.len() < *width {
            return Err(CodecError::CommandWidth {
                topic: topic.clone(),
                expected: *width,
                got: msg.data.len(),
            });
        }
        for (ci, ei) in entries {
            if let Some(slot) = command.get_mut(*ci) {
                *slot = msg.data[*ei];
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tendon() -> RobotProfile {
        crate::robots::profile("tendon-1dof").unwrap()
    }

    #[test]
    fn state_round_trips_through_joint_states() {
        let profile = tendon();
        let mut codec = StateCodec::new(&profile);
        let state = [-0.5, 10.0, 20.0, 30.0];
        let msgs = codec.encode(&state, &[], 1.25);
        assert_eq!(msgs.len(), 2);
        assert_eq!(msgs[0].0, "joint_states");
        assert_eq!(msgs[0].1.name, ["theta"]);
        assert_eq!(msgs[1].1.name, ["muscle0", "muscle1", "muscle2"]);
        assert_eq!(msgs[1].1.effort, [10.0, 20.0, 30.0]);
        assert!(msgs[1].1.position.is_empty());
        let msgs: Vec<(String, JointState)> =
            msgs.into_iter().map(|(t, m)| (t.to_string(), m)).collect();
        let mut back = [0.0; 4];
        for (topic, msg) in &msgs {
            let i = codec.topic_index(topic).unwrap();
            codec.decode_into(i, msg, &mut back, &mut []).unwrap();
        }
        assert_eq!(back, state);
    }

    #[test]
    fn observed_signals_travel_beside_the_state() {
        let profile = crate::robots::profile("pr2").unwrap();
        let codec = StateCodec::new(&profile);
        assert_eq!((codec.n_state(), codec.n_observed()), (12, 14));
        let observed: Vec<f64> = (0..14).map(|i| i as f64 * 0.1 - 0.7).collect();
        let msgs = codec.encode(&[f64::NAN; 12], &observed, 2.0);
        assert_eq!(msgs.len(), 1);
        assert_eq!(msgs[0].0, "joint_states");
        assert_eq!(msgs[0].1.name.len(), 14);
        assert_eq!(msgs[0].1.name[0], "l_shoulder_pan_joint");
        let mut asm = StateAssembler::new(codec.clone());
        let msg = msgs[0].1.clone();
        let got = asm.on_message(0, &msg).unwrap().unwrap();
        assert_eq!(got.observed, observed);
        assert!(got.values.iter().all(|v| v.is_nan()));
        assert_eq!(got.stamp_s, 2.0);
    }

    #[test]
    fn decoding_finds_joints_by_name_in_any_order() {
        let profile = tendon();
        let mut codec = StateCodec::new(&profile);
        let mut msg = codec.encode(&[0.0, 1.0, 2.0, 3.0], &[], 0.0)[1].1.clone();
        msg.name = vec![
            "muscle2".into(),
            "extra".into(),
            "muscle0".into(),
            "muscle1".into(),
        ];
        msg.effort = vec![3.0, 99.0, 1.0, 2.0];
        let mut s = [0.0; 4];
        codec.decode_into(1, &msg, &mut s, &mut []).unwrap();
        assert_eq!(s, [0.0, 1.0, 2.0, 3.0]);
        msg.name.truncate(2);
        assert!(matches!(
            codec.decode_into(1, &msg, &mut s, &mut []),
            Err(CodecError::MissingJoint { joint, .. }) if joint == "muscle0"
        ));
        msg.name = vec!["muscle0".into(), "muscle1".into(), "muscle2".into()];
        msg.effort = vec![1.0];
        assert!(matches!(
            codec.decode_into(1, &msg, &mut s, &mut []),
            Err(CodecError::MissingField { joint, .. }) if joint == "muscle1"
        ));
    }

    #[test]
    fn commands_round_trip_and_short_arrays_are_refused() {
        let profile = tendon();
        let codec = CommandCodec::new(&profile);
        let msgs = codec.encode(&[0.31, 0.29, 0.30]);
        assert_eq!(msgs.len(), 1);
        assert_eq!(msgs[0].0, "muscle_controller/commands");
        let mut u = [0.0; 3];
        codec.decode_into(0, &msgs[0].1, &mut u).unwrap();
        assert_eq!(u, [0.31, 0.29, 0.30]);
        let mut short = msgs[0].1.clone();
        short.data.pop();
        assert!(codec.decode_into(0, &short, &mut u).is_err());
    }
}

/// One complete state as the messages carried it.
#[derive(Debug, Clone, PartialEq)]
pub struct WireState {
    /// State `s`, profile order and units (NaN where the wire does not
    /// carry it, e.g. a camera latent).
    pub values: Vec<f64>,
    /// The observed signals, profile order and units.
    pub observed: Vec<f64>,
    /// Robot time of the state [s]: the oldest stamp among its topics.
    pub stamp_s: f64,
}

/// Assembles states from the state topics: a new state when every topic has
/// caught up to a newer stamp than the last state's.
#[derive(Debug)]
pub struct StateAssembler {
    codec: StateCodec,
    values: Vec<f64>,
    observed: Vec<f64>,
    stamps_s: Vec<Option<f64>>,
    last_stamp_s: f64,
}

impl StateAssembler {
    /// An assembler for the topics of `codec`.
    pub fn new(codec: StateCodec) -> Self {
        let n = codec.n_topics();
        Self {
            values: vec![f64::NAN; codec.n_state()],
            observed: vec![f64::NAN; codec.n_observed()],
            stamps_s: vec![None; n],
            last_stamp_s: f64::NEG_INFINITY,
            codec,
        }
    }

    /// Take one message of topic `i`: the new state when it completed one.
    pub fn on_message(
        &mut self,
        i: usize,
        msg: &JointState,
    ) -> Result<Option<WireState>, CodecError> {
        self.codec
            .decode_into(i, msg, &mut self.values, &mut self.observed)?;
        self.stamps_s[i] = Some(msg.header.stamp.as_secs_f64());
        let mut oldest = f64::INFINITY;
        for s in &self.stamps_s {
            match s {
                Some(s) => oldest = oldest.min(*s),
                None => return Ok(None),
            }
        }
        if oldest <= self.last_stamp_s {
            return Ok(None);
        }
        self.last_stamp_s = oldest;
        Ok(Some(WireState {
            values: self.values.clone(),
            observed: self.observed.clone(),
            stamp_s: oldest,
        }))
    }

    /// The codec it decodes with.
    pub fn codec(&self) -> &StateCodec {
        &self.codec
    }
}
