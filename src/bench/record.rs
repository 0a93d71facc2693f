//! Recorder throughput: a camera stream (`sensor_msgs/msg/Image`, 96x96
//! RGB8, about 27 KB, 300 Hz by default) and a fast joint-state stream
//! (`sensor_msgs/msg/JointState`, 10 kHz) written through the real
//! [`Recorder`] into an episode directory, with its periodic syncs.
//!
//! Unpaced, messages are written as fast as the recorder takes them, and the
//! real-time factor (recorded seconds per wall second) says how much headroom
//! there is. Paced, they are written at their real rate (in 1 ms batches), and
//! the CPU share and write latencies are what a station would see.

use std::fs;
use std::path::Path;
use std::thread;
use std::time::{Duration, Instant, SystemTime};

use serde::Serialize;

use super::Percentiles;
use crate::episode::meta::{time_to_ns, EpisodeKind, EpisodeMeta, Outcome};
use crate::episode::recording::{ChunkCompression, RecordError, RecordOptions, Recorder};
use crate::wire::msg::{self, Header, Image, JointState, RosMessage, Time, WireError};

/// Why the benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordBenchError {
    /// The recorder failed.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// A message did not encode.
    #[error("encoding a benchmark message: {0}")]
    Encode(#[from] WireError),
}

/// What to record.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordBenchConfig {
    /// Length of the recording [s of message time].
    pub seconds: f64,
    /// Image rate [Hz].
    pub image_hz: f64,
    /// Image width [px] (RGB8).
    pub image_width: u32,
    /// Image height [px].
    pub image_height: u32,
    /// Joint-state rate [Hz].
    pub joint_hz: f64,
    /// Joints per joint-state message.
    pub joints: usize,
    /// Write at the real rate (true) or as fast as possible (false).
    pub paced: bool,
    /// Recorder options.
    pub options: RecordOptions,
}

impl Default for RecordBenchConfig {
    fn default() -> Self {
        Self {
            seconds: 10.0,
            image_hz: 300.0,
            image_width: 96,
            image_height: 96,
            joint_hz: 10_000.0,
            joints: 7,
            paced: false,
            options: RecordOptions::default(),
        }
    }
}

/// Result of a recorder benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct RecordBench {
    /// Whether messages were written at their real rate.
    pub paced: bool,
    /// Compression (`none` or `zstd-N`) and zstd worker threads.
    pub compression: String,
    /// zstd worker threads.
    pub compression_threads: u32,
    /// Target chunk size [bytes].
    pub chunk_size: u64,
    /// Sync interval [ms].
    pub sync_interval_ms: f64,
    /// Messages written.
    pub messages: u64,
    /// Images among them.
    pub images: u64,
    /// Size of one image message [bytes].
    pub image_bytes: usize,
    /// Size of one joint-state message [bytes].
    pub joint_bytes: usize,
    /// Message bytes written [bytes].
    pub payload_bytes: u64,
    /// Size of the finished file [bytes].
    pub file_bytes: u64,
    /// Recorded time [s].
    pub data_s: f64,
    /// Wall time of the writes, finish included [s].
    pub wall_s: f64,
    /// `data_s / wall_s`: above 1 the rates are sustainable.
    pub realtime_factor: f64,
    /// Message bytes per wall second [MB/s].
    pub payload_mb_per_s: f64,
    /// CPU time of the process during the run over its wall time (Linux; null elsewhere).
    pub cpu_share: Option<f64>,
    /// Time one `write` call took, periodic syncs included [us].
    pub write_us: Percentiles,
    /// Number of syncs.
    pub syncs: u64,
    /// Mean sync time [ms].
    pub sync_mean_ms: f64,
    /// Longest sync [ms].
    pub sync_max_ms: f64,
    /// Finish (final record, summary, fsync, rename, index) [ms].
    pub finish_ms: f64,
}

fn header(t_ns: u64, frame: &str) -> Header {
    Header {
        stamp: Time::from_secs_f64(t_ns as f64 * 1e-9),
        frame_id: frame.into(),
    }
}

fn image(t_ns: u64, w: u32, h: u32, frame: u64) -> Result<Vec<u8>, WireError> {
    let n = (w * h * 3) as usize;
    // A smooth moving gradient with a few bits of sensor noise: compresses
    // somewhat, like a camera image, not like zeros or white noise.
    let mut x = 0x9e37_79b9_7f4a_7c15u64 ^ frame;
    let data = (0..n)
        .map(|i| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let px = i / 3;
            let v = ((px % w as usize) + (px / w as usize) + frame as usize * 3) as u64;
            ((v & 0xff) ^ (x & 0x0f)) as u8
        })
        .collect();
    let msg = Image {
        header: header(t_ns, "camera"),
        height: h,
        width: w,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: w * 3,
        data,
    };
    msg::encode(&msg)
}

fn joint_state(t_ns: u64, joints: usize) -> Result<Vec<u8>, WireError> {
    let t = t_ns as f64 * 1e-9;
    let wave = |k: f64| (0..joints).map(|j| (t + j as f64 + k).sin()).collect();
    let msg = JointState {
        header: header(t_ns, "base"),
        name: (0..joints).map(|j| format!("joint{j}")).collect(),
        position: wave(0.0),
        velocity: wave(1.0),
        effort: wave(2.0),
    };
    msg::encode(&msg)
}

/// Process CPU time [s] from `/proc/self/task/*/schedstat` (Linux).
fn process_cpu_s() -> Option<f64> {
    let mut ns = 0u64;
    for task in fs::read_dir("/proc/self/task").ok()? {
        let stat = fs::read_to_string(task.ok()?.path().join("schedstat")).ok()?;
        ns += stat.split_whitespace().next()?.parse::<u64>().ok()?;
    }
    Some(ns as f64 * 1e-9)
}

/// Record `cfg` into episode directory `dir` (episode id `bench-<time>`) and time it.
pub fn record(dir: &Path, cfg: &RecordBenchConfig) -> Result<RecordBench, RecordBenchError> {
    let start_wall = SystemTime::now();
    let id = format!("bench-{}", crate::episode::meta::episode_id_at(start_wall));
    let meta = EpisodeMeta {
        device: "bench".into(),
        robot: "bench".into(),
        kind: EpisodeKind::Demonstration,
        ..EpisodeMeta::default()
    };
    let t0_ns = time_to_ns(start_wall);
    // 64 distinct frames (1.7 MB at 96x96) cycle: more than a 1 MiB chunk, so
    // no chunk's compressor sees a frame twice.
    let images: Vec<Vec<u8>> = (0..64)
        .map(|f| image(t0_ns, cfg.image_width, cfg.image_height, f))
        .collect::<Result<_, _>>()?;
    let joints: Vec<Vec<u8>> = (0..64)
        .map(|k| joint_state(t0_ns + k, cfg.joints))
        .collect::<Result<_, _>>()?;

    let mut rec = Recorder::create(dir, &id, meta, cfg.options.clone())?;
    let cam = rec.add_channel("/camera/image_raw", Image::TYPE_NAME, Image::SCHEMA)?;
    let js = rec.add_channel("/joint_states", JointState::TYPE_NAME, JointState::SCHEMA)?;
    let image_dt = 1e9 / cfg.image_hz.max(1e-9);
    let joint_dt = 1e9 / cfg.joint_hz.max(1e-9);
    let end_ns = cfg.seconds * 1e9;
    let (mut next_image, mut next_joint) = (0.0f64, 0.0f64);
    let (mut n_images, mut n_joints, mut payload) = (0u64, 0u64, 0u64);
    let mut write_us = Vec::with_capacity((cfg.seconds * (cfg.image_hz + cfg.joint_hz)) as usize);
    let cpu0 = process_cpu_s();
    let started = Instant::now();
    while next_image < end_ns || next_joint < end_ns {
        let (is_image, t) = if next_image <= next_joint {
            (true, next_image)
        } else {
            (false, next_joint)
        };
        if t >= end_ns {
            break;
        }
        if cfg.paced {
            // Release messages in 1 ms batches at their real time.
            let due = Duration::from_nanos(t as u64 / 1_000_000 * 1_000_000);
            if let Some(wait) = due.checked_sub(started.elapsed()) {
                thread::sleep(wait);
            }
        }
        let log_ns = t0_ns + t as u64;
        let (ch, data) = if is_image {
            next_image += image_dt;
            n_images += 1;
            (cam, &images[n_images as usize % images.len()])
        } else {
            next_joint += joint_dt;
            n_joints += 1;
            (js, &joints[n_joints as usize % joints.len()])
        };
        let w = Instant::now();
        rec.write(ch, log_ns, log_ns, data)?;
        write_us.push(w.elapsed().as_secs_f64() * 1e6);
        payload += data.len() as u64;
    }
    let f = Instant::now();
    let stats = rec.sync_stats();
    let info = rec.finish(Outcome::Unknown, "recorder benchmark")?;
    let finish_ms = f.elapsed().as_secs_f64() * 1e3;
    let wall_s = started.elapsed().as_secs_f64();
    let cpu_share = match (cpu0, process_cpu_s()) {
        (Some(a), Some(b)) => Some((b - a) / wall_s),
        _ => None,
    };
    let data_s = cfg.seconds;
    if write_us.is_empty() {
        write_us.push(0.0);
    }
    Ok(RecordBench {
        paced: cfg.paced,
        compression: match cfg.options.compression {
            ChunkCompression::None => "none".into(),
            ChunkCompression::Zstd(l) => format!("zstd-{l}"),
        },
        compression_threads: cfg.options.compression_threads,
        chunk_size: cfg.options.chunk_size,
        sync_interval_ms: cfg.options.sync_interval.as_secs_f64() * 1e3,
        messages: n_images + n_joints,
        images: n_images,
        image_bytes: images[0].len(),
        joint_bytes: joints[0].len(),
        payload_bytes: payload,
        file_bytes: info.size_bytes,
        data_s,
        wall_s,
        realtime_factor: data_s / wall_s,
        payload_mb_per_s: payload as f64 / wall_s / 1e6,
        cpu_share,
        write_us: super::percentiles(write_us),
        syncs: stats.count,
        sync_mean_ms: stats.mean().as_secs_f64() * 1e3,
        sync_max_ms: stats.max.as_secs_f64() * 1e3,
        finish_ms,
    })
}
