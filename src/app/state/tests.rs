use std::time::SystemTime;

use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

use super::*;
use crate::app::event::{Change, PStart, PolicyInfo, RecordingNotice, TrainerEvent};
use crate::clock::ManualClock;
use crate::episode::align::EXCLUDE_LABEL;
use crate::episode::meta::{EpisodeMeta, Status};
use crate::model::pb::{StyleCost, StyleTerm};
use crate::robots::Robot;

/// The station's spec for the default robot, as the session builds it.
pub(crate) fn spec_of(kit: &Robot) -> StationSpec {
    StationSpec {
        robot: kit.profile.name.clone(),
        profile: kit.profile.clone(),
        sources: kit.sources().iter().map(|s| s.info().clone()).collect(),
        home_ticks: kit.home_ticks(),
        timing: kit.profile.timing(1.0),
        start_hint: "start its simulator".into(),
        store: None,
        trainer: None,
    }
}

/// A station on the default robot with no robot state yet.
pub(crate) fn bare_app() -> (App, Arc<ManualClock>) {
    let clock = Arc::new(ManualClock::new());
    let kit = Robot::resolve(crate::robots::DEFAULT_PROFILE).unwrap();
    let app = App::new(
        spec_of(&kit),
        clock.clone(),
        StationSettingsV2::default(),
        true,
    );
    (app, clock)
}

/// A robot tick in idle.
pub(crate) fn idle_tick(seq: u64) -> Event {
    Event::Robot(Box::new(RobotTick {
        seq,
        stamp_s: seq as f64 * 0.2,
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
        source_status: None,
        seen: Default::default(),
    }))
}

/// A station on the default robot whose link is up.
pub(crate) fn test_app() -> (App, Arc<ManualClock>) {
    let (mut app, clock) = bare_app();
    app.update(idle_tick(1));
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

fn key_of(b: &Binding) -> Event {
    let code = match b.action {
        KeyAction::TypeChar => KeyCode::Char('x'),
        KeyAction::Do(_) => b.code,
    };
    let mut modifiers = match code {
        KeyCode::Char(c) if c.is_ascii_uppercase() => KeyModifiers::SHIFT,
        _ => KeyModifiers::NONE,
    };
    if b.ctrl {
        modifiers |= KeyModifiers::CONTROL;
    }
    Event::Key(KeyEvent::new(code, modifiers))
}

/// An app with source `source` active where `binding` has something to act on.
fn prepared(binding: &Binding, source: usize) -> App {
    let (mut app, _) = test_app();
    app.source.active = source;
    app.update(Event::Episodes(vec![
        episode("a", "20"),
        episode("b", "200"),
    ]));
    app.update(Event::Policy(Some(policy())));
    match binding.scope {
        Scope::Global => {
            app.tab = match binding.action {
                KeyAction::Do(Action::ShowTab(Tab::Capture)) => Tab::Play,
                _ => Tab::Capture,
            }
        }
        Scope::Tab(t) => app.tab = t,
        Scope::Help => app.popup = Some(Popup::Help),
        Scope::Form => {
            app.popup = Some(Popup::Form(FormState {
                episode: "a".into(),
                form: LabelForm {
                    task: "reach".into(),
                    outcome: Some(Outcome::Success),
                    ..LabelForm::default()
                },
                field: 2,
                error: None,
            }))
        }
        Scope::Confirm => app.popup = Some(Popup::ConfirmDelete("a".into())),
    }
    match (binding.scope, binding.code) {
        (Scope::Tab(Tab::Capture), KeyCode::Enter | KeyCode::Char('d')) => {
            app.recording = Some(RecordingView {
                id: Some("rec".into()),
                started_s: 0.0,
                synced_messages: 0,
                policy_run: false,
            })
        }
        (Scope::Tab(Tab::Capture), KeyCode::Char('R')) => app.last_kept = Some("a".into()),
        (Scope::Tab(Tab::Episodes), KeyCode::Up) => app.selected = 1,
        (Scope::Tab(Tab::Episodes), KeyCode::Char('s' | 'P')) => {
            app.store = StoreView::new(Some("lab".into()));
            app.store.listed = true;
            app.store.entries = vec![crate::link::zenoh::store::StoreEntryV1 {
                entry: episode("elsewhere", "50").to_disk(),
                sha256: "0".repeat(64),
            }];
        }
        (Scope::Tab(Tab::Train), KeyCode::Char('c')) => app.trainer.running = true,
        (Scope::Tab(Tab::Play), KeyCode::Char('z')) => app.play.running = true,
        _ => {}
    }
    app
}

#[test]
fn every_key_in_force_does_something() {
    let sources = test_app().0.sources.len();
    assert_eq!(sources, 2);
    for source in 0..sources {
        let mut probe = test_app().0;
        probe.source.active = source;
        for b in probe.bindings() {
            let mut app = prepared(&b, source);
            let before = format!("{app:?}");
            let effects = app.update(key_of(&b));
            let after = format!("{app:?}");
            assert!(
                !effects.is_empty() || before != after,
                "{:?} `{}` ({}) changed nothing",
                b.scope,
                b.label,
                b.what
            );
            assert!(
                !effects.iter().any(|e| matches!(e, Effect::Refused(_))),
                "{:?} `{}` ({}) was refused: {effects:?}",
                b.scope,
                b.label,
                b.what
            );
        }
    }
}

#[test]
fn the_source_keys_come_from_its_parameters_and_axes() {
    let (mut app, _) = test_app();
    let shown = |app: &App| -> Vec<String> {
        app.source_bindings()
            .iter()
            .map(|b| format!("{} {}", b.label, b.what))
            .collect()
    };
    assert_eq!(
        shown(&app),
        [
            "f force style -25 N",
            "F force style +25 N",
            "b beta -0.01",
            "B beta +0.01"
        ]
    );
    app.update(key(KeyCode::Char('s')));
    assert_eq!(app.active_source().map(|s| s.name), Some("jog"));
    assert_eq!(
        shown(&app),
        [
            "Left jog: angle -5 deg",
            "Right jog: angle +5 deg",
            "Down jog: force -10 N",
            "Up jog: force +10 N"
        ]
    );
    assert_eq!(app.settings.source, "jog");
}

#[test]
fn a_parameter_change_is_kept_per_source_and_labels_the_episode() {
    let (mut app, _) = test_app();
    app.update(key(KeyCode::Char('f')));
    app.update(key(KeyCode::Char('f')));
    assert_eq!(app.source_values(), &[50.0, 0.1]);
    assert_eq!(app.settings.param("scripted", "f_style"), Some(50.0));
    app.act(Action::Param {
        name: "beta".into(),
        change: Change::To(0.1234),
    });
    assert_eq!(app.source_values(), &[50.0, 0.123]);
    app.act(Action::Param {
        name: "force".into(),
        change: Change::By(1e9),
    });
    assert_eq!(app.source_values()[0], 3000.0);
    let refused = app.act(Action::Param {
        name: "grip".into(),
        change: Change::StepUp,
    });
    assert!(
        matches!(refused.as_slice(), [Effect::Refused(why)] if why.contains("f_style, beta")),
        "{refused:?}"
    );
    // A new station starts from the kept values.
    let kit = Robot::resolve(crate::robots::DEFAULT_PROFILE).unwrap();
    let again = App::new(
        spec_of(&kit),
        Arc::new(ManualClock::new()),
        app.settings.clone(),
        true,
    );
    assert_eq!(again.source_values(), &[3000.0, 0.123]);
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
            source: 0,
            ticks: Some(60),
            home_ticks: 10,
            await_begin: true,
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
    assert_eq!(labels.get("beta").map(String::as_str), Some("0.1"));
    assert!(!policy_run);
    // The control loop waits, homed, until the recorder has started.
    let effects = app.update(Event::Recording(RecordingNotice::Started {
        id: "ep1".into(),
    }));
    assert!(
        effects.contains(&Effect::Control(ControlCmd::Begin)),
        "{effects:?}"
    );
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
    // The run is over for a script once its episode is kept.
    assert!(app.play_in_progress());
    app.update(Event::Recording(RecordingNotice::Kept {
        id: "run1".into(),
        messages: 10,
        duration_s: Some(1.0),
    }));
    assert!(!app.play_in_progress());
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
    assert!(effects.contains(&Effect::StartTraining {
        epochs: crate::model::train::DEFAULT_EPOCHS,
        scratch: false
    }));
    app.update(Event::Trainer(TrainerEvent::Cancelled));
    let effects = app.update(key(KeyCode::Char('T')));
    assert!(effects.contains(&Effect::StartTraining {
        epochs: crate::model::train::DEFAULT_EPOCHS,
        scratch: true
    }));
    app.update(Event::Trainer(TrainerEvent::Progress {
        phase: crate::app::event::TrainPhase::Rnnpb,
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
fn each_training_phase_has_its_own_loss_curve_and_is_announced() {
    use crate::app::event::TrainPhase;
    let (mut app, _) = test_app();
    let progress = |phase, epoch, loss| {
        Event::Trainer(TrainerEvent::Progress {
            phase,
            epoch,
            epochs: 30,
            loss,
            eta_s: 5.0,
            pks: Vec::new(),
        })
    };
    let announced = |effects: &[Effect], what: &str| {
        effects
            .iter()
            .any(|e| matches!(e, Effect::Emit(n) if n.text.contains(what)))
    };
    let effects = app.update(progress(TrainPhase::Autoencoder, 1, 0.08));
    assert!(announced(&effects, "autoencoder"), "{effects:?}");
    assert!(app
        .update(progress(TrainPhase::Autoencoder, 2, 0.05))
        .is_empty());
    assert_eq!(app.trainer.phase, Some(TrainPhase::Autoencoder));
    assert_eq!(app.trainer.loss, vec![(1, 0.08), (2, 0.05)]);
    let effects = app.update(progress(TrainPhase::Rnnpb, 1, 0.9));
    assert!(announced(&effects, "RNNPB"), "{effects:?}");
    assert_eq!(app.trainer.phase, Some(TrainPhase::Rnnpb));
    assert_eq!(app.trainer.loss, vec![(1, 0.9)]);
}

#[test]
fn excluding_an_episode_labels_it_and_the_link_ages() {
    let (mut app, clock) = bare_app();
    app.tab = Tab::Episodes;
    app.update(Event::Episodes(vec![episode("a", "20")]));
    let effects = app.update(key(KeyCode::Char('e')));
    assert!(effects.iter().any(|e| matches!(e, Effect::Relabel { set, .. } if set.get(EXCLUDE_LABEL).map(String::as_str) == Some("true"))));
    assert!(!app.link_ok());
    app.update(idle_tick(1));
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

#[test]
fn every_binding_dispatches_its_own_action() {
    for source in 0..2 {
        let (mut app, _) = test_app();
        app.source.active = source;
        for b in app.bindings() {
            let mut here = prepared(&b, source);
            here.source.active = source;
            let Event::Key(k) = key_of(&b) else {
                unreachable!()
            };
            let want = match (&b.action, k.code) {
                (KeyAction::Do(a), _) => Some(a.clone()),
                (KeyAction::TypeChar, KeyCode::Char(c)) => Some(Action::FormChar(c)),
                (KeyAction::TypeChar, _) => None,
            };
            let got = here.key_action(k);
            // Ctrl-C quits from anywhere, whatever else the key means.
            let want = if b.ctrl { Some(Action::Quit) } else { want };
            assert_eq!(got, want, "{:?} `{}` ({})", b.scope, b.label, b.what);
        }
    }
}

#[test]
fn recording_is_refused_without_robot_state_and_says_how_to_get_some() {
    let (mut app, clock) = bare_app();
    let effects = app.act(Action::RecordStart { ticks: None });
    let [Effect::Refused(why)] = effects.as_slice() else {
        panic!("{effects:?}")
    };
    assert!(
        why.contains("no state") && why.contains("start its simulator"),
        "{why}"
    );
    assert!(app.pending.is_none());
    // With a state it starts; once the link has gone quiet it is refused.
    app.update(idle_tick(1));
    assert!(app
        .act(Action::RecordStart { ticks: None })
        .iter()
        .any(|e| matches!(e, Effect::Control(ControlCmd::Teleop { .. }))));
    app.act(Action::RecordDiscard);
    clock.advance(5.0);
    app.update(Event::Control(ControlNotice::LinkDown {
        reason: "no state for 5.0 s".into(),
    }));
    let effects = app.act(Action::RecordStart { ticks: None });
    assert!(
        matches!(effects.as_slice(), [Effect::Refused(why)] if why.contains("link is down")),
        "{effects:?}"
    );
    let effects = app.act(Action::PlayStart {
        p: None,
        ticks: None,
    });
    assert!(
        matches!(effects.as_slice(), [Effect::Refused(why)] if why.contains("no policy")),
        "{effects:?}"
    );
    let effects = app.act(Action::TrainStart {
        epochs: None,
        scratch: false,
    });
    assert!(
        matches!(effects.as_slice(), [Effect::Refused(why)] if why.contains("no training episodes")),
        "{effects:?}"
    );
}

#[test]
fn a_play_start_p_the_policy_does_not_know_is_refused_at_once() {
    let (mut app, _) = test_app();
    app.update(Event::Policy(Some(policy())));
    for (p, needle) in [
        (PStart::Episode("nope".into()), "it knows: weak, strong"),
        (
            PStart::Values(vec![0.1, 0.2, 0.3]),
            "p needs 2 finite values, got 3",
        ),
        (
            PStart::Values(vec![f64::NAN, 0.0]),
            "p needs 2 finite values",
        ),
    ] {
        let effects = app.act(Action::PlayStart {
            p: Some(p),
            ticks: None,
        });
        assert!(
            matches!(effects.as_slice(), [Effect::Refused(why)] if why.contains(needle)),
            "{effects:?}"
        );
        assert!(!app.play.running && app.pending.is_none());
    }
    let effects = app.act(Action::PlayStart {
        p: Some(PStart::Values(vec![0.0, 0.1])),
        ticks: Some(5),
    });
    assert!(matches!(
        effects.first(),
        Some(Effect::StartPlay {
            horizon: Some(60),
            ..
        })
    ));
}

/// A recorder that cannot start releases the homed control loop: an
/// unrecorded take is not what was asked for.
#[test]
fn a_recording_that_cannot_start_stops_the_take() {
    let (mut app, _clock) = test_app();
    app.update(key(KeyCode::Char('r')));
    app.update(Event::Control(ControlNotice::Homed {
        mode: ModeKind::Teleop,
    }));
    let effects = app.update(Event::Recording(RecordingNotice::Failed {
        reason: "disk full".into(),
    }));
    assert!(
        effects.contains(&Effect::Control(ControlCmd::Idle)),
        "{effects:?}"
    );
    assert!(app.recording.is_none());
    assert_eq!(app.mode, ModeKind::Idle);
}

#[test]
fn a_gamepad_jogs_in_the_axes_units_and_toggles_the_recording() {
    let (mut app, _clock) = test_app();
    // The scripted demonstrator has no axes: a stick does nothing, quietly.
    assert!(app
        .update(Event::Action(Action::JogSteps(vec![1.0, 1.0])))
        .is_empty());
    app.update(Event::Action(Action::SetSource("jog".into())));
    let axes = app.active_source().unwrap().axes.clone();
    assert!(axes.len() >= 2);
    let effects = app.update(Event::Action(Action::JogSteps(vec![2.0, -0.5, 9.0, 9.0])));
    let expected: Vec<f64> = [2.0, -0.5]
        .iter()
        .chain(std::iter::repeat(&0.0))
        .zip(&axes)
        .map(|(s, a)| s * a.step)
        .collect();
    assert_eq!(effects, vec![Effect::Control(ControlCmd::Jog(expected))]);
    assert!(app
        .update(Event::Action(Action::JogSteps(vec![0.0; 6])))
        .is_empty());
    // Record: it homes, then records; again: it stops and keeps.
    let effects = app.update(Event::Action(Action::RecordToggle));
    assert!(
        effects
            .iter()
            .any(|e| matches!(e, Effect::Control(ControlCmd::Teleop { .. }))),
        "{effects:?}"
    );
    app.update(Event::Control(ControlNotice::Homed {
        mode: ModeKind::Teleop,
    }));
    app.update(Event::Recording(RecordingNotice::Started {
        id: "ep1".into(),
    }));
    assert!(app.recording.is_some());
    app.update(Event::Action(Action::RecordToggle));
    assert!(
        matches!(app.popup, Some(Popup::Form(_))),
        "stopping opens the label form: {:?}",
        app.popup
    );
}
