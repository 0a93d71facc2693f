//! The paper's simulated 1-DOF tendon arm, exactly as `shared/design/tendon-arm.md`
//! specifies it.
//!
//! OWNED BY HELPER H1.

/// The tendon arm's constants (the spec's defaults; a profile may override each).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TendonParams {
    /// Pulley radius r [m].
    pub r_m: f64,
    /// Nominal radius the body image assumes [m].
    pub r_nom_m: f64,
    /// Muscle rest path length L0 [m].
    pub l0_m: f64,
    /// Moment-arm scale of each muscle [1].
    pub moment_scale: [f64; 3],
    /// Linear stiffness K1 [N/m].
    pub k1_n_per_m: f64,
    /// Quadratic stiffness K2 [N/m^2].
    pub k2_n_per_m2: f64,
    /// Link mass M [kg].
    pub mass_kg: f64,
    /// Distance of the centre of mass from the joint LC [m].
    pub com_m: f64,
    /// Gravity G [m/s^2].
    pub gravity_m_per_s2: f64,
    /// Muscle friction coefficient MU [1].
    pub muscle_friction: f64,
    /// Friction smoothing velocity (tanh(omega / this)) [rad/s].
    pub friction_smoothing_rad_per_s: f64,
    /// Viscous damping B [N m s].
    pub viscous_nms: f64,
    /// Extra inertia added to M*LC^2 [kg m^2].
    pub extra_inertia_kgm2: f64,
    /// Physics substep dt [s].
    pub dt_s: f64,
    /// Control period [s] (200 substeps at the defaults).
    pub control_period_s: f64,
    /// Settling time before an episode [s].
    pub settle_s: f64,
    /// Sensor noise std on theta [deg].
    pub noise_theta_deg: f64,
    /// Sensor noise std on each tension [N].
    pub noise_tension_n: f64,
    /// The demonstrator's task angle [deg].
    pub theta_task_deg: f64,
    /// The demonstrator's initial force reference [N].
    pub f_ref_start_n: f64,
}

impl Default for TendonParams {
    fn default() -> Self {
        Self {
            r_m: 0.04,
            r_nom_m: 0.035,
            l0_m: 0.30,
            moment_scale: [1.0, -1.0, 0.6],
            k1_n_per_m: 2.0e4,
            k2_n_per_m2: 4.0e6,
            mass_kg: 1.0,
            com_m: 0.2,
            gravity_m_per_s2: 9.81,
            muscle_friction: 0.3,
            friction_smoothing_rad_per_s: 0.05,
            viscous_nms: 0.05,
            extra_inertia_kgm2: 0.01,
            dt_s: 1e-3,
            control_period_s: 0.2,
            settle_s: 2.0,
            noise_theta_deg: 0.1,
            noise_tension_n: 0.5,
            theta_task_deg: -90.0,
            f_ref_start_n: 10.0,
        }
    }
}
