use super::chain::{Chain, LinkSpec};
use super::*;

fn link(name: &str, origin: [f64; 3], axis: [f64; 3], mass: f64, com: [f64; 3]) -> LinkSpec {
    LinkSpec {
        name: name.into(),
        origin_m: origin,
        axis,
        mass_kg: mass,
        com_m: com,
        inertia_kgm2: [0.002, 0.002, 0.001],
        armature_kgm2: 0.005,
    }
}

fn muscle(name: &str, g: Vec<f64>) -> MuscleSpec {
    MuscleSpec {
        name: name.into(),
        l0_m: 0.3,
        friction_lever_m: g.iter().map(|v: &f64| v.abs()).collect(),
        moment_arm_m: g,
    }
}

/// Two joints (shoulder and elbow about y), two antagonist pairs and one
/// biarticular muscle.
fn two_joint(gravity: f64) -> BodyParams {
    BodyParams {
        chain: Chain::new(
            vec![
                link(
                    "shoulder",
                    [0.0; 3],
                    [0.0, 1.0, 0.0],
                    1.5,
                    [0.0, 0.0, -0.14],
                ),
                link(
                    "elbow",
                    [0.0, 0.0, -0.28],
                    [0.0, 1.0, 0.0],
                    1.0,
                    [0.0, 0.0, -0.12],
                ),
            ],
            [0.0, 0.0, -gravity],
        ),
        muscles: vec![
            muscle("flexor", vec![0.03, 0.0]),
            muscle("extensor", vec![-0.03, 0.0]),
            muscle("elbow_flexor", vec![0.0, 0.025]),
            muscle("elbow_extensor", vec![0.0, -0.025]),
            muscle("biarticular", vec![0.02, 0.02]),
        ],
        k1_n_per_m: 2.0e4,
        k2_n_per_m2: 4.0e6,
        muscle_friction: 0.3,
        friction_smoothing_rad_per_s: 0.05,
        joint_viscous_nms: vec![0.05, 0.05],
        joint_limits_rad: vec![[-1.0, 2.5], [0.0, 2.4]],
        stop_stiffness_nm_per_rad: 200.0,
        stop_damping_nms: 2.0,
        dt_s: 1e-3,
    }
}

/// The lengths that stretch every muscle by the same `stretch` at `q`.
fn lengths_at(params: &BodyParams, q: &[f64], stretch: f64) -> Vec<f64> {
    params
        .muscles
        .iter()
        .map(|m| {
            m.l0_m
                - m.moment_arm_m
                    .iter()
                    .zip(q)
                    .map(|(g, q)| g * q)
                    .sum::<f64>()
                - stretch
        })
        .collect()
}

#[test]
fn the_elastic_law_and_its_inverse_agree() {
    for f in [0.5, 10.0, 250.0, 2000.0] {
        let d = elastic_stretch_m(2.0e4, 4.0e6, f);
        assert!((elastic_tension_n(2.0e4, 4.0e6, d) - f).abs() < 1e-9 * f);
        let linear = elastic_stretch_m(2.0e4, 0.0, f);
        assert!((linear - f / 2.0e4).abs() < 1e-15);
    }
    assert_eq!(elastic_tension_n(2.0e4, 4.0e6, -0.001), 0.0);
    assert_eq!(elastic_stretch_m(2.0e4, 4.0e6, -3.0), 0.0);
}

#[test]
fn the_first_substep_follows_g_transpose_f() {
    // From rest without gravity, one substep's velocity is
    // M^-1 G^T f dt: the biarticular muscle alone turns both joints.
    let params = two_joint(0.0);
    let mut body = MusculoBody::new(params.clone());
    let mut l_ref: Vec<f64> = params.muscles.iter().map(|m| m.l0_m).collect();
    l_ref[4] -= 0.004;
    body.set_l_ref(&l_ref);
    let f = body.tensions_n();
    assert_eq!(&f[..4], &[0.0; 4]);
    let f4 = 2.0e4 * 0.004 + 4.0e6 * 0.004 * 0.004;
    assert!((f[4] - f4).abs() < 1e-9);
    let tau = [0.02 * f4, 0.02 * f4];
    let mut scratch = params.chain.scratch();
    let (mut m, mut b) = (vec![0.0; 4], vec![0.0; 2]);
    params
        .chain
        .mass_and_bias(&[0.0, 0.0], &[0.0, 0.0], &mut scratch, &mut m, &mut b);
    let mut acc = tau.to_vec();
    assert!(chain::solve_spd(&mut m, &mut acc, 2));
    body.step_n(1);
    assert!(acc.iter().all(|a| a.abs() > 1.0), "{acc:?}");
    for (qd, a) in body.qd_rad_s().iter().zip(&acc) {
        assert!((qd - a * 1e-3).abs() < 1e-12);
    }
}

#[test]
fn equal_stretch_holds_a_posture_without_gravity_and_sags_with_it() {
    let target = [0.6, 1.0];
    for (gravity, still) in [(0.0, true), (9.81, false)] {
        let params = two_joint(gravity);
        let mut body = MusculoBody::new(params.clone());
        body.set_state(&target, &[0.0, 0.0]);
        // Antagonists at equal stretch cancel; the biarticular one is slack.
        let mut l_ref = lengths_at(&params, &target, 0.003);
        l_ref[4] += 0.01;
        body.set_l_ref(&l_ref);
        body.step_n(3000);
        let moved = (body.q_rad()[0] - target[0]).abs() + (body.q_rad()[1] - target[1]).abs();
        if still {
            assert!(moved < 1e-9, "moved {moved}");
        } else {
            assert!(moved > 0.01, "gravity moved the arm only {moved} rad");
            // It comes to rest where the muscles carry the weight.
            let before = body.q_rad().to_vec();
            body.step_n(1000);
            let drift: f64 = before
                .iter()
                .zip(body.q_rad())
                .map(|(a, b)| (a - b).abs())
                .sum();
            assert!(drift < 1e-3, "still moving: {drift}");
        }
    }
}

#[test]
fn a_joint_stop_holds_against_a_strong_muscle() {
    let params = two_joint(0.0);
    let mut body = MusculoBody::new(params.clone());
    // The elbow flexor pulls hard towards positive angles past the 2.4 rad stop.
    let mut l_ref = lengths_at(&params, &[0.0, 0.0], 0.0);
    l_ref[2] = params.muscles[2].l0_m - 0.025 * 2.4 - 0.004;
    l_ref[3] += 1.0;
    body.set_l_ref(&l_ref);
    body.step_n(4000);
    let elbow = body.q_rad()[1];
    let torque = 0.025 * elastic_tension_n(2.0e4, 4.0e6, 0.004);
    assert!(elbow > 2.4, "{elbow}");
    assert!(
        elbow < 2.4 + 1.5 * torque / 200.0,
        "the stop gave way: {elbow}"
    );
}

#[test]
fn check_names_the_muscle_with_the_wrong_number_of_moment_arms() {
    let mut params = two_joint(9.81);
    params.muscles[1].moment_arm_m.push(0.01);
    let err = params.check().unwrap_err();
    assert!(
        err.contains("extensor") && err.contains("expected 2"),
        "{err}"
    );
    let mut params = two_joint(9.81);
    params.joint_limits_rad[0] = [1.0, 1.0];
    assert!(params.check().is_err());
    assert!(two_joint(9.81).check().is_ok());
}
