//! The RNNPB network the candle way: a [`RnnpbConfig`], [`Rnnpb::new`] from a
//! `VarBuilder`, `vb.pp("name")` naming.
//!
//! Layers: `pre.0..3` (Linear + tanh), `lstm.0`, `lstm.1` (candle-nn LSTM,
//! gate order i, f, g, o), `post.0..4` (Linear, tanh but after the last).
//! Tensor names (shared with [`crate::model::engine`] and checkpoints):
//! `pre.{i}.weight` `[out, in]`, `pre.{i}.bias` `[out]`,
//! `lstm.{j}.weight_ih_l0` `[4H, in]`, `lstm.{j}.weight_hh_l0` `[4H, H]`,
//! `lstm.{j}.bias_ih_l0` `[4H]`, `lstm.{j}.bias_hh_l0` `[4H]`,
//! `post.{i}.weight`, `post.{i}.bias`.
//!
//! OWNED BY HELPER H2 (candle module); the config is shared.

/// Shape of an RNNPB: `{N_in, pre..., LSTM..., post..., N_out}`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RnnpbConfig {
    /// State dimension `N_s`.
    pub n_state: usize,
    /// Command dimension `N_u`.
    pub n_command: usize,
    /// Parametric-bias dimension `N_p`.
    pub n_pb: usize,
    /// Widths of the fully connected layers before the LSTMs (the paper: 500, 300, 100).
    pub pre: Vec<usize>,
    /// Hidden sizes of the LSTM layers (the paper: 100, 100).
    pub lstm: Vec<usize>,
    /// Widths of the fully connected layers after the LSTMs, before the output layer (the paper: 100, 300, 500).
    pub post: Vec<usize>,
}

impl RnnpbConfig {
    /// The paper's network for a robot with `n_state`, `n_command`, `n_pb`.
    pub fn paper(n_state: usize, n_command: usize, n_pb: usize) -> Self {
        Self {
            n_state,
            n_command,
            n_pb,
            pre: vec![500, 300, 100],
            lstm: vec![100, 100],
            post: vec![100, 300, 500],
        }
    }
    /// `N_x = N_s + N_u`, the width of `x` and of the output.
    pub fn n_x(&self) -> usize {
        self.n_state + self.n_command
    }
    /// `N_in = N_s + N_u + N_p`.
    pub fn n_in(&self) -> usize {
        self.n_x() + self.n_pb
    }
    /// Every parameter tensor as (name, shape), in a fixed order.
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let mut out = Vec::new();
        let mut width = self.n_in();
        for (i, &w) in self.pre.iter().enumerate() {
            out.push((format!("pre.{i}.weight"), vec![w, width]));
            out.push((format!("pre.{i}.bias"), vec![w]));
            width = w;
        }
        for (j, &h) in self.lstm.iter().enumerate() {
            out.push((format!("lstm.{j}.weight_ih_l0"), vec![4 * h, width]));
            out.push((format!("lstm.{j}.weight_hh_l0"), vec![4 * h, h]));
            out.push((format!("lstm.{j}.bias_ih_l0"), vec![4 * h]));
            out.push((format!("lstm.{j}.bias_hh_l0"), vec![4 * h]));
            width = h;
        }
        let mut post = self.post.clone();
        post.push(self.n_x());
        for (i, &w) in post.iter().enumerate() {
            out.push((format!("post.{i}.weight"), vec![w, width]));
            out.push((format!("post.{i}.bias"), vec![w]));
            width = w;
        }
        out
    }
    /// Total number of parameters.
    pub fn n_params(&self) -> usize {
        self.tensor_shapes()
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum()
    }
}

#[cfg(test)]
mod config_tests {
    use super::*;

    #[test]
    fn paper_network_has_the_reference_parameter_count() {
        // 541,407 parameters for N_s = 4, N_u = 3, N_p = 2 (the PyTorch reference).
        assert_eq!(RnnpbConfig::paper(4, 3, 2).n_params(), 541_407);
    }
}
