//! The safety filter every outgoing command passes, just before the link.
//!
//! [`SafetyFilter::filter`] refuses a command (nothing is sent) when the
//! e-stop is latched, the command has the wrong width or a non-finite value,
//! or the state it was computed from is missing or older than the profile's
//! `state_timeout_s`. Otherwise it clamps each channel into the profile's
//! `[min, max]` and within `max_delta_per_tick` of the last command that left
//! the filter (or the reference set by [`SafetyFilter::set_reference`]), and
//! says which clamps applied. Every outcome is counted in [`SafetyCounts`].
//!
//! Plain computation on values: no clock, no I/O. The caller measures the
//! state's age.

use crate::profile::{RobotProfile, SignalRole};

/// The limits of one command channel, from its profile signal.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ChannelLimit {
    /// Signal name.
    pub name: String,
    /// Lowest value sent, in the signal's unit.
    pub min: f64,
    /// Highest value sent, in the signal's unit.
    pub max: f64,
    /// Largest change between two commands sent, in the signal's unit; `None` for no limit.
    pub max_delta_per_tick: Option<f64>,
}

/// Why a command was refused: nothing was sent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// The e-stop is latched until [`SafetyFilter::reset_estop`].
    #[error("e-stop latched")]
    EStop,
    /// The command has the wrong number of channels.
    #[error("command has {got} channels, the robot takes {expected}")]
    Width {
        /// Channels the robot takes.
        expected: usize,
        /// Channels in the command.
        got: usize,
    },
    /// A channel is NaN or infinite.
    #[error("command channel {channel} is {value}")]
    NonFinite {
        /// First offending channel.
        channel: usize,
        /// Its value.
        value: f64,
    },
    /// The state the command was computed from is missing, too old, or has a
    /// negative or NaN age.
    #[error("{}", stale_message(.age_s, .timeout_s))]
    Stale {
        /// Age of the state [s]; `None` when there was none.
        age_s: Option<f64>,
        /// Oldest state allowed [s].
        timeout_s: f64,
    },
}

/// The text of [`Refusal::Stale`].
fn stale_message(age_s: &Option<f64>, timeout_s: &f64) -> String {
    match age_s {
        None => "no robot state to compute the command from".to_string(),
        Some(age) => format!("robot state is {age} s old (limit {timeout_s} s)"),
    }
}

/// A profile whose limits cannot be enforced, or a reference that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SafetyError {
    /// A command signal's limits are not finite, not ordered, or not positive.
    #[error("command signal `{channel}`: {problem}")]
    InvalidLimit {
        /// Signal name.
        channel: String,
        /// What is wrong.
        problem: String,
    },
    /// The profile's `state_timeout_s` is not a finite number > 0.
    #[error("state_timeout_s must be a finite number > 0, found {0}")]
    InvalidTimeout(f64),
    /// A reference of the wrong width or with a non-finite value.
    #[error("reference refused: {0}")]
    BadReference(Refusal),
}

/// One channel of a command that was changed on its way out.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Clamp {
    /// Command channel index.
    pub channel: usize,
    /// Value asked for, in the signal's unit.
    pub requested: f64,
    /// Value sent, in the signal's unit.
    pub sent: f64,
    /// The request was outside `[min, max]`.
    pub range: bool,
    /// The change per tick was limited beyond what the range alone did.
    pub rate: bool,
}

/// A command that left the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Passed {
    /// What to send, profile order and units.
    pub command: Vec<f64>,
    /// Channels that were changed, in channel order; empty when sent as asked.
    pub clamps: Vec<Clamp>,
}

/// Clamp counts of one command channel.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct ChannelCounts {
    /// Signal name.
    pub name: String,
    /// Commands in which this channel was clamped into `[min, max]`.
    pub clamped_range: u64,
    /// Commands in which this channel's change per tick was limited.
    pub clamped_rate: u64,
}

/// What the filter did, counted since it was made. Every call to
/// [`SafetyFilter::filter`] adds one to exactly one of `passed` and the
/// `refused_*` counters.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct SafetyCounts {
    /// Commands that left the filter, clamped or not.
    pub passed: u64,
    /// Passed commands with at least one channel clamped into range.
    pub clamped_range: u64,
    /// Passed commands with at least one channel rate limited.
    pub clamped_rate: u64,
    /// Refused: a NaN or infinite channel.
    pub refused_non_finite: u64,
    /// Refused: wrong number of channels.
    pub refused_width: u64,
    /// Refused: state missing or too old.
    pub refused_stale: u64,
    /// Refused: e-stop latched.
    pub refused_estop: u64,
    /// Per command channel, in profile order.
    pub channels: Vec<ChannelCounts>,
}

impl SafetyCounts {
    /// Commands refused, for any reason.
    pub fn refused(&self) -> u64 {
        self.refused_non_finite + self.refused_width + self.refused_stale + self.refused_estop
    }
    /// Commands that reached the filter.
    pub fn total(&self) -> u64 {
        self.passed + self.refused()
    }
}

/// Profile limits, the largest change per tick, state freshness and an e-stop
/// latch, applied to every outgoing command.
#[derive(Debug, Clone)]
pub struct SafetyFilter {
    limits: Vec<ChannelLimit>,
    state_timeout_s: f64,
    /// The last command that left, or the one set explicitly.
    reference: Option<Vec<f64>>,
    estopped: bool,
    counts: SafetyCounts,
}

impl SafetyFilter {
    /// A filter with the limits of `profile`'s command signals (profile
    /// order) and its `state_timeout_s`; no reference, e-stop released.
    pub fn new(profile: &RobotProfile) -> Result<SafetyFilter, SafetyError> {
        let t = profile.state_timeout_s;
        if !(t.is_finite() && t > 0.0) {
            return Err(SafetyError::InvalidTimeout(t));
        }
        let mut limits = Vec::new();
        for s in profile
            .signals
            .iter()
            .filter(|s| s.role == SignalRole::Command)
        {
            let bad = |problem: String| SafetyError::InvalidLimit {
                channel: s.name.clone(),
                problem,
            };
            if !(s.min.is_finite() && s.max.is_finite() && s.min < s.max) {
                return Err(bad(format!(
                    "expected finite min < max, found min = {} and max = {}",
                    s.min, s.max
                )));
            }
            if let Some(d) = s.max_delta_per_tick {
                if !(d.is_finite() && d > 0.0) {
                    return Err(bad(format!(
                        "expected max_delta_per_tick a finite number > 0, found {d}"
                    )));
                }
            }
            limits.push(ChannelLimit {
                name: s.name.clone(),
                min: s.min,
                max: s.max,
                max_delta_per_tick: s.max_delta_per_tick,
            });
        }
        let channels = limits
            .iter()
            .map(|l| ChannelCounts {
                name: l.name.clone(),
                ..ChannelCounts::default()
            })
            .collect();
        Ok(SafetyFilter {
            limits,
            state_timeout_s: t,
            reference: None,
            estopped: false,
            counts: SafetyCounts {
                channels,
                ..SafetyCounts::default()
            },
        })
    }

    /// Check and clamp one command computed from a state `state_age_s` [s]
    /// old (`None`: no state). On success the returned command is what to send.
    pub fn filter(&mut self, command: &[f64], state_age_s: Option<f64>) -> Result<Passed, Refusal> {
        match self.check(command, state_age_s) {
            Ok(()) => {}
            Err(refusal) => {
                let c = &mut self.counts;
                match refusal {
                    Refusal::EStop => c.refused_estop += 1,
                    Refusal::Width { .. } => c.refused_width += 1,
                    Refusal::NonFinite { .. } => c.refused_non_finite += 1,
                    Refusal::Stale { .. } => c.refused_stale += 1,
                }
                return Err(refusal);
            }
        }
        let mut sent = Vec::with_capacity(command.len());
        let mut clamps = Vec::new();
        for (i, (&v, lim)) in command.iter().zip(&self.limits).enumerate() {
            let reference = self.reference.as_ref().map(|r| r[i]);
            let (out, range, rate) = clamp_channel(v, lim, reference);
            if range || rate {
                let ch = &mut self.counts.channels[i];
                ch.clamped_range += u64::from(range);
                ch.clamped_rate += u64::from(rate);
                clamps.push(Clamp {
                    channel: i,
                    requested: v,
                    sent: out,
                    range,
                    rate,
                });
            }
            sent.push(out);
        }
        let c = &mut self.counts;
        c.passed += 1;
        c.clamped_range += u64::from(clamps.iter().any(|k| k.range));
        c.clamped_rate += u64::from(clamps.iter().any(|k| k.rate));
        match &mut self.reference {
            Some(r) => r.copy_from_slice(&sent),
            None => self.reference = Some(sent.clone()),
        }
        Ok(Passed {
            command: sent,
            clamps,
        })
    }

    /// The first reason to refuse `command`, if any: e-stop, width, non-finite, stale.
    fn check(&self, command: &[f64], state_age_s: Option<f64>) -> Result<(), Refusal> {
        if self.estopped {
            return Err(Refusal::EStop);
        }
        self.check_values(command)?;
        let fresh = matches!(state_age_s, Some(a) if (0.0..=self.state_timeout_s).contains(&a));
        if !fresh {
            return Err(Refusal::Stale {
                age_s: state_age_s,
                timeout_s: self.state_timeout_s,
            });
        }
        Ok(())
    }

    /// Width and finiteness of `values`.
    fn check_values(&self, values: &[f64]) -> Result<(), Refusal> {
        if values.len() != self.limits.len() {
            return Err(Refusal::Width {
                expected: self.limits.len(),
                got: values.len(),
            });
        }
        if let Some((channel, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(Refusal::NonFinite { channel, value });
        }
        Ok(())
    }

    /// Make `reference` the command the next one's change is limited against,
    /// e.g. what the robot holds at the start of a run. A reference outside
    /// `[min, max]` is kept as is; the range then wins over the rate limit.
    pub fn set_reference(&mut self, reference: &[f64]) -> Result<(), SafetyError> {
        self.check_values(reference)
            .map_err(SafetyError::BadReference)?;
        self.reference = Some(reference.to_vec());
        Ok(())
    }

    /// Forget the reference: the next command is limited by the range only.
    pub fn clear_reference(&mut self) {
        self.reference = None;
    }

    /// The command the next one's change is limited against, if any.
    pub fn reference(&self) -> Option<&[f64]> {
        self.reference.as_deref()
    }

    /// Latch the e-stop: every command is refused until [`Self::reset_estop`].
    pub fn estop(&mut self) {
        self.estopped = true;
    }

    /// Release the e-stop latch. The reference is kept, so the next command
    /// is still rate limited against the last one sent.
    pub fn reset_estop(&mut self) {
        self.estopped = false;
    }

    /// Whether the e-stop is latched.
    pub fn is_estopped(&self) -> bool {
        self.estopped
    }

    /// What the filter has done so far.
    pub fn counts(&self) -> &SafetyCounts {
        &self.counts
    }

    /// Limits of each command channel, profile order.
    pub fn limits(&self) -> &[ChannelLimit] {
        &self.limits
    }

    /// Oldest state a command may be computed from [s].
    pub fn state_timeout_s(&self) -> f64 {
        self.state_timeout_s
    }

    /// The same filter with the effective state timeout of the robot's
    /// [`crate::profile::Timing`] (scaled for a sped-up simulator) instead
    /// of the profile's own. A timeout that is not a finite number > 0
    /// leaves it as it was.
    pub fn with_state_timeout_s(mut self, state_timeout_s: f64) -> Self {
        if state_timeout_s.is_finite() && state_timeout_s > 0.0 {
            self.state_timeout_s = state_timeout_s;
        }
        self
    }
}

/// Clamp finite `v` into `[min, max]` and within `max_delta_per_tick` of
/// `reference`. Returns the value and whether the range and the rate
/// limit changed it. When the reference is so far outside the range that
/// no value satisfies both, the range bound nearest the reference is used.
fn clamp_channel(v: f64, lim: &ChannelLimit, reference: Option<f64>) -> (f64, bool, bool) {
    let ranged = v.max(lim.min).min(lim.max);
    let out = match (reference, lim.max_delta_per_tick) {
        (Some(r), Some(d)) => {
            let lo = (r - d).max(lim.min);
            let hi = (r + d).min(lim.max);
            if lo <= hi {
                ranged.max(lo).min(hi)
            } else if r > lim.max {
                lim.max
            } else {
                lim.min
            }
        }
        _ => ranged,
    };
    (out, ranged != v, out != ranged)
}

#[cfg(test)]
mod tests;
