//! The gamepad's device adapter (feature `gamepad`): `gilrs` reads every
//! pad the OS has (evdev through libudev on Linux), hot-plug included, and
//! its events become [`PadInput`]s. The only place kata touches a pad.

use gilrs::{Axis, Button, EventType, Gilrs};

use super::{PadAxis, PadButton, PadInput};

/// The pad button of a `gilrs` button (`None`: one kata does not map,
/// such as `C`, `Z` or an unknown one).
pub fn button(b: Button) -> Option<PadButton> {
    Some(match b {
        Button::South => PadButton::South,
        Button::East => PadButton::East,
        Button::West => PadButton::West,
        Button::North => PadButton::North,
        Button::LeftTrigger => PadButton::LeftTrigger,
        Button::LeftTrigger2 => PadButton::LeftTrigger2,
        Button::RightTrigger => PadButton::RightTrigger,
        Button::RightTrigger2 => PadButton::RightTrigger2,
        Button::Select => PadButton::Select,
        Button::Start => PadButton::Start,
        Button::Mode => PadButton::Mode,
        Button::LeftThumb => PadButton::LeftThumb,
        Button::RightThumb => PadButton::RightThumb,
        Button::DPadUp => PadButton::DpadUp,
        Button::DPadDown => PadButton::DpadDown,
        Button::DPadLeft => PadButton::DpadLeft,
        Button::DPadRight => PadButton::DpadRight,
        _ => return None,
    })
}

/// The stick axis of a `gilrs` axis (`None`: the analog triggers and a
/// D-pad reported as axes, which `gilrs` also reports as buttons).
pub fn axis(a: Axis) -> Option<PadAxis> {
    Some(match a {
        Axis::LeftStickX => PadAxis::LeftStickX,
        Axis::LeftStickY => PadAxis::LeftStickY,
        Axis::RightStickX => PadAxis::RightStickX,
        Axis::RightStickY => PadAxis::RightStickY,
        _ => return None,
    })
}

/// The input of one `gilrs` event; `name` gives a connected pad's name.
pub fn input(event: &EventType, name: impl FnOnce() -> String) -> Option<PadInput> {
    match *event {
        EventType::ButtonPressed(b, _) => button(b).map(|b| PadInput::Button(b, true)),
        EventType::ButtonReleased(b, _) => button(b).map(|b| PadInput::Button(b, false)),
        EventType::AxisChanged(a, v, _) => axis(a).map(|a| PadInput::Axis(a, f64::from(v))),
        EventType::Connected => Some(PadInput::Connected(name())),
        EventType::Disconnected => Some(PadInput::Disconnected),
        _ => None,
    }
}

/// Every pad the OS has.
pub struct Pads {
    gilrs: Gilrs,
}

impl Pads {
    /// Open the OS's pads: an error in words where it has no pad support
    /// (no udev, say). Pads already plugged in are announced as
    /// [`PadInput::Connected`] by the first [`Pads::poll`].
    pub fn open() -> Result<Self, String> {
        let gilrs = Gilrs::new().map_err(|e| format!("no gamepad support: {e}"))?;
        Ok(Pads { gilrs })
    }

    /// The inputs since the last call.
    pub fn poll(&mut self) -> Vec<PadInput> {
        let mut out = Vec::new();
        while let Some(ev) = self.gilrs.next_event() {
            let gilrs = &self.gilrs;
            let name = || {
                gilrs
                    .connected_gamepad(ev.id)
                    .map_or_else(|| format!("pad {}", ev.id), |g| g.name().to_string())
            };
            if let Some(i) = input(&ev.event, name) {
                out.push(i);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gilrs_buttons_and_axes_map_to_the_pad_and_unknown_ones_to_nothing() {
        assert_eq!(button(Button::South), Some(PadButton::South));
        assert_eq!(button(Button::DPadLeft), Some(PadButton::DpadLeft));
        assert_eq!(button(Button::Select), Some(PadButton::Select));
        assert_eq!(button(Button::Unknown), None);
        assert_eq!(button(Button::C), None);
        assert_eq!(axis(Axis::RightStickY), Some(PadAxis::RightStickY));
        assert_eq!(axis(Axis::LeftZ), None);
        assert_eq!(axis(Axis::DPadX), None);
    }

    #[test]
    fn hot_plug_events_become_connection_inputs() {
        assert_eq!(
            input(&EventType::Connected, || "Xbox Wireless Controller".into()),
            Some(PadInput::Connected("Xbox Wireless Controller".into()))
        );
        assert_eq!(
            input(&EventType::Disconnected, || unreachable!()),
            Some(PadInput::Disconnected)
        );
        assert_eq!(input(&EventType::Dropped, String::new), None);
    }
}
