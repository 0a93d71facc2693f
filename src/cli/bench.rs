//! `kata bench` glue.

use std::collections::BTreeMap;
use std::process::ExitCode;

use anyhow::Result;
use rand::{Rng, SeedableRng};

use crate::episode::Episode;
use crate::model::pb::Channels;

/// `kata bench model`.
pub fn model(args: &super::BenchModelArgs) -> Result<ExitCode> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let episodes: Vec<Episode> = (0..15)
        .map(|k| Episode {
            id: format!("e{k}"),
            labels: BTreeMap::new(),
            state: (0..60)
                .map(|_| (0..4).map(|_| rng.random_range(0.0..1.0)).collect())
                .collect(),
            command: (0..60)
                .map(|_| (0..3).map(|_| rng.random_range(0.0..1.0)).collect())
                .collect(),
        })
        .collect();
    let channels = Channels {
        state: vec![0, 1, 2, 3],
        by_cost: [vec![1, 2, 3], vec![4, 5, 6], vec![0]],
    };
    let result = crate::bench::model(&episodes, 4, &channels, args.reps);
    println!("{}", serde_json::to_string_pretty(&result)?);
    Ok(ExitCode::SUCCESS)
}
