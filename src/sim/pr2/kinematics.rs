//! Forward kinematics, Jacobians and damped-least-squares position IK for the
//! two 7-DOF arms of the PR2, built on the `k` crate from the flattened URDF in
//! `assets/pr2/pr2_arms.urdf`.
//!
//! Frames and units: every pose is the pose of a frame in `base_link`, in
//! metres; joint positions are in radians, joint velocities in rad/s. Joint
//! vectors are ordered shoulder pan, shoulder lift, upper-arm roll, elbow flex,
//! forearm roll, wrist flex, wrist roll (see [`Side::joint_names`]).
//!
//! `k` keeps joint positions and cached transforms inside its nodes, so every
//! call here sets the arm's joints and reads the result under one internal
//! lock: a [`Pr2Arms`] may be shared between threads, and calls on it are
//! serialised.

use std::sync::{Mutex, MutexGuard};

use k::nalgebra::{self as na, Matrix3, Matrix6, SMatrix, SVector, Vector3};

/// Number of joints in one PR2 arm.
pub const ARM_JOINTS: usize = 7;

/// Number of points returned by [`Pr2Arms::joint_positions`]: the origins of
/// the seven joint frames, then the gripper tool frame.
pub const CHAIN_POINTS: usize = ARM_JOINTS + 1;

/// The flattened PR2 two-arm URDF embedded in the binary.
pub const PR2_ARMS_URDF: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/pr2/pr2_arms.urdf"
));

/// Name of the root link every pose is expressed in.
pub const BASE_LINK: &str = "base_link";

const LEFT_JOINTS: [&str; ARM_JOINTS] = [
    "l_shoulder_pan_joint",
    "l_shoulder_lift_joint",
    "l_upper_arm_roll_joint",
    "l_elbow_flex_joint",
    "l_forearm_roll_joint",
    "l_wrist_flex_joint",
    "l_wrist_roll_joint",
];

const RIGHT_JOINTS: [&str; ARM_JOINTS] = [
    "r_shoulder_pan_joint",
    "r_shoulder_lift_joint",
    "r_upper_arm_roll_joint",
    "r_elbow_flex_joint",
    "r_forearm_roll_joint",
    "r_wrist_flex_joint",
    "r_wrist_roll_joint",
];

/// Which PR2 arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// The left arm (`l_` joints, shoulder at +y).
    Left,
    /// The right arm (`r_` joints, shoulder at -y).
    Right,
}

impl Side {
    /// Both sides, left first.
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// The URDF names of this arm's seven joints, shoulder to wrist.
    pub fn joint_names(self) -> [&'static str; ARM_JOINTS] {
        match self {
            Side::Left => LEFT_JOINTS,
            Side::Right => RIGHT_JOINTS,
        }
    }

    /// The URDF name of this arm's gripper tool frame link.
    pub fn tool_frame(self) -> &'static str {
        match self {
            Side::Left => "l_gripper_tool_frame",
            Side::Right => "r_gripper_tool_frame",
        }
    }

    fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }
}

/// Errors building the kinematic model from a URDF string.
#[derive(Debug, thiserror::Error)]
pub enum KinematicsError {
    /// The string is not a URDF that `urdf-rs` can read.
    #[error("URDF could not be parsed: {0}")]
    Parse(String),
    /// A joint the model needs is missing from the URDF.
    #[error("URDF has no joint named {0}")]
    MissingJoint(String),
    /// A link the model needs is missing from the URDF.
    #[error("URDF has no link named {0}")]
    MissingLink(String),
    /// A joint has the wrong type (an arm joint must be revolute or continuous).
    #[error("joint {name} must be {expected}")]
    WrongJointType {
        /// The joint's name.
        name: String,
        /// What it should be.
        expected: &'static str,
    },
    /// A joint references a mimic joint that does not exist (k would panic).
    #[error("joint {joint} mimics unknown joint {mimicked}")]
    BadMimic {
        /// The mimicking joint.
        joint: String,
        /// The joint it names.
        mimicked: String,
    },
    /// The chain from `base_link` to the tool frame is not the expected 7 joints.
    #[error("chain to {tool} has joints {found:?}, expected {expected:?}")]
    WrongChain {
        /// The tool frame link.
        tool: String,
        /// Movable joints found root to tip.
        found: Vec<String>,
        /// Movable joints expected root to tip.
        expected: Vec<String>,
    },
    /// A limit in the URDF is not a finite, ordered, usable number.
    #[error("joint {0} has an invalid limit")]
    BadLimit(String),
    /// An input to IK was NaN or infinite.
    #[error("non-finite input: {0}")]
    NonFinite(&'static str),
}

/// One joint's limits as read from the URDF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimit {
    /// Hard lower position limit (`<limit lower>`), rad; `None` for a continuous joint.
    pub lower: Option<f64>,
    /// Hard upper position limit (`<limit upper>`), rad; `None` for a continuous joint.
    pub upper: Option<f64>,
    /// Soft lower limit (`<safety_controller soft_lower_limit>`), rad; `None` for a continuous joint.
    pub soft_lower: Option<f64>,
    /// Soft upper limit (`<safety_controller soft_upper_limit>`), rad; `None` for a continuous joint.
    pub soft_upper: Option<f64>,
    /// Velocity limit (`<limit velocity>`), rad/s.
    pub velocity: f64,
}

impl JointLimit {
    /// `true` when the joint has no position limits (a continuous joint).
    pub fn is_continuous(&self) -> bool {
        self.lower.is_none()
    }

    /// Clamps a joint position (rad) into the hard limits, or the soft ones
    /// when `soft` is set; a continuous joint is returned unchanged.
    pub fn clamp(&self, q: f64, soft: bool) -> f64 {
        let (lo, hi) = self.range(soft);
        q.clamp(lo, hi)
    }

    /// The (lower, upper) range in rad, hard or soft; `(-inf, inf)` for a continuous joint.
    pub fn range(&self, soft: bool) -> (f64, f64) {
        let (lo, hi) = if soft {
            (self.soft_lower, self.soft_upper)
        } else {
            (self.lower, self.upper)
        };
        (lo.unwrap_or(f64::NEG_INFINITY), hi.unwrap_or(f64::INFINITY))
    }

    /// `true` when `q` (rad) lies within the hard (or soft) limits, inclusive.
    pub fn contains(&self, q: f64, soft: bool) -> bool {
        let (lo, hi) = self.range(soft);
        q >= lo && q <= hi
    }
}

/// A rigid pose of a frame in `base_link`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Origin of the frame, metres.
    pub position: [f64; 3],
    /// Rotation matrix, row-major: column `j` is the frame's `j`-th axis in `base_link`.
    pub rotation: [[f64; 3]; 3],
}

impl Pose {
    fn from_isometry(iso: &na::Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let r = iso.rotation.to_rotation_matrix();
        let m = r.matrix();
        let mut rotation = [[0.0; 3]; 3];
        for (i, row) in rotation.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = m[(i, j)];
            }
        }
        Pose {
            position: [t.x, t.y, t.z],
            rotation,
        }
    }
}

/// An orientation goal for [`Pr2Arms::solve_ik`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationGoal {
    /// Wanted tool-frame rotation in `base_link`, row-major (as in [`Pose::rotation`]).
    pub rotation: [[f64; 3]; 3],
    /// Weight of one radian of orientation error against one metre of position error, m/rad.
    pub weight_m_per_rad: f64,
    /// Orientation error (rad) under which the goal counts as reached.
    pub tolerance_rad: f64,
}

/// Tuning of the damped-least-squares IK.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkParams {
    /// Most iterations of one descent (each one FK + Jacobian + a 6x6 solve).
    pub max_iterations: usize,
    /// Position error (m) under which the target counts as reached.
    pub tolerance_m: f64,
    /// Damping factor lambda of the DLS step, m (larger: slower but steadier near singularities).
    pub damping: f64,
    /// Largest change of any joint in one iteration, rad.
    pub max_step_rad: f64,
    /// Fraction of `(rest - q)` pulled toward per iteration in the task's null space (0 disables).
    pub nullspace_gain: f64,
    /// Rest posture for the null-space pull, rad; `None` uses [`rest_posture`].
    pub rest: Option<[f64; ARM_JOINTS]>,
    /// Clamp to the soft (safety-controller) limits instead of the hard ones.
    pub use_soft_limits: bool,
    /// Extra descents from pseudo-random postures when the first one stalls
    /// short of the target (0: only the seed is tried).
    pub max_restarts: usize,
}

impl Default for IkParams {
    fn default() -> Self {
        IkParams {
            max_iterations: 200,
            tolerance_m: 1e-4,
            damping: 0.02,
            max_step_rad: 0.2,
            nullspace_gain: 0.02,
            rest: None,
            use_soft_limits: false,
            max_restarts: 10,
        }
    }
}

/// What an IK solve produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkResult {
    /// Best joint positions found (rad), always finite and within the limits used.
    pub q: [f64; ARM_JOINTS],
    /// Distance from the tool frame at `q` to the target, m.
    pub position_error_m: f64,
    /// Orientation error at `q`, rad (0 when no orientation goal was given).
    pub orientation_error_rad: f64,
    /// `true` when the errors are within the tolerances.
    pub reached: bool,
    /// Iterations run.
    pub iterations: usize,
}

/// A sensible relaxed posture (rad) inside both arms' soft limits: elbow and
/// wrist bent, upper arm slightly lowered. Mirror-symmetric between the sides.
pub fn rest_posture(side: Side) -> [f64; ARM_JOINTS] {
    let left = [0.0, 0.3, 0.0, -1.2, 0.0, -0.8, 0.0];
    match side {
        Side::Left => left,
        Side::Right => mirror_joint_signs(&left),
    }
}

/// Flips the joints whose axes are reversed by the y -> -y reflection (pan,
/// upper-arm roll, forearm roll, wrist roll): `S = diag(-1,+1,-1,+1,-1,+1,-1)`.
fn mirror_joint_signs(q: &[f64; ARM_JOINTS]) -> [f64; ARM_JOINTS] {
    let mut out = *q;
    for v in out.iter_mut().step_by(2) {
        *v = -*v;
    }
    out
}

struct Arm {
    chain: k::SerialChain<f64>,
    limits: [JointLimit; ARM_JOINTS],
    /// Shoulder pan joint origin in `base_link` (m); it does not move.
    pan_origin: [f64; 3],
    /// Upper bound on the tool's distance from `pan_origin` (m): the sum of
    /// the fixed distances between consecutive joint origins and the tool.
    reach: f64,
}

/// Both PR2 arms as `k` serial chains from `base_link` to each gripper tool frame.
pub struct Pr2Arms {
    arms: [Arm; 2],
    lock: Mutex<()>,
}

impl std::fmt::Debug for Pr2Arms {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pr2Arms").finish_non_exhaustive()
    }
}

type Jacobian6 = SMatrix<f64, 6, ARM_JOINTS>;
type JointVec = SVector<f64, ARM_JOINTS>;

impl Pr2Arms {
    /// Builds the model from the embedded [`PR2_ARMS_URDF`].
    pub fn new() -> Result<Self, KinematicsError> {
        Self::from_urdf_str(PR2_ARMS_URDF)
    }

    /// Builds the model from any URDF text that has PR2's arm joints and tool
    /// frames; checks every name, type, limit and the shape of each chain.
    pub fn from_urdf_str(urdf: &str) -> Result<Self, KinematicsError> {
        let robot =
            urdf_rs::read_from_string(urdf).map_err(|e| KinematicsError::Parse(e.to_string()))?;
        // k's URDF import panics on a mimic of an unknown joint: refuse it first.
        for j in &robot.joints {
            if let Some(m) = &j.mimic {
                if !robot.joints.iter().any(|o| o.name == m.joint) {
                    return Err(KinematicsError::BadMimic {
                        joint: j.name.clone(),
                        mimicked: m.joint.clone(),
                    });
                }
            }
        }
        if !robot.links.iter().any(|l| l.name == BASE_LINK) {
            return Err(KinematicsError::MissingLink(BASE_LINK.to_string()));
        }
        let mut limits = [[JointLimit {
            lower: None,
            upper: None,
            soft_lower: None,
            soft_upper: None,
            velocity: 0.0,
        }; ARM_JOINTS]; 2];
        for side in Side::BOTH {
            for (i, name) in side.joint_names().iter().enumerate() {
                let j = robot
                    .joints
                    .iter()
                    .find(|j| j.name == *name)
                    .ok_or_else(|| KinematicsError::MissingJoint(name.to_string()))?;
                limits[side.index()][i] = read_limit(j)?;
            }
        }
        let chain = k::Chain::<f64>::from(&robot);
        let mut arms = Vec::with_capacity(2);
        for side in Side::BOTH {
            let tool = side.tool_frame();
            let end = chain
                .find_link(tool)
                .ok_or_else(|| KinematicsError::MissingLink(tool.to_string()))?;
            let serial = k::SerialChain::from_end(end);
            let found: Vec<String> = serial.iter_joints().map(|j| j.name.clone()).collect();
            let root_link = serial
                .iter()
                .next()
                .and_then(|n| n.link().as_ref().map(|l| l.name.clone()));
            let expected = side.joint_names();
            if found != expected || root_link.as_deref() != Some(BASE_LINK) {
                return Err(KinematicsError::WrongChain {
                    tool: tool.to_string(),
                    found,
                    expected: expected.iter().map(|s| s.to_string()).collect(),
                });
            }
            serial.set_joint_positions_unchecked(&[0.0; ARM_JOINTS]);
            let transforms = serial.update_transforms();
            let points: Vec<Vector3<f64>> = serial
                .iter()
                .zip(transforms.iter())
                .enumerate()
                .filter(|(i, (n, _))| n.joint().is_movable() || *i + 1 == transforms.len())
                .map(|(_, (_, t))| t.translation.vector)
                .collect();
            let reach = points.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
            let pan = points.first().copied().unwrap_or_else(Vector3::zeros);
            arms.push(Arm {
                chain: serial,
                limits: limits[side.index()],
                pan_origin: [pan.x, pan.y, pan.z],
                reach,
            });
        }
        let [left, right]: [Arm; 2] = arms
            .try_into()
            .map_err(|_| KinematicsError::Parse("internal: expected two arms".into()))?;
        Ok(Pr2Arms {
            arms: [left, right],
            lock: Mutex::new(()),
        })
    }

    fn guard(&self) -> MutexGuard<'_, ()> {
        self.lock.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn arm(&self, side: Side) -> &Arm {
        &self.arms[side.index()]
    }

    /// The seven joint limits of one arm (rad, rad/s), shoulder to wrist.
    pub fn limits(&self, side: Side) -> [JointLimit; ARM_JOINTS] {
        self.arm(side).limits
    }

    /// Clamps `q` (rad) into one arm's hard limits (or soft ones when `soft`).
    pub fn clamp(&self, side: Side, q: &[f64; ARM_JOINTS], soft: bool) -> [f64; ARM_JOINTS] {
        let lim = &self.arm(side).limits;
        std::array::from_fn(|i| lim[i].clamp(q[i], soft))
    }

    /// Pose of the gripper tool frame in `base_link` for joint positions `q` (rad).
    /// `q` is not checked against the limits.
    pub fn tool_pose(&self, side: Side, q: &[f64; ARM_JOINTS]) -> Pose {
        let _g = self.guard();
        Pose::from_isometry(&self.tool_isometry_locked(side, q))
    }

    fn tool_isometry_locked(&self, side: Side, q: &[f64; ARM_JOINTS]) -> na::Isometry3<f64> {
        let chain = &self.arm(side).chain;
        chain.set_joint_positions_unchecked(q);
        chain.end_transform()
    }

    /// Positions (m, in `base_link`) of the shoulder pan, shoulder lift,
    /// upper-arm roll, elbow flex, forearm roll, wrist flex and wrist roll
    /// joint origins, then the tool frame: the arm drawn as a polyline.
    pub fn joint_positions(&self, side: Side, q: &[f64; ARM_JOINTS]) -> [[f64; 3]; CHAIN_POINTS] {
        let _g = self.guard();
        let chain = &self.arm(side).chain;
        chain.set_joint_positions_unchecked(q);
        let transforms = chain.update_transforms();
        let mut out = [[0.0; 3]; CHAIN_POINTS];
        let mut n = 0;
        for (node, t) in chain.iter().zip(transforms.iter()) {
            if node.joint().is_movable() && n < ARM_JOINTS {
                let v = t.translation.vector;
                out[n] = [v.x, v.y, v.z];
                n += 1;
            }
        }
        if let Some(t) = transforms.last() {
            let v = t.translation.vector;
            out[ARM_JOINTS] = [v.x, v.y, v.z];
        }
        out
    }

    /// Geometric Jacobian of the tool frame in `base_link` at `q` (rad): rows
    /// 0-2 are the tool origin's linear velocity (m/s per rad/s), rows 3-5 the
    /// angular velocity (rad/s per rad/s); column `i` is joint `i`.
    pub fn jacobian(&self, side: Side, q: &[f64; ARM_JOINTS]) -> [[f64; ARM_JOINTS]; 6] {
        let _g = self.guard();
        let (_, j) = self.fk_and_jacobian_locked(side, q);
        std::array::from_fn(|r| std::array::from_fn(|c| j[(r, c)]))
    }

    fn fk_and_jacobian_locked(
        &self,
        side: Side,
        q: &[f64; ARM_JOINTS],
    ) -> (na::Isometry3<f64>, Jacobian6) {
        let chain = &self.arm(side).chain;
        chain.set_joint_positions_unchecked(q);
        let end = chain.end_transform();
        let j = k::jacobian(chain);
        let mut out = Jacobian6::zeros();
        if j.nrows() == 6 && j.ncols() == ARM_JOINTS {
            out.copy_from(&j);
        }
        (end, out)
    }

    /// Position-only IK: joint positions (rad) that put the tool frame at
    /// `target` (m, in `base_link`), warm-started from `q_seed`. See [`Pr2Arms::solve_ik`].
    pub fn solve_position_ik(
        &self,
        side: Side,
        target: [f64; 3],
        q_seed: &[f64; ARM_JOINTS],
        params: &IkParams,
    ) -> Result<IkResult, KinematicsError> {
        self.solve_ik(side, target, None, q_seed, params)
    }

    /// Damped-least-squares IK on the tool position (m, in `base_link`) and,
    /// when `orientation` is given, its rotation, weighted. Each iteration:
    /// `dq = J^T (J J^T + lambda^2 I)^-1 e` plus a null-space pull toward the
    /// rest posture, with joints that sit on a limit and would be pushed
    /// through it removed from `J`; the step is scaled so no joint moves more
    /// than `max_step_rad`, then clamped to the limits. The first descent
    /// starts from `q_seed`; when it stalls short of the target, up to
    /// `max_restarts` more start from pseudo-random postures within the limits
    /// (deterministic for a given target; skipped when the target lies beyond
    /// the arm's reach sphere). Returns the best `q` seen: for an
    /// unreachable target that is the closest reachable pose found, with
    /// `reached == false`. Errors only on non-finite inputs.
    pub fn solve_ik(
        &self,
        side: Side,
        target: [f64; 3],
        orientation: Option<&OrientationGoal>,
        q_seed: &[f64; ARM_JOINTS],
        params: &IkParams,
    ) -> Result<IkResult, KinematicsError> {
        if target.iter().any(|v| !v.is_finite()) {
            return Err(KinematicsError::NonFinite("target position"));
        }
        if q_seed.iter().any(|v| !v.is_finite()) {
            return Err(KinematicsError::NonFinite("seed"));
        }
        let rest = params.rest.unwrap_or_else(|| rest_posture(side));
        if rest.iter().any(|v| !v.is_finite()) {
            return Err(KinematicsError::NonFinite("rest posture"));
        }
        let goal = match orientation {
            Some(o) => {
                if o.rotation.iter().flatten().any(|v| !v.is_finite())
                    || !o.weight_m_per_rad.is_finite()
                    || !o.tolerance_rad.is_finite()
                {
                    return Err(KinematicsError::NonFinite("orientation goal"));
                }
                let m = Matrix3::from_fn(|r, c| o.rotation[r][c]);
                let rot = na::UnitQuaternion::from_matrix(&m);
                Some((rot, o.weight_m_per_rad.max(0.0), o.tolerance_rad.abs()))
            }
            None => None,
        };
        let num = |v: f64, default: f64| if v.is_finite() { v } else { default };
        let setup = Descent {
            side,
            target: Vector3::from(target),
            goal,
            rest,
            lambda: num(params.damping, 0.02).abs().max(1e-6),
            max_step: num(params.max_step_rad, 0.2).abs().max(1e-6),
            k_null: num(params.nullspace_gain, 0.0).clamp(0.0, 1.0),
            tol: num(params.tolerance_m, 1e-4).abs(),
            soft: params.use_soft_limits,
            max_iterations: params.max_iterations,
        };

        let _g = self.guard();
        let limits = self.arm(side).limits;
        let mut rng = target
            .iter()
            .fold(0x9e37_79b9_7f4a_7c15_u64, |h, v| {
                (h ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3)
            })
            .max(1);
        let mut best = self.descend(&setup, self.clamp(side, q_seed, setup.soft));
        let mut iterations = best.iterations;
        // Past the arm's reach no restart can reach the target: skip them.
        let arm = self.arm(side);
        let beyond = (setup.target - Vector3::from(arm.pan_origin)).norm() > arm.reach + setup.tol;
        let restarts = if beyond { 0 } else { params.max_restarts };
        for _ in 0..restarts {
            if best.reached {
                break;
            }
            let start: [f64; ARM_JOINTS] = std::array::from_fn(|i| {
                let (lo, hi) = limits[i].range(setup.soft);
                let (lo, hi) = if limits[i].is_continuous() {
                    (-std::f64::consts::PI, std::f64::consts::PI)
                } else {
                    (lo, hi)
                };
                rng ^= rng << 13;
                rng ^= rng >> 7;
                rng ^= rng << 17;
                lo + (hi - lo) * ((rng >> 11) as f64 / (1u64 << 53) as f64)
            });
            let r = self.descend(&setup, start);
            iterations += r.iterations;
            if r.reached || r.cost(&setup) < best.cost(&setup) {
                best = r;
            }
        }
        best.iterations = iterations;
        Ok(best)
    }

    /// One damped-least-squares descent from `q0` (already within limits);
    /// the caller holds the lock.
    fn descend(&self, s: &Descent, q0: [f64; ARM_JOINTS]) -> IkResult {
        let limits = self.arm(s.side).limits;
        let weight = s.goal.map_or(0.0, |g| g.1);
        let mut q = q0;
        let mut best: Option<IkResult> = None;
        let mut iterations = 0;
        // Stall detection: the best cost must drop by 1% every STALL iterations.
        const STALL: usize = 25;
        let mut checkpoint = (f64::INFINITY, 0usize);
        loop {
            let (iso, jac) = self.fk_and_jacobian_locked(s.side, &q);
            let ep = s.target - iso.translation.vector;
            let eo = match s.goal {
                Some((rot, _, _)) => (rot * iso.rotation.inverse()).scaled_axis(),
                None => Vector3::zeros(),
            };
            let (pe, oe) = (ep.norm(), eo.norm());
            let reached = pe <= s.tol && s.goal.is_none_or(|(_, _, otol)| oe <= otol);
            let here = IkResult {
                q,
                position_error_m: pe,
                orientation_error_rad: oe,
                reached,
                iterations,
            };
            let cost = here.cost(s);
            if best.as_ref().is_none_or(|b| reached || cost < b.cost(s)) {
                best = Some(here);
            }
            if reached || iterations >= s.max_iterations || !cost.is_finite() {
                break;
            }
            let best_cost = best.as_ref().map_or(cost, |b| b.cost(s));
            if iterations >= checkpoint.1 + STALL {
                if best_cost > 0.99 * checkpoint.0 {
                    break;
                }
                checkpoint = (best_cost, iterations);
            } else if checkpoint.0.is_infinite() {
                checkpoint = (best_cost, iterations);
            }
            iterations += 1;

            // Task error and Jacobian, orientation rows weighted (zero when unused).
            let mut e = SVector::<f64, 6>::zeros();
            e.fixed_rows_mut::<3>(0).copy_from(&ep);
            e.fixed_rows_mut::<3>(3).copy_from(&(eo * weight));
            let mut jt = jac;
            for r in 3..6 {
                for c in 0..ARM_JOINTS {
                    jt[(r, c)] *= weight;
                }
            }
            // Damping shrinks with the error (Levenberg-Marquardt style) so the
            // last millimetres converge fast; full `lambda` from 5 cm out.
            let lambda = s.lambda * (e.norm() / 0.05).clamp(0.02, 1.0);
            let pull = JointVec::from_fn(|i, _| s.k_null * (s.rest[i] - q[i]));
            let mut free = [true; ARM_JOINTS];
            let mut dq = JointVec::zeros();
            for _pass in 0..ARM_JOINTS {
                let mut jm = jt;
                for (c, f) in free.iter().enumerate() {
                    if !f {
                        jm.column_mut(c).fill(0.0);
                    }
                }
                let a = jm * jm.transpose() + Matrix6::identity() * (lambda * lambda);
                let Some(chol) = a.cholesky() else {
                    break;
                };
                let y = chol.solve(&e);
                let task = jm.transpose() * y;
                // Null space of the damped inverse: N = I - J# J.
                let j_pinv = jm.transpose() * chol.inverse();
                let n = SMatrix::<f64, ARM_JOINTS, ARM_JOINTS>::identity() - j_pinv * jm;
                let mut step = task + n * pull;
                for (c, f) in free.iter().enumerate() {
                    if !f {
                        step[c] = 0.0;
                    }
                }
                dq = step;
                // Lock joints on a limit that this step pushes through it.
                let mut changed = false;
                for i in 0..ARM_JOINTS {
                    let (lo, hi) = limits[i].range(s.soft);
                    if free[i] && ((q[i] <= lo && dq[i] < 0.0) || (q[i] >= hi && dq[i] > 0.0)) {
                        free[i] = false;
                        changed = true;
                    }
                }
                if !changed {
                    break;
                }
            }
            let biggest = dq.amax();
            if !biggest.is_finite() || biggest < 1e-12 {
                break; // nothing usable left to move
            }
            if biggest > s.max_step {
                dq *= s.max_step / biggest;
            }
            let next: [f64; ARM_JOINTS] = std::array::from_fn(|i| q[i] + dq[i]);
            q = self.clamp(s.side, &next, s.soft);
        }
        let mut b = best.unwrap_or(IkResult {
            q: q0,
            position_error_m: f64::INFINITY,
            orientation_error_rad: 0.0,
            reached: false,
            iterations: 0,
        });
        b.iterations = iterations;
        b
    }
}

/// Fixed inputs of one IK descent, checked and defaulted.
struct Descent {
    side: Side,
    target: Vector3<f64>,
    goal: Option<(na::UnitQuaternion<f64>, f64, f64)>,
    rest: [f64; ARM_JOINTS],
    lambda: f64,
    max_step: f64,
    k_null: f64,
    tol: f64,
    soft: bool,
    max_iterations: usize,
}

impl IkResult {
    fn cost(&self, s: &Descent) -> f64 {
        let w = s.goal.map_or(0.0, |g| g.1);
        self.position_error_m.powi(2) + (w * self.orientation_error_rad).powi(2)
    }
}

fn read_limit(j: &urdf_rs::Joint) -> Result<JointLimit, KinematicsError> {
    let bad = || KinematicsError::BadLimit(j.name.clone());
    let velocity = j.limit.velocity;
    if !velocity.is_finite() || velocity <= 0.0 {
        return Err(bad());
    }
    match j.joint_type {
        urdf_rs::JointType::Continuous => Ok(JointLimit {
            lower: None,
            upper: None,
            soft_lower: None,
            soft_upper: None,
            velocity,
        }),
        urdf_rs::JointType::Revolute => {
            let (lo, hi) = (j.limit.lower, j.limit.upper);
            if !lo.is_finite() || !hi.is_finite() || lo >= hi {
                return Err(bad());
            }
            let (slo, shi) = match &j.safety_controller {
                Some(s) => (s.soft_lower_limit.max(lo), s.soft_upper_limit.min(hi)),
                None => (lo, hi),
            };
            if !slo.is_finite() || !shi.is_finite() || slo > shi {
                return Err(bad());
            }
            Ok(JointLimit {
                lower: Some(lo),
                upper: Some(hi),
                soft_lower: Some(slo),
                soft_upper: Some(shi),
                velocity,
            })
        }
        _ => Err(KinematicsError::WrongJointType {
            name: j.name.clone(),
            expected: "revolute or continuous",
        }),
    }
}

#[cfg(test)]
mod tests;
