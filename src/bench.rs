//! Benchmarks that print JSON: model speed (training epoch, inference step,
//! PB updates), recorder throughput ([`record`]), the PR2 path ([`pr2`]) and
//! MusashiLarm's capture path ([`musashi`]). Plain timed loops over
//! the real code paths, run from the CLI, never from tests.

pub mod musashi;
pub mod pr2;
pub mod record;
pub mod station;

use std::time::Instant;

pub mod link;

use serde::Serialize;

use crate::control::Policy;
use crate::episode::Episode;
use crate::model::pb::{
    update_offline, Channels, OnlinePb, PbSettings, ReachGuard, StyleCost, StyleTerm, Travel,
    REACH_SLACK,
};
use crate::model::train::{Precision, TrainConfig, Trainer};

/// Median and minimum of a set of timings.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MedianMin {
    /// Median.
    pub median: f64,
    /// Minimum.
    pub min: f64,
}

/// 50th and 99th percentile and maximum of a set of timings.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// Result of `kata bench model`.
#[derive(Debug, Clone, Serialize)]
pub struct ModelBench {
    /// One training epoch on the whole batch, f32 products (the default) [ms].
    pub train_epoch_ms: MedianMin,
    /// The same with the large products in bf16 ([`Precision::Bf16`]) [ms];
    /// `None` where the CPU lacks AVX-512 BF16.
    pub train_epoch_bf16_ms: Option<MedianMin>,
    /// One closed-loop inference step [us].
    pub infer_step_us: Percentiles,
    /// One offline PB update (30 iterations, term B, 60-step window) [ms].
    pub pb_update_offline_ms: MedianMin,
    /// The same with term A as well [ms].
    pub pb_update_offline_ab_ms: MedianMin,
    /// One online PB iteration (N_max = 20, terms A and B) [ms].
    pub pb_update_online_iter_ms: MedianMin,
    /// The same as the station's runs take it: the tension over a whole
    /// task (a demonstration's length) and the reach guard's rollout
    /// ([`PbSettings::task_ticks`], [`ReachGuard`]) [ms].
    pub pb_update_online_task_iter_ms: MedianMin,
    /// Episodes x ticks of the training batch.
    pub batch: [usize; 2],
    /// Network parameters.
    pub parameters: usize,
    /// Threads rayon uses for the large products.
    pub threads: usize,
}

/// Median and minimum of `v` (empty: NaN).
pub fn median_min(mut v: Vec<f64>) -> MedianMin {
    if v.is_empty() {
        return MedianMin {
            median: f64::NAN,
            min: f64::NAN,
        };
    }
    v.sort_by(f64::total_cmp);
    MedianMin {
        median: v[v.len() / 2],
        min: v[0],
    }
}

/// Percentiles of `v` (empty: all NaN).
pub fn percentiles(mut v: Vec<f64>) -> Percentiles {
    if v.is_empty() {
        return Percentiles {
            p50: f64::NAN,
            p99: f64::NAN,
            max: f64::NAN,
        };
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    Percentiles {
        p50: at(0.5),
        p99: at(0.99),
        max: v[v.len() - 1],
    }
}

fn ms(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

/// Time the model on `episodes` (Exp 1's data set: 15 x 60) with `n_state`
/// state channels; `channels` locate the style costs. `reps` repetitions each.
pub fn model(episodes: &[Episode], n_state: usize, channels: &Channels, reps: usize) -> ModelBench {
    let reps = reps.max(3);
    let time_epochs = |precision| {
        let config = TrainConfig {
            precision,
            ..TrainConfig::default()
        };
        let mut trainer = Trainer::new(episodes, n_state, config);
        // Warm up (page in buffers, let the thread pool start).
        for _ in 0..3 {
            trainer.step();
        }
        let times: Vec<f64> = (0..reps)
            .map(|_| {
                let t = Instant::now();
                trainer.step();
                ms(t)
            })
            .collect();
        (trainer, times)
    };
    let train_bf16 = Precision::bf16_available().then(|| time_epochs(Precision::Bf16).1);
    let (trainer, train) = time_epochs(Precision::F32);
    let engine = &trainer.engine;
    let norm = &trainer.normalizer;
    let demo = &episodes[0];
    let window: Vec<Vec<f64>> = (0..demo.len()).map(|t| demo.x(t)).collect();
    let p0 = vec![0.0; trainer.config.pb_dim];

    let mut policy = Policy::new(engine, norm.clone());
    let mut infer = Vec::new();
    for round in 0..(reps * 20).max(200) {
        if round % window.len() == 0 {
            policy.reset();
        }
        let x = &window[round % window.len()];
        let t = Instant::now();
        std::hint::black_box(policy.step(engine, x, &p0));
        infer.push(t.elapsed().as_secs_f64() * 1e6);
    }

    let tension = vec![StyleTerm {
        cost: StyleCost::Tension,
        alpha: 0.1,
    }];
    let time_offline = |term_a: bool| {
        let settings = PbSettings::paper(term_a, tension.clone());
        (0..reps.min(10))
            .map(|_| {
                let t = Instant::now();
                update_offline(
                    engine,
                    norm,
                    channels,
                    &window,
                    p0.clone(),
                    &settings,
                    |_| {},
                );
                ms(t)
            })
            .collect::<Vec<_>>()
    };
    let offline_b = time_offline(false);
    let offline_ab = time_offline(true);

    let time_online = |settings: PbSettings| {
        let mut online = OnlinePb::new(p0.clone(), settings, channels.clone());
        let mut online_ms = Vec::new();
        for (i, x) in window
            .iter()
            .cycle()
            .take(online.n_max + reps.max(20))
            .enumerate()
        {
            let t = Instant::now();
            let its = online.tick(engine, norm, x.clone());
            if i >= online.n_max && !its.is_empty() {
                online_ms.push(ms(t));
            }
        }
        online_ms
    };
    let online_ms = time_online(PbSettings::paper(true, tension.clone()));
    let online_task_ms = time_online(PbSettings {
        task_ticks: demo.len(),
        // The joint angles, the channels `jvelocity` is taken on: the
        // tendon arm's task channels.
        reach: ReachGuard::from_demos(
            episodes,
            channels.of(StyleCost::Jvelocity),
            REACH_SLACK,
            Travel::Farthest,
        ),
        ..PbSettings::paper(true, tension.clone())
    });
    ModelBench {
        train_epoch_ms: median_min(train),
        train_epoch_bf16_ms: train_bf16.map(median_min),
        infer_step_us: percentiles(infer),
        pb_update_offline_ms: median_min(offline_b),
        pb_update_offline_ab_ms: median_min(offline_ab),
        pb_update_online_iter_ms: median_min(online_ms),
        pb_update_online_task_iter_ms: median_min(online_task_ms),
        batch: [
            episodes.len(),
            episodes.iter().map(Episode::len).max().unwrap_or(0),
        ],
        parameters: engine.params.data.len(),
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
    }
}
