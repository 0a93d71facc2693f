//! Snapshots of every screen in the states that matter, on ratatui's
//! `TestBackend`, and a resize sweep that must never panic.

use ratatui::backend::TestBackend;
use ratatui::Terminal;

use super::{draw, Theme};
use crate::app::event::{Event, ModeKind, Preview, RecordingNotice, RobotTick, Tab, TrainerEvent};
use crate::app::state::tests::{bare_app, episode, policy, test_app};
use crate::app::state::App;
use crate::link::safety::SafetyCounts;
use crate::model::pb::{PbTerms, StyleCost};

fn render(app: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| draw(f, app, &Theme { colour: false })).unwrap();
    t.backend().to_string()
}

/// A fresh app for `kit`'s robot on a manual clock.
fn app_of(kit: &crate::robots::Robot) -> (App, std::sync::Arc<crate::clock::ManualClock>) {
    let clock = std::sync::Arc::new(crate::clock::ManualClock::new());
    let app = App::new(
        crate::app::state::tests::spec_of(kit),
        clock.clone(),
        crate::app::settings::StationSettingsV2::default(),
        true,
    );
    (app, clock)
}

fn tick(k: usize, mode: ModeKind, p: Option<Vec<f64>>) -> Event {
    let theta = -(k as f64 * 0.05).min(1.57);
    let f = 10.0 + 4.0 * k as f64;
    Event::Robot(Box::new(RobotTick {
        seq: k as u64,
        stamp_s: k as f64 * 0.2,
        state: vec![theta, f, f * 0.8, f * 0.5],
        command: Some(vec![0.3 - 0.001 * k as f64, 0.28, 0.3]),
        mode,
        paused: false,
        ticks_in_mode: k,
        p,
        pb_terms: (mode == ModeKind::Play).then(|| PbTerms {
            total: 1.0 / (1.0 + k as f64),
            match_a: Some(0.5 / (1.0 + k as f64)),
            style: vec![(StyleCost::Tension, 100.0 + k as f64)],
            p_norm: 0.1,
        }),
        safety: SafetyCounts {
            passed: k as u64,
            clamped_rate: 2,
            ..SafetyCounts::default()
        },
        estopped: false,
        state_age_s: 0.002,
        jitter_s: 0.0015,
        source_status: None,
        seen: Default::default(),
    }))
}

#[test]
fn capture_empty() {
    let (app, _) = bare_app();
    insta::assert_snapshot!(render(&app, 100, 30));
}

#[test]
fn capture_recording() {
    let (mut app, clock) = test_app();
    app.update(Event::Action(crate::app::Action::RecordStart {
        ticks: None,
    }));
    app.update(Event::Control(crate::app::event::ControlNotice::Homed {
        mode: ModeKind::Teleop,
    }));
    app.update(Event::Recording(RecordingNotice::Started {
        id: "20261215-120000-000".into(),
    }));
    for k in 0..40 {
        clock.advance(0.2);
        app.update(tick(k, ModeKind::Teleop, None));
    }
    app.update(Event::Recording(RecordingNotice::Synced { messages: 110 }));
    insta::assert_snapshot!(render(&app, 100, 30));
}

#[test]
fn episodes_with_preview() {
    let (mut app, _) = bare_app();
    app.tab = Tab::Episodes;
    app.update(Event::Episodes(vec![
        episode("demo-a", "20"),
        episode("demo-b", "200"),
    ]));
    app.update(Event::Preview(Box::new(Preview {
        id: "demo-a".into(),
        state: (0..30)
            .map(|k| vec![-(k as f64) * 0.05, 10.0 + k as f64, 8.0, 5.0])
            .collect(),
        command: (0..30).map(|_| vec![0.3, 0.28, 0.3]).collect(),
        frames: Vec::new(),
    })));
    insta::assert_snapshot!(render(&app, 100, 30));
}

/// The Train tab 600 epochs into a 1,500-epoch run on two demonstrations.
fn training_app() -> App {
    let (mut app, _) = test_app();
    app.tab = Tab::Train;
    app.update(Event::Episodes(vec![
        episode("demo-a", "20"),
        episode("demo-b", "200"),
    ]));
    app.update(Event::Trainer(TrainerEvent::Started {
        episodes: vec!["demo-a".into(), "demo-b".into()],
        labels: vec![
            [("f_style".to_string(), "20".to_string())].into(),
            [("f_style".to_string(), "200".to_string())].into(),
        ],
        epochs: 1500,
    }));
    for e in (10..=600).step_by(10) {
        let s = e as f64 / 600.0;
        app.update(Event::Trainer(TrainerEvent::Progress {
            phase: crate::app::event::TrainPhase::Rnnpb,
            epoch: e,
            epochs: 1500,
            loss: 0.9 * (-(e as f64) / 120.0).exp() + 1e-4,
            eta_s: 45.0,
            pks: vec![vec![0.2 * s, 0.1 * s], vec![-0.2 * s, -0.15 * s]],
        }));
    }
    app
}

#[test]
fn training_with_a_loss_curve() {
    insta::assert_snapshot!(render(&training_app(), 100, 30));
}

#[test]
fn training_on_a_training_server() {
    let mut app = training_app();
    app.trains_on = Some("lab-gpu".into());
    app.update(Event::Trainer(TrainerEvent::Note {
        text: "job 2-5d1c09aa on `lab-gpu`: 2 episodes, 2 sent".into(),
    }));
    insta::assert_snapshot!(render(&app, 100, 30));
}

#[test]
fn playing_with_online_pb() {
    let (mut app, clock) = test_app();
    app.tab = Tab::Play;
    app.update(Event::Policy(Some(policy())));
    app.update(Event::Action(crate::app::Action::ToggleOnline));
    app.update(Event::Action(crate::app::Action::AlphaForce(
        crate::app::event::Change::StepDown,
    )));
    app.update(Event::Action(crate::app::Action::PlayStart {
        p: None,
        ticks: None,
    }));
    app.update(Event::Control(crate::app::event::ControlNotice::Homed {
        mode: ModeKind::Play,
    }));
    for k in 0..50 {
        clock.advance(0.2);
        let p = vec![0.2 - 0.008 * k as f64, 0.1 - 0.004 * k as f64];
        app.update(tick(k, ModeKind::Play, Some(p)));
    }
    insta::assert_snapshot!(render(&app, 100, 30));
}

#[test]
fn help_and_label_form() {
    let (mut app, _) = bare_app();
    app.update(Event::Action(crate::app::Action::ToggleHelp));
    insta::assert_snapshot!("help", render(&app, 100, 30));
    let (mut app, _) = test_app();
    app.tab = Tab::Episodes;
    app.update(Event::Episodes(vec![episode("demo-a", "20")]));
    app.update(Event::Action(crate::app::Action::RelabelEpisode));
    insta::assert_snapshot!("label_form", render(&app, 100, 30));
}

#[test]
fn small_terminal_and_estop() {
    let (mut app, _) = bare_app();
    app.update(Event::Action(crate::app::Action::EStop));
    insta::assert_snapshot!(render(&app, 80, 24));
}

#[test]
fn any_size_draws_without_panicking() {
    let (mut app, clock) = test_app();
    app.update(Event::Policy(Some(policy())));
    for k in 0..20 {
        clock.advance(0.2);
        app.update(tick(k, ModeKind::Teleop, None));
    }
    for tab in Tab::ALL {
        app.tab = tab;
        for (w, h) in [
            (1, 1),
            (10, 3),
            (20, 6),
            (40, 12),
            (80, 24),
            (100, 30),
            (250, 70),
        ] {
            render(&app, w, h);
        }
    }
}

/// A profile whose command is a muscle tension (no tension in the state)
/// plays and draws: every tension lookup reads the state.
#[test]
fn a_tension_command_profile_plays_and_draws() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/profiles/tension_command.toml"
    );
    let kit = crate::robots::Robot::resolve(path).unwrap();
    let (mut app, clock) = app_of(&kit);
    app.update(Event::Policy(Some(policy())));
    app.play.running = true;
    for k in 0..10u64 {
        clock.advance(0.1);
        app.update(Event::Robot(Box::new(RobotTick {
            seq: k,
            stamp_s: k as f64 * 0.1,
            state: vec![0.1 * k as f64],
            command: Some(vec![5.0]),
            mode: ModeKind::Play,
            paused: false,
            ticks_in_mode: k as usize,
            p: Some(vec![0.0]),
            pb_terms: None,
            safety: SafetyCounts::default(),
            estopped: false,
            state_age_s: 0.0,
            jitter_s: 0.0,
            source_status: None,
            seen: Default::default(),
        })));
    }
    assert!(app.play.tension.is_empty());
    for tab in Tab::ALL {
        app.tab = tab;
        let screen = render(&app, 100, 30);
        assert!(screen.contains("tension-command"), "{screen}");
    }
}

/// The PR2's Capture tab: the camera (a grey ramp without colour), what
/// the autoencoder sees, the leader beside the follower command.
/// Teleoperation tick `k` (5 Hz) with `state`, the held `command`, what
/// the source reported and what the robot showed.
fn teleop_tick(
    k: u64,
    state: Vec<f64>,
    command: &[f64],
    source_status: Option<crate::teleop::SourceStatus>,
    seen: crate::app::event::Seen,
) -> Event {
    Event::Robot(Box::new(RobotTick {
        seq: k,
        stamp_s: k as f64 * 0.2,
        state,
        command: Some(command.to_vec()),
        mode: ModeKind::Teleop,
        paused: false,
        ticks_in_mode: k as usize,
        p: None,
        pb_terms: None,
        safety: SafetyCounts::default(),
        estopped: false,
        state_age_s: 0.0,
        jitter_s: 0.0,
        source_status,
        seen,
    }))
}

#[test]
fn capture_pr2_camera_and_mirror() {
    use crate::sim::SimRobot;
    use std::sync::Arc;
    let kit = crate::robots::Robot::resolve("pr2").unwrap();
    let (mut app, clock) = app_of(&kit);
    let mut robot = kit.sim.as_ref().unwrap().robot(None);
    robot.scene_command("open").unwrap();
    let frame = Arc::new(robot.camera().unwrap());
    let observed = robot.observe();
    let command = observed[..7].to_vec();
    for k in 0..3u64 {
        clock.advance(0.2);
        app.update(teleop_tick(
            k,
            vec![f64::NAN; 12],
            &command,
            None,
            crate::app::event::Seen {
                observed: observed.clone(),
                frame: Some(frame.clone()),
                reconstruction: None,
            },
        ));
    }
    let screen = render(&app, 120, 44);
    assert!(screen.contains("camera head_camera/image_raw"), "{screen}");
    assert!(screen.contains("appears after training"), "{screen}");
    assert!(screen.contains("r_shoulder_pan_joint"), "{screen}");
    insta::assert_snapshot!(screen);
}

/// A camera robot's Episodes preview shows frames spread over the episode,
/// each with its tick, beside the plots.
#[test]
fn episodes_preview_with_camera_frames() {
    use crate::sim::SimRobot;
    let kit = crate::robots::Robot::resolve("pr2").unwrap();
    let (mut app, _) = app_of(&kit);
    app.tab = Tab::Episodes;
    app.update(Event::Episodes(vec![episode("box-1", "1")]));
    let mut robot = kit.sim.as_ref().unwrap().robot(None);
    // Ten ticks: the lid closed for five, then open.
    let frames: Vec<_> = (0..10)
        .map(|k| {
            if k == 5 {
                robot.scene_command("open").unwrap();
            }
            robot.camera().unwrap()
        })
        .collect();
    let sampled = Preview::sample_frames(frames.clone());
    let ticks: Vec<usize> = sampled.iter().map(|(k, _)| *k).collect();
    assert_eq!(
        ticks,
        [0, 3, 6, 9],
        "spread from the first tick to the last"
    );
    assert_eq!(*sampled[3].1, frames[9]);
    app.update(Event::Preview(Box::new(Preview {
        id: "box-1".into(),
        state: vec![vec![f64::NAN; 12]; 10],
        command: vec![vec![0.0; 7]; 10],
        frames: sampled,
    })));
    let screen = render(&app, 140, 44);
    for tick in ["tick 0", "tick 3", "tick 6", "tick 9"] {
        assert!(screen.contains(tick), "{tick}: {screen}");
    }
    assert!(screen.contains("Camera"), "{screen}");
    insta::assert_snapshot!(screen);
}

#[test]
fn episodes_with_the_lab_store_listed() {
    use crate::app::event::StoreListing;
    use crate::link::zenoh::store::StoreEntryV1;
    let (mut app, _) = bare_app();
    app.tab = Tab::Episodes;
    app.store = crate::app::state::StoreView::new(Some("lab".into()));
    app.update(Event::Episodes(vec![
        episode("lab-pc-20250301-142233-123", "20"),
        episode("lab-pc-play-20250301-142301-007", "20"),
    ]));
    let ids = [
        "lab-pc-20250301-142233-123",
        "arm-2-20250302-090000-001",
        "arm-2-20250302-090100-002",
    ];
    app.update(Event::Store(StoreListing {
        store: "lab".into(),
        entries: Ok(ids
            .iter()
            .map(|id| StoreEntryV1 {
                entry: episode(id, "200").to_disk(),
                sha256: "0".repeat(64),
            })
            .collect()),
    }));
    insta::assert_snapshot!(render(&app, 110, 30));
}

/// MusashiLarm's hand jog on the Capture tab: its six axes with their
/// keys, and the Hand panel with the target, the reached pose and the IK
/// status the source reported; a warning is drawn wrapped to the panel.
#[test]
fn capture_musashi_hand_status() {
    use crate::app::event::Action;
    use crate::teleop::Reading;
    let kit = crate::robots::Robot::resolve("musashilarm").unwrap();
    let (mut app, clock) = app_of(&kit);
    app.update(Event::Action(Action::SetSource("jog".into())));
    let sources = kit.sources();
    let jog = sources.iter().find(|s| s.info().name == "jog").unwrap();
    let mut source = jog.build(&[]);
    source.jog(&[3.0, 0.0, 2.0, 0.0, 0.0, 0.0]);
    let mut command = source.start_command();
    let n_state = kit.profile.n_state();
    let tick = |k: u64, command: &[f64], status| {
        teleop_tick(
            k,
            vec![f64::NAN; n_state],
            command,
            status,
            Default::default(),
        )
    };
    for k in 0..3u64 {
        clock.advance(0.2);
        command = source.next_command(&Reading::default());
        app.update(tick(k, &command, source.status()));
    }
    let screen = render(&app, 120, 44);
    assert!(screen.contains("b/w hand yaw"), "{screen}");
    assert!(screen.contains("hand target  +"), "{screen}");
    assert!(screen.contains("IK           reached"), "{screen}");
    insta::assert_snapshot!(screen);

    let mut status = source.status().unwrap();
    status.warning = Some("tracker lost (1.2 s without a pose): holding the last pose".into());
    app.update(tick(3, &command, Some(status)));
    let screen = render(&app, 120, 44);
    assert!(
        screen.contains("│tracker lost (1.2 s without a pose):"),
        "{screen}"
    );
    assert!(screen.contains("│holding the last pose "), "{screen}");
}

/// With the tracker as the source, the Capture tab shows its calibration
/// key in the source panel and the key line, and `C` calibrates.
#[test]
fn capture_with_the_tracker_shows_its_calibration_key() {
    use crate::app::event::{Action, Effect};
    use crate::teleop::tracker::{PoseSlot, TrackedHandKind};
    use crate::teleop::SourceKind;
    use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
    use std::sync::Arc;
    let kit = crate::robots::Robot::resolve("musashilarm").unwrap();
    let clock = Arc::new(crate::clock::ManualClock::new());
    let tracker = TrackedHandKind::new(
        kit.tracked_hand().unwrap(),
        Arc::new(PoseSlot::new("zenoh vive/pose")),
        None,
        clock.clone(),
    );
    let mut spec = crate::app::state::tests::spec_of(&kit);
    spec.sources.push(tracker.info().clone());
    let mut app = App::new(
        spec,
        clock,
        crate::app::settings::StationSettingsV2::default(),
        true,
    );
    app.update(Event::Action(Action::SetSource("tracker".into())));
    let screen = render(&app, 120, 44);
    assert!(
        screen.contains("hand tracker (IK and body image)"),
        "{screen}"
    );
    assert!(
        screen.contains("C calibrate: controller at the hand"),
        "{screen}"
    );
    assert!(screen.contains("C calibrate the tracker"), "{screen}");
    let effects = app.update(Event::Key(KeyEvent::new(
        KeyCode::Char('C'),
        KeyModifiers::SHIFT,
    )));
    assert_eq!(effects, vec![Effect::CalibrateTracker]);
}
