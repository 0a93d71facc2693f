//! `kata bench link`: state-to-command round trip over loopback Zenoh. A
//! robot process publishes a wide `JointState` at a fixed rate; a station
//! process (a second `kata` process) answers each one with a
//! `Float64MultiArray` command; the robot times each answer.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::Serialize;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;
use zenoh::Wait;

use super::{percentiles, Percentiles};
use crate::link::zenoh::{Role, ZenohOptions};
use crate::link::LinkError;
use crate::wire::msg::{self, Float64MultiArray, Header, JointState, Time};

/// Key prefix of the benchmark's topics.
pub const BENCH_ROBOT: &str = "kata-bench";

/// What `kata bench link` measured.
#[derive(Debug, Clone, Serialize)]
pub struct LinkBench {
    /// States published per second.
    pub rate_hz: f64,
    /// Channels in each JointState (name, position, velocity, effort each).
    pub channels: usize,
    /// Bytes of one encoded JointState.
    pub state_bytes: usize,
    /// Length of the measurement [s].
    pub duration_s: f64,
    /// States published.
    pub sent: u64,
    /// Answers received.
    pub answered: u64,
    /// States that got no answer.
    pub dropped: u64,
    /// State publish to answer receipt [us].
    pub round_trip_us: Percentiles,
    /// Lateness of each publish against its schedule [us] (the sender's jitter).
    pub publish_lateness_us: Percentiles,
}

fn put_error(e: zenoh::Error) -> LinkError {
    LinkError::Down(format!("publish failed: {e}"))
}

/// The station side: answer every state on `kata-bench/joint_states` with a
/// command carrying its stamp, until `stop`.
pub fn run_echo(options: &ZenohOptions, stop: &AtomicBool) -> Result<u64, LinkError> {
    let session = options.open(Role::Station)?;
    let publisher = session
        .declare_publisher(format!("{BENCH_ROBOT}/commands"))
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| LinkError::Setup(e.to_string()))?;
    let answered = Arc::new(AtomicU64::new(0));
    let count = answered.clone();
    let _sub = session
        .declare_subscriber(format!("{BENCH_ROBOT}/joint_states"))
        .callback(move |sample: Sample| {
            let Ok(state) = msg::decode::<JointState>(&sample.payload().to_bytes()) else {
                return;
            };
            let mut data = state.position.clone();
            data.insert(0, state.header.stamp.as_nanos() as f64);
            if let Ok(bytes) = msg::encode(&Float64MultiArray::from_slice(&data)) {
                if publisher.put(bytes).wait().is_ok() {
                    count.fetch_add(1, Ordering::Relaxed);
                }
            }
        })
        .wait()
        .map_err(|e| LinkError::Setup(e.to_string()))?;
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(answered.load(Ordering::Relaxed))
}

/// The robot side: wait for the echo to be connected, publish `channels`-wide
/// states at `rate_hz` for `duration`, and time the answers.
pub fn run_robot(
    options: &ZenohOptions,
    rate_hz: f64,
    channels: usize,
    duration: Duration,
) -> Result<LinkBench, LinkError> {
    let session = options.open(Role::Robot)?;
    let publisher = session
        .declare_publisher(format!("{BENCH_ROBOT}/joint_states"))
        .congestion_control(CongestionControl::Block)
        .priority(Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| LinkError::Setup(e.to_string()))?;
    let epoch = Instant::now();
    let rtts = Arc::new(Mutex::new(Vec::<f64>::with_capacity(
        (rate_hz * duration.as_secs_f64()) as usize + 16,
    )));
    let answered = Arc::new(AtomicU64::new(0));
    let (rtts_cb, answered_cb) = (rtts.clone(), answered.clone());
    let _sub = session
        .declare_subscriber(format!("{BENCH_ROBOT}/commands"))
        .callback(move |sample: Sample| {
            let now_ns = epoch.elapsed().as_nanos() as f64;
            let Ok(cmd) = msg::decode::<Float64MultiArray>(&sample.payload().to_bytes()) else {
                return;
            };
            if let Some(&sent_ns) = cmd.data.first() {
                answered_cb.fetch_add(1, Ordering::Relaxed);
                if let Ok(mut v) = rtts_cb.lock() {
                    v.push((now_ns - sent_ns) / 1e3);
                }
            }
        })
        .wait()
        .map_err(|e| LinkError::Setup(e.to_string()))?;
    let mut state = JointState {
        header: Header {
            stamp: Time::from_nanos(0),
            frame_id: String::new(),
        },
        name: (0..channels).map(|i| format!("joint{i}")).collect(),
        position: vec![0.0; channels],
        velocity: vec![0.0; channels],
        effort: vec![0.0; channels],
    };
    // Warm up until answers come back, so connection set-up is not measured.
    let warm_until = Instant::now() + Duration::from_secs(20);
    while answered.load(Ordering::Relaxed) == 0 {
        if Instant::now() > warm_until {
            return Err(LinkError::Down(
                "no answer from the echo process within 20 s".into(),
            ));
        }
        state.header.stamp = Time::from_nanos(epoch.elapsed().as_nanos() as u64);
        publisher
            .put(msg::encode(&state).map_err(|e| LinkError::Down(e.to_string()))?)
            .wait()
            .map_err(put_error)?;
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(200));
    if let Ok(mut v) = rtts.lock() {
        v.clear();
    }
    answered.store(0, Ordering::Relaxed);

    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let n = (duration.as_secs_f64() * rate_hz).round() as u64;
    let mut lateness_us = Vec::with_capacity(n as usize);
    let start = Instant::now();
    let mut state_bytes = 0;
    for k in 0..n {
        let due = start + period * k as u32;
        // Sleep most of the wait, spin the rest: thread::sleep alone
        // oversleeps by up to a scheduler tick.
        loop {
            let now = Instant::now();
            if now >= due {
                break;
            }
            let left = due - now;
            if left > Duration::from_micros(200) {
                std::thread::sleep(left - Duration::from_micros(150));
            } else {
                std::hint::spin_loop();
            }
        }
        let now = Instant::now();
        lateness_us.push((now - due).as_secs_f64() * 1e6);
        let t = (k as f64) * 1e-3;
        for (i, p) in state.position.iter_mut().enumerate() {
            *p = (t + i as f64).sin();
        }
        state.header.stamp = Time::from_nanos(epoch.elapsed().as_nanos() as u64);
        let bytes = msg::encode(&state).map_err(|e| LinkError::Down(e.to_string()))?;
        state_bytes = bytes.len();
        publisher.put(bytes).wait().map_err(put_error)?;
    }
    std::thread::sleep(Duration::from_millis(500));
    let answered = answered.load(Ordering::Relaxed);
    let rtt = rtts.lock().map(|v| v.clone()).unwrap_or_default();
    Ok(LinkBench {
        rate_hz,
        channels,
        state_bytes,
        duration_s: duration.as_secs_f64(),
        sent: n,
        answered,
        dropped: n.saturating_sub(answered),
        round_trip_us: percentiles(rtt),
        publish_lateness_us: percentiles(lateness_us),
    })
}
