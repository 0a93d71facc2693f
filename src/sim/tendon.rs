//! The paper's simulated 1-DOF tendon arm, exactly as `shared/design/tendon-arm.md`
//! specifies it.
//!
//! The arm is one revolute joint driven by three muscles on a pulley. Each
//! muscle is a motor that winds its wire to a commanded length `l_ref_i` in
//! series with a nonlinear spring; the physics is integrated with
//! semi-implicit Euler at `dt_s`. See [`TendonArm`] for the simulator,
//! [`body_image`] for the demonstrator's static model.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::musculo::chain::{Chain, LinkSpec};
use super::musculo::{elastic_stretch_m, elastic_tension_n, BodyParams, MuscleSpec, MusculoBody};
use super::SimRobot;
use crate::profile::{FieldChecker, ProfileError, RobotProfile};

/// The name of the tendon arm's table in a profile: `[sim.tendon]`.
pub const SIM_NAME: &str = "tendon";

/// Number of muscles of the arm.
pub const N_MUSCLES: usize = 3;

/// Number of state channels the arm reports: `[theta_rad, f0_n, f1_n, f2_n]`.
pub const N_STATE: usize = 1 + N_MUSCLES;

/// The tendon arm's constants (the spec's defaults; a profile may override each).
///
/// In serialised form (a profile's `[sim.tendon]` table) every field is
/// optional and defaults to [`TendonParams::default`]; unknown fields are an
/// error.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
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

impl TendonParams {
    /// The labels of an episode on an arm with these constants: its
    /// configuration, the pulley radius `r` [m] as decimal text.
    pub fn configuration_labels(&self) -> Vec<(String, String)> {
        vec![("r".to_string(), format!("{}", self.r_m))]
    }

    /// The constants of `profile`'s `[sim.tendon]` table, checked: every
    /// field optional (the spec's defaults), unknown fields and bad values an
    /// error naming the file and field, and the profile's signals must fit
    /// the arm (4 states, 3 commands, its control period).
    pub fn from_profile(profile: &RobotProfile) -> Result<Self, ProfileError> {
        let ck = FieldChecker::new(profile, format!("sim.{SIM_NAME}"));
        let table = match &profile.sim {
            Some(t) if t.name == SIM_NAME => &t.table,
            Some(t) => {
                return Err(FieldChecker::new(profile, "sim").err(
                    &t.name,
                    format!("expected the `[sim.{SIM_NAME}]` table of the tendon arm"),
                ))
            }
            None => {
                return Err(FieldChecker::new(profile, "").err(
                    "sim",
                    format!(
                        "expected a `[sim.{SIM_NAME}]` table: this is not a simulated tendon arm"
                    ),
                ))
            }
        };
        let params: TendonParams = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e| ck.parse_err(e.to_string().trim_end()))?;
        params.validate(&ck, profile)?;
        Ok(params)
    }

    fn validate(&self, ck: &FieldChecker<'_>, profile: &RobotProfile) -> Result<(), ProfileError> {
        let t = self;
        for (name, v) in [
            ("r_m", t.r_m),
            ("r_nom_m", t.r_nom_m),
            ("l0_m", t.l0_m),
            ("k1_n_per_m", t.k1_n_per_m),
            ("mass_kg", t.mass_kg),
            ("com_m", t.com_m),
            (
                "friction_smoothing_rad_per_s",
                t.friction_smoothing_rad_per_s,
            ),
            ("dt_s", t.dt_s),
            ("control_period_s", t.control_period_s),
        ] {
            ck.positive(name, v)?;
        }
        for (name, v) in [
            ("k2_n_per_m2", t.k2_n_per_m2),
            ("gravity_m_per_s2", t.gravity_m_per_s2),
            ("muscle_friction", t.muscle_friction),
            ("viscous_nms", t.viscous_nms),
            ("extra_inertia_kgm2", t.extra_inertia_kgm2),
            ("settle_s", t.settle_s),
            ("noise_theta_deg", t.noise_theta_deg),
            ("noise_tension_n", t.noise_tension_n),
            ("f_ref_start_n", t.f_ref_start_n),
        ] {
            ck.non_negative(name, v)?;
        }
        ck.finite("theta_task_deg", t.theta_task_deg)?;
        for (i, c) in t.moment_scale.iter().enumerate() {
            ck.finite(&format!("moment_scale[{i}]"), *c)?;
        }
        if t.dt_s > t.control_period_s {
            return Err(ck.err(
                "dt_s",
                format!(
                    "expected dt_s <= control_period_s ({}), found {}",
                    t.control_period_s, t.dt_s
                ),
            ));
        }
        let rate = profile.control_rate_hz;
        if (t.control_period_s * rate - 1.0).abs() > 1e-9 {
            return Err(ck.err(
                "control_period_s",
                format!(
                    "expected 1 / control_rate_hz = {}, found {}",
                    1.0 / rate,
                    t.control_period_s
                ),
            ));
        }
        let (n_state, n_command) = (profile.n_state(), profile.n_command());
        if n_state != N_STATE || n_command != N_MUSCLES {
            return Err(FieldChecker::new(profile, "").err(
                "signals",
                format!(
                    "the tendon arm takes {N_STATE} state signals (theta, f0, f1, f2) and {N_MUSCLES} command signals (lref0..2), found {n_state} and {n_command}"
                ),
            ));
        }
        Ok(())
    }

    /// Moment of inertia of the link about the joint, `M*LC^2 + extra` [kg m^2].
    pub fn inertia_kgm2(&self) -> f64 {
        self.mass_kg * self.com_m * self.com_m + self.extra_inertia_kgm2
    }
    /// Physics substeps per control period, `round(control_period_s / dt_s)` [1].
    pub fn substeps_per_tick(&self) -> usize {
        substeps(self.control_period_s, self.dt_s)
    }
    /// The demonstrator's task angle [rad].
    pub fn theta_task_rad(&self) -> f64 {
        self.theta_task_deg.to_radians()
    }
}

/// Number of substeps of `dt_s` that make up `duration_s` (rounded, never negative).
fn substeps(duration_s: f64, dt_s: f64) -> usize {
    let n = (duration_s / dt_s).round();
    if n.is_finite() && n > 0.0 {
        n as usize
    } else {
        0
    }
}

/// Tension of one elastic element stretched by `stretch_m` [m]:
/// `K1*d + K2*d^2` for `d > 0`, else 0 (wires only pull). Returns newtons.
#[inline]
pub fn tension_n(params: &TendonParams, stretch_m: f64) -> f64 {
    elastic_tension_n(params.k1_n_per_m, params.k2_n_per_m2, stretch_m)
}

/// The stretch [m] at which an elastic element pulls with `f_n` [N]: the
/// inverse of [`tension_n`], `(-K1 + sqrt(K1^2 + 4*K2*f)) / (2*K2)`. Zero for
/// `f_n <= 0`; `f/K1` when `K2 = 0`.
pub fn stretch_for_tension_m(params: &TendonParams, f_n: f64) -> f64 {
    elastic_stretch_m(params.k1_n_per_m, params.k2_n_per_m2, f_n)
}

/// The body image, the demonstrator's static model: the commanded lengths
/// `l_ref_i = L0 - c_i * R_NOM * theta_ref - stretch(f_ref)` [m] that would
/// hold the joint at `theta_ref_rad` [rad] with every muscle pulling
/// `f_ref_n` [N], ignoring gravity, friction and the real radius.
pub fn body_image(params: &TendonParams, theta_ref_rad: f64, f_ref_n: f64) -> [f64; N_MUSCLES] {
    let stretch = stretch_for_tension_m(params, f_ref_n);
    let mut l = [0.0; N_MUSCLES];
    for (li, c) in l.iter_mut().zip(params.moment_scale) {
        *li = params.l0_m - c * params.r_nom_m * theta_ref_rad - stretch;
    }
    l
}

/// The tendon arm's muscles: moment arms `c_i * r` and, since all three
/// wires run over the one pulley, the friction lever `r` for each.
fn tendon_muscles(p: &TendonParams) -> Vec<MuscleSpec> {
    p.moment_scale
        .iter()
        .enumerate()
        .map(|(i, c)| MuscleSpec {
            name: format!("muscle{i}"),
            l0_m: p.l0_m,
            moment_arm_m: vec![c * p.r_m],
            friction_lever_m: vec![p.r_m],
        })
        .collect()
}

/// The tendon arm as a [`MusculoBody`]'s constants: one joint about the
/// base's x axis with the link's mass `M` at `LC` below it (so `theta = 0`
/// hangs straight down and gravity's torque is `-M G LC sin(theta)`), the
/// extra inertia as armature, three muscles, no joint stops.
pub fn body_params(p: &TendonParams) -> BodyParams {
    let link = LinkSpec {
        name: "theta".to_string(),
        origin_m: [0.0; 3],
        axis: [1.0, 0.0, 0.0],
        mass_kg: p.mass_kg,
        com_m: [0.0, 0.0, -p.com_m],
        inertia_kgm2: [0.0; 3],
        armature_kgm2: p.extra_inertia_kgm2,
    };
    BodyParams {
        chain: Chain::new(vec![link], [0.0, 0.0, -p.gravity_m_per_s2]),
        muscles: tendon_muscles(p),
        k1_n_per_m: p.k1_n_per_m,
        k2_n_per_m2: p.k2_n_per_m2,
        muscle_friction: p.muscle_friction,
        friction_smoothing_rad_per_s: p.friction_smoothing_rad_per_s,
        joint_viscous_nms: vec![p.viscous_nms],
        joint_limits_rad: vec![[f64::NEG_INFINITY, f64::INFINITY]],
        stop_stiffness_nm_per_rad: 0.0,
        stop_damping_nms: 0.0,
        dt_s: p.dt_s,
    }
}

/// The simulated 1-DOF tendon arm: the `N = 1, M = 3` [`MusculoBody`] with
/// the spec's sensors.
///
/// State `[theta_rad, f0_n, f1_n, f2_n]`, command `l_ref` (3 lengths [m]).
/// Starts at rest at `theta = 0` with every `l_ref = L0`.
#[derive(Debug, Clone)]
pub struct TendonArm {
    params: TendonParams,
    body: MusculoBody,
    noise: Option<ChaCha8Rng>,
    noise_theta_rad: f64,
}

impl TendonArm {
    /// A new arm at rest at `theta = 0`. Sensor noise is drawn from a
    /// ChaCha8 generator seeded with `noise_seed`; `None` turns it off.
    pub fn new(params: TendonParams, noise_seed: Option<u64>) -> Self {
        let noise_theta_rad = params.noise_theta_deg.to_radians();
        Self {
            body: MusculoBody::new(body_params(&params)),
            params,
            noise: noise_seed.map(ChaCha8Rng::seed_from_u64),
            noise_theta_rad,
        }
    }

    /// The constants in use.
    pub fn params(&self) -> &TendonParams {
        &self.params
    }

    /// The true (noise-free) joint angle [rad].
    pub fn true_theta_rad(&self) -> f64 {
        self.body.q_rad()[0]
    }

    /// The true joint velocity [rad/s].
    pub fn omega_rad_per_s(&self) -> f64 {
        self.body.qd_rad_s()[0]
    }

    /// The commanded lengths currently held [m].
    pub fn l_ref_m(&self) -> [f64; N_MUSCLES] {
        let l = self.body.l_ref_m();
        [l[0], l[1], l[2]]
    }

    /// The true (noise-free) tensions of the three muscles [N].
    pub fn tensions_n(&self) -> [f64; N_MUSCLES] {
        let mut f = [0.0; N_MUSCLES];
        self.body.tensions_into(&mut f);
        f
    }

    /// Change the pulley radius r [m] (the robot's configuration), keeping the state.
    pub fn set_r(&mut self, r_m: f64) {
        self.params.r_m = r_m;
        self.body.set_muscles(tendon_muscles(&self.params));
    }

    /// The measured state `[theta_rad, f0_n, f1_n, f2_n]` without allocating.
    /// Noise (if on) is drawn in that order: theta, then each tension.
    pub fn measure_array(&mut self) -> [f64; N_STATE] {
        let f = self.tensions_n();
        let mut s = [self.true_theta_rad(), f[0], f[1], f[2]];
        if let Some(rng) = self.noise.as_mut() {
            let z: f64 = rng.sample(StandardNormal);
            s[0] += self.noise_theta_rad * z;
            for v in s.iter_mut().skip(1) {
                let z: f64 = rng.sample(StandardNormal);
                *v += self.params.noise_tension_n * z;
            }
        }
        s
    }

    /// Hold the commanded lengths `l_ref_m` [m] from now on.
    pub fn apply_array(&mut self, l_ref_m: [f64; N_MUSCLES]) {
        self.body.set_l_ref(&l_ref_m);
    }

    /// Run `n` physics substeps of semi-implicit Euler.
    pub fn step_n(&mut self, n: usize) {
        self.body.step_n(n);
    }
}

impl SimRobot for TendonArm {
    fn measure(&mut self) -> Vec<f64> {
        self.measure_array().to_vec()
    }

    /// Holds the first three values as `l_ref` [m]; missing values keep
    /// their previous command.
    fn apply(&mut self, command: &[f64]) {
        self.body.set_l_ref(command);
    }

    fn advance(&mut self, duration_s: f64) {
        self.step_n(substeps(duration_s, self.params.dt_s));
    }

    fn time_s(&self) -> f64 {
        self.body.time_s()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo_no_noise(f_style: f64) -> (Vec<f64>, f64) {
        // A minimal copy of the demonstrator loop so the simulator is tested on its own.
        let p = TendonParams::default();
        let mut arm = TendonArm::new(p.clone(), None);
        let (mut th_ref, mut f_ref) = (0.0, p.f_ref_start_n);
        arm.apply_array(body_image(&p, th_ref, f_ref));
        arm.advance(p.settle_s);
        let (mut thetas, mut fsum) = (Vec::new(), 0.0);
        for _ in 0..60 {
            let s = arm.measure_array();
            thetas.push(s[0]);
            fsum += (s[1] * s[1] + s[2] * s[2] + s[3] * s[3]).sqrt();
            th_ref += 0.1 * (p.theta_task_rad() - s[0]);
            f_ref += 0.1 * (f_style - f_ref);
            arm.apply_array(body_image(&p, th_ref, f_ref));
            arm.advance(p.control_period_s);
        }
        (thetas, fsum / 60.0)
    }

    #[test]
    fn sanity_figures_of_the_spec() {
        let (th, mean_f) = demo_no_noise(100.0);
        assert!(
            (th[10].to_degrees() + 54.0).abs() < 1.5,
            "{}",
            th[10].to_degrees()
        );
        assert!(
            (th[59].to_degrees() + 89.7).abs() < 0.5,
            "{}",
            th[59].to_degrees()
        );
        assert!((mean_f / 156.0 - 1.0).abs() < 0.03, "{mean_f}");
        let (_, f10) = demo_no_noise(10.0);
        assert!((f10 / 53.0 - 1.0).abs() < 0.03, "{f10}");
        let (_, f200) = demo_no_noise(200.0);
        assert!((f200 / 301.0 - 1.0).abs() < 0.03, "{f200}");
    }

    #[test]
    fn body_image_inverts_the_elastic_law() {
        let p = TendonParams::default();
        for f in [0.5, 10.0, 100.0, 1234.5] {
            let d = stretch_for_tension_m(&p, f);
            assert!((tension_n(&p, d) - f).abs() < 1e-9 * f.max(1.0));
        }
        assert_eq!(stretch_for_tension_m(&p, 0.0), 0.0);
        assert_eq!(tension_n(&p, -0.01), 0.0);
        // At theta_ref with r = r_nom, every muscle pulls exactly f_ref.
        let mut q = p.clone();
        q.r_m = q.r_nom_m;
        let th = -0.7;
        let l = body_image(&q, th, 80.0);
        for (li, c) in l.iter().zip(q.moment_scale) {
            let stretch = q.l0_m - c * q.r_m * th - li;
            assert!((tension_n(&q, stretch) - 80.0).abs() < 1e-8);
        }
    }

    #[test]
    fn noise_is_seeded_and_off_with_none() {
        let p = TendonParams::default();
        let mut a = TendonArm::new(p.clone(), Some(3));
        let mut b = TendonArm::new(p.clone(), Some(3));
        let mut c = TendonArm::new(p.clone(), Some(4));
        let mut quiet = TendonArm::new(p.clone(), None);
        for arm in [&mut a, &mut b, &mut c, &mut quiet] {
            arm.apply_array(body_image(&p, -0.5, 50.0));
            arm.advance(1.0);
        }
        let (sa, sb, sc) = (a.measure(), b.measure(), c.measure());
        assert_eq!(sa, sb);
        assert_ne!(sa, sc);
        let truth = [
            quiet.true_theta_rad(),
            quiet.tensions_n()[0],
            quiet.tensions_n()[1],
            quiet.tensions_n()[2],
        ];
        assert_eq!(quiet.measure(), truth.to_vec());
        assert_eq!(
            a.true_theta_rad(),
            quiet.true_theta_rad(),
            "noise never touches the physics"
        );
    }

    #[test]
    fn noise_std_is_about_right() {
        let p = TendonParams::default();
        let mut arm = TendonArm::new(p.clone(), Some(11));
        arm.apply_array(body_image(&p, -0.5, 50.0));
        arm.advance(2.0);
        let th = arm.true_theta_rad();
        let f = arm.tensions_n();
        let n = 20_000;
        let (mut sth, mut sf) = (0.0, 0.0);
        for _ in 0..n {
            let s = arm.measure_array();
            sth += (s[0] - th).powi(2);
            sf += (0..3).map(|i| (s[i + 1] - f[i]).powi(2)).sum::<f64>();
        }
        let std_th_deg = (sth / n as f64).sqrt().to_degrees();
        let std_f = (sf / (3 * n) as f64).sqrt();
        assert!((std_th_deg / 0.1 - 1.0).abs() < 0.03, "{std_th_deg}");
        assert!((std_f / 0.5 - 1.0).abs() < 0.03, "{std_f}");
    }

    fn profile_with(text: &str, name: &str) -> Result<TendonParams, ProfileError> {
        let p = RobotProfile::from_toml_str(text, std::path::Path::new(name))?;
        TendonParams::from_profile(&p)
    }

    #[test]
    fn the_builtin_profile_has_the_spec_constants() {
        let p = crate::robots::profile("tendon-1dof").unwrap();
        assert_eq!(
            TendonParams::from_profile(&p).unwrap(),
            TendonParams::default()
        );
    }

    #[test]
    fn r_can_be_overridden_alone() {
        let text = include_str!("../../profiles/tendon-1dof.toml");
        let start = text.find("[sim.tendon]").unwrap();
        let short = format!("{}[sim.tendon]\nr_m = 0.03\n", &text[..start]);
        let t = profile_with(&short, "short.toml").unwrap();
        assert_eq!(t.r_m, 0.03);
        assert_eq!(t.k1_n_per_m, TendonParams::default().k1_n_per_m);
    }

    #[test]
    fn constants_and_signals_are_checked_naming_file_and_field() {
        let text = include_str!("../../profiles/tendon-1dof.toml");
        let err = profile_with(&text.replace("r_m = 0.04 ", "r_m = -0.04 "), "neg.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("neg.toml") && err.contains("sim.tendon.r_m"),
            "{err}"
        );
        let err = profile_with(
            &text.replace("control_period_s = 0.2 ", "control_period_s = 0.1 "),
            "p.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("sim.tendon.control_period_s"), "{err}");
        let err = profile_with(&text.replace("r_nom_m = ", "r_nominal = "), "u.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("u.toml") && err.contains("sim.tendon") && err.contains("r_nominal"),
            "{err}"
        );
        let start = text.find("[[signals]]\nname = \"lref2\"").unwrap();
        let end = text.find("# Simulator constants").unwrap();
        let two = format!("{}{}", &text[..start], &text[end..]);
        let err = profile_with(&two, "two.toml").unwrap_err().to_string();
        assert!(
            err.contains("two.toml") && err.contains("signals") && err.contains("3 command"),
            "{err}"
        );
    }

    #[test]
    fn advance_rounds_to_substeps_and_tracks_time() {
        let p = TendonParams::default();
        assert_eq!(p.substeps_per_tick(), 200);
        let mut arm = TendonArm::new(p, None);
        arm.advance(0.2);
        arm.advance(0.2);
        assert!((arm.time_s() - 0.4).abs() < 1e-12);
        arm.set_r(0.03);
        assert_eq!(arm.params().r_m, 0.03);
    }
}
