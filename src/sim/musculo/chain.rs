//! A serial chain of rigid links on revolute joints: forward kinematics,
//! the joint-space mass matrix and the bias torques (gravity, Coriolis and
//! centrifugal) by the recursive Newton-Euler algorithm.
//!
//! Frames: the base frame is fixed (z up for a robot standing upright;
//! gravity is whatever vector [`Chain::gravity_m_s2`] says). Joint `j` sits
//! at `origin_m` in the frame of link `j - 1` (the base for `j = 0`) and
//! turns link `j` about `axis` (a unit vector in that same frame) by `q_j`
//! [rad]. At `q = 0` every link frame is parallel to the base frame.
//!
//! `k` (the URDF kinematics crate kata uses for PR2) has no dynamics, so
//! the recursion is written here, on its `nalgebra` types.

use k::nalgebra::{Matrix3, Rotation3, Unit, Vector3};

/// One joint and the link it turns.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkSpec {
    /// Name of the joint, e.g. `shoulder_flexion`.
    pub name: String,
    /// Where the joint sits in the parent link's frame [m].
    pub origin_m: [f64; 3],
    /// The joint's axis in the parent link's frame (normalised on use) [1].
    pub axis: [f64; 3],
    /// Mass of the link [kg].
    pub mass_kg: f64,
    /// The link's centre of mass in its own frame [m].
    pub com_m: [f64; 3],
    /// The link's principal moments of inertia about its centre of mass,
    /// along its frame's axes [kg m^2].
    pub inertia_kgm2: [f64; 3],
    /// Inertia added on the joint's diagonal (rotor, pulley) [kg m^2].
    pub armature_kgm2: f64,
}

/// Where one link is, for a given `q`, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkPose {
    /// Orientation of the link frame.
    pub rotation: Matrix3<f64>,
    /// Position of the joint (the link frame's origin) [m].
    pub joint_m: Vector3<f64>,
    /// The joint axis [1].
    pub axis: Vector3<f64>,
    /// The link's centre of mass [m].
    pub com_m: Vector3<f64>,
}

/// A serial chain of rigid links under gravity.
#[derive(Debug, Clone)]
pub struct Chain {
    links: Vec<Link>,
    /// Gravity in the base frame [m/s^2], e.g. `[0, 0, -9.81]`.
    pub gravity_m_s2: [f64; 3],
}

#[derive(Debug, Clone)]
struct Link {
    spec: LinkSpec,
    origin: Vector3<f64>,
    axis: Unit<Vector3<f64>>,
    com: Vector3<f64>,
    inertia: Matrix3<f64>,
}

/// Scratch of one evaluation, reused so that a physics substep allocates
/// nothing.
#[derive(Debug, Clone, Default)]
pub struct ChainScratch {
    poses: Vec<LinkPose>,
    inertia_world: Vec<Matrix3<f64>>,
    omega: Vec<Vector3<f64>>,
    alpha: Vec<Vector3<f64>>,
    accel: Vec<Vector3<f64>>,
    zeros: Vec<f64>,
    unit: Vec<f64>,
    column: Vec<f64>,
}

impl Chain {
    /// A chain of `links`, base first, under `gravity_m_s2`.
    pub fn new(links: Vec<LinkSpec>, gravity_m_s2: [f64; 3]) -> Chain {
        let links = links
            .into_iter()
            .map(|spec| Link {
                origin: Vector3::from(spec.origin_m),
                axis: Unit::new_normalize(Vector3::from(spec.axis)),
                com: Vector3::from(spec.com_m),
                inertia: Matrix3::from_diagonal(&Vector3::from(spec.inertia_kgm2)),
                spec,
            })
            .collect();
        Chain {
            links,
            gravity_m_s2,
        }
    }

    /// Number of joints.
    pub fn n_joints(&self) -> usize {
        self.links.len()
    }

    /// The joints and links as given.
    pub fn specs(&self) -> impl Iterator<Item = &LinkSpec> {
        self.links.iter().map(|l| &l.spec)
    }

    /// A scratch buffer sized for this chain.
    pub fn scratch(&self) -> ChainScratch {
        let n = self.n_joints();
        ChainScratch {
            poses: Vec::with_capacity(n),
            inertia_world: vec![Matrix3::zeros(); n],
            omega: vec![Vector3::zeros(); n],
            alpha: vec![Vector3::zeros(); n],
            accel: vec![Vector3::zeros(); n],
            zeros: vec![0.0; n],
            unit: vec![0.0; n],
            column: vec![0.0; n],
        }
    }

    /// Every link's pose at `q_rad` (one angle per joint), base first.
    pub fn poses(&self, q_rad: &[f64]) -> Vec<LinkPose> {
        let mut out = Vec::with_capacity(self.n_joints());
        self.poses_into(q_rad, &mut out);
        out
    }

    fn poses_into(&self, q_rad: &[f64], out: &mut Vec<LinkPose>) {
        out.clear();
        let mut rotation = Matrix3::identity();
        let mut position = Vector3::zeros();
        for (link, q) in self.links.iter().zip(q_rad) {
            let joint = position + rotation * link.origin;
            let axis = rotation * link.axis.into_inner();
            rotation *= Rotation3::from_axis_angle(&link.axis, *q).into_inner();
            position = joint;
            out.push(LinkPose {
                rotation,
                joint_m: joint,
                axis,
                com_m: joint + rotation * link.com,
            });
        }
    }

    /// A point given in link `link`'s frame, in the base frame [m], from
    /// poses of [`Chain::poses`].
    pub fn point(poses: &[LinkPose], link: usize, local_m: [f64; 3]) -> Vector3<f64> {
        let pose = &poses[link];
        pose.joint_m + pose.rotation * Vector3::from(local_m)
    }

    /// The joint torques that give accelerations `qdd` at `(q, qd)`,
    /// gravity and armature included (inverse dynamics) [N m], into `tau`.
    pub fn inverse_dynamics(
        &self,
        q_rad: &[f64],
        qd_rad_s: &[f64],
        qdd_rad_s2: &[f64],
        scratch: &mut ChainScratch,
        tau_nm: &mut [f64],
    ) {
        self.prepare(q_rad, scratch);
        self.newton_euler(scratch, qd_rad_s, qdd_rad_s2, true, tau_nm);
        for ((t, link), a) in tau_nm.iter_mut().zip(&self.links).zip(qdd_rad_s2) {
            *t += link.spec.armature_kgm2 * a;
        }
    }

    /// The mass matrix `M(q)` (row-major `n x n`, armature on the diagonal)
    /// and the bias torques `b(q, qd)` (gravity, Coriolis, centrifugal),
    /// so that the dynamics is `M qdd + b = tau` [kg m^2], [N m].
    pub fn mass_and_bias(
        &self,
        q_rad: &[f64],
        qd_rad_s: &[f64],
        scratch: &mut ChainScratch,
        mass: &mut [f64],
        bias_nm: &mut [f64],
    ) {
        let n = self.n_joints();
        self.prepare(q_rad, scratch);
        // Taken out of the scratch for the passes, which borrow it too.
        let zeros = std::mem::take(&mut scratch.zeros);
        let mut unit = std::mem::take(&mut scratch.unit);
        let mut column = std::mem::take(&mut scratch.column);
        self.newton_euler(scratch, qd_rad_s, &zeros, true, bias_nm);
        for j in 0..n {
            unit[j] = 1.0;
            self.newton_euler(scratch, &zeros, &unit, false, &mut column);
            unit[j] = 0.0;
            for i in 0..n {
                mass[i * n + j] = column[i];
            }
            mass[j * n + j] += self.links[j].spec.armature_kgm2;
        }
        scratch.zeros = zeros;
        scratch.unit = unit;
        scratch.column = column;
    }

    /// Poses and world-frame inertias at `q`.
    fn prepare(&self, q_rad: &[f64], s: &mut ChainScratch) {
        self.poses_into(q_rad, &mut s.poses);
        for ((iw, pose), link) in s.inertia_world.iter_mut().zip(&s.poses).zip(&self.links) {
            *iw = pose.rotation * link.inertia * pose.rotation.transpose();
        }
    }

    /// The recursive Newton-Euler pass on prepared poses: torques for
    /// `(qd, qdd)`, with gravity when `gravity` is set.
    fn newton_euler(
        &self,
        s: &mut ChainScratch,
        qd: &[f64],
        qdd: &[f64],
        gravity: bool,
        tau: &mut [f64],
    ) {
        let n = self.n_joints();
        let mut omega = Vector3::zeros();
        let mut alpha = Vector3::zeros();
        // Gravity as an upward acceleration of the base.
        let mut accel = if gravity {
            -Vector3::from(self.gravity_m_s2)
        } else {
            Vector3::zeros()
        };
        let mut prev_joint = Vector3::zeros();
        for i in 0..n {
            let pose = &s.poses[i];
            let step = pose.joint_m - prev_joint;
            accel += alpha.cross(&step) + omega.cross(&omega.cross(&step));
            let spin = pose.axis * qd[i];
            alpha += pose.axis * qdd[i] + omega.cross(&spin);
            omega += spin;
            prev_joint = pose.joint_m;
            s.omega[i] = omega;
            s.alpha[i] = alpha;
            s.accel[i] = accel;
        }
        let mut f_next = Vector3::zeros();
        let mut n_next = Vector3::zeros();
        let mut next_joint = Vector3::zeros();
        for i in (0..n).rev() {
            let pose = &s.poses[i];
            let link = &self.links[i];
            let r = pose.com_m - pose.joint_m;
            let (w, a) = (s.omega[i], s.alpha[i]);
            let a_com = s.accel[i] + a.cross(&r) + w.cross(&w.cross(&r));
            let force = a_com * link.spec.mass_kg;
            let iw = &s.inertia_world[i];
            let moment = iw * a + w.cross(&(iw * w));
            let to_next = if i + 1 < n {
                next_joint - pose.joint_m
            } else {
                Vector3::zeros()
            };
            let n_i = moment + n_next + r.cross(&force) + to_next.cross(&f_next);
            let f_i = force + f_next;
            tau[i] = pose.axis.dot(&n_i);
            f_next = f_i;
            n_next = n_i;
            next_joint = pose.joint_m;
        }
    }
}

/// Solve `a x = b` in place for a symmetric positive definite `a`
/// (row-major `n x n`, overwritten by its Cholesky factor); `b` becomes `x`.
/// Returns false (leaving `b` unusable) when `a` is not positive definite.
///
/// Written out rather than through `nalgebra` so that a physics substep
/// allocates nothing.
pub fn solve_spd(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut v = a[i * n + j];
            for k in 0..j {
                v -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = v / d;
        }
    }
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= a[i * n + k] * b[k];
        }
        b[i] = v / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..n {
            v -= a[k * n + i] * b[k];
        }
        b[i] = v / a[i * n + i];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pendulum(mass: f64, lc: f64, armature: f64) -> Chain {
        Chain::new(
            vec![LinkSpec {
                name: "j".into(),
                origin_m: [0.0; 3],
                axis: [1.0, 0.0, 0.0],
                mass_kg: mass,
                com_m: [0.0, 0.0, -lc],
                inertia_kgm2: [0.0; 3],
                armature_kgm2: armature,
            }],
            [0.0, 0.0, -9.81],
        )
    }

    /// Three links with offsets, skewed axes and full inertias.
    fn arm() -> Chain {
        let link = |name: &str, origin: [f64; 3], axis: [f64; 3], m: f64, com: [f64; 3]| LinkSpec {
            name: name.into(),
            origin_m: origin,
            axis,
            mass_kg: m,
            com_m: com,
            inertia_kgm2: [0.01 * m, 0.02 * m, 0.015 * m],
            armature_kgm2: 0.003,
        };
        Chain::new(
            vec![
                link(
                    "a",
                    [0.0, 0.1, 0.0],
                    [0.0, 1.0, 0.0],
                    1.5,
                    [0.0, 0.0, -0.12],
                ),
                link(
                    "b",
                    [0.0, 0.0, -0.28],
                    [1.0, 0.2, 0.0],
                    1.0,
                    [0.01, 0.0, -0.1],
                ),
                link(
                    "c",
                    [0.02, 0.0, -0.25],
                    [0.0, 0.3, 1.0],
                    0.4,
                    [0.0, 0.03, -0.05],
                ),
            ],
            [0.0, 0.0, -9.81],
        )
    }

    fn mass_and_bias(chain: &Chain, q: &[f64], qd: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let n = chain.n_joints();
        let mut s = chain.scratch();
        let (mut m, mut b) = (vec![0.0; n * n], vec![0.0; n]);
        chain.mass_and_bias(q, qd, &mut s, &mut m, &mut b);
        (m, b)
    }

    #[test]
    fn a_pendulum_has_the_textbook_inertia_and_gravity_torque() {
        let chain = pendulum(1.0, 0.2, 0.01);
        for theta in [-1.3f64, 0.0, 0.4, 2.0] {
            let (m, b) = mass_and_bias(&chain, &[theta], &[0.7]);
            assert!((m[0] - 0.05).abs() < 1e-12, "{}", m[0]);
            // b = M G LC sin(theta): the gravity torque is -b.
            assert!((b[0] - 9.81 * 0.2 * theta.sin()).abs() < 1e-12, "{}", b[0]);
        }
    }

    /// Kinetic energy from the links' motion, by finite differences of
    /// forward kinematics.
    fn kinetic_energy(chain: &Chain, q: &[f64], qd: &[f64]) -> f64 {
        let h = 1e-6;
        let q2: Vec<f64> = q.iter().zip(qd).map(|(a, b)| a + b * h).collect();
        let (p1, p2) = (chain.poses(q), chain.poses(&q2));
        let mut e = 0.0;
        for ((a, b), spec) in p1.iter().zip(&p2).zip(chain.specs()) {
            let v = (b.com_m - a.com_m) / h;
            let dr = (b.rotation - a.rotation) / h;
            let w_skew = dr * a.rotation.transpose();
            let w = Vector3::new(w_skew[(2, 1)], w_skew[(0, 2)], w_skew[(1, 0)]);
            let iw = a.rotation
                * Matrix3::from_diagonal(&Vector3::from(spec.inertia_kgm2))
                * a.rotation.transpose();
            e += 0.5 * spec.mass_kg * v.norm_squared() + 0.5 * w.dot(&(iw * w));
        }
        let qd2: f64 = chain
            .specs()
            .zip(qd)
            .map(|(s, v)| 0.5 * s.armature_kgm2 * v * v)
            .sum();
        e + qd2
    }

    #[test]
    fn the_mass_matrix_is_symmetric_and_gives_the_kinetic_energy() {
        let chain = arm();
        let q = [0.3, -0.8, 1.1];
        let qd = [0.5, -1.2, 0.9];
        let (m, _) = mass_and_bias(&chain, &q, &qd);
        for i in 0..3 {
            for j in 0..3 {
                assert!((m[i * 3 + j] - m[j * 3 + i]).abs() < 1e-12);
            }
        }
        let quad: f64 = (0..3)
            .flat_map(|i| (0..3).map(move |j| (i, j)))
            .map(|(i, j)| 0.5 * qd[i] * m[i * 3 + j] * qd[j])
            .sum();
        let e = kinetic_energy(&chain, &q, &qd);
        assert!((quad - e).abs() < 1e-5 * e, "{quad} vs {e}");
    }

    #[test]
    fn gravity_torque_is_minus_the_gradient_of_potential_energy() {
        let chain = arm();
        let q = [0.4, 0.9, -0.5];
        let (_, b) = mass_and_bias(&chain, &q, &[0.0; 3]);
        let potential = |q: &[f64]| -> f64 {
            chain
                .poses(q)
                .iter()
                .zip(chain.specs())
                .map(|(p, s)| s.mass_kg * 9.81 * p.com_m.z)
                .sum()
        };
        for j in 0..3 {
            let h = 1e-6;
            let (mut up, mut down) = (q, q);
            up[j] += h;
            down[j] -= h;
            let grad = (potential(&up) - potential(&down)) / (2.0 * h);
            assert!((b[j] - grad).abs() < 1e-6, "joint {j}: {} vs {grad}", b[j]);
        }
    }

    #[test]
    fn a_free_chain_conserves_energy() {
        // Semi-implicit Euler at 0.1 ms over 1 s: the Coriolis terms are
        // right if the energy holds.
        let chain = arm();
        let n = 3;
        let mut s = chain.scratch();
        let (mut q, mut qd) = (vec![0.3, -0.8, 1.1], vec![2.0, -1.0, 3.0]);
        let energy = |q: &[f64], qd: &[f64]| {
            let pe: f64 = chain
                .poses(q)
                .iter()
                .zip(chain.specs())
                .map(|(p, s)| s.mass_kg * 9.81 * p.com_m.z)
                .sum();
            kinetic_energy(&chain, q, qd) + pe
        };
        let e0 = energy(&q, &qd);
        let (mut m, mut b) = (vec![0.0; n * n], vec![0.0; n]);
        let dt = 1e-4;
        for _ in 0..10_000 {
            chain.mass_and_bias(&q, &qd, &mut s, &mut m, &mut b);
            let mut acc: Vec<f64> = b.iter().map(|v| -v).collect();
            assert!(solve_spd(&mut m, &mut acc, n));
            for j in 0..n {
                qd[j] += acc[j] * dt;
                q[j] += qd[j] * dt;
            }
        }
        let e1 = energy(&q, &qd);
        assert!((e1 - e0).abs() < 0.01 * e0.abs().max(1.0), "{e0} -> {e1}");
    }

    #[test]
    fn inverse_dynamics_inverts_the_forward_dynamics() {
        let chain = arm();
        let (q, qd) = ([0.2, 0.5, -0.3], [0.4, -0.6, 1.0]);
        let tau = [1.0, -2.0, 0.5];
        let (mut m, b) = mass_and_bias(&chain, &q, &qd);
        let mut acc: Vec<f64> = tau.iter().zip(&b).map(|(t, b)| t - b).collect();
        assert!(solve_spd(&mut m, &mut acc, 3));
        let mut s = chain.scratch();
        let mut back = [0.0; 3];
        chain.inverse_dynamics(&q, &qd, &acc, &mut s, &mut back);
        for j in 0..3 {
            assert!((back[j] - tau[j]).abs() < 1e-9, "{back:?}");
        }
    }

    #[test]
    fn solve_spd_refuses_an_indefinite_matrix() {
        let mut a = vec![1.0, 2.0, 2.0, 1.0];
        let mut b = vec![1.0, 1.0];
        assert!(!solve_spd(&mut a, &mut b, 2));
    }
}
