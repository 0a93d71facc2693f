//! `kata station` glue (and `kata` alone): open the session, then the TUI or
//! the headless front end.

use std::io::IsTerminal;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};

use super::StationArgs;
use crate::app::session::{data_dir_for, RobotChoice, Session, SessionConfig, TrackerChoice};
use crate::robots::Robot;

/// `kata station`.
pub fn run(args: &StationArgs) -> Result<ExitCode> {
    let kit = Robot::resolve(crate::robots::profile_for(
        args.profile.as_deref(),
        args.robot.as_deref(),
    ))
    .context("loading the robot profile")?;
    let robot = args
        .robot
        .clone()
        .unwrap_or_else(|| kit.profile.name.clone());
    crate::episode::meta::validate_id(&robot).with_context(|| format!("--robot `{robot}`"))?;
    if !(args.rate_scale.is_finite() && args.rate_scale > 0.0) {
        bail!("--rate-scale must be > 0, got {}", args.rate_scale);
    }
    if !args.headless && !std::io::stdout().is_terminal() {
        bail!("stdout is not a terminal: run `kata station --headless` to drive the station from stdin");
    }
    for (flag, given) in [
        ("--store", args.store.is_some()),
        ("--trainer", args.trainer.is_some()),
    ] {
        if args.embedded && given {
            bail!(
                "{flag} is reached over the network, which an --embedded station does not \
                 join: run the simulator as its own process (`kata sim NAME serve`) and the \
                 station with --connect"
            );
        }
    }
    let choice = if args.embedded {
        RobotChoice::Embedded {
            rate_scale: args.rate_scale,
            noise_seed: Some(args.seed),
        }
    } else {
        RobotChoice::Network(args.zenoh.options())
    };
    let data_dir = data_dir_for(&robot, args.data.as_deref());
    #[cfg(feature = "gamepad")]
    let pad_mapping = crate::teleop::gamepad::GamepadMapping::load_or_default(
        &args
            .gamepad_map
            .clone()
            .unwrap_or_else(crate::app::paths::gamepad_mapping),
    )
    .context("the gamepad mapping")?;
    #[cfg(not(feature = "gamepad"))]
    if args.gamepad_map.is_some() {
        bail!(
            "--gamepad-map: this kata was built without gamepads \
             (cargo build --release --features gamepad)"
        );
    }
    let session = Session::open(SessionConfig {
        robot,
        kit,
        data_dir,
        choice,
        interactive: !args.headless,
        seed: args.seed,
        store: args.store.clone(),
        trainer: args.trainer.clone(),
        tracker: match (&args.tracker, args.vive) {
            (Some(key), _) => Some(TrackerChoice::Zenoh {
                key: key.clone(),
                network: args.zenoh.options(),
            }),
            (None, true) => Some(TrackerChoice::Vive),
            (None, false) => args.tracker_replay.clone().map(TrackerChoice::Replay),
        },
    })
    .context("opening the station")?;
    // The pad's thread ends by itself once the session is gone.
    #[cfg(feature = "gamepad")]
    crate::app::gamepad::spawn(pad_mapping, session.sender())
        .context("starting the gamepad thread")?;
    if args.headless {
        crate::headless::run(session);
    } else {
        crate::tui::run(session).context("the terminal UI")?;
    }
    Ok(ExitCode::SUCCESS)
}
