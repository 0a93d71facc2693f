//! Developer tool: run N training epochs on Exp 1's data set, for profilers.
//!
//! `cargo run --release --example profile_train -- [EPOCHS]`

use kata::model::train::{TrainConfig, Trainer};
use kata::sim::tendon::TendonParams;
use kata::teleop::scripted::exp1_demos;

fn main() {
    let epochs: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let demos = exp1_demos(&TendonParams::default(), 0, 60);
    let mut trainer = Trainer::new(&demos, 4, TrainConfig::default());
    let start = std::time::Instant::now();
    for _ in 0..epochs {
        trainer.step();
    }
    let ms = start.elapsed().as_secs_f64() * 1e3 / epochs as f64;
    println!(
        "{epochs} epochs, {ms:.2} ms/epoch, loss {:.3e}",
        trainer.loss_history.last().unwrap_or(&f64::NAN)
    );
}
