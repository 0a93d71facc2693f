//! A gamepad in the station: its button presses become the same
//! [`Action`]s as the keys, its sticks a jog of the current source every
//! [`JOG_PERIOD_S`], its hot-plug a notice. [`PadDriver`] is the pure part;
//! [`spawn`] (feature `gamepad`) runs it on a thread over the OS's pads.

use super::event::{Action, Change, Event, Notice};
use crate::teleop::gamepad::{GamepadMapping, PadAction, PadEvent, PadInput, PadMapper};

/// How often a held stick jogs the source [s].
pub const JOG_PERIOD_S: f64 = 0.1;

/// The station's action for a pad's.
pub fn action_of(a: PadAction) -> Action {
    match a {
        PadAction::Record => Action::RecordToggle,
        PadAction::Discard => Action::RecordDiscard,
        PadAction::Estop => Action::EStop,
        PadAction::ResetEstop => Action::ResetEStop,
        PadAction::NextSource => Action::CycleSource,
        PadAction::Pause => Action::TogglePause,
        PadAction::SpeedUp => Action::AlphaSpeed(Change::StepUp),
        PadAction::SpeedDown => Action::AlphaSpeed(Change::StepDown),
        PadAction::ForceUp => Action::AlphaForce(Change::StepUp),
        PadAction::ForceDown => Action::AlphaForce(Change::StepDown),
    }
}

/// A pad under a mapping, turning its inputs and the passing time into the
/// station's events.
#[derive(Debug, Clone)]
pub struct PadDriver {
    mapper: PadMapper,
    n_axes: usize,
    since_jog_s: f64,
}

impl PadDriver {
    /// A centred pad under `mapping`.
    pub fn new(mapping: GamepadMapping) -> Self {
        let n_axes = mapping.axes.values().map(|b| b.jog + 1).max().unwrap_or(0);
        PadDriver {
            mapper: PadMapper::new(mapping),
            n_axes,
            since_jog_s: 0.0,
        }
    }

    /// The events of `inputs`: actions of pressed buttons, notices of pads
    /// plugged in and out.
    pub fn on_inputs(&mut self, inputs: Vec<PadInput>) -> Vec<Event> {
        inputs
            .into_iter()
            .filter_map(|i| self.mapper.on_input(i))
            .map(|e| match e {
                PadEvent::Action(a) => Event::Action(action_of(a)),
                PadEvent::Connection(Some(name)) => {
                    Event::Notice(Notice::info(format!("gamepad connected: {name}")))
                }
                PadEvent::Connection(None) => {
                    Event::Notice(Notice::warn("gamepad disconnected: its sticks are centred"))
                }
            })
            .collect()
    }

    /// `dt_s` [s] have passed: once every [`JOG_PERIOD_S`], the jog of the
    /// sticks held over that time, if any.
    pub fn on_elapsed(&mut self, dt_s: f64) -> Option<Event> {
        self.since_jog_s += dt_s.max(0.0);
        if self.since_jog_s < JOG_PERIOD_S {
            return None;
        }
        let period = std::mem::take(&mut self.since_jog_s);
        self.mapper
            .jog_steps(self.n_axes, period)
            .map(|steps| Event::Action(Action::JogSteps(steps)))
    }
}

/// Read the OS's pads on a thread of its own under `mapping`, sending what
/// they do to `events` until the station is gone. A machine without pad
/// support gets a notice, not an error: the keys still work.
#[cfg(feature = "gamepad")]
pub fn spawn(
    mapping: GamepadMapping,
    events: std::sync::mpsc::Sender<Event>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    use crate::teleop::gamepad::device::Pads;
    use std::time::{Duration, Instant};
    std::thread::Builder::new()
        .name("kata-gamepad".into())
        .spawn(move || {
            let mut pads = match Pads::open() {
                Ok(p) => p,
                Err(e) => {
                    let _ = events.send(Event::Notice(Notice::warn(e)));
                    return;
                }
            };
            let mut driver = PadDriver::new(mapping);
            let mut last = Instant::now();
            loop {
                let now = Instant::now();
                let mut out = driver.on_inputs(pads.poll());
                out.extend(driver.on_elapsed((now - last).as_secs_f64()));
                last = now;
                for e in out {
                    if events.send(e).is_err() {
                        return;
                    }
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teleop::gamepad::{PadAxis, PadButton};

    #[test]
    fn presses_become_the_keys_actions_and_held_sticks_a_jog_each_period() {
        let mut pad = PadDriver::new(GamepadMapping::default());
        let events = pad.on_inputs(vec![
            PadInput::Connected("Pad".into()),
            PadInput::Button(PadButton::South, true),
            PadInput::Button(PadButton::South, false),
            PadInput::Button(PadButton::East, true),
            PadInput::Button(PadButton::DpadRight, true),
        ]);
        assert!(matches!(&events[0], Event::Notice(n) if n.text.contains("Pad")));
        assert!(matches!(events[1], Event::Action(Action::RecordToggle)));
        assert!(matches!(events[2], Event::Action(Action::EStop)));
        assert!(matches!(
            events[3],
            Event::Action(Action::AlphaForce(Change::StepUp))
        ));
        assert_eq!(events.len(), 4);
        // A stick held up: nothing until a period has passed, then that
        // period's steps of the first axis.
        pad.on_inputs(vec![PadInput::Axis(PadAxis::LeftStickY, 1.0)]);
        assert!(pad.on_elapsed(0.05).is_none());
        let Some(Event::Action(Action::JogSteps(steps))) = pad.on_elapsed(0.06) else {
            panic!("a jog after a period");
        };
        assert_eq!(steps.len(), 6);
        assert!((steps[0] - 5.0 * 0.11).abs() < 1e-9, "{steps:?}");
        // Released: no more jogs.
        pad.on_inputs(vec![PadInput::Axis(PadAxis::LeftStickY, 0.0)]);
        assert!(pad.on_elapsed(0.2).is_none());
    }
}
