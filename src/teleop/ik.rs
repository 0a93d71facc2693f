//! Inverse kinematics on a [`Chain`]: damped least squares on the hand's
//! position and, weighted, its orientation, inside the joint limits, with
//! the null space pulled toward a rest posture, warm-started from the last
//! solution and bounded in how far one solve may move the joints. An
//! unreachable target gives the closest reachable pose found, flagged, never
//! a jump. No I/O.
//!
//! PR2's IK (`sim::pr2::kinematics`) runs on `k`'s URDF chains; this one
//! runs on the musculoskeletal bodies' chains, which `k` does not describe.

use k::nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

use crate::sim::musculo::chain::Chain;

/// Tuning of the solver.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSettings {
    /// Weight of one radian of orientation error against one metre of
    /// position error [m/rad]; 0 solves for the position alone.
    pub orientation_weight_m_per_rad: f64,
    /// Damping lambda of the least-squares step [m].
    pub damping_m: f64,
    /// Most iterations of one solve.
    pub max_iterations: usize,
    /// Position error under which the target counts as reached [m].
    pub tolerance_m: f64,
    /// Orientation error under which it counts as reached [rad].
    pub tolerance_rad: f64,
    /// Largest change of any joint in one iteration [rad].
    pub max_iteration_step_rad: f64,
    /// Largest change of any joint in one solve, from its seed [rad]: the
    /// bounded step per tick (the whole change is scaled down to it).
    pub max_solve_step_rad: f64,
    /// Fraction of `(rest - q)` pulled toward per iteration in the task's
    /// null space [1].
    pub nullspace_gain: f64,
    /// The rest posture of the null-space pull [rad].
    pub rest_rad: Vec<f64>,
}

/// What a solve wants: where the hand should be and, optionally, how it is
/// turned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTarget {
    /// The hand point's position in the base frame [m].
    pub position_m: [f64; 3],
    /// The hand link's orientation in the base frame, row-major (column `j`
    /// is its `j`-th axis); `None`: any.
    pub rotation: Option<[[f64; 3]; 3]>,
}

impl IkTarget {
    /// A target at `position_m` [m] with the hand link turned as `rotation`.
    pub fn pose(position_m: Vector3<f64>, rotation: &Matrix3<f64>) -> IkTarget {
        IkTarget {
            position_m: position_m.into(),
            rotation: Some(std::array::from_fn(|i| {
                std::array::from_fn(|j| rotation[(i, j)])
            })),
        }
    }
}

/// What a solve found.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// The joint angles, finite and inside the limits [rad].
    pub q_rad: Vec<f64>,
    /// Distance of the hand from the target at `q_rad` [m].
    pub position_error_m: f64,
    /// Orientation error at `q_rad` (0 without an orientation goal) [rad].
    pub orientation_error_rad: f64,
    /// Whether the errors are within the tolerances.
    pub reached: bool,
    /// Whether the per-solve step bound held the joints back.
    pub step_limited: bool,
    /// Iterations run.
    pub iterations: usize,
}

/// A solver for one chain and hand point.
#[derive(Debug, Clone)]
pub struct ChainIk {
    chain: Chain,
    hand_m: [f64; 3],
    limits_rad: Vec<[f64; 2]>,
    /// Its tuning.
    pub settings: IkSettings,
}

/// The pose of the hand: its point [m] and its link's rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandPose {
    /// The hand point in the base frame [m].
    pub position_m: Vector3<f64>,
    /// The hand link's rotation.
    pub rotation: Matrix3<f64>,
}

impl ChainIk {
    /// A solver for `chain`'s last link's point `hand_m` [m], within
    /// `limits_rad` (`[min, max]` per joint).
    pub fn new(
        chain: Chain,
        hand_m: [f64; 3],
        limits_rad: Vec<[f64; 2]>,
        settings: IkSettings,
    ) -> ChainIk {
        ChainIk {
            chain,
            hand_m,
            limits_rad,
            settings,
        }
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.chain.n_joints()
    }

    /// `q_rad` clamped into the limits (non-finite values to the middle of
    /// their range).
    pub fn clamp(&self, q_rad: &[f64]) -> Vec<f64> {
        q_rad
            .iter()
            .zip(&self.limits_rad)
            .map(|(q, [lo, hi])| {
                if q.is_finite() {
                    q.clamp(*lo, *hi)
                } else {
                    0.5 * (lo + hi)
                }
            })
            .collect()
    }

    /// The hand's pose at `q_rad`.
    pub fn hand_pose(&self, q_rad: &[f64]) -> HandPose {
        let poses = self.chain.poses(q_rad);
        let last = poses.len() - 1;
        HandPose {
            position_m: Chain::point(&poses, last, self.hand_m),
            rotation: poses[last].rotation,
        }
    }

    /// The hand's pose and the `6 x N` Jacobian (linear rows, then angular).
    fn pose_and_jacobian(&self, q_rad: &[f64]) -> (HandPose, DMatrix<f64>) {
        let poses = self.chain.poses(q_rad);
        let last = poses.len() - 1;
        let p = Chain::point(&poses, last, self.hand_m);
        let mut jac = DMatrix::zeros(6, poses.len());
        for (j, pose) in poses.iter().enumerate() {
            let v = pose.axis.cross(&(p - pose.joint_m));
            for r in 0..3 {
                jac[(r, j)] = v[r];
                jac[(r + 3, j)] = pose.axis[r];
            }
        }
        let hand = HandPose {
            position_m: p,
            rotation: poses[last].rotation,
        };
        (hand, jac)
    }

    /// Solve for `target` from `seed_rad` (the last solution).
    pub fn solve(&self, target: &IkTarget, seed_rad: &[f64]) -> IkSolution {
        let s = &self.settings;
        let n = self.n_joints();
        let seed = self.clamp(seed_rad);
        let goal = Vector3::from(target.position_m);
        let goal_rot = target
            .rotation
            .filter(|r| r.iter().flatten().all(|v| v.is_finite()))
            .map(|r| {
                let m = Matrix3::from_fn(|i, j| r[i][j]);
                Rotation3::from_matrix(&m).into_inner()
            });
        let weight = if goal_rot.is_some() {
            s.orientation_weight_m_per_rad.max(0.0)
        } else {
            0.0
        };
        let rest = self.clamp(&s.rest_rad);
        let errors = |hand: &HandPose| -> (Vector3<f64>, Vector3<f64>) {
            let ep = goal - hand.position_m;
            let eo = goal_rot.map_or(Vector3::zeros(), |g| {
                Rotation3::from_matrix_unchecked(g * hand.rotation.transpose()).scaled_axis()
            });
            (ep, eo)
        };
        let cost = |ep: &Vector3<f64>, eo: &Vector3<f64>| ep.norm() + weight * eo.norm();
        let mut q = seed.clone();
        let mut best = (f64::INFINITY, q.clone(), 0.0, 0.0);
        let mut iterations = 0;
        if goal.iter().all(|v| v.is_finite()) {
            loop {
                let (hand, mut jac) = self.pose_and_jacobian(&q);
                let (ep, eo) = errors(&hand);
                let c = cost(&ep, &eo);
                if c < best.0 {
                    best = (c, q.clone(), ep.norm(), eo.norm());
                }
                let reached = ep.norm() <= s.tolerance_m
                    && (goal_rot.is_none() || eo.norm() <= s.tolerance_rad);
                if reached || iterations >= s.max_iterations {
                    break;
                }
                iterations += 1;
                let mut e = DVector::zeros(6);
                for r in 0..3 {
                    e[r] = ep[r];
                    e[r + 3] = weight * eo[r];
                }
                for j in 0..n {
                    for r in 3..6 {
                        jac[(r, j)] *= weight;
                    }
                }
                let Some(mut dq) = self.dls_step(&jac, &e, &q, &rest) else {
                    break;
                };
                // Joints on a limit that the step pushes outwards are
                // taken out of the task and the step solved again.
                let mut blocked = false;
                for j in 0..n {
                    let [lo, hi] = self.limits_rad[j];
                    if (q[j] <= lo && dq[j] < 0.0) || (q[j] >= hi && dq[j] > 0.0) {
                        jac.column_mut(j).fill(0.0);
                        blocked = true;
                    }
                }
                if blocked {
                    match self.dls_step(&jac, &e, &q, &rest) {
                        Some(again) => dq = again,
                        None => break,
                    }
                }
                let biggest = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                if biggest > s.max_iteration_step_rad {
                    dq *= s.max_iteration_step_rad / biggest;
                }
                if biggest < 1e-12 {
                    break;
                }
                for j in 0..n {
                    q[j] = (q[j] + dq[j]).clamp(self.limits_rad[j][0], self.limits_rad[j][1]);
                }
            }
        }
        let (_, mut q, mut pe, mut oe) = best;
        // The bounded step per solve: scale the whole change down.
        let change = q
            .iter()
            .zip(&seed)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let step_limited = change > s.max_solve_step_rad;
        if step_limited {
            let k = s.max_solve_step_rad / change;
            q = seed.iter().zip(&q).map(|(a, b)| a + k * (b - a)).collect();
            let (ep, eo) = errors(&self.hand_pose(&q));
            pe = ep.norm();
            oe = eo.norm();
        }
        let reached =
            !step_limited && pe <= s.tolerance_m && (goal_rot.is_none() || oe <= s.tolerance_rad);
        IkSolution {
            q_rad: q,
            position_error_m: pe,
            orientation_error_rad: oe,
            reached,
            step_limited,
            iterations,
        }
    }

    /// `J^T (J J^T + lambda^2 I)^-1 e` plus the null-space pull toward
    /// `rest`; `None` if the system cannot be solved.
    fn dls_step(
        &self,
        jac: &DMatrix<f64>,
        e: &DVector<f64>,
        q: &[f64],
        rest: &[f64],
    ) -> Option<DVector<f64>> {
        let s = &self.settings;
        let n = q.len();
        let lambda2 = s.damping_m * s.damping_m;
        let jjt = jac * jac.transpose() + DMatrix::identity(6, 6) * lambda2;
        let chol = jjt.cholesky()?;
        let task = jac.transpose() * chol.solve(e);
        let pull = DVector::from_iterator(
            n,
            q.iter().zip(rest).map(|(q, r)| s.nullspace_gain * (r - q)),
        );
        // Project the pull onto the task's (damped) null space.
        let projected = &pull - jac.transpose() * chol.solve(&(jac * &pull));
        Some(task + projected)
    }
}

#[cfg(test)]
mod tests;
