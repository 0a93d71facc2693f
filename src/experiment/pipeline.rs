//! The stages the camera experiments (`pr2-box`, `musashi-box`) share after
//! their demonstrations are recorded: the image autoencoder trained on the
//! frames (every tenth demonstration held out to judge it), every frame
//! encoded to `z`, and the RNNPB trained on the episodes, each kept in the
//! output directory's [`Cache`] and reused by a rerun on the same options.

use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use serde::Serialize;

use super::metrics::{fit_linear, r2_quadratic};
use super::ExperimentError;
use crate::episode::Episode;
use crate::model::checkpoint::Checkpoint;
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;
use crate::model::pb::task_channels;
use crate::model::train::{TrainConfig, TrainProgress, Trainer};
use crate::model::vision::{Vision, VisionTraining};
use crate::profile::RobotProfile;
use crate::wire::image::Frame;

mod cache;

pub use cache::Cache;

/// Autoencoder figures.
#[derive(Debug, Clone, Serialize)]
pub struct AeMetrics {
    /// Mean |pixel - reconstruction| on held-out frames, pixels in [0, 1].
    pub mean_abs_pixel_error: f64,
    /// R^2 of a linear read-out of the lid angle from `z` on held-out frames
    /// (fitted on the training frames).
    pub lid_r2: f64,
    /// Training wall time [s].
    pub wall_s: f64,
    /// Images per second in training.
    pub images_per_s: f64,
    /// Loss per epoch.
    pub loss_history: Vec<f64>,
}

/// One box yaw of one PB-update condition of a camera experiment, its
/// trials of type `T`.
#[derive(Debug, Clone, Serialize)]
pub struct YawResult<T> {
    /// Box yaw [deg].
    pub yaw_deg: f64,
    /// Trials with `p = 0`.
    pub before: Vec<T>,
    /// Trials with the `p` the online update ended with.
    pub after: Vec<T>,
    /// That `p`.
    pub p_after: Vec<f64>,
    /// The online run itself.
    pub online: T,
    /// Steps of the online update the reach guard refused
    /// ([`crate::model::pb::OnlinePb::refused_steps`]).
    pub refused_steps: usize,
    /// `p` at every tick of the online run.
    #[serde(skip)]
    pub p_trail: Vec<Vec<f64>>,
}

/// RNNPB figures.
#[derive(Debug, Clone, Serialize)]
pub struct RnnpbMetrics {
    /// Loss of the best epoch.
    pub final_loss: f64,
    /// Training wall time [s].
    pub wall_s: f64,
    /// R^2 of a quadratic fit from `p_k` to each label.
    pub r2_quadratic: BTreeMap<String, f64>,
}

impl RnnpbMetrics {
    /// The figures of `ckpt`, trained on `episodes`, for `labels`.
    pub fn of(ckpt: &Checkpoint, episodes: &[Episode], labels: &[&str]) -> Self {
        let pks: Vec<Vec<f64>> = ckpt.meta.pb.iter().map(|e| e.p.clone()).collect();
        RnnpbMetrics {
            final_loss: ckpt.meta.best_loss().map_or(f64::NAN, |(l, _)| l),
            wall_s: ckpt.meta.wall_s,
            r2_quadratic: label_r2(&pks, episodes, labels),
        }
    }
}

/// One demonstration's camera: its frames and the lid's angle at each
/// (for the read-out check only) [rad].
#[derive(Debug, Clone, Copy)]
pub struct CameraDemo<'a> {
    /// Frame of each tick.
    pub frames: &'a [Frame],
    /// Lid angle of each tick [rad].
    pub lid_rad: &'a [f64],
}

/// The trained autoencoder and what it made of the demonstrations.
pub struct Encoded {
    /// The autoencoder.
    pub vision: Vision,
    /// Its figures.
    pub metrics: AeMetrics,
    /// `z` of every frame: demonstration, tick, latent.
    pub zs: Vec<Vec<Vec<f64>>>,
    /// A few held-out frames with their reconstructions.
    pub frames: Vec<(Frame, Frame)>,
}

/// Train (or take from `cache`) the autoencoder on `demos`' frames, every
/// tenth demonstration (the last one, with fewer than ten) held out, and
/// encode every frame.
pub fn autoencode(
    demos: &[CameraDemo<'_>],
    ae_epochs: usize,
    seed: u64,
    cache: Option<&Cache>,
    cancel: &AtomicBool,
    on_progress: &mut impl FnMut(&str, &TrainProgress),
) -> Result<Encoded, ExperimentError> {
    let n_demos = demos.len();
    let held_out = move |k: usize| k % 10 == 9 || (n_demos < 10 && k + 1 == n_demos);
    let train_frames: Vec<&Frame> = demos
        .iter()
        .enumerate()
        .filter(|(k, _)| !held_out(*k))
        .flat_map(|(_, d)| d.frames.iter())
        .collect();
    let VisionTraining {
        vision,
        loss_history: ae_loss,
        images_per_s,
        wall_s: ae_wall_s,
    } = match cache.and_then(Cache::vision) {
        Some(v) => v,
        None => {
            let t = Vision::train(&train_frames, ae_epochs, seed, cancel, |p| {
                on_progress("autoencoder", p)
            })
            .map_err(|e| match e {
                crate::model::vision::VisionError::Cancelled => ExperimentError::Cancelled,
                other => ExperimentError::Setup(other.to_string()),
            })?;
            if let Some(c) = cache {
                c.keep_vision(&t)?;
            }
            t
        }
    };
    let mut vision = vision;
    let zs: Vec<Vec<Vec<f64>>> = demos
        .iter()
        .map(|d| d.frames.iter().map(|f| vision.encode(f)).collect())
        .collect();
    let (mut fit_z, mut fit_lid, mut test_z, mut test_lid) = (vec![], vec![], vec![], vec![]);
    let mut pixel_err = (0.0, 0usize);
    let mut frames = Vec::new();
    for (k, d) in demos.iter().enumerate() {
        for (t, z) in zs[k].iter().enumerate() {
            if held_out(k) {
                test_z.push(z.clone());
                test_lid.push(d.lid_rad[t]);
                if t % 4 == 0 {
                    let recon = vision.reconstruct(&d.frames[t]);
                    let e: f64 = recon
                        .rgb
                        .iter()
                        .zip(&d.frames[t].rgb)
                        .map(|(a, b)| f64::from(a.abs_diff(*b)) / 255.0)
                        .sum();
                    pixel_err.0 += e;
                    pixel_err.1 += recon.rgb.len();
                    if frames.len() < 6 && t % 20 == 0 {
                        frames.push((d.frames[t].clone(), recon));
                    }
                }
            } else {
                fit_z.push(z.clone());
                fit_lid.push(d.lid_rad[t]);
            }
        }
    }
    let lid_r2 = held_out_r2(&fit_z, &fit_lid, &test_z, &test_lid);
    let metrics = AeMetrics {
        mean_abs_pixel_error: if pixel_err.1 > 0 {
            pixel_err.0 / pixel_err.1 as f64
        } else {
            f64::NAN
        },
        lid_r2,
        wall_s: ae_wall_s,
        images_per_s,
        loss_history: ae_loss,
    };
    Ok(Encoded {
        vision,
        metrics,
        zs,
        frames,
    })
}

/// A trained RNNPB ready to run, with its figures.
pub struct TrainedRnnpb {
    /// The network.
    pub engine: Engine,
    /// Its normaliser.
    pub normalizer: Normalizer,
    /// The trained `p_k`, episode order.
    pub pks: Vec<Vec<f64>>,
    /// Its figures, R^2 for the labels asked.
    pub metrics: RnnpbMetrics,
}

/// Train (or take from `cache`) the RNNPB on `episodes` for `profile`, for
/// at most `epochs` from `seed`; its `p_k` judged against `labels`.
#[allow(clippy::too_many_arguments)]
pub fn train_rnnpb(
    episodes: &[Episode],
    profile: &RobotProfile,
    epochs: usize,
    seed: u64,
    labels: &[&str],
    cache: Option<&Cache>,
    cancel: &AtomicBool,
    on_progress: &mut impl FnMut(&str, &TrainProgress),
) -> Result<TrainedRnnpb, ExperimentError> {
    let ckpt = match cache.and_then(Cache::rnnpb) {
        Some(c) => c,
        None => {
            let config = TrainConfig {
                epochs,
                seed,
                pb_dim: profile.pb_dim,
                ..TrainConfig::default()
            };
            let start = Instant::now();
            let mut trainer = Trainer::new(episodes, profile.n_state(), config);
            if !trainer.run(cancel, |_, p| {
                on_progress("rnnpb", p);
                true
            }) {
                return Err(ExperimentError::Cancelled);
            }
            let wall_s = start.elapsed().as_secs_f64();
            let ckpt = trainer.to_checkpoint(
                episodes,
                &profile.name,
                &profile.source_hash,
                &task_channels(profile),
                wall_s,
            );
            if let Some(c) = cache {
                c.keep_rnnpb(&ckpt)?;
            }
            ckpt
        }
    };
    Ok(TrainedRnnpb {
        engine: Engine::new(ckpt.params.clone()),
        normalizer: ckpt.meta.normalizer.clone(),
        pks: ckpt.meta.pb.iter().map(|e| e.p.clone()).collect(),
        metrics: RnnpbMetrics::of(&ckpt, episodes, labels),
    })
}

/// R^2 of a quadratic fit from the trained `p_k` to each of `labels`.
pub fn label_r2(pks: &[Vec<f64>], episodes: &[Episode], labels: &[&str]) -> BTreeMap<String, f64> {
    labels
        .iter()
        .map(|label| {
            let ys: Vec<f64> = episodes
                .iter()
                .map(|e| e.label_f64(label).unwrap_or(f64::NAN))
                .collect();
            (label.to_string(), r2_quadratic(pks, &ys))
        })
        .collect()
}

/// R^2 on `(test_x, test_y)` of the linear read-out fitted on
/// `(fit_x, fit_y)`.
fn held_out_r2(fit_x: &[Vec<f64>], fit_y: &[f64], test_x: &[Vec<f64>], test_y: &[f64]) -> f64 {
    let Some(coef) = fit_linear(fit_x, fit_y) else {
        return f64::NAN;
    };
    let pred = |x: &[f64]| -> f64 {
        x.iter().zip(&coef).map(|(a, c)| a * c).sum::<f64>() + coef.last().copied().unwrap_or(0.0)
    };
    let mean = test_y.iter().sum::<f64>() / test_y.len().max(1) as f64;
    let ss_tot: f64 = test_y.iter().map(|y| (y - mean) * (y - mean)).sum();
    let ss_res: f64 = test_x
        .iter()
        .zip(test_y)
        .map(|(x, y)| (y - pred(x)) * (y - pred(x)))
        .sum();
    if ss_tot > 0.0 {
        1.0 - ss_res / ss_tot
    } else {
        f64::NAN
    }
}
