//! `kata-bridge-ros2dds`: a zenoh router that runs the real
//! `zenoh-plugin-ros2dds` (the code the official `zenoh-bridge-ros2dds`
//! binary runs), configured the way the official bridge is. kata's tests put
//! it between a real DDS participant and kata; people without the official
//! binary can use it the same way.
//!
//! Only the command line is kata's: the routing, discovery, namespacing and
//! allow/deny filtering are the plugin's own.

use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::Parser;
use zenoh::config::{Config, WhatAmI};
use zenoh::internal::plugins::PluginsManager;
use zenoh::internal::runtime::RuntimeBuilder;
use zenoh_plugin_trait::Plugin;

/// How this zenoh node joins the network.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    /// Routes for others (the official bridge's default).
    Router,
    /// A peer among peers.
    Peer,
    /// Connects to a router only.
    Client,
}

impl From<Mode> for WhatAmI {
    fn from(mode: Mode) -> Self {
        match mode {
            Mode::Router => WhatAmI::Router,
            Mode::Peer => WhatAmI::Peer,
            Mode::Client => WhatAmI::Client,
        }
    }
}

/// The official bridge's options that kata's set-ups use, spelled the same.
#[derive(Parser, Debug)]
#[command(
    version,
    about = "zenoh-bridge-ros2dds for kata: the real zenoh-plugin-ros2dds in a zenoh router",
    long_about = None
)]
struct Args {
    /// A zenoh JSON5 configuration file (as the official bridge's `-c`);
    /// the options below override it.
    #[arg(short, long)]
    config: Option<std::path::PathBuf>,
    /// Zenoh mode (default: router, as the official bridge).
    #[arg(short, long, value_enum)]
    mode: Option<Mode>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7447` (repeatable).
    #[arg(short, long)]
    listen: Vec<String>,
    /// Endpoints to connect to (repeatable).
    #[arg(short = 'e', long)]
    connect: Vec<String>,
    /// Turn zenoh's multicast scouting off (tests on a shared machine do).
    #[arg(long)]
    no_multicast_scouting: bool,
    /// ROS namespace added to every routed interface (`/cmd_vel` is seen as
    /// `NAMESPACE/cmd_vel` in zenoh).
    #[arg(short, long)]
    namespace: Option<String>,
    /// DDS domain ID.
    #[arg(short, long, env = "ROS_DOMAIN_ID")]
    domain: Option<u32>,
    /// Keep DDS discovery and traffic on 127.0.0.1.
    #[arg(long, env = "ROS_LOCALHOST_ONLY", value_parser = clap::builder::FalseyValueParser::new())]
    ros_localhost_only: bool,
    /// How far DDS discovery reaches: SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT.
    #[arg(long, env = "ROS_AUTOMATIC_DISCOVERY_RANGE")]
    ros_automatic_discovery_range: Option<String>,
    /// Route only these publishers (regular expressions on the full ROS
    /// name, repeatable); the other interface kinds then follow `--allow-*`.
    #[arg(long)]
    allow_publisher: Vec<String>,
    /// Route only these subscribers (regular expressions, repeatable).
    #[arg(long)]
    allow_subscriber: Vec<String>,
    /// Route every publisher but these (regular expressions, repeatable).
    #[arg(long)]
    deny_publisher: Vec<String>,
    /// Route every subscriber but these (regular expressions, repeatable).
    #[arg(long)]
    deny_subscriber: Vec<String>,
}

/// Set `key` of `config` to `value` as JSON5, naming the key on error.
fn set(config: &mut Config, key: &str, value: &serde_json::Value) -> Result<()> {
    config
        .insert_json5(key, &value.to_string())
        .map_err(|e| anyhow::anyhow!("{e}"))
        .with_context(|| format!("set the zenoh configuration's `{key}` to {value}"))
}

/// The zenoh configuration, plugin included, that `args` describe.
fn config(args: &Args) -> Result<Config> {
    let mut config = match &args.config {
        Some(path) => Config::from_file(path)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("read the zenoh configuration {}", path.display()))?,
        None => Config::default(),
    };
    let mode = args.mode.map(WhatAmI::from).or(config.mode().to_owned());
    config
        .set_mode(Some(mode.unwrap_or(WhatAmI::Router)))
        .map_err(|_| anyhow::anyhow!("set the zenoh mode"))?;
    if !args.listen.is_empty() {
        set(&mut config, "listen/endpoints", &args.listen.clone().into())?;
    }
    if !args.connect.is_empty() {
        set(
            &mut config,
            "connect/endpoints",
            &args.connect.clone().into(),
        )?;
    }
    if args.no_multicast_scouting {
        set(&mut config, "scouting/multicast/enabled", &false.into())?;
    }
    let mut plugin = serde_json::Map::new();
    if let Some(ns) = &args.namespace {
        plugin.insert("namespace".into(), ns.clone().into());
    }
    if let Some(domain) = args.domain {
        plugin.insert("domain".into(), domain.into());
    }
    plugin.insert("ros_localhost_only".into(), args.ros_localhost_only.into());
    if let Some(range) = &args.ros_automatic_discovery_range {
        plugin.insert("ros_automatic_discovery_range".into(), range.clone().into());
    }
    let lists = |publishers: &[String], subscribers: &[String]| serde_json::json!({ "publishers": publishers, "subscribers": subscribers });
    let allowing = !(args.allow_publisher.is_empty() && args.allow_subscriber.is_empty());
    let denying = !(args.deny_publisher.is_empty() && args.deny_subscriber.is_empty());
    if allowing && denying {
        anyhow::bail!("--allow-* and --deny-* cannot be used together (as in the official bridge)");
    }
    if allowing {
        plugin.insert(
            "allow".into(),
            lists(&args.allow_publisher, &args.allow_subscriber),
        );
    }
    if denying {
        plugin.insert(
            "deny".into(),
            lists(&args.deny_publisher, &args.deny_subscriber),
        );
    }
    set(&mut config, "plugins/ros2dds", &plugin.into())?;
    // As the official bridge: timestamps (for TRANSIENT_LOCAL publication
    // caches), the admin space, and plugin loading.
    set(&mut config, "timestamping/enabled", &true.into())?;
    set(&mut config, "adminspace/enabled", &true.into())?;
    set(&mut config, "plugins_loading/enabled", &true.into())?;
    Ok(config)
}

async fn run(args: Args) -> Result<()> {
    let config = config(&args)?;
    let mut plugins = PluginsManager::static_plugins_only();
    plugins.declare_static_plugin::<zenoh_plugin_ros2dds::ROS2Plugin, &str>("ros2dds", true);
    let mut runtime = RuntimeBuilder::new(config)
        .plugins_manager(plugins)
        .build()
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("build the zenoh runtime")?;
    runtime
        .start()
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("start the zenoh runtime")?;
    eprintln!(
        "kata-bridge-ros2dds: zenoh-plugin-ros2dds {} running (zenoh id {})",
        zenoh_plugin_ros2dds::ROS2Plugin::PLUGIN_VERSION,
        runtime.zid()
    );
    tokio::signal::ctrl_c().await.context("wait for Ctrl-C")?;
    Ok(())
}

fn main() -> ExitCode {
    zenoh::init_log_from_env_or("error");
    let args = Args::parse();
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(run(args)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
