//! What the network sees of a camera: each new frame encoded once, its
//! latent `z` written into the state's `image_latent` entries (which the
//! link leaves NaN), and now and then the frame's reconstruction for the
//! station to show beside it.

use crate::link::StateSample;
use crate::model::vision::Vision;
use crate::profile::{RobotProfile, SignalKind};
use crate::wire::image::Frame;

/// A trained autoencoder applied to a profile's state.
#[derive(Debug, Clone)]
pub struct Perception {
    vision: Vision,
    latents: Vec<usize>,
    last_reconstruction_s: Option<f64>,
}

impl Perception {
    /// `vision` for `profile`'s camera latents; `None` when the profile has
    /// none.
    pub fn new(vision: Vision, profile: &RobotProfile) -> Option<Self> {
        let latents = profile.state_indices_of_kind(SignalKind::ImageLatent);
        (!latents.is_empty()).then_some(Perception {
            vision,
            latents,
            last_reconstruction_s: None,
        })
    }

    /// Fill `sample`'s latents from its frame. Without a frame they stay
    /// NaN, so no command computed from them passes the safety filter;
    /// returns whether they were filled.
    pub fn fill(&mut self, sample: &mut StateSample) -> bool {
        let Some(frame) = sample.frame.as_deref() else {
            return false;
        };
        let z = self.vision.encode(frame);
        for (&i, v) in self.latents.iter().zip(&z) {
            if let Some(slot) = sample.values.get_mut(i) {
                *slot = *v;
            }
        }
        true
    }

    /// The reconstruction of `sample`'s frame, at most once every
    /// `every_s` of robot time (it costs as much as an encode).
    pub fn reconstruction(&mut self, sample: &StateSample, every_s: f64) -> Option<Frame> {
        let frame = sample.frame.as_deref()?;
        if self
            .last_reconstruction_s
            .is_some_and(|t| (sample.stamp_s - t).abs() < every_s)
        {
            return None;
        }
        self.last_reconstruction_s = Some(sample.stamp_s);
        Some(self.vision.reconstruct(frame))
    }
}
