//! Keyboard jog of the tendon arm: the arrow keys move the angle and the
//! co-contraction force references, and the body image turns them into
//! muscle lengths, as a demonstrator would with a teach pendant.

use super::{CommandSource, JogAxis, Reading, SourceInfo, SourceKey, SourceKind};
use crate::sim::tendon::{body_image, TendonParams};

/// The device an episode jogged from the keyboard records.
pub const JOG_DEVICE: &str = "keyboard";

/// The tendon jog's axes: the angle reference [deg] (Left/Right, 5 deg a
/// press) and the co-contraction force reference [N] (Down/Up, 10 N).
pub fn jog_axes() -> Vec<JogAxis> {
    vec![
        JogAxis {
            name: "angle",
            unit: "deg",
            step: 5.0,
            keys: (SourceKey::Left, SourceKey::Right),
        },
        JogAxis {
            name: "force",
            unit: "N",
            step: 10.0,
            keys: (SourceKey::Down, SourceKey::Up),
        },
    ]
}

/// Keyboard jog of the tendon arm as a station source.
#[derive(Debug, Clone)]
pub struct TendonJogSource {
    params: TendonParams,
    info: SourceInfo,
}

impl TendonJogSource {
    /// The source for an arm with constants `params`.
    pub fn new(params: &TendonParams) -> Self {
        Self {
            params: params.clone(),
            info: SourceInfo {
                name: "jog",
                title: "keyboard jog",
                device: JOG_DEVICE,
                params: Vec::new(),
                axes: jog_axes(),
                scripted: false,
            },
        }
    }
}

impl SourceKind for TendonJogSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn build(&self, _params: &[f64]) -> Box<dyn CommandSource> {
        Box::new(TendonJog::new(&self.params))
    }
}

/// Angle and force references moved by keys.
#[derive(Debug, Clone, PartialEq)]
pub struct TendonJog {
    /// Angle reference [rad].
    pub theta_ref_rad: f64,
    /// Force reference [N].
    pub f_ref_n: f64,
    params: TendonParams,
}

impl TendonJog {
    /// At rest: 0 rad, the spec's starting force.
    pub fn new(params: &TendonParams) -> Self {
        Self {
            theta_ref_rad: 0.0,
            f_ref_n: params.f_ref_start_n,
            params: params.clone(),
        }
    }

    /// Move the references by `theta_deg` [deg] and `force_n` [N]; the force
    /// stays within 0..=3000 N.
    pub fn jog(&mut self, theta_deg: f64, force_n: f64) {
        if theta_deg.is_finite() {
            self.theta_ref_rad =
                (self.theta_ref_rad + theta_deg.to_radians()).clamp(-std::f64::consts::PI, 1.5);
        }
        if force_n.is_finite() {
            self.f_ref_n = (self.f_ref_n + force_n).clamp(0.0, 3000.0);
        }
    }
}

impl CommandSource for TendonJog {
    /// `[angle_deg, force_n]` ([`jog_axes`]).
    fn jog(&mut self, deltas: &[f64]) {
        TendonJog::jog(
            self,
            deltas.first().copied().unwrap_or(0.0),
            deltas.get(1).copied().unwrap_or(0.0),
        );
    }

    fn start_command(&self) -> Vec<f64> {
        body_image(&self.params, 0.0, self.params.f_ref_start_n).to_vec()
    }

    fn reset(&mut self) {
        *self = TendonJog::new(&self.params);
    }

    fn next_command(&mut self, _reading: &Reading<'_>) -> Vec<f64> {
        body_image(&self.params, self.theta_ref_rad, self.f_ref_n).to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jogging_the_angle_shortens_the_agonist() {
        let profile = crate::robots::profile("tendon-1dof").unwrap();
        let params = TendonParams::from_profile(&profile).unwrap();
        let mut jog = TendonJog::new(&params);
        let rest = jog.next_command(&Reading::default());
        jog.jog(-30.0, 0.0);
        let bent = jog.next_command(&Reading::default());
        assert!((jog.theta_ref_rad + 30f64.to_radians()).abs() < 1e-12);
        assert_ne!(rest, bent);
        jog.jog(0.0, 1e6);
        assert_eq!(jog.f_ref_n, 3000.0);
        jog.reset();
        assert_eq!(jog.next_command(&Reading::default()), rest);
        CommandSource::jog(&mut jog, &[10.0, -5.0]);
        assert!((jog.theta_ref_rad - 10f64.to_radians()).abs() < 1e-12);
        assert_eq!(jog.f_ref_n, params.f_ref_start_n - 5.0);
    }
}
