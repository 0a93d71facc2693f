//! The paper's simulated experiments, end to end.

pub mod report;

/// Which of the paper's experiments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExperimentKind {
    /// Experiment 1: configuration r and force style (15 episodes).
    #[value(name = "tendon-1")]
    Tendon1,
    /// Experiment 2: force style and speed style (9 episodes).
    #[value(name = "tendon-2")]
    Tendon2,
}
