use std::collections::BTreeMap;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use super::*;
use crate::link::{LinkError, StateSample};
use crate::model::checkpoint::PbEntry;
use crate::model::engine::{Engine, Params};
use crate::model::norm::Normalizer;
use crate::model::rnnpb::RnnpbConfig;
use crate::robots::Robot;
use crate::sim::SimRobot;

/// A simulated robot that runs on by one period whenever a state is asked
/// for, as a real robot publishes at its rate whatever the station does.
struct FreeRunning {
    robot: Box<dyn SimRobot>,
    period_s: f64,
    seq: u64,
    /// Commands sent so far.
    sent: Arc<std::sync::atomic::AtomicUsize>,
}

impl FreeRunning {
    fn new(robot: Box<dyn SimRobot>, period_s: f64) -> Self {
        Self {
            robot,
            period_s,
            seq: 0,
            sent: Default::default(),
        }
    }
}

impl RobotLink for FreeRunning {
    fn latest_state(&mut self) -> Result<Option<StateSample>, LinkError> {
        Ok(None)
    }
    fn next_state(
        &mut self,
        _after_seq: Option<u64>,
        _timeout: Duration,
    ) -> Result<Option<StateSample>, LinkError> {
        self.robot.advance(self.period_s);
        self.seq += 1;
        let t = self.robot.time_s();
        Ok(Some(StateSample {
            values: self.robot.measure(),
            observed: Vec::new(),
            frame: None,
            stamp_s: t,
            received_s: t,
            seq: self.seq,
        }))
    }
    fn send_command(&mut self, command: &[f64]) -> Result<(), LinkError> {
        self.sent.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        self.robot.apply(command);
        Ok(())
    }
    fn is_alive(&self) -> bool {
        true
    }
    fn now_s(&self) -> f64 {
        self.robot.time_s()
    }
}

/// The control thread on `kit`'s simulated robot, free-running: the thread,
/// its events and the count of commands it sent.
fn spawn_free_running(
    kit: &Robot,
) -> (
    ControlThread,
    mpsc::Receiver<Event>,
    Arc<std::sync::atomic::AtomicUsize>,
) {
    let profile = &kit.profile;
    let sim = kit.sim.as_ref().unwrap();
    let link = FreeRunning::new(sim.robot(None), profile.control_period_s());
    let sent = link.sent.clone();
    let (tx, events) = mpsc::channel();
    let control = ControlThread::spawn(
        Box::new(link),
        profile.clone(),
        kit.sources(),
        profile.timing(1.0),
        tx,
    )
    .unwrap();
    (control, events, sent)
}

/// A small untrained policy for the tendon arm, with two `p_k`.
fn policy(profile: &RobotProfile) -> LoadedPolicy {
    let (n_s, n_u) = (profile.n_state(), profile.n_command());
    let mut config = RnnpbConfig::paper(n_s, n_u, 2);
    config.pre = vec![16];
    config.lstm = vec![8];
    config.post = vec![16];
    let rows: Vec<Vec<f64>> = (0..10)
        .map(|t| {
            let v = t as f64;
            vec![-0.1 * v, 10.0 + v, 12.0, 8.0, 0.3, 0.29, 0.31]
        })
        .collect();
    LoadedPolicy {
        path: "current.safetensors".into(),
        engine: Engine::new(Params::init_pytorch(&config, 3)),
        normalizer: Normalizer::fit(rows.iter().map(Vec::as_slice), n_s + n_u),
        pb: ["a", "b"]
            .iter()
            .enumerate()
            .map(|(k, id)| PbEntry {
                episode_id: id.to_string(),
                labels: BTreeMap::new(),
                p: vec![0.1 * k as f64, -0.1],
                ticks: 0,
                reach: None,
            })
            .collect(),
        pb_dim: 2,
        final_loss: None,
        vision: None,
    }
}

fn wait_for(events: &mpsc::Receiver<Event>, mut hit: impl FnMut(&Event) -> bool) -> Vec<Event> {
    let until = Instant::now() + Duration::from_secs(30);
    let mut seen = Vec::new();
    while Instant::now() < until {
        if let Ok(e) = events.recv_timeout(Duration::from_millis(100)) {
            let done = hit(&e);
            seen.push(e);
            if done {
                return seen;
            }
        }
    }
    panic!("not within 30 s; seen {} events", seen.len());
}

/// The rows the offline PB update gets are the run that just ended, tick
/// for tick: each is the state of a policy tick with the command the robot
/// held when it was measured.
#[test]
fn the_last_run_is_the_rows_the_network_took() {
    let kit = Robot::resolve(crate::robots::DEFAULT_PROFILE).unwrap();
    let profile = kit.profile.clone();
    let sim = kit.sim.clone().unwrap();
    let (control, events, _) = spawn_free_running(&kit);
    let (reply, answer) = mpsc::channel();
    control.send(ControlMsg::LastRun(reply));
    assert_eq!(answer.recv_timeout(Duration::from_secs(5)).unwrap(), None);
    let policy = Arc::new(policy(&profile));
    control.send(ControlMsg::Play(Box::new(PlayRequest {
        p0: policy.pb[1].p.clone(),
        policy,
        start_command: sim.home_command(),
        online: false,
        term_a: false,
        style: Vec::new(),
        home_ticks: 3,
        ticks: Some(8),
        await_begin: false,
        keep_rows: None,
    })));
    let mut seen = wait_for(&events, |e| {
        matches!(
            e,
            Event::Control(ControlNotice::Done {
                mode: ModeKind::Play,
                ..
            })
        )
    });
    // The tick that ended the run is reported just after the notice.
    seen.extend(wait_for(&events, |e| matches!(e, Event::Robot(_))));
    let ticks: Vec<&RobotTick> = seen
        .iter()
        .filter_map(|e| match e {
            Event::Robot(t) if t.mode == ModeKind::Play => Some(t.as_ref()),
            _ => None,
        })
        .collect();
    let (reply, answer) = mpsc::channel();
    control.send(ControlMsg::LastRun(reply));
    let rows = answer
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("the run that ended");
    assert_eq!(rows.len(), 8);
    assert_eq!(ticks.len(), 9);
    for (t, row) in rows.iter().enumerate() {
        let (s, u) = row.split_at(profile.n_state());
        assert_eq!(s, ticks[t + 1].state.as_slice(), "tick {}", t + 1);
        assert_eq!(Some(u.to_vec()), ticks[t].command, "tick {}", t + 1);
    }
    control.stop();
}

/// A take that waits for its recorder homes, then sends nothing (the robot
/// holds the home command) until `Begin`, and only then runs its ticks.
#[test]
fn a_take_waits_homed_for_begin_sending_nothing() {
    let kit = Robot::resolve(crate::robots::DEFAULT_PROFILE).unwrap();
    let (control, events, sent) = spawn_free_running(&kit);
    control.send(ControlMsg::Cmd(ControlCmd::Teleop {
        source: 0,
        params: Vec::new(),
        home_ticks: 2,
        ticks: Some(3),
        await_begin: true,
    }));
    wait_for(&events, |e| {
        matches!(e, Event::Control(ControlNotice::Homed { .. }))
    });
    let homed = sent.load(std::sync::atomic::Ordering::SeqCst);
    assert_eq!(homed, 2, "one home command per homing tick");
    // Twenty ticks later, still homed and silent.
    let armed = wait_for(&events, {
        let mut ticks = 0;
        move |e| {
            ticks += usize::from(matches!(e, Event::Robot(_)));
            ticks == 20
        }
    });
    assert!(armed.iter().all(|e| match e {
        Event::Robot(t) => t.mode == ModeKind::Homing,
        _ => !matches!(e, Event::Control(ControlNotice::Done { .. })),
    }));
    assert_eq!(sent.load(std::sync::atomic::Ordering::SeqCst), homed);
    control.send(ControlMsg::Cmd(ControlCmd::Begin));
    wait_for(&events, |e| {
        matches!(
            e,
            Event::Control(ControlNotice::Done {
                mode: ModeKind::Teleop,
                ticks: 3
            })
        )
    });
    // u_0 and the source's three ticks.
    assert_eq!(sent.load(std::sync::atomic::Ordering::SeqCst), homed + 4);
    control.stop();
}
