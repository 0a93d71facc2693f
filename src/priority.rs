//! Thread priorities: the control loop (and a simulator standing in for the
//! robot) ask for real-time scheduling, the trainer steps back. The only
//! place kata talks to the OS scheduler.
//!
//! Real-time scheduling (`SCHED_FIFO`) needs the right to it: root, the
//! `CAP_SYS_NICE` capability, or an `rtprio` limit (`ulimit -r`). Where the
//! process lacks it, the thread runs at normal priority and [`Promotion`]
//! says why and how to grant it. A `SCHED_FIFO` thread that never blocks
//! would starve the rest of its core, so only threads that wait every tick
//! ask for it; the kernel's real-time throttling (95% by default) is the
//! last guard.

mod wake;

pub use wake::{CpuWake, WakeStanding, CPU_LATENCY_ENV, HOLD_AWAKE_PERIOD_S};

/// `SCHED_FIFO` priority of the control thread (1-99; above the simulator's,
/// which feeds it).
pub const CONTROL_PRIORITY: i32 = 20;

/// `SCHED_FIFO` priority of a simulator standing in for the robot.
pub const SIM_PRIORITY: i32 = 10;

/// Set `KATA_REALTIME=0` to keep every thread at normal priority.
pub const REALTIME_ENV: &str = "KATA_REALTIME";

/// What came of asking for real-time scheduling.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "scheduling")]
pub enum Promotion {
    /// The thread now runs under `SCHED_FIFO` at this priority.
    Realtime {
        /// `SCHED_FIFO` priority (1-99).
        priority: i32,
    },
    /// The thread runs at normal priority.
    Normal {
        /// Why, with what would grant it.
        reason: String,
    },
}

impl Promotion {
    /// Whether the thread runs real-time.
    pub fn is_realtime(&self) -> bool {
        matches!(self, Promotion::Realtime { .. })
    }

    /// One line for the station's log.
    pub fn describe(&self, thread: &str) -> String {
        match self {
            Promotion::Realtime { priority } => {
                format!("{thread} runs real-time (SCHED_FIFO {priority})")
            }
            Promotion::Normal { reason } => {
                format!("{thread} runs at normal priority: {reason}")
            }
        }
    }
}

/// Whether [`REALTIME_ENV`] allows real-time threads (anything but `0`,
/// `off`, `no` or `false`; unset allows).
pub fn realtime_allowed() -> bool {
    switch_allows(REALTIME_ENV)
}

/// Whether the on/off switch in environment variable `name` is on: anything
/// but `0`, `off`, `no` or `false`; unset is on.
pub fn switch_allows(name: &str) -> bool {
    match std::env::var(name) {
        Ok(v) => !matches!(
            v.trim().to_ascii_lowercase().as_str(),
            "0" | "off" | "no" | "false"
        ),
        Err(_) => true,
    }
}

/// Ask for `SCHED_FIFO` at `priority` (clamped to 1-99) for the calling
/// thread.
pub fn promote_current_thread(priority: i32) -> Promotion {
    if !realtime_allowed() {
        return Promotion::Normal {
            reason: format!("{REALTIME_ENV} turns real-time scheduling off"),
        };
    }
    promote(priority.clamp(1, 99))
}

/// Set the calling thread's scheduling policy (`libc::SCHED_*`) and
/// priority; returns pthread's error number (0: done).
#[cfg(target_os = "linux")]
fn set_current_policy(policy: i32, priority: i32) -> i32 {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self() names the calling thread, which is alive for
    // the call; `param` is a valid sched_param that the call only reads.
    unsafe { libc::pthread_setschedparam(libc::pthread_self(), policy, &param) }
}

#[cfg(target_os = "linux")]
fn promote(priority: i32) -> Promotion {
    let rc = set_current_policy(libc::SCHED_FIFO, priority);
    if rc == 0 {
        Promotion::Realtime { priority }
    } else {
        Promotion::Normal {
            reason: format!(
                "SCHED_FIFO refused ({}); grant it with `ulimit -r {priority}` \
                 (an rtprio line in /etc/security/limits.conf) or \
                 `setcap cap_sys_nice+ep` on the kata binary",
                std::io::Error::from_raw_os_error(rc)
            ),
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn promote(_priority: i32) -> Promotion {
    Promotion::Normal {
        reason: "real-time scheduling is only asked for on Linux".into(),
    }
}

/// Overruns (ticks whose work took longer than the period) after which a
/// real-time thread gives real time up.
pub const MAX_OVERRUNS: usize = 5;

/// A periodic thread's real-time standing. It asks for `SCHED_FIFO` once and
/// gives it up after [`MAX_OVERRUNS`] overruns: a real-time thread that
/// cannot keep up with its period would keep its core from everything else.
#[derive(Debug)]
pub struct RealtimeThread {
    promotion: Promotion,
    overruns: usize,
}

impl RealtimeThread {
    /// Ask for `SCHED_FIFO` at `priority` for the calling thread.
    pub fn promote(priority: i32) -> Self {
        Self {
            promotion: promote_current_thread(priority),
            overruns: 0,
        }
    }

    /// The current standing.
    pub fn promotion(&self) -> &Promotion {
        &self.promotion
    }

    /// Count one overrun of the calling (promoted) thread; returns the new
    /// standing when this overrun made it give real time up.
    pub fn overran(&mut self) -> Option<&Promotion> {
        if !self.promotion.is_realtime() {
            return None;
        }
        self.overruns += 1;
        if self.overruns < MAX_OVERRUNS {
            return None;
        }
        demote_current_thread();
        self.promotion = Promotion::Normal {
            reason: format!(
                "gave real time up after {MAX_OVERRUNS} ticks that took longer than the period"
            ),
        };
        Some(&self.promotion)
    }
}

/// Back to normal scheduling (`SCHED_OTHER`) for the calling thread.
fn demote_current_thread() {
    #[cfg(target_os = "linux")]
    {
        let rc = set_current_policy(libc::SCHED_OTHER, 0);
        if rc != 0 {
            tracing::warn!("could not leave real-time scheduling (error {rc})");
        }
    }
}

/// Make the calling thread (and the threads it spawns, which inherit it)
/// yield to everything else: `SCHED_IDLE`, which any thread may take and
/// which the kernel preempts as soon as any other thread wakes on its core,
/// and nice 19 where that is refused. (At nice 19 alone a waking thread can
/// wait out the rest of the trainer's time slice, a few milliseconds: the
/// 50 Hz loop's late ticks.) Elsewhere than Linux the thread keeps its
/// priority.
pub fn lower_current_thread() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: setpriority only reads its integer arguments; `who = 0`
        // names the calling thread on Linux.
        let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, 19) };
        if rc != 0 {
            tracing::debug!("could not lower the thread's nice value");
        }
        let rc = set_current_policy(libc::SCHED_IDLE, 0);
        if rc != 0 {
            tracing::debug!("SCHED_IDLE refused (error {rc}); the thread stays at nice 19");
        }
    }
}

/// The calling thread's scheduling policy (`libc::SCHED_*`), for tests.
#[cfg(all(test, target_os = "linux"))]
fn current_policy() -> i32 {
    let mut policy = 0;
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: both out-pointers point at live locals of the right types.
    let rc = unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
    assert_eq!(rc, 0);
    policy
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    #[test]
    fn promotion_changes_the_thread_policy_or_says_why_not() {
        // On a thread of its own: the test harness's threads stay as they are.
        std::thread::spawn(|| match promote(5) {
            Promotion::Realtime { priority } => {
                assert_eq!(priority, 5);
                assert_eq!(current_policy(), libc::SCHED_FIFO);
            }
            Promotion::Normal { reason } => {
                assert!(reason.contains("SCHED_FIFO refused"), "{reason}");
                assert_eq!(current_policy(), libc::SCHED_OTHER);
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_thread_that_keeps_overrunning_gives_real_time_up() {
        std::thread::spawn(|| {
            let mut rt = RealtimeThread {
                promotion: promote(5),
                overruns: 0,
            };
            if !rt.promotion().is_realtime() {
                eprintln!("skipped: no real-time scheduling here ({rt:?})");
                return;
            }
            for _ in 1..MAX_OVERRUNS {
                assert!(rt.overran().is_none());
            }
            let now = rt.overran().cloned();
            assert!(matches!(now, Some(Promotion::Normal { .. })), "{now:?}");
            assert_eq!(current_policy(), libc::SCHED_OTHER);
            assert!(rt.overran().is_none());
        })
        .join()
        .unwrap();
    }

    #[test]
    fn lowering_makes_this_thread_and_its_children_idle_priority_and_no_other() {
        std::thread::spawn(|| {
            lower_current_thread();
            assert_eq!(current_policy(), libc::SCHED_IDLE);
            // SAFETY: getpriority only reads its integer arguments.
            let nice = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
            assert_eq!(nice, 19);
            // A shard thread it spawns inherits it.
            let child = std::thread::spawn(current_policy).join().unwrap();
            assert_eq!(child, libc::SCHED_IDLE);
        })
        .join()
        .unwrap();
        assert_eq!(current_policy(), libc::SCHED_OTHER);
    }
}
