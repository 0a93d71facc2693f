//! Data sets: episodes aligned into one padded, masked batch for training.
