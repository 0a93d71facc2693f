//! Mirrored PR2 demonstrations recorded in lockstep with the simulator, as
//! MCAP from the robot's raw topics, for the tests that need camera
//! episodes.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use kata::episode::meta::{EpisodeKind, EpisodeMeta, Outcome};
use kata::episode::recording::{RecordOptions, Recorder};
use kata::link::safety::SafetyFilter;
use kata::profile::RobotProfile;
use kata::sim::box_scene::SceneCommand;
use kata::sim::pr2::kinematics::{Pr2Arms, Side};
use kata::sim::pr2::{Pr2Params, Pr2Sim, REST_LEFT};
use kata::teleop::mirror::MirrorMap;
use kata::teleop::pr2_demo::{BoxOpeningDemo, DemoStyle};
use kata::wire::codec::CommandCodec;
use kata::wire::msg::{self, Header, JointState, Time};
use kata::wire::topics::robot_topics;

const MS: u64 = 1_000_000;

/// Record `episodes` mirrored demonstrations (`demo-0`, ...) of `ticks`
/// ticks in lockstep,
/// as `experiment::pr2::record_demos` does, writing what the robot would
/// publish: at tick `t` (`200 t` ms) the camera frame, then both arms'
/// joint states, then the follower command computed from them.
pub fn record(dir: &Path, profile: &RobotProfile, episodes: usize, ticks: usize) {
    let arms = Arc::new(Pr2Arms::new().unwrap());
    let mirror = MirrorMap::from_profile(profile).unwrap();
    let commands = CommandCodec::new(profile);
    let names: Vec<String> = profile.observed.iter().map(|s| s.name.clone()).collect();
    let period = profile.control_period_s();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for k in 0..episodes {
        let yaw = -20.0 + 40.0 * k as f64 / (episodes.max(2) - 1) as f64;
        let style = DemoStyle::draw(&mut rng);
        let mut sim = Pr2Sim::new(Pr2Params::default(), arms.clone(), Some(k as u64));
        sim.scene_command(&SceneCommand::Yaw(yaw));
        let mut filter = SafetyFilter::new(profile).unwrap();
        filter.set_reference(&REST_LEFT).unwrap();
        let mut demo = BoxOpeningDemo::new(
            arms.clone(),
            sim.scene(),
            sim.joints(Side::Left),
            style.clone(),
        );
        let meta = EpisodeMeta {
            labels: style.labels(yaw).into_iter().collect::<BTreeMap<_, _>>(),
            operator: "test".into(),
            robot: "pr2".into(),
            robot_profile: profile.name.clone(),
            robot_profile_hash: profile.source_hash.clone(),
            device: "scripted".into(),
            kind: EpisodeKind::Demonstration,
        };
        let mut rec =
            Recorder::create(dir, &format!("demo-{k}"), meta, RecordOptions::default()).unwrap();
        let mut channel = BTreeMap::new();
        for t in robot_topics(profile, "pr2") {
            let id = rec
                .add_channel(&t.ros_topic, t.type_name, t.schema)
                .unwrap();
            channel.insert(t.key, id);
        }
        let mut held = REST_LEFT.to_vec();
        for t in 0..ticks {
            let log = t as u64 * 200 * MS;
            let header = Header {
                stamp: Time::from_secs_f64(sim.time_s()),
                frame_id: String::new(),
            };
            let image = sim.render().to_image_msg(header.clone());
            rec.write(
                channel["pr2/head_camera/image_raw"],
                log,
                log,
                &msg::encode(&image).unwrap(),
            )
            .unwrap();
            let leader = demo.step(period);
            sim.place_leader(&leader);
            let measured = sim.measure();
            let observed: Vec<f64> = measured
                .left
                .iter()
                .chain(&measured.right)
                .copied()
                .collect();
            let js = JointState {
                header,
                name: names.clone(),
                position: observed.clone(),
                velocity: Vec::new(),
                effort: Vec::new(),
            };
            rec.write(
                channel["pr2/joint_states"],
                log + MS,
                log + MS,
                &msg::encode(&js).unwrap(),
            )
            .unwrap();
            let wanted = mirror.follower_command(&[], &observed, &held);
            if let Ok(passed) = filter.filter(&wanted, Some(0.0)) {
                held = passed.command;
            }
            for (topic, a) in commands.encode(&held) {
                rec.write(
                    channel[&format!("pr2/{topic}")],
                    log + 2 * MS,
                    log + 2 * MS,
                    &msg::encode(&a).unwrap(),
                )
                .unwrap();
            }
            let q: [f64; 7] = std::array::from_fn(|i| held[i]);
            sim.command_left(&q);
            sim.advance(period);
        }
        rec.finish(Outcome::Success, "").unwrap();
    }
}
