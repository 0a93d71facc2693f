use std::collections::VecDeque;

use super::*;
use crate::sim::tendon::{body_image, TendonArm, TendonParams};

/// A port that answers each state with the next scripted command (or
/// nothing), and records what the node published. Like the Zenoh port's
/// inbox, a command already waiting is returned at once; a reply whose
/// index is in `late` arrives only after its tick's deadline.
#[derive(Default)]
struct ScriptedPort {
    replies: VecDeque<Option<Vec<f64>>>,
    late: Vec<usize>,
    answered: usize,
    inbox: Option<(u64, Vec<f64>)>,
    estops: VecDeque<Option<bool>>,
    seq: u64,
    states: Vec<(Vec<f64>, f64)>,
    statuses: Vec<NodeStatus>,
}

impl RobotPort for ScriptedPort {
    fn publish_state(
        &mut self,
        state: &[f64],
        _observed: &[f64],
        stamp_s: f64,
    ) -> Result<(), LinkError> {
        self.states.push((state.to_vec(), stamp_s));
        Ok(())
    }
    fn wait_command(&mut self, after: u64, _deadline: Instant) -> Option<(u64, Vec<f64>)> {
        if let Some(waiting) = self.poll_command(after) {
            return Some(waiting);
        }
        let index = self.answered;
        self.answered += 1;
        let reply = self.replies.pop_front().flatten()?;
        self.seq += 1;
        if self.late.contains(&index) {
            self.inbox = Some((self.seq, reply));
            return None;
        }
        Some((self.seq, reply))
    }
    fn poll_command(&mut self, after: u64) -> Option<(u64, Vec<f64>)> {
        self.inbox.take_if(|(seq, _)| *seq > after)
    }
    fn take_estop(&mut self) -> Option<bool> {
        self.estops.pop_front().flatten()
    }
    fn publish_status(&mut self, json: &str) -> Result<(), LinkError> {
        self.statuses.push(serde_json::from_str(json).unwrap());
        Ok(())
    }
}

fn setup(max_ticks: u64) -> (TendonArm, NodeSettings) {
    let profile = crate::robots::profile("tendon-1dof").unwrap();
    let params = TendonParams::from_profile(&profile).unwrap();
    let home = body_image(&params, 0.0, params.f_ref_start_n).to_vec();
    let mut settings = NodeSettings::from_profile(&profile, "t", home);
    settings.rate_scale = 1e6;
    settings.max_ticks = Some(max_ticks);
    (TendonArm::new(params, None), settings)
}

#[test]
fn node_publishes_every_tick_and_applies_commands_clamped() {
    let (mut arm, settings) = setup(4);
    let mut port = ScriptedPort {
        replies: vec![
            Some(vec![0.30, 0.31, 0.5]),
            None,
            Some(vec![0.3, 0.3, 0.3]),
            None,
        ]
        .into(),
        ..Default::default()
    };
    let status = run_node(&mut arm, &mut port, &settings, &AtomicBool::new(false)).unwrap();
    assert_eq!(port.states.len(), 4);
    let stamps: Vec<f64> = port.states.iter().map(|(_, t)| *t).collect();
    for w in stamps.windows(2) {
        assert!((w[1] - w[0] - 0.2).abs() < 1e-9, "{stamps:?}");
    }
    assert_eq!(status.commands_applied, 2);
    assert_eq!(status.commands_clamped, 1);
    assert_eq!(status.held_command, vec![0.3, 0.3, 0.3]);
    assert!(!status.watchdog_tripped);
}

#[test]
fn watchdog_trips_without_commands_and_holds_the_last_safe_command() {
    let (mut arm, settings) = setup(10);
    let mut port = ScriptedPort {
        replies: vec![Some(vec![0.31, 0.29, 0.30])].into(),
        ..Default::default()
    };
    let status = run_node(&mut arm, &mut port, &settings, &AtomicBool::new(false)).unwrap();
    assert!(status.watchdog_tripped);
    assert_eq!(status.watchdog_trips, 1);
    assert_eq!(status.held_command, vec![0.31, 0.29, 0.30]);
    // The trip was reported when it happened, not only at the end.
    let first = port
        .statuses
        .iter()
        .position(|s| s.watchdog_tripped)
        .unwrap();
    assert!(port.statuses[first].ticks < 10);
    assert!(!port.statuses[..first].iter().any(|s| s.watchdog_tripped));
}

/// A command that misses its deadline is held from the next tick, which
/// still waits for its own answer: the commands after it are applied in the
/// period after their state, not one period late for good.
#[test]
fn a_late_command_does_not_delay_the_commands_after_it() {
    let (mut arm, settings) = setup(4);
    let command = |v: f64| vec![v, v, v];
    let mut port = ScriptedPort {
        replies: (1..=4)
            .map(|i| Some(command(0.30 + 0.001 * i as f64)))
            .collect(),
        late: vec![1],
        ..Default::default()
    };
    let status = run_node(&mut arm, &mut port, &settings, &AtomicBool::new(false)).unwrap();
    assert_eq!(status.commands_late, 1);
    assert_eq!(status.commands_applied, 4);
    // The fourth tick ran on the fourth answer.
    assert_eq!(status.held_command, command(0.304));
    assert_eq!(arm.l_ref_m().to_vec(), command(0.304));
}

#[test]
fn estop_ignores_commands_until_reset() {
    let (mut arm, settings) = setup(4);
    let mut port = ScriptedPort {
        replies: vec![
            Some(vec![0.31, 0.29, 0.30]),
            Some(vec![0.25, 0.25, 0.25]),
            Some(vec![0.26, 0.26, 0.26]),
            Some(vec![0.27, 0.27, 0.27]),
        ]
        .into(),
        estops: vec![None, Some(true), None, Some(false)].into(),
        ..Default::default()
    };
    let status = run_node(&mut arm, &mut port, &settings, &AtomicBool::new(false)).unwrap();
    assert_eq!(status.commands_ignored, 2);
    assert_eq!(status.held_command, vec![0.27, 0.27, 0.27]);
    assert!(!status.estopped);
    assert!(port.statuses.iter().any(|s| s.estopped));
}

#[test]
fn non_finite_commands_are_ignored() {
    let (mut arm, settings) = setup(2);
    let mut port = ScriptedPort {
        replies: vec![Some(vec![f64::NAN, 0.3, 0.3]), Some(vec![0.3, 0.3])].into(),
        ..Default::default()
    };
    let status = run_node(&mut arm, &mut port, &settings, &AtomicBool::new(false)).unwrap();
    assert_eq!(status.commands_ignored, 2);
    assert_eq!(status.held_command, settings.home_command);
}
