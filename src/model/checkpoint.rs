//! Checkpoints: weights as safetensors plus a JSON sidecar, written atomically.
//!
//! OWNED BY HELPER H2.
