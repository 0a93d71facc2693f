use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::sim::musashi::robot::MusashiSetup;

fn solver() -> ChainIk {
    let profile = crate::robots::profile("musashilarm").unwrap();
    let setup = MusashiSetup::from_profile(&profile).unwrap();
    let body = &setup.params.body;
    let n = body.n_joints();
    ChainIk::new(
        body.chain.clone(),
        setup.params.hand_m,
        body.joint_limits_rad.clone(),
        IkSettings {
            orientation_weight_m_per_rad: 0.0,
            damping_m: 0.01,
            max_iterations: 200,
            tolerance_m: 1e-3,
            tolerance_rad: 0.02,
            max_iteration_step_rad: 0.2,
            max_solve_step_rad: 10.0,
            nullspace_gain: 0.0,
            rest_rad: vec![0.0; n],
        },
    )
}

fn random_posture(ik: &ChainIk, rng: &mut ChaCha8Rng) -> Vec<f64> {
    ik.limits_rad
        .iter()
        .map(|[lo, hi]| {
            // Away from the limits, where a target is surely reachable.
            let margin = 0.15 * (hi - lo);
            rng.random_range(lo + margin..hi - margin)
        })
        .collect()
}

fn within_limits(ik: &ChainIk, q: &[f64]) -> bool {
    q.iter()
        .zip(&ik.limits_rad)
        .all(|(q, [lo, hi])| q.is_finite() && *lo <= *q && *q <= *hi)
}

#[test]
fn reachable_targets_are_reached_within_5_mm_from_a_nearby_seed() {
    let ik = solver();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for case in 0..200 {
        let q_true = random_posture(&ik, &mut rng);
        let target = ik.hand_pose(&q_true).position_m;
        let seed: Vec<f64> = q_true
            .iter()
            .map(|q| q + rng.random_range(-0.3..0.3))
            .collect();
        let sol = ik.solve(
            &IkTarget {
                position_m: target.into(),
                rotation: None,
            },
            &seed,
        );
        assert!(
            within_limits(&ik, &sol.q_rad),
            "case {case}: {:?}",
            sol.q_rad
        );
        assert!(sol.reached, "case {case}: {} m", sol.position_error_m);
        let got = ik.hand_pose(&sol.q_rad).position_m;
        assert!((got - target).norm() < 5e-3, "case {case}");
    }
}

#[test]
fn a_pose_with_orientation_is_reached_in_both() {
    let mut ik = solver();
    ik.settings.orientation_weight_m_per_rad = 0.1;
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut reached = 0;
    for _ in 0..100 {
        let q_true = random_posture(&ik, &mut rng);
        let pose = ik.hand_pose(&q_true);
        let seed: Vec<f64> = q_true
            .iter()
            .map(|q| q + rng.random_range(-0.2..0.2))
            .collect();
        let sol = ik.solve(&IkTarget::pose(pose.position_m, &pose.rotation), &seed);
        assert!(within_limits(&ik, &sol.q_rad));
        if sol.reached {
            reached += 1;
            assert!(sol.position_error_m < 5e-3 && sol.orientation_error_rad < 0.02);
        }
    }
    // Near a limit a 7-joint arm may stall; nearly all are reached.
    assert!(reached >= 95, "reached {reached} of 100");
}

#[test]
fn an_unreachable_target_gives_the_closest_pose_inside_the_limits() {
    let ik = solver();
    let seed = vec![0.3, 0.2, 0.0, 0.8, 0.0, 0.0, 0.0];
    let far = [1.5, 0.4, 0.2];
    let sol = ik.solve(
        &IkTarget {
            position_m: far,
            rotation: None,
        },
        &seed,
    );
    assert!(!sol.reached);
    assert!(within_limits(&ik, &sol.q_rad));
    // The arm stretches towards it: the hand is about a reach from the shoulder.
    let hand = ik.hand_pose(&sol.q_rad).position_m;
    let reach = 0.28 + 0.25 + 0.09;
    assert!((hand.norm() - reach).abs() < 0.02, "{}", hand.norm());
    let to_target = Vector3::from(far).normalize();
    assert!(hand.normalize().dot(&to_target) > 0.99);
    assert!((sol.position_error_m - (Vector3::from(far).norm() - reach)).abs() < 0.02);
}

#[test]
fn one_solve_moves_no_joint_more_than_its_bound() {
    let mut ik = solver();
    ik.settings.max_solve_step_rad = 0.05;
    let seed = vec![0.3, 0.2, 0.0, 0.8, 0.0, 0.0, 0.0];
    let target = ik
        .hand_pose(&[1.2, 0.6, 0.3, 1.4, 0.2, 0.2, 0.0])
        .position_m;
    let mut q = seed.clone();
    let mut solves = 0;
    loop {
        let sol = ik.solve(
            &IkTarget {
                position_m: target.into(),
                rotation: None,
            },
            &q,
        );
        let change = sol
            .q_rad
            .iter()
            .zip(&q)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(change <= 0.05 + 1e-12, "{change}");
        q = sol.q_rad;
        solves += 1;
        if sol.reached {
            break;
        }
        assert!(
            sol.step_limited || solves < 3,
            "stuck short without the bound"
        );
        assert!(solves < 100, "never got there");
    }
    assert!(solves > 3, "the bound should have taken several solves");
}

#[test]
fn the_null_space_pull_reaches_the_same_target_nearer_the_rest_posture() {
    let mut ik = solver();
    let q0 = vec![0.6, 0.3, 0.4, 1.0, 0.5, 0.2, 0.1];
    let target = ik.hand_pose(&q0).position_m + Vector3::new(0.05, -0.03, 0.04);
    let rest = vec![0.6, 0.3, 0.0, 1.0, 0.0, 0.0, 0.0];
    ik.settings.rest_rad = rest.clone();
    ik.settings.tolerance_m = 1e-4;
    let dist = |q: &[f64]| -> f64 {
        q.iter()
            .zip(&rest)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
    };
    let mut solve = |gain: f64| {
        ik.settings.nullspace_gain = gain;
        ik.solve(
            &IkTarget {
                position_m: target.into(),
                rotation: None,
            },
            &q0,
        )
    };
    let (free, pulled) = (solve(0.0), solve(0.05));
    assert!(free.reached && pulled.reached, "{free:?} {pulled:?}");
    assert!(
        dist(&pulled.q_rad) < 0.9 * dist(&free.q_rad),
        "{} vs {}",
        dist(&pulled.q_rad),
        dist(&free.q_rad)
    );
}
