//! The headless station's command language: one command per line, turned
//! into the same [`Action`]s the keys give. Pure parsing; errors say what
//! was expected.

use crate::episode::meta::Outcome;
use crate::model::pb::StyleCost;

use super::event::{Action, Change, LabelForm, PStart, Tab};

/// What a headless script waits for before its next command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitFor {
    /// No recording (nor homing for one).
    Record,
    /// No training.
    Train,
    /// No play run.
    Play,
    /// The robot's first state.
    Robot,
    /// No listing of or pull from the episode store.
    Store,
}

/// One parsed line.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Do this.
    Action(Action),
    /// Hold the next commands until this is over.
    Wait(WaitFor),
    /// Hold the next commands this long [s].
    Sleep(f64),
    /// Nothing (blank line or comment).
    Nothing,
}

/// Every command, for `help`.
pub const COMMANDS: &str = "\
record start [--ticks N] | record stop [--task T] [--label k=v]... [--outcome O] [--notes TEXT] | record discard | record redo
style PARAM +D|-D|=V (a parameter of the source, e.g. style force =100) | source NAME | jog D... (one change per jog axis)
train start [--epochs N] [--scratch] | train cancel
play start [--origin | --episode ID | --p X,Y] [--ticks N] | play stop | pause
alpha force|speed|tension|lvelocity|jvelocity +0.5|-0.5|=2 | online on|off | terma on|off | reset-p
store list | store pull [ID...] (none: every store episode not here) | tracker calibrate
estop | reset-estop | status | wait record|train|play|robot|store | sleep SECONDS | quit";

fn number(s: &str, what: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("{what}: `{s}` is not a number"))
}

fn change(s: &str) -> Result<Change, String> {
    if let Some(v) = s.strip_prefix('=') {
        Ok(Change::To(number(v, "value")?))
    } else if s.starts_with('+') || s.starts_with('-') {
        Ok(Change::By(number(s, "change")?))
    } else {
        Err(format!("`{s}`: give +D, -D or =V"))
    }
}

fn count(s: Option<&&str>, what: &str) -> Result<usize, String> {
    let s = s.ok_or_else(|| format!("{what} needs a value"))?;
    s.parse()
        .map_err(|_| format!("{what}: `{s}` is not a whole number"))
}

/// Split a line into words, keeping "quoted text" together.
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            c if c.is_whitespace() && !quoted => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
            c => cur.push(c),
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Parse one line.
pub fn parse(line: &str) -> Result<Command, String> {
    let line = line.trim();
    if line.is_empty() || line.starts_with('#') {
        return Ok(Command::Nothing);
    }
    let owned = words(line);
    let w: Vec<&str> = owned.iter().map(String::as_str).collect();
    let act = |a| Ok(Command::Action(a));
    match w.as_slice() {
        ["record", "start", rest @ ..] => {
            let ticks = match rest {
                [] => None,
                ["--ticks", n] => Some(count(Some(n), "--ticks")?),
                _ => return Err("record start [--ticks N]".into()),
            };
            act(Action::RecordStart { ticks })
        }
        ["record", "stop", rest @ ..] => {
            let mut form = LabelForm::default();
            let mut labels = Vec::new();
            let mut it = rest.iter();
            while let Some(flag) = it.next() {
                let mut value = || {
                    it.next()
                        .map(|s| s.to_string())
                        .ok_or_else(|| format!("{flag} needs a value"))
                };
                match *flag {
                    "--task" => form.task = value()?,
                    "--label" => labels.push(value()?),
                    "--notes" => form.notes = value()?,
                    "--outcome" => {
                        form.outcome = Some(
                            value()?
                                .parse::<Outcome>()
                                .map_err(|e| format!("--outcome: {e}"))?,
                        )
                    }
                    other => return Err(format!("record stop: unknown flag `{other}`")),
                }
            }
            form.labels = labels.join(",");
            form.label_map()?;
            act(Action::RecordStop { labels: Some(form) })
        }
        ["record", "discard"] => act(Action::RecordDiscard),
        ["record", "redo"] => act(Action::ReRecord),
        ["style", name, c] => act(Action::Param {
            name: name.to_string(),
            change: change(c)?,
        }),
        ["style", ..] => Err("style PARAM +D|-D|=V, e.g. style force =100".into()),
        ["source", name] => act(Action::SetSource(name.to_string())),
        ["jog", deltas @ ..] if !deltas.is_empty() => act(Action::Jog(
            deltas
                .iter()
                .map(|d| number(d, "jog"))
                .collect::<Result<_, _>>()?,
        )),
        ["train", "start", rest @ ..] => {
            let (mut epochs, mut scratch) = (None, false);
            let mut it = rest.iter();
            while let Some(flag) = it.next() {
                match *flag {
                    "--epochs" => epochs = Some(count(it.next(), "--epochs")?),
                    "--scratch" => scratch = true,
                    _ => return Err("train start [--epochs N] [--scratch]".into()),
                }
            }
            act(Action::TrainStart { epochs, scratch })
        }
        ["train", "cancel"] => act(Action::TrainCancel),
        ["play", "start", rest @ ..] => {
            let mut p = None;
            let mut ticks = None;
            let mut it = rest.iter();
            while let Some(flag) = it.next() {
                match *flag {
                    "--origin" => p = Some(PStart::Origin),
                    "--episode" => {
                        p = Some(PStart::Episode(
                            it.next().ok_or("--episode needs an id")?.to_string(),
                        ))
                    }
                    "--p" => {
                        let v = it.next().ok_or("--p needs values, e.g. --p 0.1,-0.2")?;
                        p = Some(PStart::Values(
                            v.split(',')
                                .map(|x| number(x.trim(), "--p"))
                                .collect::<Result<_, _>>()?,
                        ));
                    }
                    "--ticks" => ticks = Some(count(it.next(), "--ticks")?),
                    other => return Err(format!("play start: unknown flag `{other}`")),
                }
            }
            act(Action::PlayStart { p, ticks })
        }
        ["play", "stop"] => act(Action::PlayStop),
        ["pause"] => act(Action::TogglePause),
        ["alpha", which, c] => {
            let c = change(c)?;
            match *which {
                "force" => act(Action::AlphaForce(c)),
                "speed" => act(Action::AlphaSpeed(c)),
                name => match StyleCost::parse(name) {
                    Some(cost) => act(Action::Alpha(cost, c)),
                    None => Err(format!(
                        "alpha: `{name}` is not force, speed, tension, lvelocity or jvelocity"
                    )),
                },
            }
        }
        ["online", v @ ("on" | "off")] => act(Action::SetOnline(*v == "on")),
        ["terma", v @ ("on" | "off")] => act(Action::SetTermA(*v == "on")),
        ["reset-p"] => act(Action::ResetP),
        ["store", "list"] => act(Action::StoreList),
        ["tracker", "calibrate"] => act(Action::CalibrateTracker),
        ["store", "pull", ids @ ..] => act(Action::StorePull(
            ids.iter().map(|id| id.to_string()).collect(),
        )),
        ["estop"] => act(Action::EStop),
        ["reset-estop"] => act(Action::ResetEStop),
        ["status"] => act(Action::Status),
        ["tab", name] => match Tab::ALL
            .iter()
            .find(|t| t.title().eq_ignore_ascii_case(name))
        {
            Some(t) => act(Action::ShowTab(*t)),
            None => Err(format!(
                "tab: `{name}` is not capture, episodes, train or play"
            )),
        },
        ["wait", what] => Ok(Command::Wait(match *what {
            "record" => WaitFor::Record,
            "train" => WaitFor::Train,
            "play" => WaitFor::Play,
            "robot" => WaitFor::Robot,
            "store" => WaitFor::Store,
            other => {
                return Err(format!(
                    "wait: `{other}` is not record, train, play, robot or store"
                ))
            }
        })),
        ["sleep", s] => Ok(Command::Sleep(number(s, "sleep")?.max(0.0))),
        ["quit"] => act(Action::QuitNow),
        _ => Err(format!("unknown command `{line}`; commands:\n{COMMANDS}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_parse_to_actions() {
        assert_eq!(
            parse("record start --ticks 30").unwrap(),
            Command::Action(Action::RecordStart { ticks: Some(30) })
        );
        let Command::Action(Action::RecordStop { labels: Some(f) }) =
            parse(r#"record stop --task reach --label style=strong --outcome success --notes "two words""#)
                .unwrap()
        else {
            panic!("not a stop")
        };
        assert_eq!(f.task, "reach");
        assert_eq!(f.labels, "style=strong");
        assert_eq!(f.outcome, Some(Outcome::Success));
        assert_eq!(f.notes, "two words");
        assert_eq!(
            parse("alpha force +0.5").unwrap(),
            Command::Action(Action::AlphaForce(Change::By(0.5)))
        );
        assert_eq!(
            parse("alpha lvelocity =-2").unwrap(),
            Command::Action(Action::Alpha(StyleCost::Lvelocity, Change::To(-2.0)))
        );
        assert_eq!(
            parse("play start --episode ep1 --ticks 40").unwrap(),
            Command::Action(Action::PlayStart {
                p: Some(PStart::Episode("ep1".into())),
                ticks: Some(40)
            })
        );
        assert_eq!(parse("wait train").unwrap(), Command::Wait(WaitFor::Train));
        assert_eq!(parse("wait store").unwrap(), Command::Wait(WaitFor::Store));
        assert_eq!(
            parse("store list").unwrap(),
            Command::Action(Action::StoreList)
        );
        assert_eq!(
            parse("store pull a b").unwrap(),
            Command::Action(Action::StorePull(vec!["a".into(), "b".into()]))
        );
        assert_eq!(
            parse("store pull").unwrap(),
            Command::Action(Action::StorePull(Vec::new()))
        );
        assert_eq!(parse("  # comment").unwrap(), Command::Nothing);
        assert_eq!(
            parse("online off").unwrap(),
            Command::Action(Action::SetOnline(false))
        );
        assert_eq!(
            parse("style force =150").unwrap(),
            Command::Action(Action::Param {
                name: "force".into(),
                change: Change::To(150.0)
            })
        );
        assert_eq!(
            parse("jog -5 10").unwrap(),
            Command::Action(Action::Jog(vec![-5.0, 10.0]))
        );
        assert_eq!(
            parse("source jog").unwrap(),
            Command::Action(Action::SetSource("jog".into()))
        );
    }

    #[test]
    fn bad_commands_say_what_was_expected() {
        assert!(parse("record stop --label nokey")
            .unwrap_err()
            .contains("nokey"));
        assert!(parse("alpha force 0.5")
            .unwrap_err()
            .contains("+D, -D or =V"));
        assert!(parse("alpha grip +1").unwrap_err().contains("`grip`"));
        assert!(parse("train start --epochs many")
            .unwrap_err()
            .contains("many"));
        assert!(parse("fly").unwrap_err().contains("commands:"));
    }
}
