//! The station end to end in a real terminal: `kata station --embedded` in
//! a 100x30 tmux pane, driven only by keys. Record two episodes with the
//! scripted demonstrator at two force styles, label one, train, play, nudge
//! the force alpha up and down, and check from `tmux capture-pane` and from
//! the episode files that the mean tension went up and then down.
//!
//! Needs tmux (installed by `.ci/run`); without it the test says so and
//! skips, unless `KATA_REQUIRE_TMUX=1`.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use kata::episode::meta::EpisodeKind;
use kata::episode::store::EpisodeStore;

use crate::common::busy;
use crate::common::cycle;

struct Tmux {
    socket: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux")
            .args(["-L", &self.socket])
            .args(args)
            .output()
            .expect("run tmux")
    }

    fn keys(&self, keys: &[&str]) {
        for k in keys {
            let out = self.cmd(&["send-keys", "-t", "kata", k]);
            assert!(out.status.success(), "send-keys {k}: {out:?}");
            std::thread::sleep(Duration::from_millis(60));
        }
    }

    fn screen(&self) -> String {
        String::from_utf8_lossy(&self.cmd(&["capture-pane", "-p", "-t", "kata"]).stdout)
            .into_owned()
    }

    fn wait_for(&self, secs: u64, what: &str, pred: impl Fn(&str) -> bool) -> String {
        let until = Instant::now() + Duration::from_secs(secs);
        loop {
            let s = self.screen();
            if pred(&s) {
                return s;
            }
            if Instant::now() > until {
                panic!("no {what} on screen within {secs} s:\n{s}");
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

fn has_tmux() -> bool {
    let ok = Command::new("tmux")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        if std::env::var("KATA_REQUIRE_TMUX").as_deref() == Ok("1") {
            panic!("KATA_REQUIRE_TMUX=1 but tmux is not installed");
        }
        eprintln!("SKIPPED: tmux is not installed");
    }
    ok
}

/// `last run mean 123 N (run 4)` on the Play tab: the mean and the run.
fn last_mean(screen: &str) -> Option<(f64, u64)> {
    let i = screen.find("last run mean ")?;
    let mut words = screen[i + 14..].split_whitespace();
    let mean = words.next()?.parse().ok()?;
    let run = words.nth(2)?.trim_end_matches(')').parse().ok()?;
    Some((mean, run))
}

/// What the station logged about its runs, for a failure message.
fn station_log(data: &Path) -> String {
    let text =
        std::fs::read_to_string(data.join("logs").join("kata-station.log")).unwrap_or_default();
    text.lines()
        .filter(|l| {
            l.contains("play")
                || l.contains("PB")
                || l.contains("alpha")
                || l.contains("WARN")
                || l.contains("ERROR")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Play for `seconds` and stop: the run's mean tension [N]. The run is the
/// one after `previous` runs, told apart by its number (two runs can have
/// the same mean to the newton).
fn play_once(t: &Tmux, seconds: f64, previous: u64) -> f64 {
    t.keys(&["p"]);
    t.wait_for(30, "a running policy", |s| s.contains("PLAYING"));
    std::thread::sleep(Duration::from_secs_f64(seconds));
    t.keys(&["p"]);
    let s = t.wait_for(30, "the run's mean tension", |s| {
        s.contains("stopped") && last_mean(s).is_some_and(|(_, run)| run > previous)
    });
    last_mean(&s).map_or(f64::NAN, |(mean, _)| mean)
}

fn run_station(t: &Tmux, data: &Path) {
    let cmd = format!(
        "{} station --embedded --rate-scale 10 --data {}",
        env!("CARGO_BIN_EXE_kata"),
        data.display()
    );
    let out = t.cmd(&[
        "new-session",
        "-d",
        "-s",
        "kata",
        "-x",
        "100",
        "-y",
        "30",
        "-e",
        &format!("KATA_LOG_DIR={}", data.join("logs").display()),
        &cmd,
    ]);
    assert!(out.status.success(), "tmux new-session: {out:?}");
}

#[test]
fn tmux_record_label_train_play_and_nudge_the_force() {
    if !has_tmux() {
        return;
    }
    let _one = busy::one_at_a_time();
    record_train_play("idle");
}

/// The same keys give the same result while another process keeps a core
/// busy.
#[test]
fn tmux_cycle_with_one_core_kept_busy() {
    if !has_tmux() {
        return;
    }
    let _one = busy::one_at_a_time();
    let _busy = busy::BusyCore::start();
    record_train_play("busy");
}

/// Record two styles, label, train, play, force up and down; check the
/// screen and the files.
fn record_train_play(name: &str) {
    let tmp = tempfile::tempdir().unwrap();
    // KATA_KEEP_TEST_DATA=1 keeps the station's data (episodes, checkpoint,
    // log) for a look after a failure.
    let tmp_path = if std::env::var("KATA_KEEP_TEST_DATA").as_deref() == Ok("1") {
        let kept = tmp.keep();
        eprintln!("{name}: data kept in {}", kept.display());
        kept
    } else {
        tmp.path().to_path_buf()
    };
    let data = tmp_path.as_path();
    // Half the default training bound, as the headless test trains: the
    // cycle is the point, and the station's training takes the other half
    // of CI's time in this test.
    let settings = kata::app::settings::StationSettingsV2 {
        epochs: cycle::TEST_EPOCHS,
        ..Default::default()
    };
    settings
        .save(&kata::app::settings::StationSettingsV2::path(data))
        .unwrap();
    let t = Tmux {
        socket: format!("kata-test-{}-{name}", std::process::id()),
    };
    run_station(&t, data);
    t.wait_for(30, "the station with a live link", |s| {
        s.contains("link ok")
    });

    // Two demonstrations: 25 N (labelled in the form), then 200 N (form skipped).
    t.keys(&["f", "f", "f"]);
    t.wait_for(10, "force style 25 N", |s| {
        s.contains("force style     25 N")
    });
    t.keys(&["r"]);
    t.wait_for(60, "the label form", |s| s.contains(" Label "));
    t.keys(&["r", "e", "a", "c", "h", "Enter"]);
    t.wait_for(10, "the form closed", |s| !s.contains(" Label "));
    t.keys(&["F", "F", "F", "F", "F", "F", "F"]);
    t.wait_for(10, "force style 200 N", |s| {
        s.contains("force style    200 N")
    });
    t.keys(&["r"]);
    t.wait_for(60, "the label form", |s| s.contains(" Label "));
    t.keys(&["Escape"]);
    t.keys(&["2"]);
    t.wait_for(10, "two episodes", |s| {
        s.contains("Episodes: 2 (2 for training)")
    });

    // Train; the loss and the p_k show up.
    t.keys(&["3", "t"]);
    let s = t.wait_for(300, "a trained policy", |s| {
        s.contains("policy: current.safetensors (2 p_k)")
    });
    assert!(s.contains("loss (log10)"), "{s}");

    // Play from the gentle demonstration's p_k, then force up, then force down.
    t.keys(&["4", "]"]);
    t.wait_for(10, "the gentle p_k chosen", |s| {
        s.contains("start p: p_k of")
    });
    let t0 = play_once(&t, 2.0, 0);
    t.keys(&["F", "F", "F"]);
    t.wait_for(10, "force alpha -3", |s| {
        s.contains("-3.00 (maximise: stronger)")
    });
    let t1 = play_once(&t, 2.0, 1);
    t.keys(&["f", "f", "f", "f", "f", "f"]);
    t.wait_for(10, "force alpha +3", |s| {
        s.contains("+3.00 (minimise: gentler)")
    });
    let t2 = play_once(&t, 2.0, 2);
    eprintln!("{name}: mean tension on screen: {t0} N -> {t1} N -> {t2} N");
    cycle::judge_nudges(t0, t1, t2, || {
        format!(
            "{name}: mean tension on screen: {t0} N -> (force up) {t1} N -> (force down) {t2} N\n{}",
            station_log(data)
        )
    });

    // Quit (nothing running: no question), then check the files.
    t.keys(&["q"]);
    let until = Instant::now() + Duration::from_secs(20);
    while t.cmd(&["has-session", "-t", "kata"]).status.success() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(200));
    }
    let all = EpisodeStore::new(data.join("episodes")).list().unwrap();
    let demos: Vec<_> = all
        .iter()
        .filter(|e| e.meta.kind == EpisodeKind::Demonstration)
        .collect();
    assert_eq!(demos.len(), 2);
    assert_eq!(
        demos[0].meta.labels.get("task").map(String::as_str),
        Some("reach")
    );
    assert_eq!(
        demos[0].meta.labels.get("f_style").map(String::as_str),
        Some("25")
    );
    assert_eq!(
        demos[1].meta.labels.get("f_style").map(String::as_str),
        Some("200")
    );
    let runs = all
        .iter()
        .filter(|e| e.meta.kind == EpisodeKind::PolicyRun)
        .count();
    assert_eq!(runs, 3);
}
