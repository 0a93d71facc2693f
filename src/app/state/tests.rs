use std::time::SystemTime;

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use super::*;
use crate::app::event::{PolicyInfo, RecordingNotice};
use crate::clock::ManualClock;
use crate::episode::meta::{EpisodeMeta, Status};

pub(crate) fn test_app() -> (App, Arc<ManualClock>) {
    let clock = Arc::new(ManualClock::new());
    let profile = Arc::new(RobotProfile::resolve("tendon-1dof").unwrap());
    let app = App::new(
        "tendon-1dof",
        profile,
        clock.clone(),
        StationSettingsV1::default(),
        true,
    );
    (app, clock)
}

pub(crate) fn episode(id: &str, f_style: &str) -> EpisodeInfo {
    let meta = EpisodeMeta {
        labels: BTreeMap::from([("f_style".to_string(), f_style.to_string())]),
        robot: "tendon-1dof".into(),
        robot_profile: "tendon-1dof".into(),
        ..EpisodeMeta::default()
    };
    let mut e = EpisodeInfo::starting(id, meta, SystemTime::UNIX_EPOCH);
    e.status = Status::Complete;
    e.duration_s = Some(12.0);
    e
}

pub(crate) fn policy() -> PolicyInfo {
    PolicyInfo {
        path: "current.safetensors".into(),
        pks: vec![
            (
                "weak".into(),
                BTreeMap::from([("f_style".to_string(), "20".to_string())]),
                vec![0.2, 0.1],
            ),
            (
                "strong".into(),
                BTreeMap::from([("f_style".to_string(), "200".to_string())]),
                vec![-0.2, -0.1],
            ),
        ],
        final_loss: Some(1e-4),
    }
}

fn key(code: KeyCode) -> Event {
    let modifiers = match code {
        KeyCode::Char(c) if c.is_ascii_uppercase() => KeyModifiers::SHIFT,
        _ => KeyModifiers::NONE,
    };
    Event::Key(KeyEvent::new(code, modifiers))
}

fn code_of(label: &str) -> KeyCode {
    match label {
        "1-4" => KeyCode::Char('3'),
        "Tab" => KeyCode::Tab,
        "BackTab" => KeyCode::BackTab,
        "Space" => KeyCode::Char(' '),
        "Enter" => KeyCode::Enter,
        "Esc" => KeyCode::Esc,
        "Left" => KeyCode::Left,
        "Right" => KeyCode::Right,
        "Up" => KeyCode::Up,
        "Down" => KeyCode::Down,
        "Delete" => KeyCode::Delete,
        s if s.chars().count() == 1 => KeyCode::Char(s.chars().next().unwrap()),
        other => panic!("no key code for help label `{other}`"),
    }
}

/// An app where `binding` has something to act on.
fn prepared(binding: &Binding) -> App {
    let (mut app, _) = test_app();
    app.update(Event::Episodes(vec![
        episode("a", "20"),
        episode("b", "200"),
    ]));
    app.update(Event::Policy(Some(policy())));
    match binding.scope {
        Scope::Global => {}
        Scope::Tab(t) => app.tab = t,
        Scope::Form => {
            app.popup = Some(Popup::Form(FormState {
                episode: "a".into(),
                form: LabelForm {
                    task: "reach".into(),
                    ..LabelForm::default()
                },
                field: 2,
                error: None,
            }))
        }
        Scope::Confirm => app.popup = Some(Popup::ConfirmDelete("a".into())),
    }
    match (binding.scope, binding.key) {
        (Scope::Tab(Tab::Capture), "Enter" | "d") => {
            app.recording = Some(RecordingView {
                id: Some("rec".into()),
                started_s: 0.0,
                synced_messages: 0,
                policy_run: false,
            })
        }
        (Scope::Tab(Tab::Capture), "R") => app.last_kept = Some("a".into()),
        (Scope::Tab(Tab::Capture), "Left" | "Right" | "Up" | "Down") => {
            app.source = SourceSpec::Jog
        }
        (Scope::Tab(Tab::Episodes), "Up") => app.selected = 1,
        (Scope::Tab(Tab::Train), "c") => app.trainer.running = true,
        (Scope::Tab(Tab::Play), "z") => app.play.running = true,
        _ => {}
    }
    app
}

#[test]
fn every_key_in_the_help_does_something() {
    for b in KEYS {
        let mut app = prepared(b);
        let before = format!("{app:?}");
        let effects = app.update(key(code_of(b.key)));
        let after = format!("{app:?}");
        assert!(
            !effects.is_empty() || before != after,
            "{:?} `{}` ({}) changed nothing",
            b.scope,
            b.key,
            b.what
        );
    }
}

#[test]
fn number_keys_tab_and_backtab_switch_tabs() {
    let (mut app, _) = test_app();
    app.update(key(KeyCode::Char('4')));
    assert_eq!(app.tab, Tab::Play);
    app.update(key(KeyCode::Tab));
    assert_eq!(app.tab, Tab::Capture);
    app.update(key(KeyCode::BackTab));
    assert_eq!(app.tab, Tab::Play);
}

#[test]
fn a_recording_homes_first_then_starts_then_keeps_with_the_label_form() {
    let (mut app, clock) = test_app();
    let effects = app.update(key(KeyCode::Char('r')));
    assert!(effects.iter().any(|e| matches!(
        e,
        Effect::Control(ControlCmd::Teleop {
            ticks: Some(60),
            home_ticks: 10,
            ..
        })
    )));
    assert!(app.pending.is_some() && app.recording.is_none());
    // Homing done: the recorder starts, with the demonstrator's styles.
    let effects = app.update(Event::Control(ControlNotice::Homed {
        mode: ModeKind::Teleop,
    }));
    let Some(Effect::StartRecording {
        labels, policy_run, ..
    }) = effects.first()
    else {
        panic!("{effects:?}")
    };
    assert_eq!(labels.get("f_style").map(String::as_str), Some("100"));
    assert!(!policy_run);
    app.update(Event::Recording(RecordingNotice::Started {
        id: "ep1".into(),
    }));
    clock.advance(3.0);
    app.update(Event::Tick);
    // Enter stops and keeps, and opens the form pre-filled with the last values.
    app.settings.last_task = "reach".into();
    let effects = app.update(key(KeyCode::Enter));
    assert!(effects.contains(&Effect::Control(ControlCmd::Idle)));
    assert!(effects
        .iter()
        .any(|e| matches!(e, Effect::FinishRecording { keep: true, .. })));
    let Some(Popup::Form(f)) = &app.popup else {
        panic!("no form: {:?}", app.popup)
    };
    assert_eq!((f.episode.as_str(), f.form.task.as_str()), ("ep1", "reach"));
    // Type a label, save: the episode is relabelled.
    app.update(key(KeyCode::Tab));
    for c in "style=strong".chars() {
        app.update(key(KeyCode::Char(c)));
    }
    let effects = app.update(key(KeyCode::Enter));
    let relabel = effects
        .iter()
        .find_map(|e| match e {
            Effect::Relabel { id, set, .. } => Some((id.clone(), set.clone())),
            _ => None,
        })
        .expect("a relabel");
    assert_eq!(relabel.0, "ep1");
    assert_eq!(relabel.1.get("style").map(String::as_str), Some("strong"));
    assert_eq!(relabel.1.get("task").map(String::as_str), Some("reach"));
    assert!(app.popup.is_none());
    assert_eq!(app.settings.last_labels, "style=strong");
}

#[test]
fn a_bad_label_keeps_the_form_open_with_the_error() {
    let (mut app, _) = test_app();
    app.popup = Some(Popup::Form(FormState {
        episode: "ep".into(),
        form: LabelForm {
            labels: "novalue".into(),
            ..LabelForm::default()
        },
        field: 1,
        error: None,
    }));
    let effects = app.update(key(KeyCode::Enter));
    assert!(effects.is_empty());
    let Some(Popup::Form(f)) = &app.popup else {
        panic!()
    };
    assert!(f.error.as_deref().unwrap_or("").contains("novalue"));
}

#[test]
fn discard_throws_the_episode_away_and_redo_deletes_the_last_one() {
    let (mut app, _) = test_app();
    app.update(key(KeyCode::Char('r')));
    app.update(Event::Control(ControlNotice::Homed {
        mode: ModeKind::Teleop,
    }));
    let effects = app.update(key(KeyCode::Char('d')));
    assert!(effects
        .iter()
        .any(|e| matches!(e, Effect::FinishRecording { keep: false, .. })));
    app.update(Event::Recording(RecordingNotice::Discarded {
        id: "x".into(),
    }));
    assert!(app.recording.is_none());
    app.last_kept = Some("ep0".into());
    let effects = app.update(key(KeyCode::Char('R')));
    assert!(effects.contains(&Effect::DeleteEpisode("ep0".into())));
    assert!(app.pending.is_some());
}

#[test]
fn force_alpha_steps_through_zero_to_the_other_sign() {
    let (mut app, _) = test_app();
    app.tab = Tab::Play;
    for _ in 0..2 {
        app.update(key(KeyCode::Char('F')));
    }
    assert_eq!(app.play.alpha_force, -2.0);
    for _ in 0..4 {
        app.update(key(KeyCode::Char('f')));
    }
    assert_eq!(app.play.alpha_force, 2.0);
    assert_eq!(
        app.play.style(),
        vec![StyleTerm {
            cost: StyleCost::Tension,
            alpha: 2.0
        }]
    );
    app.update(key(KeyCode::Char('V')));
    assert_eq!(app.play.speed_cost, Some(StyleCost::Lvelocity));
    assert_eq!(app.play.style().len(), 2);
}

#[test]
fn playing_sends_alpha_changes_to_the_running_loop_and_records_a_policy_run() {
    let (mut app, _) = test_app();
    app.update(Event::Policy(Some(policy())));
    app.tab = Tab::Play;
    app.update(key(KeyCode::Char(']')));
    assert_eq!(app.start_p(), PStart::Episode("weak".into()));
    app.update(key(KeyCode::Char('o')));
    let effects = app.update(key(KeyCode::Char('p')));
    assert!(matches!(
        effects.first(),
        Some(Effect::StartPlay {
            p: PStart::Episode(_),
            online: true,
            ..
        })
    ));
    assert!(effects.contains(&Effect::LoadPreview("weak".into())));
    let effects = app.update(Event::Control(ControlNotice::Homed {
        mode: ModeKind::Play,
    }));
    assert!(matches!(
        effects.first(),
        Some(Effect::StartRecording {
            policy_run: true,
            ..
        })
    ));
    let effects = app.update(key(KeyCode::Char('F')));
    assert!(
        effects.contains(&Effect::Control(ControlCmd::SetStyle(vec![StyleTerm {
            cost: StyleCost::Tension,
            alpha: -1.0
        }])))
    );
    let effects = app.update(key(KeyCode::Char('z')));
    assert!(effects.contains(&Effect::Control(ControlCmd::SetP(vec![0.2, 0.1]))));
    // p stops the run and keeps its recording.
    let effects = app.update(key(KeyCode::Char('p')));
    assert!(effects.contains(&Effect::Control(ControlCmd::Idle)));
    assert!(effects
        .iter()
        .any(|e| matches!(e, Effect::FinishRecording { keep: true, .. })));
    assert!(!app.play.running);
}

#[test]
fn estop_latches_refuses_new_runs_and_resets_only_on_request() {
    let (mut app, _) = test_app();
    let effects = app.update(key(KeyCode::Char('x')));
    assert!(effects.contains(&Effect::Control(ControlCmd::EStop(true))));
    assert!(app.estopped);
    let effects = app.update(key(KeyCode::Char('r')));
    assert!(!effects.iter().any(|e| matches!(e, Effect::Control(_))));
    assert!(app.pending.is_none());
    app.update(key(KeyCode::Char('X')));
    assert!(!app.estopped);
    let effects = app.update(key(KeyCode::Char('r')));
    assert!(effects
        .iter()
        .any(|e| matches!(e, Effect::Control(ControlCmd::Teleop { .. }))));
}

#[test]
fn quitting_asks_while_recording_or_training() {
    let (mut app, _) = test_app();
    app.trainer.running = true;
    assert!(app.update(key(KeyCode::Char('q'))).is_empty());
    assert_eq!(app.popup, Some(Popup::ConfirmQuit));
    app.update(key(KeyCode::Char('n')));
    assert!(!app.should_quit && app.popup.is_none());
    app.update(key(KeyCode::Char('q')));
    let effects = app.update(key(KeyCode::Char('y')));
    assert!(app.should_quit);
    assert!(effects.contains(&Effect::CancelTraining));
    assert!(effects.contains(&Effect::Quit));
}

#[test]
fn training_needs_episodes_and_reports_progress() {
    let (mut app, _) = test_app();
    app.tab = Tab::Train;
    assert!(!app
        .update(key(KeyCode::Char('t')))
        .iter()
        .any(|e| matches!(e, Effect::StartTraining { .. })));
    app.update(Event::Episodes(vec![episode("a", "20")]));
    let effects = app.update(key(KeyCode::Char('t')));
    assert!(effects.contains(&Effect::StartTraining { epochs: 1500 }));
    app.update(Event::Trainer(TrainerEvent::Progress {
        epoch: 10,
        epochs: 1500,
        loss: 0.5,
        eta_s: 30.0,
        pks: vec![vec![0.1, 0.2]],
    }));
    assert_eq!(app.trainer.loss, vec![(10, 0.5)]);
    assert_eq!(app.trainer.pks, vec![vec![0.1, 0.2]]);
}

#[test]
fn excluding_an_episode_labels_it_and_the_link_ages() {
    let (mut app, clock) = test_app();
    app.tab = Tab::Episodes;
    app.update(Event::Episodes(vec![episode("a", "20")]));
    let effects = app.update(key(KeyCode::Char('e')));
    assert!(effects.iter().any(|e| matches!(e, Effect::Relabel { set, .. } if set.get(EXCLUDE_LABEL).map(String::as_str) == Some("true"))));
    assert!(!app.link_ok());
    app.update(Event::Robot(Box::new(RobotTick {
        seq: 1,
        stamp_s: 0.0,
        state: vec![0.0, 1.0, 2.0, 3.0],
        command: None,
        mode: ModeKind::Idle,
        paused: false,
        ticks_in_mode: 0,
        p: None,
        pb_terms: None,
        safety: SafetyCounts::default(),
        estopped: false,
        state_age_s: 0.0,
        jitter_s: 0.001,
    })));
    assert!(app.link_ok());
    clock.advance(5.0);
    app.update(Event::Tick);
    assert!(!app.link_ok());
}

#[test]
fn the_start_p_can_be_picked_in_the_pb_plot() {
    let (mut app, _) = test_app();
    app.update(Event::Policy(Some(policy())));
    app.tab = Tab::Play;
    app.update(key(KeyCode::Right));
    app.update(key(KeyCode::Up));
    let PStart::Values(v) = app.start_p() else {
        panic!("{:?}", app.start_p())
    };
    assert!(
        (v[0] - 0.02).abs() < 1e-12 && (v[1] - 0.02).abs() < 1e-12,
        "{v:?}"
    );
    // Cycling goes origin, p_k..., picked.
    app.update(key(KeyCode::Char(']')));
    assert_eq!(app.start_p(), PStart::Origin);
    app.update(key(KeyCode::Char('[')));
    assert!(matches!(app.start_p(), PStart::Values(_)));
}
