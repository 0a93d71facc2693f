//! kata has nothing to generate at build time. This script exists so that
//! Cargo.toml's `[build-dependencies]` entry for syn counts: it unifies syn's
//! features between the default build and the hardware features' build (see
//! the comment there), so that neither rebuilds the other's dependency tree.

fn main() {
    // Run again only when this file changes, not on every edit of the crate.
    println!("cargo:rerun-if-changed=build.rs");
}
