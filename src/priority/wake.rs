//! Keeping the CPUs out of slow idle states while a fast control loop runs:
//! a PM QoS request on `/dev/cpu_dma_latency`, as `cyclictest` makes.
//!
//! A control thread spends most of each period blocked. When its CPU has
//! nothing else to run, the kernel's cpuidle halts it, and a halted CPU can
//! be slow to wake: on a KVM guest (`haltpoll` driver) the halt hands the
//! vCPU back to the host, and the wake-up that follows took 1-4 ms on this
//! project's VM, 5-20% of a 50 Hz period. Writing 0 to
//! `/dev/cpu_dma_latency` and holding the file open tells cpuidle that no
//! idle state's exit may take time, so idle CPUs poll instead of halting.
//! That costs power (an idle CPU spins), so it is asked for only while a
//! control loop runs with a short period ([`HOLD_AWAKE_PERIOD_S`]) and no
//! local training fills the cores, and given back when the loop ends.

use std::io::Write;

/// Set `KATA_CPU_LATENCY=0` to leave the CPUs' idle states alone.
pub const CPU_LATENCY_ENV: &str = "KATA_CPU_LATENCY";

/// Control periods at or under this hold the CPUs awake [s] (20 Hz and
/// faster; at 5 Hz a wake-up of a few ms is about 1% of the period).
pub const HOLD_AWAKE_PERIOD_S: f64 = 0.05;

/// The kernel's PM QoS device for the CPUs' wake-up latency.
const DEVICE: &str = "/dev/cpu_dma_latency";

/// What came of asking to keep the CPUs awake.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "cpu_wake")]
pub enum WakeStanding {
    /// Idle CPUs poll instead of halting while the request is held (and
    /// no local training runs).
    Held,
    /// Not asked for: the period is long enough, or a switch turns it off.
    NotAsked {
        /// Why.
        reason: String,
    },
    /// Asked for and refused.
    Refused {
        /// Why, with what would grant it.
        reason: String,
    },
}

impl WakeStanding {
    /// One line for the station's log.
    pub fn describe(&self) -> String {
        match self {
            WakeStanding::Held => {
                "idle CPUs poll instead of halting while the control loop runs and no local \
                 training fills them (PM QoS 0 us)"
                    .into()
            }
            WakeStanding::NotAsked { reason } => format!("CPUs may halt when idle: {reason}"),
            WakeStanding::Refused { reason } => format!(
                "CPUs may halt when idle, so the control loop's wake-ups can be late: {reason}"
            ),
        }
    }
}

/// PM QoS value that asks nothing of the CPUs [us] (the kernel's default).
const NO_CONSTRAINT_US: i32 = 2_000_000_000;

/// The process's one request: the device held open while any [`CpuWake`]
/// lives, with 0 written while no local training fills the cores.
#[derive(Debug)]
struct Shared {
    device: Option<std::fs::File>,
    holders: usize,
    training: usize,
    written_us: Option<i32>,
}

static SHARED: std::sync::Mutex<Shared> = std::sync::Mutex::new(Shared {
    device: None,
    holders: 0,
    training: 0,
    written_us: None,
});

fn shared() -> std::sync::MutexGuard<'static, Shared> {
    // The state stays consistent across a panic (counters and a file).
    SHARED
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Shared {
    /// Write what the holders and the training call for, if it changed.
    fn apply(&mut self) {
        let want = if self.holders > 0 && self.training == 0 {
            0
        } else {
            NO_CONSTRAINT_US
        };
        if self.written_us == Some(want) {
            return;
        }
        if let Some(f) = self.device.as_mut() {
            match f.write_all(&want.to_ne_bytes()) {
                Ok(()) => self.written_us = Some(want),
                Err(e) => tracing::warn!("cannot update the CPU latency request: {e}"),
            }
        }
    }
}

/// A held PM QoS request for a control loop; the CPUs may halt again when
/// the last one is dropped. While local training runs ([`CpuWake::training`])
/// the request asks nothing: the trainer fills the idle time, so the CPUs
/// seldom halt, and polling in the gaps between its shards cost about a
/// quarter of its epochs on this project's VM.
#[derive(Debug)]
pub struct CpuWake {
    standing: WakeStanding,
}

/// While it lives, local training fills the cores and the control loop's
/// request asks nothing (see [`CpuWake`]).
#[derive(Debug)]
pub struct TrainingFillsCores(());

impl CpuWake {
    /// Ask to keep the CPUs awake for a control loop of period `period_s`
    /// [s]: only at or under [`HOLD_AWAKE_PERIOD_S`] and where
    /// [`CPU_LATENCY_ENV`] (and [`super::REALTIME_ENV`]) allow it.
    pub fn for_period(period_s: f64) -> Self {
        if period_s.is_nan() || period_s > HOLD_AWAKE_PERIOD_S {
            return Self::not_asked(format!(
                "the period ({:.0} ms) is over {:.0} ms",
                period_s * 1e3,
                HOLD_AWAKE_PERIOD_S * 1e3
            ));
        }
        if !super::switch_allows(CPU_LATENCY_ENV) {
            return Self::not_asked(format!("{CPU_LATENCY_ENV} turns it off"));
        }
        if !super::realtime_allowed() {
            return Self::not_asked(format!("{} turns it off", super::REALTIME_ENV));
        }
        Self::request()
    }

    /// Mark local training as running on this machine's cores until the
    /// guard is dropped.
    pub fn training() -> TrainingFillsCores {
        let mut s = shared();
        s.training += 1;
        s.apply();
        TrainingFillsCores(())
    }

    /// What came of it.
    pub fn standing(&self) -> &WakeStanding {
        &self.standing
    }

    fn not_asked(reason: String) -> Self {
        Self {
            standing: WakeStanding::NotAsked { reason },
        }
    }

    fn request() -> Self {
        let mut s = shared();
        if s.device.is_none() {
            match std::fs::OpenOptions::new().write(true).open(DEVICE) {
                Ok(f) => s.device = Some(f),
                Err(e) => {
                    return Self {
                        standing: WakeStanding::Refused {
                            reason: format!(
                                "cannot open {DEVICE} ({e}); it needs root, or a udev rule \
                                 that gives the station's user write access to it"
                            ),
                        },
                    }
                }
            }
        }
        s.holders += 1;
        s.apply();
        Self {
            standing: WakeStanding::Held,
        }
    }
}

impl Drop for CpuWake {
    fn drop(&mut self) {
        if self.standing != WakeStanding::Held {
            return;
        }
        let mut s = shared();
        s.holders = s.holders.saturating_sub(1);
        if s.holders == 0 {
            // Closing the device withdraws the request.
            s.device = None;
            s.written_us = None;
        }
    }
}

impl Drop for TrainingFillsCores {
    fn drop(&mut self) {
        let mut s = shared();
        s.training = s.training.saturating_sub(1);
        s.apply();
    }
}
