//! What several integration tests share: processes, simulators, the
//! station, Python clients and the bridge.

pub mod bridge;
pub mod busy;
pub mod cli;
pub mod crash;
pub mod cycle;
pub mod pr2_demos;
pub mod process;
pub mod python;
pub mod sim_node;
pub mod station;
