//! `kata episodes serve|pull|push` and `kata router`: the lab-wide episode
//! store ([`crate::link::zenoh::store`]) and a Zenoh router to meet at.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Args;
use zenoh::Wait;

use super::ZenohArgs;
use crate::episode::meta;
use crate::link::zenoh::store::{self, PullReport, Selection, StoreServer};
use crate::link::zenoh::Role;

/// `kata router`
#[derive(Debug, Args)]
pub struct RouterArgs {
    /// Endpoints to listen on (repeatable) [default: `tcp/0.0.0.0:7447`].
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// A Zenoh configuration file (JSON5) for everything else: TLS,
    /// user/password, access control. Its mode is set to router.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

/// A flag Ctrl-C sets.
pub(super) fn ctrl_c() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("cannot install the Ctrl-C handler")?;
    Ok(stop)
}

pub(super) fn wait_for(stop: &AtomicBool) {
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// `kata router`: the zenoh crate in router mode.
pub fn router(args: &RouterArgs) -> Result<ExitCode> {
    let mut config = match &args.zenoh_config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| anyhow::anyhow!("{}: invalid Zenoh config: {e}", path.display()))?,
        None => zenoh::Config::default(),
    };
    let listen = if args.listen.is_empty() {
        vec!["tcp/0.0.0.0:7447".to_string()]
    } else {
        args.listen.clone()
    };
    let set = |c: &mut zenoh::Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("Zenoh config `{key}` = {value}: {e}"))
    };
    set(&mut config, "mode", "\"router\"".into())?;
    if args.zenoh_config.is_none() || !args.listen.is_empty() {
        set(
            &mut config,
            "listen/endpoints",
            serde_json::to_string(&listen)?,
        )?;
    }
    if args.zenoh_config.is_none() {
        set(&mut config, "scouting/multicast/enabled", "false".into())?;
    }
    let stop = ctrl_c()?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot start the Zenoh router: {e}"))?;
    println!(
        "kata router {} listening on {}; Ctrl-C stops",
        session.zid(),
        listen.join(", ")
    );
    wait_for(&stop);
    let _ = session.close().wait();
    Ok(ExitCode::SUCCESS)
}

fn open(zenoh: &ZenohArgs) -> Result<zenoh::Session> {
    Ok(zenoh.options().open(Role::Station)?)
}

fn selection(ids: &[String], labels: &[String]) -> Result<Selection> {
    let mut wanted = BTreeMap::new();
    for l in labels {
        let (k, v) = meta::parse_label(l)?;
        wanted.insert(k, v);
    }
    for id in ids {
        meta::validate_id(id).with_context(|| format!("episode id `{id}`"))?;
    }
    Ok(Selection {
        ids: ids.to_vec(),
        labels: wanted,
    })
}

/// `kata episodes serve`.
pub fn serve(dir: &Path, name: &str, zenoh: &ZenohArgs) -> Result<ExitCode> {
    super::logging::init("store", true);
    let stop = ctrl_c()?;
    let session = open(zenoh)?;
    let index = crate::episode::store::EpisodeStore::new(dir).list()?;
    let _server = StoreServer::start(&session, name, dir)?;
    println!(
        "kata: serving {} ({} episodes) as store `{name}`; Ctrl-C stops",
        dir.display(),
        index.len()
    );
    wait_for(&stop);
    Ok(ExitCode::SUCCESS)
}

fn print_report(verb: &str, store: &str, r: &PullReport) -> ExitCode {
    println!("{}", r.describe(verb, store));
    if r.is_clean() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// `kata episodes pull`.
pub fn pull(
    dir: &Path,
    store_name: &str,
    ids: &[String],
    labels: &[String],
    zenoh: &ZenohArgs,
) -> Result<ExitCode> {
    let select = selection(ids, labels)?;
    let session = open(zenoh)?;
    let mut line = super::progress::counted("pulled", |d, t| {
        format!("{:.1}/{:.1} MB", d as f64 / 1e6, t as f64 / 1e6)
    });
    let report = store::pull(&session, store_name, dir, &select, &mut line)
        .with_context(|| format!("pulling from store `{store_name}` into {}", dir.display()))?;
    Ok(print_report("pulled", store_name, &report))
}

/// `kata episodes push`.
pub fn push(
    dir: &Path,
    store_name: &str,
    ids: &[String],
    labels: &[String],
    station: Option<&str>,
    zenoh: &ZenohArgs,
) -> Result<ExitCode> {
    let select = selection(ids, labels)?;
    let station = match station {
        Some(s) => s.to_string(),
        None => format!(
            "push-{}-{}",
            crate::episode::meta::station_name(),
            std::process::id()
        ),
    };
    if station == store_name {
        bail!("--as `{station}` is the store's own name");
    }
    let session = open(zenoh)?;
    let report = store::push(&session, store_name, &station, dir, &select)
        .with_context(|| format!("pushing {} to store `{store_name}`", dir.display()))?;
    Ok(print_report("pushed", store_name, &report))
}
