//! Where the station keeps its files.

use std::path::PathBuf;

/// The station's data directory for robot `robot`: `$KATA_DATA_DIR/<robot>`
/// if set, else `<XDG data dir>/kata/<robot>` (`~/.local/share/kata/<robot>`).
pub fn data_dir(robot: &str) -> PathBuf {
    let base = match std::env::var_os("KATA_DATA_DIR") {
        Some(d) => PathBuf::from(d),
        None => dirs::data_dir()
            .unwrap_or_else(std::env::temp_dir)
            .join("kata"),
    };
    base.join(robot)
}

/// The default episode directory of robot `robot`: `<data dir>/episodes`.
pub fn episodes_dir(robot: &str) -> PathBuf {
    data_dir(robot).join("episodes")
}

/// The current policy of robot `robot`: `<data dir>/checkpoints/current.safetensors`.
pub fn current_checkpoint(robot: &str) -> PathBuf {
    data_dir(robot)
        .join("checkpoints")
        .join("current.safetensors")
}

/// The gamepad mapping of this machine's stations:
/// `~/.config/kata/gamepad.toml` (or `$KATA_CONFIG_DIR/gamepad.toml`);
/// without the file, the built-in mapping.
pub fn gamepad_mapping() -> PathBuf {
    match std::env::var_os("KATA_CONFIG_DIR") {
        Some(d) => PathBuf::from(d),
        None => dirs::config_dir()
            .unwrap_or_else(std::env::temp_dir)
            .join("kata"),
    }
    .join("gamepad.toml")
}
