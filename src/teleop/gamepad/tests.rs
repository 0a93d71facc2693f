use super::*;

#[test]
fn the_default_mapping_parses_and_covers_the_station() {
    let m = GamepadMapping::default();
    assert_eq!(m.buttons.get(&PadButton::South), Some(&PadAction::Record));
    assert_eq!(m.buttons.get(&PadButton::East), Some(&PadAction::Estop));
    assert_eq!(m.buttons.get(&PadButton::DpadUp), Some(&PadAction::SpeedUp));
    assert_eq!(
        m.buttons.get(&PadButton::DpadLeft),
        Some(&PadAction::ForceDown)
    );
    assert_eq!(m.axes[&PadAxis::LeftStickY].jog, 0);
    assert_eq!(m.axes[&PadAxis::RightStickX].jog, 5);
    // Every action is on some button.
    for a in [
        PadAction::Record,
        PadAction::Discard,
        PadAction::Estop,
        PadAction::ResetEstop,
        PadAction::NextSource,
        PadAction::Pause,
        PadAction::SpeedUp,
        PadAction::SpeedDown,
        PadAction::ForceUp,
        PadAction::ForceDown,
    ] {
        assert!(m.buttons.values().any(|b| *b == a), "{a:?} has no button");
    }
    let text = toml::to_string(&m).unwrap();
    assert_eq!(GamepadMapping::parse(&text, Path::new("x")).unwrap(), m);
}

#[test]
fn a_bad_mapping_names_the_file_and_the_field() {
    let path = Path::new("/home/demo/.config/kata/gamepad.toml");
    let err = |text: &str| GamepadMapping::parse(text, path).unwrap_err().to_string();
    let e = err("deadzone = 0.1\n[buttons]\nsouthh = \"record\"\n[axes]\n");
    assert!(e.contains("gamepad.toml") && e.contains("southh"), "{e}");
    let e = err("deadzone = 0.1\n[buttons]\nsouth = \"recrd\"\n[axes]\n");
    assert!(e.contains("recrd"), "{e}");
    let e = err("deadzone = 1.5\n[buttons]\n[axes]\n");
    assert!(e.contains("deadzone") && e.contains("1.5"), "{e}");
    let e =
        err("deadzone = 0.1\n[buttons]\n[axes]\nleft_stick_y = { jog = 0, steps_per_s = nan }\n");
    assert!(e.contains("axes.left_stick_y.steps_per_s"), "{e}");
    let e = err("deadzone = 0.1\n[buttons]\n[axes]\nleft_stick_y = { jog = 0, speed = 1.0 }\n");
    assert!(e.contains("speed"), "{e}");
}

#[test]
fn a_missing_file_gives_the_default_and_a_present_one_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gamepad.toml");
    assert_eq!(
        GamepadMapping::load_or_default(&path).unwrap(),
        GamepadMapping::default()
    );
    std::fs::write(
        &path,
        "deadzone = 0.05\n[buttons]\nmode = \"estop\"\n[axes]\nright_stick_y = { jog = 0, steps_per_s = 2.0 }\n",
    )
    .unwrap();
    let m = GamepadMapping::load_or_default(&path).unwrap();
    assert_eq!(m.deadzone, 0.05);
    assert_eq!(m.buttons.len(), 1);
    assert_eq!(m.buttons[&PadButton::Mode], PadAction::Estop);
}

#[test]
fn buttons_act_on_their_press_and_unmapped_ones_do_nothing() {
    let mut pad = PadMapper::new(GamepadMapping::default());
    assert_eq!(
        pad.on_input(PadInput::Button(PadButton::South, true)),
        Some(PadEvent::Action(PadAction::Record))
    );
    assert_eq!(
        pad.on_input(PadInput::Button(PadButton::South, false)),
        None
    );
    assert_eq!(
        pad.on_input(PadInput::Button(PadButton::LeftThumb, true)),
        None
    );
    assert_eq!(
        pad.on_input(PadInput::Connected("Pad".into())),
        Some(PadEvent::Connection(Some("Pad".into())))
    );
}

#[test]
fn sticks_jog_outside_the_deadzone_and_stop_when_the_pad_goes() {
    let mut pad = PadMapper::new(GamepadMapping::default());
    assert_eq!(pad.jog_steps(6, 0.1), None);
    // Inside the deadzone: nothing.
    pad.on_input(PadInput::Axis(PadAxis::LeftStickY, 0.1));
    assert_eq!(pad.jog_steps(6, 0.1), None);
    // Full up: 5 steps a second of axis 0; full right: -5 of axis 1.
    pad.on_input(PadInput::Axis(PadAxis::LeftStickY, 1.0));
    pad.on_input(PadInput::Axis(PadAxis::LeftStickX, 1.0));
    let steps = pad.jog_steps(6, 0.1).unwrap();
    assert!(
        (steps[0] - 0.5).abs() < 1e-12 && (steps[1] + 0.5).abs() < 1e-12,
        "{steps:?}"
    );
    assert!(steps[2..].iter().all(|s| *s == 0.0));
    // Half way past the deadzone's edge is half speed.
    pad.on_input(PadInput::Axis(PadAxis::LeftStickY, 0.15 + 0.85 / 2.0));
    let steps = pad.jog_steps(6, 1.0).unwrap();
    assert!((steps[0] - 2.5).abs() < 1e-9, "{steps:?}");
    // A source with two axes gets no third or sixth.
    pad.on_input(PadInput::Axis(PadAxis::RightStickX, -1.0));
    assert_eq!(pad.jog_steps(2, 1.0).unwrap().len(), 2);
    // Out of range and non-finite values are held to -1..1 and 0.
    pad.on_input(PadInput::Axis(PadAxis::LeftStickY, 7.0));
    assert!((pad.jog_steps(6, 1.0).unwrap()[0] - 5.0).abs() < 1e-12);
    pad.on_input(PadInput::Axis(PadAxis::LeftStickY, f64::NAN));
    assert_eq!(pad.jog_steps(6, 1.0).unwrap()[0], 0.0);
    // Unplugged mid-jog: the sticks are centred, nothing moves on.
    assert_eq!(
        pad.on_input(PadInput::Disconnected),
        Some(PadEvent::Connection(None))
    );
    assert_eq!(pad.jog_steps(6, 1.0), None);
}
