//! Musculoskeletal bodies: `N` revolute joints in a serial [`chain`] driven
//! by `M` muscles, the generalisation of `shared/design/tendon-arm.md` that
//! every muscle-driven simulator of kata runs on (the tendon arm is the
//! `N = 1, M = 3` case).
//!
//! - Muscle `i`'s path length is linear in the joint angles around the rest
//!   posture, `l_i = l0_i - sum_j G_ij q_j`, with the moment-arm matrix `G`
//!   (`M x N`, signed) [m].
//! - Each muscle is a motor that winds its wire to the commanded length
//!   `l_ref_i`, in series with the nonlinear elastic element of the spec:
//!   stretch `d_i = l_i - l_ref_i`, tension `f_i = K1 d_i + K2 d_i^2` for
//!   `d_i > 0`, else 0 (wires only pull).
//! - Joint torques: `tau = G^T f - MU (W^T f) * tanh(qd / v) - B qd`, plus
//!   soft joint stops, against the chain's gravity, Coriolis and inertia.
//!   `W` (`M x N`, unsigned) is where each muscle rubs: the friction lever at
//!   each joint it crosses (the pulley radius on the tendon arm).
//! - Semi-implicit Euler at `dt_s`: `qd += M(q)^-1 (tau - b(q, qd)) dt`,
//!   `q += qd dt`, tensions from the state at the start of each substep.
//!
//! Sensors and noise are the robot's own and live with each simulator.

pub mod chain;
pub mod layout;
pub mod table;

use chain::{solve_spd, Chain, ChainScratch};

/// One muscle of a body.
#[derive(Debug, Clone, PartialEq)]
pub struct MuscleSpec {
    /// Name, e.g. `deltoid_anterior`.
    pub name: String,
    /// Path length at `q = 0` [m].
    pub l0_m: f64,
    /// Signed moment arm at each joint, `G_i` (`N` values) [m]: a pulling
    /// muscle turns joint `j` towards positive `q_j` when `G_ij > 0`.
    pub moment_arm_m: Vec<f64>,
    /// Friction lever at each joint, `W_i` (`N` values, >= 0) [m].
    pub friction_lever_m: Vec<f64>,
}

/// The constants of a musculoskeletal body.
#[derive(Debug, Clone)]
pub struct BodyParams {
    /// The links and joints, with gravity.
    pub chain: Chain,
    /// The muscles.
    pub muscles: Vec<MuscleSpec>,
    /// Linear stiffness of every elastic element K1 [N/m].
    pub k1_n_per_m: f64,
    /// Quadratic stiffness K2 [N/m^2].
    pub k2_n_per_m2: f64,
    /// Muscle friction coefficient MU [1].
    pub muscle_friction: f64,
    /// Friction smoothing velocity v (tanh(qd / v)) [rad/s].
    pub friction_smoothing_rad_per_s: f64,
    /// Viscous damping of each joint B [N m s].
    pub joint_viscous_nms: Vec<f64>,
    /// Each joint's range `[min, max]` [rad]; past it a stiff spring and
    /// damper push back. Infinite bounds: no stop.
    pub joint_limits_rad: Vec<[f64; 2]>,
    /// Stiffness of the joint stops [N m/rad].
    pub stop_stiffness_nm_per_rad: f64,
    /// Damping of the joint stops while inside them [N m s].
    pub stop_damping_nms: f64,
    /// Physics substep [s].
    pub dt_s: f64,
}

impl BodyParams {
    /// Number of joints `N`.
    pub fn n_joints(&self) -> usize {
        self.chain.n_joints()
    }
    /// Number of muscles `M`.
    pub fn n_muscles(&self) -> usize {
        self.muscles.len()
    }
    /// The nominal body image: the lengths `l_ref_i = l0_i - G_i q -
    /// stretch(f_n)` [m] that would hold the joints at `q_rad` [rad] with
    /// every muscle pulling `f_n` [N], ignoring gravity and friction.
    pub fn nominal_lengths_m(&self, q_rad: &[f64], f_n: f64) -> Vec<f64> {
        let stretch = elastic_stretch_m(self.k1_n_per_m, self.k2_n_per_m2, f_n);
        self.muscles
            .iter()
            .map(|m| path_length_m(m.l0_m, &m.moment_arm_m, q_rad) - stretch)
            .collect()
    }

    /// What is wrong with these constants, if anything: sizes that do not
    /// match the chain, non-finite or negative values.
    pub fn check(&self) -> Result<(), String> {
        let n = self.n_joints();
        for m in &self.muscles {
            if m.moment_arm_m.len() != n || m.friction_lever_m.len() != n {
                return Err(format!(
                    "muscle `{}`: expected {n} moment arms and friction levers, found {} and {}",
                    m.name,
                    m.moment_arm_m.len(),
                    m.friction_lever_m.len()
                ));
            }
            if !m.l0_m.is_finite() || m.moment_arm_m.iter().any(|g| !g.is_finite()) {
                return Err(format!(
                    "muscle `{}`: non-finite length or moment arm",
                    m.name
                ));
            }
            if m.friction_lever_m
                .iter()
                .any(|w| !(w.is_finite() && *w >= 0.0))
            {
                return Err(format!("muscle `{}`: friction levers must be >= 0", m.name));
            }
        }
        if self.joint_viscous_nms.len() != n || self.joint_limits_rad.len() != n {
            return Err(format!(
                "expected {n} joint dampings and limits, found {} and {}",
                self.joint_viscous_nms.len(),
                self.joint_limits_rad.len()
            ));
        }
        if let Some([lo, hi]) = self
            .joint_limits_rad
            .iter()
            .find(|[lo, hi]| lo.is_nan() || hi.is_nan() || lo >= hi)
        {
            return Err(format!("a joint range [{lo}, {hi}] is empty"));
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return Err(format!("dt_s must be > 0, found {}", self.dt_s));
        }
        Ok(())
    }
}

/// A muscle's path length at `q_rad`, `l0 - sum_j G_j q_j` [m], from its
/// rest length `l0_m` and its moment arms `moment_arm_m` (one per joint).
#[inline(always)]
pub fn path_length_m(l0_m: f64, moment_arm_m: &[f64], q_rad: &[f64]) -> f64 {
    let mut l = l0_m;
    for (g, q) in moment_arm_m.iter().zip(q_rad) {
        l -= g * q;
    }
    l
}

/// Tension of an elastic element stretched by `d` [m]: `K1 d + K2 d^2` for
/// `d > 0`, else 0 [N].
#[inline(always)]
pub fn elastic_tension_n(k1: f64, k2: f64, d: f64) -> f64 {
    if d > 0.0 {
        k1 * d + k2 * d * d
    } else {
        0.0
    }
}

/// The stretch [m] at which an elastic element pulls with `f_n` [N], the
/// inverse of [`elastic_tension_n`]: 0 for `f_n <= 0`, `f/K1` when `K2 = 0`.
pub fn elastic_stretch_m(k1: f64, k2: f64, f_n: f64) -> f64 {
    if f_n <= 0.0 {
        0.0
    } else if k2 == 0.0 {
        f_n / k1
    } else {
        (-k1 + (k1 * k1 + 4.0 * k2 * f_n).sqrt()) / (2.0 * k2)
    }
}

/// A musculoskeletal body in motion: joint angles and velocities, the
/// commanded muscle lengths, and the scratch one substep needs.
#[derive(Debug, Clone)]
pub struct MusculoBody {
    params: BodyParams,
    /// `G`, row-major `M x N` [m].
    moment: Vec<f64>,
    /// `W`, row-major `M x N` [m].
    lever: Vec<f64>,
    l0: Vec<f64>,
    q: Vec<f64>,
    qd: Vec<f64>,
    l_ref: Vec<f64>,
    steps: u64,
    scratch: ChainScratch,
    tension: Vec<f64>,
    tau: Vec<f64>,
    mass: Vec<f64>,
    bias: Vec<f64>,
}

impl MusculoBody {
    /// A body at rest at `q = 0` with every `l_ref = l0` (no stretch).
    pub fn new(params: BodyParams) -> MusculoBody {
        let (n, m) = (params.n_joints(), params.n_muscles());
        let mut body = MusculoBody {
            moment: Vec::new(),
            lever: Vec::new(),
            l0: Vec::new(),
            q: vec![0.0; n],
            qd: vec![0.0; n],
            l_ref: params.muscles.iter().map(|m| m.l0_m).collect(),
            steps: 0,
            scratch: params.chain.scratch(),
            tension: vec![0.0; m],
            tau: vec![0.0; n],
            mass: vec![0.0; n * n],
            bias: vec![0.0; n],
            params,
        };
        body.flatten();
        body
    }

    fn flatten(&mut self) {
        let muscles = &self.params.muscles;
        self.moment = muscles
            .iter()
            .flat_map(|m| m.moment_arm_m.clone())
            .collect();
        self.lever = muscles
            .iter()
            .flat_map(|m| m.friction_lever_m.clone())
            .collect();
        self.l0 = muscles.iter().map(|m| m.l0_m).collect();
    }

    /// The constants in use.
    pub fn params(&self) -> &BodyParams {
        &self.params
    }

    /// Change the muscles (a new robot configuration), keeping the state.
    /// The number of muscles and joints must stay the same.
    pub fn set_muscles(&mut self, muscles: Vec<MuscleSpec>) {
        debug_assert_eq!(muscles.len(), self.params.n_muscles());
        self.params.muscles = muscles;
        self.flatten();
    }

    /// Joint angles [rad].
    pub fn q_rad(&self) -> &[f64] {
        &self.q
    }
    /// Joint velocities [rad/s].
    pub fn qd_rad_s(&self) -> &[f64] {
        &self.qd
    }
    /// Put the body at `q_rad` with velocities `qd_rad_s` (missing values
    /// keep theirs).
    pub fn set_state(&mut self, q_rad: &[f64], qd_rad_s: &[f64]) {
        for (a, b) in self.q.iter_mut().zip(q_rad) {
            *a = *b;
        }
        for (a, b) in self.qd.iter_mut().zip(qd_rad_s) {
            *a = *b;
        }
    }
    /// The commanded lengths held [m].
    pub fn l_ref_m(&self) -> &[f64] {
        &self.l_ref
    }
    /// Hold `l_ref_m` [m] from now on; missing values keep their command.
    pub fn set_l_ref(&mut self, l_ref_m: &[f64]) {
        for (a, b) in self.l_ref.iter_mut().zip(l_ref_m) {
            *a = *b;
        }
    }
    /// Substeps run since the start.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Simulated time since the start [s].
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.params.dt_s
    }

    /// The muscles' path lengths now, `l0 - G q` [m].
    pub fn muscle_lengths_m(&self) -> Vec<f64> {
        let n = self.q.len();
        (0..self.l0.len()).map(|i| self.path_length(i, n)).collect()
    }

    #[inline(always)]
    fn path_length(&self, i: usize, n: usize) -> f64 {
        path_length_m(self.l0[i], &self.moment[i * n..(i + 1) * n], &self.q)
    }

    /// The true (noise-free) tensions now [N], into `out` (`M` values).
    pub fn tensions_into(&self, out: &mut [f64]) {
        let (k1, k2) = (self.params.k1_n_per_m, self.params.k2_n_per_m2);
        let n = self.q.len();
        for (i, f) in out.iter_mut().enumerate().take(self.l0.len()) {
            *f = elastic_tension_n(k1, k2, self.path_length(i, n) - self.l_ref[i]);
        }
    }

    /// The true tensions now [N].
    pub fn tensions_n(&self) -> Vec<f64> {
        let mut f = vec![0.0; self.l0.len()];
        self.tensions_into(&mut f);
        f
    }

    /// Run `substeps` physics substeps. A singular mass matrix (a chain
    /// given no mass on some axis) leaves the body where it is.
    pub fn step_n(&mut self, substeps: usize) {
        let (n, m) = (self.q.len(), self.l0.len());
        let p = &self.params;
        let (k1, k2, mu) = (p.k1_n_per_m, p.k2_n_per_m2, p.muscle_friction);
        let inv_smooth = 1.0 / p.friction_smoothing_rad_per_s;
        let dt = p.dt_s;
        let (stop_k, stop_b) = (p.stop_stiffness_nm_per_rad, p.stop_damping_nms);
        for _ in 0..substeps {
            for i in 0..m {
                let l = self.path_length(i, n);
                self.tension[i] = elastic_tension_n(k1, k2, l - self.l_ref[i]);
            }
            for j in 0..n {
                let (mut torque, mut rubbing) = (0.0, 0.0);
                for i in 0..m {
                    torque += self.moment[i * n + j] * self.tension[i];
                    rubbing += self.lever[i * n + j] * self.tension[i];
                }
                let (q, qd) = (self.q[j], self.qd[j]);
                let mut tau = torque
                    - mu * rubbing * (qd * inv_smooth).tanh()
                    - self.params.joint_viscous_nms[j] * qd;
                let [lo, hi] = self.params.joint_limits_rad[j];
                if q < lo {
                    tau += stop_k * (lo - q) - stop_b * qd.min(0.0);
                } else if q > hi {
                    tau -= stop_k * (q - hi) + stop_b * qd.max(0.0);
                }
                self.tau[j] = tau;
            }
            let p = &self.params;
            p.chain.mass_and_bias(
                &self.q,
                &self.qd,
                &mut self.scratch,
                &mut self.mass,
                &mut self.bias,
            );
            for j in 0..n {
                self.tau[j] -= self.bias[j];
            }
            if !solve_spd(&mut self.mass, &mut self.tau, n) {
                return;
            }
            for j in 0..n {
                self.qd[j] += self.tau[j] * dt;
                self.q[j] += self.qd[j] * dt;
            }
            self.steps += 1;
        }
    }
}

#[cfg(test)]
mod tests;
