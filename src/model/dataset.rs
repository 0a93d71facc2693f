//! Data sets: episodes aligned into one padded, masked batch for training.

use super::norm::Normalizer;
use crate::episode::Episode;

/// Every episode of a data set in one time-major batch of z-scores:
/// `z[(t * batch + b) * n_x + c]`, zero-padded past each episode's length.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Number of episodes.
    pub batch: usize,
    /// Ticks of the longest episode.
    pub steps: usize,
    /// Channels of `x = (s, u)`.
    pub n_x: usize,
    /// Normalised `x`, time-major, `[steps, batch, n_x]`.
    pub z: Vec<f32>,
    /// Ticks of each episode.
    pub lengths: Vec<usize>,
}

impl Batch {
    /// Normalise and pad `episodes` with `norm`.
    pub fn new(episodes: &[Episode], norm: &Normalizer) -> Self {
        let batch = episodes.len();
        let steps = episodes.iter().map(Episode::len).max().unwrap_or(0);
        let n_x = norm.len();
        let mut z = vec![0.0f32; steps * batch * n_x];
        for (b, ep) in episodes.iter().enumerate() {
            for t in 0..ep.len() {
                let row = (t * batch + b) * n_x;
                norm.to_z(&ep.x(t), &mut z[row..row + n_x]);
            }
        }
        Self {
            batch,
            steps,
            n_x,
            z,
            lengths: episodes.iter().map(Episode::len).collect(),
        }
    }

    /// Number of valid (transition, channel) entries the loss averages over.
    pub fn n_valid_entries(&self) -> usize {
        self.lengths
            .iter()
            .map(|&l| l.saturating_sub(1))
            .sum::<usize>()
            * self.n_x
    }
}

/// Fit the per-channel normaliser over every tick of every episode.
pub fn fit_normalizer(episodes: &[Episode]) -> Normalizer {
    let n_x = episodes
        .first()
        .map(|e| e.state.first().map_or(0, Vec::len) + e.command.first().map_or(0, Vec::len))
        .unwrap_or(0);
    let rows: Vec<Vec<f64>> = episodes
        .iter()
        .flat_map(|e| (0..e.len()).map(move |t| e.x(t)))
        .collect();
    Normalizer::fit(rows.iter().map(Vec::as_slice), n_x)
}
