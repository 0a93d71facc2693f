//! A trained policy ready to run: checkpoint, network, normaliser, the
//! trained `p_k`, and the choices a run needs (starting `p`, style weights,
//! the command the robot starts from).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::episode::align::load_episode;
use crate::episode::store::EpisodeStore;
use crate::model::checkpoint::{Checkpoint, CheckpointError, PbEntry};
use crate::model::engine::Engine;
use crate::model::norm::Normalizer;
use crate::model::pb::{
    task_channels, Channels, OnlinePb, PbRegion, PbSettings, ReachGuard, StyleCost, StyleTerm,
    Travel, REACH_SLACK,
};
use crate::model::vision::Vision;
use crate::profile::{RobotProfile, SignalKind};
use crate::robots::Robot;

/// Why a policy could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The checkpoint could not be read.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The checkpoint belongs to another robot profile.
    #[error("{path}: trained for robot profile `{trained}`, not `{profile}`")]
    Profile {
        /// Checkpoint.
        path: PathBuf,
        /// Its profile.
        trained: String,
        /// The profile in use.
        profile: String,
    },
    /// The checkpoint's network does not take this profile's signals.
    #[error("{path}: the network takes {trained} signals, profile `{profile}` has {has}")]
    Width {
        /// Checkpoint.
        path: PathBuf,
        /// Signals the network takes.
        trained: usize,
        /// Profile name.
        profile: String,
        /// Signals the profile has.
        has: usize,
    },
    /// A robot whose state is the camera latent needs the checkpoint's
    /// autoencoder, trained through to the RNNPB.
    #[error("{path}: {problem}")]
    Vision {
        /// Checkpoint.
        path: PathBuf,
        /// What is missing or wrong.
        problem: String,
    },
    /// A `p` of the wrong length.
    #[error("p has {got} values, the policy's p has {expected}")]
    PDim {
        /// `N_p` of the policy.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// No such training episode in the checkpoint.
    #[error("episode `{id}` is not one the policy was trained on (it knows: {known})")]
    UnknownEpisode {
        /// Asked for.
        id: String,
        /// The ones it has, comma separated.
        known: String,
    },
    /// A style weight that does not parse or does not apply.
    #[error("style weight `{text}`: {problem}")]
    Alpha {
        /// As given.
        text: String,
        /// What is wrong.
        problem: String,
    },
    /// No command to start the robot from.
    #[error("no start command for profile `{0}`: kata does not simulate it and no training episode was found to start like")]
    NoStartCommand(String),
}

/// The least relative gain of the loss for which a run's offline PB update
/// moves `p` off its start (see [`PbSettings::min_gain`]). With two
/// demonstrations on the paper's 1-DOF arm, minimising the tension from the strong
/// run predicted gains of 2-4% for walking from the gentle `p_k` to the edge
/// of a cliff, past which the arm pulls hard; the stations' runs crossed it
/// about one time in five, depending on the demonstrations.
pub const RUN_MIN_GAIN: f64 = 0.05;

/// A loaded policy.
#[derive(Debug, Clone)]
pub struct LoadedPolicy {
    /// Where it was loaded from.
    pub path: PathBuf,
    /// The network.
    pub engine: Engine,
    /// The normaliser it was trained with.
    pub normalizer: Normalizer,
    /// The trained `p_k`, one per training episode.
    pub pb: Vec<PbEntry>,
    /// `N_p`.
    pub pb_dim: usize,
    /// Final training loss.
    pub final_loss: Option<f64>,
    /// The camera's autoencoder, for a robot whose state is the image latent.
    pub vision: Option<Vision>,
}

impl LoadedPolicy {
    /// Load checkpoint `path` for `profile`.
    pub fn load(path: &Path, profile: &RobotProfile) -> Result<Self, PolicyError> {
        let ckpt = Checkpoint::load(path)?;
        if ckpt.meta.profile_name != profile.name {
            return Err(PolicyError::Profile {
                path: path.to_path_buf(),
                trained: ckpt.meta.profile_name,
                profile: profile.name.clone(),
            });
        }
        let n_x = profile.n_state() + profile.n_command();
        if ckpt.meta.normalizer.len() != n_x {
            return Err(PolicyError::Width {
                path: path.to_path_buf(),
                trained: ckpt.meta.normalizer.len(),
                profile: profile.name.clone(),
                has: n_x,
            });
        }
        let vision = match &ckpt.vision {
            Some(part) => {
                let vision_err = |problem: String| PolicyError::Vision {
                    path: path.to_path_buf(),
                    problem,
                };
                if ckpt.meta.epochs_done == 0 {
                    return Err(vision_err(
                        "training stopped in its autoencoder phase, before the RNNPB; \
                         resume it with `kata train --resume`"
                            .into(),
                    ));
                }
                let latent = profile.state_indices_of_kind(SignalKind::ImageLatent).len();
                if part.meta.config.latent != latent {
                    return Err(vision_err(format!(
                        "its autoencoder gives {} numbers, profile `{}` has {latent} image-latent signals",
                        part.meta.config.latent, profile.name
                    )));
                }
                Some(Vision::from_part(part).map_err(|e| vision_err(e.to_string()))?)
            }
            None if profile.camera.is_some() || profile.has_state_kind(SignalKind::ImageLatent) => {
                return Err(PolicyError::Vision {
                    path: path.to_path_buf(),
                    problem: format!(
                        "profile `{}` sees the robot through its camera, and this checkpoint has no autoencoder; \
                         train it again with this build's `kata train`",
                        profile.name
                    ),
                });
            }
            None => None,
        };
        Ok(Self {
            path: path.to_path_buf(),
            vision,
            pb_dim: ckpt.meta.config.n_pb,
            final_loss: ckpt.meta.loss_history.last().copied(),
            engine: Engine::new(ckpt.params),
            normalizer: ckpt.meta.normalizer,
            pb: ckpt.meta.pb,
        })
    }

    /// The trained `p_k` of episode `id`.
    pub fn p_of(&self, id: &str) -> Result<Vec<f64>, PolicyError> {
        self.pb
            .iter()
            .find(|e| e.episode_id == id)
            .map(|e| e.p.clone())
            .ok_or_else(|| PolicyError::UnknownEpisode {
                id: id.to_string(),
                known: self
                    .pb
                    .iter()
                    .map(|e| e.episode_id.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// Check a starting `p` given by hand.
    pub fn check_p(&self, p: &[f64]) -> Result<(), PolicyError> {
        if p.len() != self.pb_dim || p.iter().any(|v| !v.is_finite()) {
            return Err(PolicyError::PDim {
                expected: self.pb_dim,
                got: p.len(),
            });
        }
        Ok(())
    }

    /// The origin of the PB space.
    pub fn origin(&self) -> Vec<f64> {
        vec![0.0; self.pb_dim]
    }

    /// Every trained `p_k`.
    pub fn pks(&self) -> Vec<Vec<f64>> {
        self.pb.iter().map(|e| e.p.clone()).collect()
    }

    /// kata's robust PB settings for a run: style terms scaled by their
    /// starting value, `p` kept in the hull of the trained `p_k`, and an
    /// offline update that leaves its start only for a predicted gain of at
    /// least [`RUN_MIN_GAIN`].
    pub fn pb_settings(&self, term_a: bool, style: Vec<StyleTerm>) -> PbSettings {
        PbSettings {
            min_gain: Some(RUN_MIN_GAIN),
            ..PbSettings::robust(term_a, style, PbRegion::hull(&self.pks(), 0.0))
        }
    }

    /// A whole task's length [ticks]: the mean of the training episodes'
    /// (0, the window alone, where the checkpoint did not record them).
    pub fn task_ticks(&self) -> usize {
        let recorded: Vec<usize> = self.pb.iter().map(|e| e.ticks).filter(|&t| t > 0).collect();
        recorded.iter().sum::<usize>() / recorded.len().max(1)
    }

    /// The online update's reach guard on `profile`'s task channels: the
    /// shortest travel the checkpoint recorded for a training episode, less
    /// [`REACH_SLACK`] (`None` where it recorded none).
    pub fn reach_guard(&self, profile: &RobotProfile) -> Option<ReachGuard> {
        ReachGuard::from_travels(
            self.pb.iter().filter_map(|e| e.reach),
            &task_channels(profile),
            REACH_SLACK,
            Travel::Farthest,
        )
    }

    /// The online PB update of a run from `p0` on `profile`'s signals, with
    /// [`Self::pb_settings`], told a whole task's length
    /// ([`Self::task_ticks`]: a state cost such as tension is taken over it)
    /// and guarded by the demonstrations' reach ([`Self::reach_guard`]), as
    /// the experiments' online updates are: the one way every runner builds
    /// it.
    pub fn online_pb(
        &self,
        profile: &RobotProfile,
        p0: Vec<f64>,
        term_a: bool,
        style: Vec<StyleTerm>,
    ) -> OnlinePb {
        let settings = PbSettings {
            task_ticks: self.task_ticks(),
            reach: self.reach_guard(profile),
            ..self.pb_settings(term_a, style)
        };
        OnlinePb::new(p0, settings, Channels::from_profile(profile))
    }
}

/// `(0.100, -0.200)`: a `p` as a label or a log line shows it.
pub fn p_text(p: &[f64]) -> String {
    let v: Vec<String> = p.iter().map(|x| format!("{x:.3}")).collect();
    format!("({})", v.join(", "))
}

/// The labels of a policy-run episode, the same from the station and from
/// `kata play`: the checkpoint's file name, the starting `p`, the online
/// update and term A, each style weight (`alpha_tension` ...), and the
/// training episode `p` was taken from.
pub fn run_labels(
    checkpoint: &Path,
    p0: &[f64],
    online: bool,
    term_a: bool,
    style: &[StyleTerm],
    p_from: Option<&str>,
) -> BTreeMap<String, String> {
    let mut labels = BTreeMap::from([
        ("p0".to_string(), p_text(p0)),
        ("online".to_string(), online.to_string()),
        ("term_a".to_string(), term_a.to_string()),
    ]);
    if let Some(name) = checkpoint.file_name() {
        labels.insert("policy".into(), name.to_string_lossy().into_owned());
    }
    for t in style {
        labels.insert(format!("alpha_{}", t.cost.name()), format!("{}", t.alpha));
    }
    if let Some(id) = p_from {
        labels.insert("p_from".into(), id.to_string());
    }
    labels
}

/// Parse style weights `cost=alpha` (`tension=0.1`, `lvelocity=-0.3`) and
/// check that `profile` has signals for each cost.
pub fn parse_alphas(
    items: &[String],
    profile: &RobotProfile,
) -> Result<Vec<StyleTerm>, PolicyError> {
    let channels = Channels::from_profile(profile);
    let mut out: Vec<StyleTerm> = Vec::new();
    for text in items.iter().filter(|t| !t.trim().is_empty()) {
        let bad = |problem: String| PolicyError::Alpha {
            text: text.clone(),
            problem,
        };
        let (name, value) = text
            .split_once('=')
            .ok_or_else(|| bad("expected cost=alpha, e.g. tension=0.1".into()))?;
        let cost = StyleCost::parse(name.trim()).ok_or_else(|| {
            bad(format!(
                "unknown cost `{}` (costs: {})",
                name.trim(),
                StyleCost::ALL.map(StyleCost::name).join(", ")
            ))
        })?;
        let alpha: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|a: &f64| a.is_finite())
            .ok_or_else(|| bad(format!("`{}` is not a number", value.trim())))?;
        if channels.of(cost).is_empty() {
            return Err(bad(format!(
                "profile `{}` has no {:?} signals",
                profile.name,
                cost.kind()
            )));
        }
        match out.iter_mut().find(|t| t.cost == cost) {
            Some(t) => t.alpha = alpha,
            None => out.push(StyleTerm { cost, alpha }),
        }
    }
    Ok(out)
}

/// The command a run starts from: the robot's home command when kata knows
/// one (its simulator's), else the first command of the first training
/// episode found in `episodes`.
pub fn start_command(
    robot: &Robot,
    policy: &LoadedPolicy,
    episodes: &EpisodeStore,
) -> Result<Vec<f64>, PolicyError> {
    if let Some(home) = robot.home_command() {
        return Ok(home);
    }
    let profile = &robot.profile;
    policy
        .pb
        .iter()
        .find_map(|e| {
            load_episode(&episodes.file_path(&e.episode_id), profile)
                .ok()
                .and_then(|l| l.episode.command.first().cloned())
        })
        .ok_or_else(|| PolicyError::NoStartCommand(profile.name.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The station's online updates take a whole task's length and the
    /// demonstrations' reach from what the checkpoint recorded with each
    /// `p_k`, as the experiments' do; a checkpoint from before they were
    /// recorded runs as before (the window alone, no guard).
    #[test]
    fn online_updates_take_the_task_length_and_reach_the_checkpoint_recorded() {
        use crate::model::engine::Params;
        use crate::model::rnnpb::RnnpbConfig;
        let profile = crate::robots::profile(crate::robots::DEFAULT_PROFILE).unwrap();
        let config = RnnpbConfig::paper(profile.n_state(), profile.n_command(), 2);
        let n_x = config.n_x();
        let entry = |ticks, reach| PbEntry {
            episode_id: format!("ep-{ticks}"),
            labels: BTreeMap::new(),
            p: vec![0.0, 0.0],
            ticks,
            reach,
        };
        let policy = LoadedPolicy {
            path: "m.safetensors".into(),
            engine: Engine::new(Params::init_pytorch(&config, 1)),
            normalizer: Normalizer {
                mean: vec![0.0; n_x],
                std: vec![1.0; n_x],
            },
            pb: vec![entry(60, Some(0.8)), entry(40, Some(0.5))],
            pb_dim: 2,
            final_loss: None,
            vision: None,
        };
        assert_eq!(policy.task_ticks(), 50);
        let guard = policy.reach_guard(&profile).unwrap();
        assert_eq!(guard.channels, task_channels(&profile));
        assert!(!guard.channels.is_empty());
        assert!((guard.min_travel - 0.5 * (1.0 - REACH_SLACK)).abs() < 1e-12);
        assert_eq!(guard.travel, Travel::Farthest);
        let online = policy.online_pb(&profile, vec![0.0, 0.0], true, Vec::new());
        assert_eq!(online.optimizer.settings.task_ticks, 50);
        assert_eq!(online.optimizer.settings.reach, Some(guard));
        let old = LoadedPolicy {
            pb: vec![entry(0, None)],
            ..policy
        };
        assert_eq!(old.task_ticks(), 0);
        assert!(old.reach_guard(&profile).is_none());
        let online = old.online_pb(&profile, vec![0.0, 0.0], true, Vec::new());
        assert_eq!(online.optimizer.settings.task_ticks, 0);
        assert!(online.optimizer.settings.reach.is_none());
    }

    #[test]
    fn alphas_parse_and_errors_name_the_item() {
        let profile = crate::robots::profile(crate::robots::DEFAULT_PROFILE).unwrap();
        let terms = parse_alphas(
            &[
                "tension=0.1".into(),
                "lvelocity=-0.3".into(),
                "tension=2".into(),
            ],
            &profile,
        )
        .unwrap();
        assert_eq!(
            terms,
            vec![
                StyleTerm {
                    cost: StyleCost::Tension,
                    alpha: 2.0
                },
                StyleTerm {
                    cost: StyleCost::Lvelocity,
                    alpha: -0.3
                }
            ]
        );
        let err = parse_alphas(&["force=1".into()], &profile).unwrap_err();
        assert!(err.to_string().contains("unknown cost `force`"), "{err}");
        let err = parse_alphas(&["tension=x".into()], &profile).unwrap_err();
        assert!(err.to_string().contains("`x` is not a number"), "{err}");
        let err = parse_alphas(&["tension".into()], &profile).unwrap_err();
        assert!(err.to_string().contains("cost=alpha"), "{err}");
    }
}
