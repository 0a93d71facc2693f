// Index loops keep the joint number visible next to the limit it is checked against.
#![allow(clippy::needless_range_loop)]

use super::*;

/// (lower, upper, soft lower, soft upper) in rad, `None` for continuous; velocity rad/s.
type ExpectedLimit = (Option<(f64, f64, f64, f64)>, f64);
use std::f64::consts::FRAC_PI_2;

/// torso_lift_joint origin in the URDF (fixed at 0.15 m of lift).
const TORSO: [f64; 3] = [-0.05, 0.0, 0.739675 + 0.15];
/// Shoulder pan origin y in torso_lift_link.
const SHOULDER_Y: f64 = 0.188;
/// shoulder pan -> lift, lift -> elbow, elbow -> wrist flex, wrist roll -> tool.
const LINKS: [f64; 4] = [0.1, 0.4, 0.321, 0.18];

fn shoulder(side: Side) -> [f64; 3] {
    let y = match side {
        Side::Left => SHOULDER_Y,
        Side::Right => -SHOULDER_Y,
    };
    [TORSO[0], TORSO[1] + y, TORSO[2]]
}

fn assert_vec_close(a: [f64; 3], b: [f64; 3], tol: f64, what: &str) {
    for i in 0..3 {
        assert!(
            (a[i] - b[i]).abs() <= tol,
            "{what}: {a:?} vs {b:?} (axis {i})"
        );
    }
}

fn assert_rot_close(a: [[f64; 3]; 3], b: [[f64; 3]; 3], tol: f64, what: &str) {
    for r in 0..3 {
        for c in 0..3 {
            assert!((a[r][c] - b[r][c]).abs() <= tol, "{what}: {a:?} vs {b:?}");
        }
    }
}

/// Tiny deterministic xorshift so the tests need no extra crates.
struct Rng(u64);
impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
    fn q_in_limits(&mut self, lim: &[JointLimit; ARM_JOINTS]) -> [f64; ARM_JOINTS] {
        std::array::from_fn(|i| {
            let (lo, hi) = lim[i].range(false);
            if lim[i].is_continuous() {
                self.uniform(-std::f64::consts::PI, std::f64::consts::PI)
            } else {
                self.uniform(lo, hi)
            }
        })
    }
}

fn arms() -> Pr2Arms {
    match Pr2Arms::new() {
        Ok(a) => a,
        Err(e) => panic!("embedded URDF must load: {e}"),
    }
}

#[test]
// -0.5236 is PR2's shoulder-lift limit as written in its URDF, not an approximate pi/6.
#[allow(clippy::approx_constant)]
fn limits_match_pr2_hard_and_soft_limits() {
    let a = arms();
    let pan = std::f64::consts::FRAC_PI_4;
    let left = a.limits(Side::Left);
    let right = a.limits(Side::Right);
    // (lower, upper, soft_lower, soft_upper, velocity) for the left arm.
    let expect_left: [ExpectedLimit; ARM_JOINTS] = [
        (
            Some((pan - 1.5, pan + 1.5, pan - 1.35, pan + 1.35)),
            0.6 * 3.48,
        ),
        (Some((-0.5236, 1.3963, -0.3536, 1.2963)), 0.6 * 3.47),
        (Some((-0.8, 3.9, -0.65, 3.75)), 0.6 * 5.45),
        (Some((-2.3213, 0.0, -2.1213, -0.15)), 0.6 * 5.5),
        (None, 0.6 * 6.0),
        (Some((-2.18, 0.0, -2.0, -0.1)), 0.6 * 5.13),
        (None, 0.6 * 6.0),
    ];
    for (i, (lims, vel)) in expect_left.iter().enumerate() {
        for (side, got) in [(Side::Left, &left[i]), (Side::Right, &right[i])] {
            assert!((got.velocity - vel).abs() < 1e-12, "{side:?} {i} velocity");
            match lims {
                None => {
                    assert!(got.is_continuous(), "{side:?} joint {i} continuous");
                    assert_eq!(got.upper, None);
                    assert_eq!(got.soft_lower, None);
                }
                Some((lo, hi, slo, shi)) => {
                    // Pan and upper-arm roll (even indices) mirror on the right.
                    let (lo, hi, slo, shi) = if side == Side::Right && i % 2 == 0 {
                        (-hi, -lo, -shi, -slo)
                    } else {
                        (*lo, *hi, *slo, *shi)
                    };
                    let g = [got.lower, got.upper, got.soft_lower, got.soft_upper];
                    for (v, w) in g.iter().zip([lo, hi, slo, shi]) {
                        let v = v.unwrap_or(f64::NAN);
                        assert!((v - w).abs() < 1e-9, "{side:?} joint {i}: {g:?}");
                    }
                }
            }
        }
    }
    // The numbers quoted in the issue, to four decimals.
    assert!((left[0].lower.unwrap_or(0.0) - -0.7146).abs() < 1e-4);
    assert!((left[0].upper.unwrap_or(0.0) - 2.2854).abs() < 1e-4);
    assert!((right[0].lower.unwrap_or(0.0) - -2.2854).abs() < 1e-4);
    assert!((right[2].upper.unwrap_or(0.0) - 0.8).abs() < 1e-12);
}

#[test]
fn fk_at_zero_matches_urdf_offsets() {
    let a = arms();
    let reach: f64 = LINKS.iter().sum();
    assert!((reach - 1.001).abs() < 1e-12);
    for side in Side::BOTH {
        let s = shoulder(side);
        let p = a.tool_pose(side, &[0.0; ARM_JOINTS]);
        assert_vec_close(p.position, [s[0] + reach, s[1], s[2]], 1e-12, "tool");
        assert_rot_close(
            p.rotation,
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            1e-12,
            "tool rotation",
        );
        let pts = a.joint_positions(side, &[0.0; ARM_JOINTS]);
        let xs = [
            0.0,
            0.1,
            0.1,
            0.5,
            0.5,
            0.5 + 0.321,
            0.5 + 0.321,
            0.5 + 0.321 + 0.18,
        ];
        for (pt, x) in pts.iter().zip(xs) {
            assert_vec_close(*pt, [s[0] + x, s[1], s[2]], 1e-12, "joint point");
        }
    }
    // Reach bound used to skip IK restarts: 0.1 + 0.4 + 0.321 + 0.18.
    for side in Side::BOTH {
        assert!((a.arm(side).reach - reach).abs() < 1e-12);
        assert_vec_close(a.arm(side).pan_origin, shoulder(side), 1e-12, "pan origin");
    }
    // Absolute numbers for the left tool frame, straight from the URDF.
    let p = a.tool_pose(Side::Left, &[0.0; ARM_JOINTS]);
    assert_vec_close(p.position, [0.951, 0.188, 0.889675], 1e-12, "left tool");
}

#[test]
fn fk_elbow_bent_up() {
    let a = arms();
    let mut q = [0.0; ARM_JOINTS];
    q[3] = -FRAC_PI_2;
    for side in Side::BOTH {
        let s = shoulder(side);
        let p = a.tool_pose(side, &q);
        // Elbow at shoulder + 0.5 x; Ry(-pi/2) turns the forearm to +z.
        assert_vec_close(p.position, [s[0] + 0.5, s[1], s[2] + 0.501], 1e-12, "tool");
        // Ry(-pi/2): x -> +z, z -> -x.
        assert_rot_close(
            p.rotation,
            [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
            1e-12,
            "rotation",
        );
        let pts = a.joint_positions(side, &q);
        assert_vec_close(pts[5], [s[0] + 0.5, s[1], s[2] + 0.321], 1e-12, "wrist");
    }
}

#[test]
fn fk_pan_elbow_wrist_and_lift() {
    let a = arms();
    for side in Side::BOTH {
        let s = shoulder(side);
        let sign = if side == Side::Left { 1.0 } else { -1.0 };
        // Pan +-90 deg points the arm outward (+y left, -y right); elbow up,
        // wrist folded back so the tool points back toward the body.
        let q = [sign * FRAC_PI_2, 0.0, 0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0];
        let p = a.tool_pose(side, &q);
        let want = [s[0], s[1] + sign * (0.1 + 0.4 - 0.18), s[2] + 0.321];
        assert_vec_close(p.position, want, 1e-12, "pan/elbow/wrist");
        // Lift 45 deg down: everything past the lift joint tilts down.
        let q = [0.0, std::f64::consts::FRAC_PI_4, 0.0, 0.0, 0.0, 0.0, 0.0];
        let p = a.tool_pose(side, &q);
        let r = 0.4 + 0.321 + 0.18;
        let c = std::f64::consts::FRAC_1_SQRT_2;
        let want = [s[0] + 0.1 + r * c, s[1], s[2] - r * c];
        assert_vec_close(p.position, want, 1e-12, "lift");
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let a = arms();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let h = 1e-6;
    for side in Side::BOTH {
        let lim = a.limits(side);
        for _ in 0..20 {
            let q = rng.q_in_limits(&lim);
            let j = a.jacobian(side, &q);
            for c in 0..ARM_JOINTS {
                let (mut qp, mut qm) = (q, q);
                qp[c] += h;
                qm[c] -= h;
                let (pp, pm) = (a.tool_pose(side, &qp), a.tool_pose(side, &qm));
                for r in 0..3 {
                    let fd = (pp.position[r] - pm.position[r]) / (2.0 * h);
                    assert!((fd - j[r][c]).abs() < 1e-6, "linear {r},{c}");
                }
                let rp = Matrix3::from_fn(|r, k| pp.rotation[r][k]);
                let rm = Matrix3::from_fn(|r, k| pm.rotation[r][k]);
                // vee of the skew part of dR: exact to O(h^2), unlike acos.
                let d = rp * rm.transpose();
                let w = Vector3::new(
                    d[(2, 1)] - d[(1, 2)],
                    d[(0, 2)] - d[(2, 0)],
                    d[(1, 0)] - d[(0, 1)],
                ) / (4.0 * h);
                for r in 0..3 {
                    assert!((w[r] - j[r + 3][c]).abs() < 1e-6, "angular {r},{c}");
                }
            }
        }
    }
}

#[test]
fn ik_reaches_random_reachable_targets_within_limits() {
    let a = arms();
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let params = IkParams::default();
    let mut worst = 0.0f64;
    let mut max_iters = 0;
    for side in Side::BOTH {
        let lim = a.limits(side);
        let rest = rest_posture(side);
        for n in 0..100 {
            let q_true = rng.q_in_limits(&lim);
            let target = a.tool_pose(side, &q_true).position;
            let res = match a.solve_position_ik(side, target, &rest, &params) {
                Ok(r) => r,
                Err(e) => panic!("ik error {e}"),
            };
            assert!(
                res.reached && res.position_error_m < 1e-3,
                "{side:?} #{n}: target {target:?} from {q_true:?}: {res:?}"
            );
            let got = a.tool_pose(side, &res.q).position;
            let d = ((got[0] - target[0]).powi(2)
                + (got[1] - target[1]).powi(2)
                + (got[2] - target[2]).powi(2))
            .sqrt();
            assert!((d - res.position_error_m).abs() < 1e-12);
            for i in 0..ARM_JOINTS {
                assert!(res.q[i].is_finite() && lim[i].contains(res.q[i], false));
            }
            worst = worst.max(res.position_error_m);
            max_iters = max_iters.max(res.iterations);
        }
    }
    eprintln!("ik random: worst error {worst:.2e} m, most iterations {max_iters}");
}

#[test]
fn ik_respects_soft_limits_when_asked() {
    let a = arms();
    let mut rng = Rng(0xdead_beef_cafe_f00d);
    let params = IkParams {
        use_soft_limits: true,
        ..IkParams::default()
    };
    for side in Side::BOTH {
        let lim = a.limits(side);
        for _ in 0..20 {
            let q_true: [f64; ARM_JOINTS] = std::array::from_fn(|i| {
                let (lo, hi) = lim[i].range(true);
                if lim[i].is_continuous() {
                    rng.uniform(-3.0, 3.0)
                } else {
                    rng.uniform(lo, hi)
                }
            });
            let target = a.tool_pose(side, &q_true).position;
            let res = a
                .solve_position_ik(side, target, &rest_posture(side), &params)
                .unwrap_or_else(|e| panic!("{e}"));
            assert!(res.reached, "{res:?}");
            for i in 0..ARM_JOINTS {
                assert!(lim[i].contains(res.q[i], true));
            }
        }
    }
}

#[test]
fn ik_unreachable_target_gives_closest_finite_pose() {
    let a = arms();
    for side in Side::BOTH {
        let s = shoulder(side);
        let lim = a.limits(side);
        // Straight ahead of the shoulder, 3 m out: the best is the arm fully
        // stretched forward, tool at shoulder + 1.001 m.
        let target = [s[0] + 3.0, s[1], s[2]];
        let res = a
            .solve_position_ik(side, target, &rest_posture(side), &IkParams::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(!res.reached);
        assert!(res.q.iter().all(|v| v.is_finite()));
        for i in 0..ARM_JOINTS {
            assert!(lim[i].contains(res.q[i], false));
        }
        assert!(
            (res.position_error_m - (3.0 - 1.001)).abs() < 1e-3,
            "{res:?}"
        );
        // Far away in a weird direction (behind and below): still finite, in limits.
        let res = a
            .solve_position_ik(
                side,
                [-5.0, 0.0, -5.0],
                &[0.0; ARM_JOINTS],
                &IkParams::default(),
            )
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(!res.reached && res.position_error_m.is_finite());
        for i in 0..ARM_JOINTS {
            assert!(res.q[i].is_finite() && lim[i].contains(res.q[i], false));
        }
    }
}

#[test]
fn ik_with_orientation_goal() {
    let a = arms();
    let mut rng = Rng(0x0bad_c0de_1234_5678);
    for side in Side::BOTH {
        let lim = a.limits(side);
        let mut reached = 0;
        for _ in 0..20 {
            let q_true = rng.q_in_limits(&lim);
            let pose = a.tool_pose(side, &q_true);
            let goal = OrientationGoal {
                rotation: pose.rotation,
                weight_m_per_rad: 0.2,
                tolerance_rad: 1e-3,
            };
            let params = IkParams {
                max_iterations: 500,
                ..IkParams::default()
            };
            let res = a
                .solve_ik(
                    side,
                    pose.position,
                    Some(&goal),
                    &rest_posture(side),
                    &params,
                )
                .unwrap_or_else(|e| panic!("{e}"));
            assert!(res.q.iter().all(|v| v.is_finite()));
            if res.reached {
                reached += 1;
            }
        }
        eprintln!("ik pose {side:?}: {reached}/20 reached");
        assert!(reached >= 16, "{side:?}: only {reached}/20 poses reached");
    }
}

#[test]
fn mirror_geometry_right_reflects_to_left() {
    let a = arms();
    let mut rng = Rng(0x5555_aaaa_3333_cccc);
    let lim = a.limits(Side::Right);
    let m = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0);
    for _ in 0..200 {
        let q_r = rng.q_in_limits(&lim);
        let q_l = mirror_joint_signs(&q_r);
        for i in 0..ARM_JOINTS {
            assert!(a.limits(Side::Left)[i].contains(q_l[i], false));
        }
        let pr = a.tool_pose(Side::Right, &q_r);
        let pl = a.tool_pose(Side::Left, &q_l);
        let reflected = [pr.position[0], -pr.position[1], pr.position[2]];
        assert_vec_close(pl.position, reflected, 1e-9, "mirror position");
        let rr = Matrix3::from_fn(|r, c| pr.rotation[r][c]);
        let want = m * rr * m;
        let want = std::array::from_fn(|r| std::array::from_fn(|c| want[(r, c)]));
        assert_rot_close(pl.rotation, want, 1e-9, "mirror rotation");
        let (jr, jl) = (
            a.joint_positions(Side::Right, &q_r),
            a.joint_positions(Side::Left, &q_l),
        );
        for (r, l) in jr.iter().zip(jl.iter()) {
            assert_vec_close(*l, [r[0], -r[1], r[2]], 1e-9, "mirror points");
        }
    }
}

#[test]
fn broken_urdf_is_an_error_not_a_panic() {
    assert!(matches!(
        Pr2Arms::from_urdf_str("<robot name='x'><link"),
        Err(KinematicsError::Parse(_))
    ));
    assert!(matches!(
        Pr2Arms::from_urdf_str("not xml at all"),
        Err(KinematicsError::Parse(_))
    ));
    let missing = PR2_ARMS_URDF.replace("r_elbow_flex_joint", "r_elbow_joint");
    assert!(matches!(
        Pr2Arms::from_urdf_str(&missing),
        Err(KinematicsError::MissingJoint(j)) if j == "r_elbow_flex_joint"
    ));
    let no_tool = PR2_ARMS_URDF.replace("l_gripper_tool_frame", "l_tool");
    assert!(matches!(
        Pr2Arms::from_urdf_str(&no_tool),
        Err(KinematicsError::MissingLink(_))
    ));
    let bad_limit = PR2_ARMS_URDF.replace("lower=\"-2.3213\"", "lower=\"0.5\"");
    assert!(matches!(
        Pr2Arms::from_urdf_str(&bad_limit),
        Err(KinematicsError::BadLimit(_))
    ));
    let a = arms();
    assert!(matches!(
        a.solve_position_ik(
            Side::Left,
            [f64::NAN, 0.0, 0.0],
            &[0.0; 7],
            &IkParams::default()
        ),
        Err(KinematicsError::NonFinite(_))
    ));
}
