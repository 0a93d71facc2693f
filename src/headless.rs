//! The headless front end: the same [`Session`] as the TUI, driven by one
//! command per line on stdin ([`crate::app::command`]), printing JSON lines
//! of events on stdout. For scripts, and for people without a terminal.
//!
//! Every command gets an answer: `{"event": "ok", "command": ..., "text":
//! ...}` saying what it did or started, or `{"event": "error", "command":
//! ..., "text": ...}` saying why not; `wait` answers with `waited` when what
//! it waits for is over.

use std::io::{BufRead, Write};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::app::command::{parse, Command, WaitFor};
use crate::app::event::{Action, Event, TrainerEvent};
use crate::app::jobs::policy_info;
use crate::app::session::{Handled, Session};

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
            phase,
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
            json!({"event": "training", "phase": phase, "epoch": epoch, "epochs": epochs, "loss": loss, "eta_s": eta_s})
        }
        Event::Trainer(t) => json!({"event": "trainer", "detail": t}),
        Event::PolicyLoaded(Some(policy)) => {
            let p = policy_info(policy);
            json!({
                "event": "policy",
                "path": p.path,
                "final_loss": p.final_loss,
                "pks": p.pks.iter().map(|(id, labels, p)| json!({"episode": id, "labels": labels, "p": p})).collect::<Vec<_>>(),
            })
        }
        Event::Episodes(list) => json!({"event": "episodes", "count": list.len()}),
        Event::Store(listing) => match &listing.entries {
            Ok(entries) => json!({
                "event": "store",
                "store": listing.store,
                "episodes": entries.iter().map(|e| e.entry.id.as_str()).collect::<Vec<_>>(),
            }),
            Err(why) => json!({"event": "store", "store": listing.store, "error": why}),
        },
        _ => return None,
    })
}

/// The answer to command `line` that the station handled as `h`.
fn answer(line: &str, h: &Handled) -> Value {
    if h.refused.is_empty() {
        let text: Vec<&str> = h.notices.iter().map(|n| n.text.as_str()).collect();
        json!({"event": "ok", "command": line, "text": text.join("; ")})
    } else {
        json!({"event": "error", "command": line, "text": h.refused.join("; ")})
    }
}

fn waiting(session: &Session, w: WaitFor) -> bool {
    let app = &session.app;
    match w {
        WaitFor::Record => app.recording.is_some() || app.pending.is_some(),
        WaitFor::Train => app.trainer.running,
        WaitFor::Play => app.play_in_progress(),
        WaitFor::Robot => app.state_age_s().is_none(),
        WaitFor::Store => app.store.busy,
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
    let mut wait: Option<(WaitFor, String)> = None;
    let mut sleep_until: Option<(Instant, String)> = None;
    let mut stdin_open = true;
    let mut runs_ended = session.app.play.runs_ended;
    loop {
        if session.app.should_quit {
            // Everything is on disk before the script hears it is over.
            session.shutdown();
            print(json!({"event": "bye"}));
            return;
        }
        while let Some(ev) = session.next_event(Duration::from_millis(10)) {
            if let Some(v) = event_json(&ev, &mut last_progress) {
                print(v);
            }
            session.handle(ev);
            // A run is reported once its episode is kept, so that a script
            // that hears `played` may start the next one.
            if session.app.play.runs_ended != runs_ended && !session.app.play_in_progress() {
                runs_ended = session.app.play.runs_ended;
                // The mean tension is null for a robot without tensions.
                print(json!({
                    "event": "played",
                    "mean_tension_n": session.app.play.last_mean_tension_n,
                    "p_final": session.app.play.trail.back(),
                }));
            }
            if session.app.should_quit {
                session.shutdown();
                print(json!({"event": "bye"}));
                return;
            }
        }
        if let Some((w, line)) = &wait {
            if waiting(&session, *w) {
                continue;
            }
            print(json!({"event": "waited", "command": line}));
            wait = None;
        }
        if let Some((t, line)) = &sleep_until {
            if Instant::now() < *t {
                continue;
            }
            print(json!({"event": "ok", "command": line, "text": ""}));
            sleep_until = None;
        }
        if !stdin_open {
            session.handle(Event::Action(Action::QuitNow));
            continue;
        }
        match rx.try_recv() {
            Ok(line) => {
                let command = line.trim().to_string();
                match parse(&line) {
                    Ok(Command::Action(a)) => {
                        let h = session.handle(Event::Action(a));
                        print(answer(&command, &h));
                    }
                    Ok(Command::Wait(w)) => wait = Some((w, command)),
                    Ok(Command::Sleep(s)) => {
                        sleep_until = Some((Instant::now() + Duration::from_secs_f64(s), command))
                    }
                    Ok(Command::Nothing) => {}
                    Err(e) => print(json!({"event": "error", "command": command, "text": e})),
                }
            }
            Err(mpsc::TryRecvError::Empty) => {}
            Err(mpsc::TryRecvError::Disconnected) => stdin_open = false,
        }
    }
}
