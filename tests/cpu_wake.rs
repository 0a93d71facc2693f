//! The control loop's CPU wake-up request (`kata::priority::CpuWake`)
//! against the kernel's own view of it, `/dev/cpu_dma_latency`. A test
//! binary of its own: the request is process-wide, and other tests' control
//! threads and trainers would change it under this one.

#![cfg(target_os = "linux")]

use std::io::Read;

use kata::priority::{realtime_allowed, switch_allows, CpuWake, WakeStanding, CPU_LATENCY_ENV};

const DEVICE: &str = "/dev/cpu_dma_latency";

/// The kernel's current CPU latency target [us], where it may be read.
fn current_target_us() -> Option<i32> {
    let mut f = std::fs::File::open(DEVICE).ok()?;
    let mut buf = [0u8; 4];
    f.read_exact(&mut buf).ok()?;
    Some(i32::from_ne_bytes(buf))
}

#[test]
fn a_short_period_holds_the_cpus_awake_except_while_training_and_a_long_one_does_not_ask() {
    let slow = CpuWake::for_period(0.2);
    assert!(
        matches!(slow.standing(), WakeStanding::NotAsked { reason } if reason.contains("200 ms")),
        "{:?}",
        slow.standing()
    );
    if !switch_allows(CPU_LATENCY_ENV) || !realtime_allowed() {
        eprintln!("skipped: {CPU_LATENCY_ENV} or the real-time switch is off here");
        return;
    }
    let Some(before) = current_target_us() else {
        let fast = CpuWake::for_period(0.02);
        assert!(
            matches!(fast.standing(), WakeStanding::Refused { reason } if reason.contains(DEVICE)),
            "{:?}",
            fast.standing()
        );
        eprintln!("skipped: {DEVICE} cannot be read here");
        return;
    };
    if before == 0 {
        eprintln!("skipped: another process holds the CPUs awake already");
        return;
    }
    let fast = CpuWake::for_period(0.02);
    if let WakeStanding::Refused { reason } = fast.standing() {
        // Readable but not writable (a container, or a user without the udev rule).
        assert!(reason.contains(DEVICE), "{reason}");
        eprintln!("skipped: {reason}");
        return;
    }
    assert_eq!(fast.standing(), &WakeStanding::Held);
    assert_eq!(current_target_us(), Some(0));
    let busy = CpuWake::training();
    assert_eq!(current_target_us(), Some(before), "asked while training");
    drop(busy);
    assert_eq!(
        current_target_us(),
        Some(0),
        "not asked again after training"
    );
    drop(fast);
    assert_eq!(current_target_us(), Some(before), "outlived its guard");
}
