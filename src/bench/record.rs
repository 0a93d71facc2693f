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

/// `sensor_msgs/msg/Image` with its dependencies, `ros2msg` style.
pub const IMAGE_SCHEMA: &str = "std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// `sensor_msgs/msg/JointState` with its dependencies, `ros2msg` style.
pub const JOINT_STATE_SCHEMA: &str = "std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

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

/// A little-endian CDR writer (alignment relative to the data after the 4-byte encapsulation header).
struct Cdr(Vec<u8>);

impl Cdr {
    fn new() -> Self {
        Cdr(vec![0, 1, 0, 0])
    }
    fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0);
        }
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
    fn header(&mut self, t_ns: u64, frame: &str) {
        self.u32((t_ns / 1_000_000_000) as u32);
        self.u32((t_ns % 1_000_000_000) as u32);
        self.string(frame);
    }
}

fn image(t_ns: u64, w: u32, h: u32, frame: u64) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(t_ns, "camera");
    c.u32(h);
    c.u32(w);
    c.string("rgb8");
    c.0.push(0);
    c.u32(w * 3);
    let n = (w * h * 3) as usize;
    c.u32(n as u32);
    // A smooth moving gradient with a few bits of sensor noise: compresses
    // somewhat, like a camera image, not like zeros or white noise.
    let mut x = 0x9e37_79b9_7f4a_7c15u64 ^ frame;
    for i in 0..n {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let px = i / 3;
        let v = ((px % w as usize) + (px / w as usize) + frame as usize * 3) as u64;
        c.0.push(((v & 0xff) ^ (x & 0x0f)) as u8);
    }
    c.0
}

fn joint_state(t_ns: u64, joints: usize) -> Vec<u8> {
    let mut c = Cdr::new();
    c.header(t_ns, "base");
    c.u32(joints as u32);
    for j in 0..joints {
        c.string(&format!("joint{j}"));
    }
    for k in 0..3 {
        c.u32(joints as u32);
        for j in 0..joints {
            c.f64((t_ns as f64 * 1e-9 + j as f64 + k as f64).sin());
        }
    }
    c.0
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
pub fn record(dir: &Path, cfg: &RecordBenchConfig) -> Result<RecordBench, RecordError> {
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
        .collect();
    let joints: Vec<Vec<u8>> = (0..64)
        .map(|k| joint_state(t0_ns + k, cfg.joints))
        .collect();

    let mut rec = Recorder::create(dir, &id, meta, cfg.options.clone())?;
    let cam = rec.add_channel("/camera/image_raw", "sensor_msgs/msg/Image", IMAGE_SCHEMA)?;
    let js = rec.add_channel(
        "/joint_states",
        "sensor_msgs/msg/JointState",
        JOINT_STATE_SCHEMA,
    )?;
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
