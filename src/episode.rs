//! Episodes: one demonstration (or policy run) of a robot.
//!
//! On disk an episode is one MCAP file (ROS 2 profile) in an episode
//! directory with an index: [`recording`] writes it crash-safely, [`recover`]
//! salvages what a crash left, [`reading`] reads it back, [`store`] manages
//! the directory and its index, [`meta`] holds the metadata types.
//! [`lerobot`] writes and reads LeRobot datasets; [`foxglove`] lays out
//! Foxglove's view of them.

use std::collections::BTreeMap;

pub mod align;
pub mod csv;
pub mod foxglove;
pub mod lerobot;
pub mod meta;
pub mod reading;
pub mod recording;
pub mod recover;
pub mod store;
#[cfg(test)]
pub(crate) mod test_util;

/// One recorded episode in memory: the state and command of every control tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Unique id (file stem or generated).
    pub id: String,
    /// Labels as key=value (style parameters, configuration, operator, ...).
    pub labels: BTreeMap<String, String>,
    /// State `s_t` per tick, in profile order and units.
    pub state: Vec<Vec<f64>>,
    /// Command `u_t` per tick, in profile order and units.
    pub command: Vec<Vec<f64>>,
}

impl Episode {
    /// Number of ticks.
    pub fn len(&self) -> usize {
        self.state.len()
    }
    /// True when it has no ticks.
    pub fn is_empty(&self) -> bool {
        self.state.is_empty()
    }
    /// `x_t = (s_t, u_t)` of tick `t`.
    pub fn x(&self, t: usize) -> Vec<f64> {
        let mut x = self.state[t].clone();
        x.extend_from_slice(&self.command[t]);
        x
    }
    /// A label parsed as a number, if present and numeric.
    pub fn label_f64(&self, key: &str) -> Option<f64> {
        self.labels.get(key).and_then(|v| v.parse().ok())
    }
}
