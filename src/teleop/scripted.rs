//! Scripted demonstrators.
//!
//! OWNED BY HELPER H1.
