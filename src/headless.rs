//! The headless front end: the same [`Session`] as the TUI, driven by one
//! command per line on stdin ([`crate::app::command`]), printing JSON lines
//! of events on stdout. For scripts, and for people without a terminal.

use std::io::{BufRead, Write};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::app::command::{parse, Command, WaitFor};
use crate::app::event::{Action, ControlNotice, Event, ModeKind, TrainerEvent};
use crate::app::session::Session;

/// Shortest time between two printed training progress lines.
const PROGRESS_EVERY: Duration = Duration::from_secs(1);

fn print(v: Value) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{v}");
    let _ = out.flush();
}

/// The JSON line for an event, if it is one a script cares about.
fn event_json(event: &Event, last_progress: &mut Instant) -> Option<Value> {
    Some(match event {
        Event::Notice(n) => json!({"event": "notice", "level": n.level, "text": n.text}),
        Event::Recording(r) => json!({"event": "recording", "detail": r}),
        Event::Control(c) => json!({"event": "control", "detail": c}),
        Event::Trainer(TrainerEvent::Progress {
            epoch,
            epochs,
            loss,
            eta_s,
            ..
        }) => {
            if last_progress.elapsed() < PROGRESS_EVERY && epoch < epochs {
                return None;
            }
            *last_progress = Instant::now();
            json!({"event": "training", "epoch": epoch, "epochs": epochs, "loss": loss, "eta_s": eta_s})
        }
        Event::Trainer(t) => json!({"event": "trainer", "detail": t}),
        Event::Policy(Some(p)) => json!({
            "event": "policy",
            "path": p.path,
            "final_loss": p.final_loss,
            "pks": p.pks.iter().map(|(id, labels, p)| json!({"episode": id, "labels": labels, "p": p})).collect::<Vec<_>>(),
        }),
        Event::Episodes(list) => json!({"event": "episodes", "count": list.len()}),
        _ => return None,
    })
}

fn waiting(session: &Session, w: WaitFor) -> bool {
    let app = &session.app;
    match w {
        WaitFor::Record => app.recording.is_some() || app.pending.is_some(),
        WaitFor::Train => app.trainer.running,
        WaitFor::Play => app.play.running,
        WaitFor::Robot => app.state_age_s().is_none(),
    }
}

/// Run `session` on stdin commands until `quit` or the end of stdin.
pub fn run(mut session: Session) {
    let (tx, rx) = mpsc::channel::<String>();
    let _ = std::thread::Builder::new()
        .name("kata-stdin".into())
        .spawn(move || {
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
    print(json!({"event": "ready", "robot": session.app.robot, "data": session.data_dir()}));
    let mut last_progress = Instant::now() - PROGRESS_EVERY;
    let mut wait: Option<WaitFor> = None;
    let mut sleep_until: Option<Instant> = None;
    let mut stdin_open = true;
    let mut was_playing = false;
    loop {
        if session.app.should_quit {
            print(json!({"event": "bye"}));
            return;
        }
        while let Some(ev) = session.next_event(Duration::from_millis(10)) {
            if let Some(v) = event_json(&ev, &mut last_progress) {
                print(v);
            }
            let done_play = matches!(
                ev,
                Event::Control(ControlNotice::Done {
                    mode: ModeKind::Play,
                    ..
                })
            );
            session.handle(ev);
            if (done_play || was_playing) && !session.app.play.running {
                if let Some(t) = session.app.play.last_mean_tension_n {
                    print(
                        json!({"event": "played", "mean_tension_n": t, "p_final": session.app.play.trail.back()}),
                    );
                }
            }
            was_playing = session.app.play.running;
            if session.app.should_quit {
                print(json!({"event": "bye"}));
                return;
            }
        }
        if let Some(w) = wait {
            if waiting(&session, w) {
                continue;
            }
            wait = None;
            print(json!({"event": "waited"}));
        }
        if let Some(t) = sleep_until {
            if Instant::now() < t {
                continue;
            }
            sleep_until = None;
        }
        if !stdin_open {
            session.handle(Event::Action(Action::QuitNow));
            continue;
        }
        match rx.try_recv() {
            Ok(line) => match parse(&line) {
                Ok(Command::Action(a)) => session.handle(Event::Action(a)),
                Ok(Command::Wait(w)) => wait = Some(w),
                Ok(Command::Sleep(s)) => {
                    sleep_until = Some(Instant::now() + Duration::from_secs_f64(s))
                }
                Ok(Command::Nothing) => {}
                Err(e) => print(json!({"event": "error", "line": line, "text": e})),
            },
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => stdin_open = false,
        }
    }
}
