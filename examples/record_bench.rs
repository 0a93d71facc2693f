//! Developer tool until `kata bench record` exists: recorder throughput with
//! a 96x96 RGB8 image stream at 300 Hz and joint states at 10 kHz, as JSON.
//!
//! `cargo run --release --example record_bench -- [--paced] [--seconds S]
//! [--compression none|zstd-N] [--threads N] [--chunk BYTES] [--dir DIR]`
//!
//! Without `--dir` it records into a temporary directory under the system's
//! temp dir and removes it afterwards.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use kata::bench::record::{record, RecordBenchConfig};
use kata::episode::recording::ChunkCompression;

fn main() -> Result<()> {
    let mut cfg = RecordBenchConfig::default();
    let mut dir: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--paced" => cfg.paced = true,
            "--seconds" => cfg.seconds = value()?.parse()?,
            "--threads" => cfg.options.compression_threads = value()?.parse()?,
            "--chunk" => cfg.options.chunk_size = value()?.parse()?,
            "--sync-ms" => {
                cfg.options.sync_interval = Duration::from_secs_f64(value()?.parse::<f64>()? / 1e3)
            }
            "--dir" => dir = Some(PathBuf::from(value()?)),
            "--compression" => {
                let v = value()?;
                cfg.options.compression = match v.strip_prefix("zstd-") {
                    _ if v == "none" => ChunkCompression::None,
                    Some(level) => ChunkCompression::Zstd(level.parse()?),
                    None => bail!("--compression: none or zstd-N, not `{v}`"),
                };
            }
            other => bail!("unknown argument `{other}`"),
        }
    }
    let (dir, temp) = match dir {
        Some(d) => (d, false),
        None => (
            std::env::temp_dir().join(format!("kata-record-bench-{}", std::process::id())),
            true,
        ),
    };
    let result = record(&dir, &cfg);
    if temp {
        let _ = std::fs::remove_dir_all(&dir);
    }
    println!("{}", serde_json::to_string_pretty(&result?)?);
    Ok(())
}
