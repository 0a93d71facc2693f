//! The station tests' record-train-play cycle, judged in one place:
//! `station_headless.rs` drives it by commands, `station_tmux.rs` by keys.
//!
//! There is no second chance. The cycle used to get one because the gentle
//! `p_k` sometimes played at the strong one's tension ("co-contraction", in
//! up to half the busy-core cycles). That came from the recordings, not the
//! method: the recorder started several ticks into a take, its subscriber
//! could log a state after the station had answered it, and a late command
//! put the simulator one period behind for good. All three are fixed (the
//! take waits for its recorder, alignment goes by publish time, the
//! simulator still waits for each state's own answer), so a cycle whose
//! nudges do not move the tension is a failure.

/// The station tests' training bound: half the station's default (the
/// plateau rule and best epoch keep it a converged run on two episodes), for
/// CI's time.
pub const TEST_EPOCHS: usize = 1500;

/// The mean tensions of the gentle `p_k`'s playback, then force up, then
/// force down [N]: force up must raise the tension and force down lower it
/// again, each by more than 100 N; else panic with `describe`'s words.
pub fn judge_nudges(t0: f64, t1: f64, t2: f64, describe: impl FnOnce() -> String) {
    assert!(t1 > t0 + 100.0 && t2 < t1 - 100.0, "{}", describe());
}
