//! `kata episodes` glue: list, show, label, rm, verify, recover over an
//! episode directory ([`EpisodeStore`]).

use std::collections::BTreeMap;
use std::io::{BufRead, IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use serde::Serialize;

use clap::{Args, Subcommand};

use crate::episode::meta::{self, EpisodeInfo, IndexEntryV1, IndexFileV1, Status};
use crate::episode::reading::{verify, EpisodeFile};
use crate::episode::recover::recover_dir;
use crate::episode::store::{EpisodeStore, MetaEdit};
use crate::robots::DEFAULT_PROFILE;

/// `kata episodes ...`
#[derive(Debug, Args)]
pub struct EpisodesArgs {
    /// Episode directory [default: the station's data directory,
    /// `$KATA_DATA_DIR/<robot>/episodes` or `~/.local/share/kata/<robot>/episodes`].
    #[arg(long, global = true)]
    pub dir: Option<PathBuf>,
    /// Robot whose episodes to use (names the default directory).
    #[arg(long, global = true, default_value = DEFAULT_PROFILE)]
    pub robot: String,
    /// What to do.
    #[command(subcommand)]
    pub action: EpisodesAction,
}

/// Episode actions.
#[derive(Debug, Subcommand)]
pub enum EpisodesAction {
    /// A table of the episodes: id, start time, duration, size, status, labels.
    List {
        /// Print the index as JSON instead.
        #[arg(long)]
        json: bool,
    },
    /// One episode: metadata, channels, message counts.
    Show {
        /// Episode id.
        id: String,
        /// Print JSON instead.
        #[arg(long)]
        json: bool,
        /// Also draw its signals, aligned to the control rate, a panel
        /// each: writes FILE (PNG) and the same stem as SVG.
        #[arg(long, value_name = "FILE")]
        plot: Option<PathBuf>,
        /// Profile to read the signals with, for `--plot` [default: the
        /// one the episode was recorded with, when it is built in].
        #[arg(long)]
        profile: Option<String>,
    },
    /// Set or remove labels, the outcome or the notes (index and file).
    Label {
        /// Episode id.
        id: String,
        /// Labels to set, as key=value.
        labels: Vec<String>,
        /// Label keys to remove.
        #[arg(long = "rm-label", value_name = "KEY")]
        rm_label: Vec<String>,
        /// New outcome: success, failure, aborted or unknown.
        #[arg(long, value_parser = |s: &str| s.parse::<crate::episode::meta::Outcome>())]
        outcome: Option<crate::episode::meta::Outcome>,
        /// New notes.
        #[arg(long)]
        notes: Option<String>,
    },
    /// Delete episodes (asks on the terminal unless --yes).
    Rm {
        /// Episode ids.
        #[arg(required = true)]
        ids: Vec<String>,
        /// Do not ask.
        #[arg(long)]
        yes: bool,
    },
    /// Read every message of the episodes (all when none are named) and check them.
    Verify {
        /// Episode ids.
        ids: Vec<String>,
    },
    /// Salvage recordings a crash left as `ID.mcap.part`, and tidy the index.
    Recover,
    /// Write a Foxglove layout for the robot's episodes (`--robot` names
    /// their topics): plots of every recorded signal, and the camera.
    Layout {
        /// Profile (a built-in name or a TOML path) [default: the built-in
        /// profile `--robot` names].
        #[arg(long)]
        profile: Option<String>,
        /// Where to write it [default: stdout].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Serve the directory as an episode store over Zenoh (until Ctrl-C):
    /// its index, its files, and pulls other stations ask it for.
    Serve {
        /// The store's name (what `pull` and `push` give as `--store`).
        #[arg(long)]
        name: String,
        /// Network options.
        #[command(flatten)]
        zenoh: super::ZenohArgs,
    },
    /// Copy episodes from a store into the directory: verified by SHA-256,
    /// resumed after a broken connection, never overwriting an episode.
    Pull {
        /// The store's name.
        #[arg(long)]
        store: String,
        /// Episode ids [default: every one].
        ids: Vec<String>,
        /// Only episodes with this label (key=value, repeatable).
        #[arg(long = "label")]
        labels: Vec<String>,
        /// Network options.
        #[command(flatten)]
        zenoh: super::ZenohArgs,
    },
    /// Copy episodes of the directory to a store (the store pulls them).
    Push {
        /// The store's name.
        #[arg(long)]
        store: String,
        /// Episode ids [default: every one].
        ids: Vec<String>,
        /// Only episodes with this label (key=value, repeatable).
        #[arg(long = "label")]
        labels: Vec<String>,
        /// The name this directory is served under while the store pulls
        /// [default: `push-<station>-<pid>`, the station as in episode ids].
        #[arg(long = "as")]
        station: Option<String>,
        /// Network options.
        #[command(flatten)]
        zenoh: super::ZenohArgs,
    },
}

/// The episode directory: `--dir`, else [`crate::app::paths::episodes_dir`].
pub fn episode_dir(dir: Option<&PathBuf>, robot: &str) -> Result<PathBuf> {
    if let Some(d) = dir {
        return Ok(d.clone());
    }
    meta::validate_id(robot).with_context(|| format!("--robot `{robot}`"))?;
    Ok(crate::app::paths::episodes_dir(robot))
}

/// `kata episodes layout`: the Foxglove layout of robot `robot`'s episodes,
/// to `out` or stdout.
fn write_layout(robot: &str, profile: Option<&str>, out: Option<&PathBuf>) -> Result<ExitCode> {
    meta::validate_id(robot).with_context(|| format!("--robot `{robot}`"))?;
    let kit = crate::robots::Robot::resolve(crate::robots::profile_for(profile, Some(robot)))
        .context("loading the robot profile")?;
    let text =
        serde_json::to_string_pretty(&crate::episode::foxglove::layout(&kit.profile, robot))?
            + "\n";
    match out {
        Some(path) => {
            std::fs::write(path, text)
                .with_context(|| format!("cannot write {}", path.display()))?;
            eprintln!(
                "kata: wrote {}: import it in Foxglove (Layouts, Import from file)",
                path.display()
            );
        }
        None => print!("{text}"),
    }
    Ok(ExitCode::SUCCESS)
}

/// `kata episodes`.
pub fn run(args: &EpisodesArgs) -> Result<ExitCode> {
    let dir = episode_dir(args.dir.as_ref(), &args.robot)?;
    let store = EpisodeStore::new(&dir);
    match &args.action {
        EpisodesAction::List { json } => list(&store, *json),
        EpisodesAction::Show {
            id,
            json,
            plot,
            profile,
        } => {
            let code = show(&store, id, *json)?;
            if let Some(file) = plot {
                plot_episode(&store, id, profile.as_deref(), file)?;
            }
            Ok(code)
        }
        EpisodesAction::Label {
            id,
            labels,
            rm_label,
            outcome,
            notes,
        } => {
            let mut edit = MetaEdit {
                remove_labels: rm_label.clone(),
                outcome: *outcome,
                notes: notes.clone(),
                ..MetaEdit::default()
            };
            for l in labels {
                let (k, v) = meta::parse_label(l)?;
                edit.set_labels.insert(k, v);
            }
            if edit.is_empty() {
                bail!("nothing to change: give key=value labels, --rm-label, --outcome or --notes");
            }
            let info = store.relabel(id, &edit)?;
            println!(
                "{}: labels {}; outcome {}; notes {:?}",
                info.id,
                labels_text(&info.meta.labels),
                info.outcome,
                info.notes
            );
            Ok(ExitCode::SUCCESS)
        }
        EpisodesAction::Rm { ids, yes } => rm(&store, ids, *yes),
        EpisodesAction::Verify { ids } => verify_cmd(&store, ids),
        EpisodesAction::Recover => recover(&store),
        EpisodesAction::Layout { profile, out } => {
            write_layout(&args.robot, profile.as_deref(), out.as_ref())
        }
        EpisodesAction::Serve { name, zenoh } => super::store::serve(&dir, name, zenoh),
        EpisodesAction::Pull {
            store: name,
            ids,
            labels,
            zenoh,
        } => super::store::pull(&dir, name, ids, labels, zenoh),
        EpisodesAction::Push {
            store: name,
            ids,
            labels,
            station,
            zenoh,
        } => super::store::push(&dir, name, ids, labels, station.as_deref(), zenoh),
    }
}

fn labels_text(labels: &BTreeMap<String, String>) -> String {
    if labels.is_empty() {
        return "-".into();
    }
    labels
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// `1.5 KiB`, `12.0 MiB`, ...
fn size_text(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < UNITS.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} B")
    } else {
        format!("{v:.1} {}", UNITS[u])
    }
}

fn duration_text(s: Option<f64>) -> String {
    match s {
        None => "-".into(),
        Some(s) if s < 60.0 => format!("{s:.1} s"),
        Some(s) => {
            let t = s.round() as u64;
            format!("{}:{:02}:{:02}", t / 3600, t / 60 % 60, t % 60)
        }
    }
}

/// Start time to the second, UTC.
fn start_text(info: &EpisodeInfo) -> String {
    humantime::format_rfc3339_seconds(info.start_time).to_string()
}

fn index_json(entries: &[EpisodeInfo]) -> Result<String> {
    let file = IndexFileV1 {
        format_version: meta::FORMAT_VERSION,
        episodes: entries.iter().map(EpisodeInfo::to_disk).collect(),
    };
    Ok(serde_json::to_string_pretty(&file)?)
}

fn list(store: &EpisodeStore, json: bool) -> Result<ExitCode> {
    let entries = store.list()?;
    if json {
        println!("{}", index_json(&entries)?);
        return Ok(ExitCode::SUCCESS);
    }
    if entries.is_empty() {
        eprintln!("no episodes in {}", store.dir().display());
        return Ok(ExitCode::SUCCESS);
    }
    let header = ["ID", "START (UTC)", "DURATION", "SIZE", "STATUS", "LABELS"];
    let rows: Vec<[String; 6]> = entries
        .iter()
        .map(|e| {
            [
                e.id.clone(),
                start_text(e),
                duration_text(e.duration_s),
                size_text(e.size_bytes),
                e.status.to_string(),
                labels_text(&e.meta.labels),
            ]
        })
        .collect();
    let mut width = header.map(str::len);
    for r in &rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: &[&str]| {
        let mut s = String::new();
        for (i, c) in cells.iter().enumerate() {
            if i + 1 == cells.len() {
                s.push_str(c);
            } else {
                s.push_str(&format!("{c:<w$}  ", w = width[i]));
            }
        }
        println!("{}", s.trim_end());
    };
    line(&header);
    for r in &rows {
        line(&r.each_ref().map(String::as_str));
    }
    Ok(ExitCode::SUCCESS)
}

#[derive(Serialize)]
struct ShowJson<'a> {
    episode: IndexEntryV1,
    file: Option<FileJson<'a>>,
}

#[derive(Serialize)]
struct FileJson<'a> {
    path: String,
    size_bytes: u64,
    profile: &'a str,
    library: &'a str,
    closed: bool,
    has_summary: bool,
    chunks: u64,
    messages: u64,
    log_time_start_ns: Option<u64>,
    log_time_end_ns: Option<u64>,
    channels: Vec<ChannelJson<'a>>,
    metadata: Vec<&'a str>,
}

#[derive(Serialize)]
struct ChannelJson<'a> {
    id: u16,
    topic: &'a str,
    schema: &'a str,
    message_encoding: &'a str,
    messages: u64,
}

fn show(store: &EpisodeStore, id: &str, json: bool) -> Result<ExitCode> {
    let info = store.get(id)?;
    let path = if info.status == Status::Recording {
        store.part_path(id)
    } else {
        store.file_path(id)
    };
    let file = EpisodeFile::open(&path);
    if json {
        let file_json = file.as_ref().ok().map(|f| FileJson {
            path: f.path.display().to_string(),
            size_bytes: f.size_bytes,
            profile: &f.profile,
            library: &f.library,
            closed: f.closed,
            has_summary: f.has_summary,
            chunks: f.chunk_count,
            messages: f.message_count,
            log_time_start_ns: f.log_range.map(|r| r.0),
            log_time_end_ns: f.log_range.map(|r| r.1),
            channels: f
                .channels
                .iter()
                .map(|c| ChannelJson {
                    id: c.id,
                    topic: &c.topic,
                    schema: &c.schema_name,
                    message_encoding: &c.message_encoding,
                    messages: c.message_count,
                })
                .collect(),
            metadata: f.metadata.iter().map(|(n, _)| n.as_str()).collect(),
        });
        let out = ShowJson {
            episode: info.to_disk(),
            file: file_json,
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(if file.is_ok() {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        });
    }
    let m = &info.meta;
    println!("episode   {}", info.id);
    println!("status    {}", info.status);
    println!("kind      {}", m.kind);
    println!("start     {}", meta::format_time(info.start_time));
    if let Some(t) = info.end_time {
        println!("end       {}", meta::format_time(t));
    }
    println!("duration  {}", duration_text(info.duration_s));
    println!("operator  {}", m.operator);
    println!(
        "robot     {} (profile {} {})",
        m.robot, m.robot_profile, m.robot_profile_hash
    );
    println!("device    {}", m.device);
    println!("outcome   {}", info.outcome);
    println!("notes     {}", info.notes);
    println!("labels    {}", labels_text(&m.labels));
    match file {
        Ok(f) => {
            println!(
                "file      {} ({}, profile {}, {} chunks{})",
                f.path.display(),
                size_text(f.size_bytes),
                f.profile,
                f.chunk_count,
                if f.closed { "" } else { ", not closed" }
            );
            println!("messages  {}", f.message_count);
            let tw = f.channels.iter().map(|c| c.topic.len()).max().unwrap_or(0);
            for c in &f.channels {
                println!(
                    "  {:<tw$}  {:>9}  {}",
                    c.topic, c.message_count, c.schema_name
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            println!("file      unreadable: {e}");
            Ok(ExitCode::FAILURE)
        }
    }
}

/// `kata episodes show ID --plot FILE`: every state and command signal of
/// the aligned episode, a panel each, against time.
fn plot_episode(
    store: &EpisodeStore,
    id: &str,
    profile: Option<&str>,
    file: &std::path::Path,
) -> Result<()> {
    use crate::experiment::report::{plot_signals, SeriesLine, SeriesPanel};
    let info = store.get(id)?;
    let name = profile.unwrap_or(info.meta.robot_profile.as_str());
    let profile = crate::robots::profile(name).with_context(|| {
        format!("loading profile `{name}` to plot {id} (give one with --profile)")
    })?;
    let loaded = crate::episode::align::load_episode(&store.file_path(id), &profile)?;
    let ep = &loaded.episode;
    let panel = |title: String, values: Vec<f64>, group: usize| SeriesPanel {
        title,
        lines: vec![SeriesLine {
            legend: if group == 0 { "state" } else { "command" }.into(),
            values,
            group,
            bold: true,
        }],
    };
    let mut panels = Vec::new();
    let (mut si, mut ci) = (0, 0);
    for s in &profile.signals {
        let (rows, i, group) = match s.role {
            crate::profile::SignalRole::State => (&ep.state, &mut si, 0),
            crate::profile::SignalRole::Command => (&ep.command, &mut ci, 1),
            crate::profile::SignalRole::Observed => continue,
        };
        let values: Vec<f64> = rows.iter().map(|r| r[*i]).collect();
        *i += 1;
        panels.push(panel(format!("{} [{}]", s.name, s.unit), values, group));
    }
    let stem = file.with_extension("");
    let columns = if panels.len() > 8 { 4 } else { 2 };
    let written = plot_signals(
        &stem,
        &format!("{id} ({}, {} ticks)", profile.name, ep.len()),
        &panels,
        columns,
        profile.control_period_s(),
    )?;
    for p in written {
        println!("plot      {}", p.display());
    }
    Ok(())
}

fn rm(store: &EpisodeStore, ids: &[String], yes: bool) -> Result<ExitCode> {
    let known: Vec<String> = store.list()?.into_iter().map(|e| e.id).collect();
    for id in ids {
        let on_disk = store.file_path(id).exists() || store.part_path(id).exists();
        if !known.contains(id) && !on_disk {
            bail!("{}: no episode `{id}`", store.dir().display());
        }
    }
    if !yes {
        if !std::io::stdin().is_terminal() {
            bail!(
                "refusing to remove {} episode(s) without asking: no terminal to ask on; pass --yes",
                ids.len()
            );
        }
        eprint!(
            "remove {} episode(s) from {}: {}? [y/N] ",
            ids.len(),
            store.dir().display(),
            ids.join(", ")
        );
        std::io::stderr().flush()?;
        let mut answer = String::new();
        std::io::stdin().lock().read_line(&mut answer)?;
        if !matches!(answer.trim(), "y" | "Y" | "yes") {
            eprintln!("nothing removed");
            return Ok(ExitCode::FAILURE);
        }
    }
    for id in ids {
        store.remove(id)?;
        println!("removed {id}");
    }
    Ok(ExitCode::SUCCESS)
}

fn verify_cmd(store: &EpisodeStore, ids: &[String]) -> Result<ExitCode> {
    let entries = store.list()?;
    let chosen: Vec<&EpisodeInfo> = if ids.is_empty() {
        entries.iter().collect()
    } else {
        ids.iter()
            .map(|id| {
                entries
                    .iter()
                    .find(|e| &e.id == id)
                    .with_context(|| format!("{}: no episode `{id}`", store.dir().display()))
            })
            .collect::<Result<_>>()?
    };
    let mut failed = 0;
    for e in &chosen {
        if e.status == Status::Recording {
            println!(
                "{}: skipped (recording, or waiting for `kata episodes recover`)",
                e.id
            );
            continue;
        }
        let path = store.file_path(&e.id);
        let report = match verify(&path) {
            Ok(r) => r,
            Err(err) => {
                failed += 1;
                println!("{}: FAILED: {err}", e.id);
                continue;
            }
        };
        let mut problem = report.error.clone();
        if problem.is_none() && report.messages != e.message_count {
            problem = Some(format!(
                "index says {} messages, the file has {}",
                e.message_count, report.messages
            ));
        }
        let topics = report
            .per_topic
            .iter()
            .map(|(t, n)| format!("{t} {n}"))
            .collect::<Vec<_>>()
            .join(", ");
        match problem {
            None => println!("{}: ok, {} messages ({topics})", e.id, report.messages),
            Some(p) => {
                failed += 1;
                println!("{}: FAILED: {}: {p}", e.id, path.display());
            }
        }
    }
    if failed > 0 {
        eprintln!(
            "{failed} of {} episode(s) failed verification",
            chosen.len()
        );
        Ok(ExitCode::FAILURE)
    } else {
        Ok(ExitCode::SUCCESS)
    }
}

fn recover(store: &EpisodeStore) -> Result<ExitCode> {
    if !store.dir().is_dir() {
        bail!("{}: no such directory", store.dir().display());
    }
    let report = recover_dir(store.dir())?;
    for r in &report.recovered {
        println!(
            "recovered {}: {} messages in {} chunks from {} ({} read; stopped at: {})",
            r.id,
            r.messages,
            r.chunks,
            meta::part_name(&r.id),
            size_text(r.part_bytes),
            r.stopped
        );
    }
    for u in &report.unsalvageable {
        println!("{}", u.describe());
    }
    for id in &report.busy {
        println!("skipped {id}: being recorded");
    }
    for id in &report.reindexed {
        println!("indexed {id} from its file's metadata");
    }
    for id in &report.refreshed {
        println!("rewrote {id}: its metadata now matches the index");
    }
    for t in &report.removed_leftovers {
        println!("removed leftover {}", t.display());
    }
    for p in &report.problems {
        println!("problem: {p}");
    }
    let nothing = report.recovered.is_empty()
        && report.unsalvageable.is_empty()
        && report.reindexed.is_empty()
        && report.refreshed.is_empty()
        && report.problems.is_empty();
    if nothing {
        println!("nothing to recover in {}", store.dir().display());
    }
    if report.unsalvageable.is_empty() && report.problems.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        Ok(ExitCode::FAILURE)
    }
}
