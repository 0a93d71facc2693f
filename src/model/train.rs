//! Training: all episodes in one padded, masked batch, teacher forcing, Adam
//! on the weights and every episode's `p_k`.

/// Default number of training epochs.
pub const DEFAULT_EPOCHS: usize = 3000;
