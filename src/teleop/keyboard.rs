//! Keyboard jog of the tendon arm: the arrow keys move the angle and the
//! co-contraction force references, and the body image turns them into
//! muscle lengths, as a demonstrator would with a teach pendant.

use crate::sim::tendon::{body_image, TendonParams};
use crate::teleop::CommandSource;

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
    fn device(&self) -> String {
        "keyboard".into()
    }

    fn start_command(&self) -> Vec<f64> {
        body_image(&self.params, 0.0, self.params.f_ref_start_n).to_vec()
    }

    fn reset(&mut self) {
        *self = TendonJog::new(&self.params);
    }

    fn next_command(&mut self, _state: &[f64]) -> Vec<f64> {
        body_image(&self.params, self.theta_ref_rad, self.f_ref_n).to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::RobotProfile;

    #[test]
    fn jogging_the_angle_shortens_the_agonist() {
        let profile = RobotProfile::resolve("tendon-1dof").unwrap();
        let params = profile.tendon_params().unwrap();
        let mut jog = TendonJog::new(params);
        let rest = jog.next_command(&[]);
        jog.jog(-30.0, 0.0);
        let bent = jog.next_command(&[]);
        assert!((jog.theta_ref_rad + 30f64.to_radians()).abs() < 1e-12);
        assert_ne!(rest, bent);
        jog.jog(0.0, 1e6);
        assert_eq!(jog.f_ref_n, 3000.0);
        jog.reset();
        assert_eq!(jog.next_command(&[]), rest);
    }
}
