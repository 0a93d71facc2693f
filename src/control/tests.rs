use super::*;
use crate::model::engine::Params;
use crate::model::rnnpb::RnnpbConfig;

#[test]
fn policy_steps_equal_a_teacher_forced_sequence() {
    let cfg = RnnpbConfig {
        n_state: 2,
        n_command: 1,
        n_pb: 2,
        pre: vec![8],
        lstm: vec![6, 5],
        post: vec![7],
    };
    let engine = Engine::new(Params::init_pytorch(&cfg, 4));
    let norm = Normalizer {
        mean: vec![0.0, 1.0, -1.0],
        std: vec![1.0, 2.0, 0.5],
    };
    let p = [0.2, -0.4];
    let xs: Vec<Vec<f64>> = (0..7)
        .map(|t| {
            vec![
                (t as f64 * 0.3).sin(),
                1.0 + t as f64 * 0.1,
                -1.0 + (t as f64).cos() * 0.2,
            ]
        })
        .collect();
    let mut policy = Policy::new(&engine, norm.clone());
    let stepped: Vec<Vec<f64>> = xs.iter().map(|x| policy.step(&engine, x, &p)).collect();
    let mut ws = engine.workspace(1, xs.len());
    let n_in = cfg.n_in();
    for (t, x) in xs.iter().enumerate() {
        norm.to_z(x, &mut ws.x0[t * n_in..t * n_in + 3]);
        ws.x0[t * n_in + 3] = p[0] as f32;
        ws.x0[t * n_in + 4] = p[1] as f32;
    }
    engine.forward_seq(&mut ws, xs.len());
    for (t, want) in stepped.iter().enumerate() {
        let got = norm.from_z(&ws.output()[t * 3..t * 3 + 3]);
        for c in 0..3 {
            assert!(
                (got[c] - want[c]).abs() < 1e-5,
                "t{t} c{c}: {} vs {}",
                got[c],
                want[c]
            );
        }
    }
}

mod loop_tests {
    use crate::control::*;
    use crate::model::engine::Params;
    use crate::model::pb::{Channels, PbSettings, StyleCost, StyleTerm};
    use crate::model::rnnpb::RnnpbConfig;
    use crate::sim::lockstep::LockstepLink;
    use crate::sim::tendon::{body_image, TendonArm, TendonParams};

    #[test]
    fn closed_loop_records_every_tick_and_updates_p_online_after_the_threshold() {
        let cfg = RnnpbConfig {
            n_state: 4,
            n_command: 3,
            n_pb: 2,
            pre: vec![16],
            lstm: vec![8],
            post: vec![16],
        };
        let engine = Engine::new(Params::init_pytorch(&cfg, 2));
        let norm = Normalizer {
            mean: vec![-0.8, 100.0, 100.0, 100.0, 0.3, 0.3, 0.3],
            std: vec![0.5, 50.0, 50.0, 50.0, 0.01, 0.01, 0.01],
        };
        let params = TendonParams::default();
        let mut link = LockstepLink::new(
            TendonArm::new(params.clone(), Some(1)),
            3,
            params.control_period_s,
        );
        let channels = Channels {
            state: vec![0, 1, 2, 3],
            by_cost: [vec![1, 2, 3], vec![4, 5, 6], vec![0]],
        };
        let mut online = OnlinePb::new(
            vec![0.0, 0.0],
            PbSettings::paper(
                true,
                vec![StyleTerm {
                    cost: StyleCost::Tension,
                    alpha: 0.1,
                }],
            ),
            channels,
        );
        let settings = RunSettings {
            steps: 25,
            settle_ticks: 10,
            start_command: body_image(&params, 0.0, 10.0).to_vec(),
            state_timeout_s: 1.0,
        };
        let profile = crate::robots::profile("tendon-1dof").unwrap();
        let mut filter = crate::link::safety::SafetyFilter::new(&profile).unwrap();
        let rec = run_closed_loop(
            &mut link,
            &mut filter,
            &engine,
            &norm,
            &[0.0, 0.0],
            Some(&mut online),
            &settings,
        )
        .unwrap();
        assert_eq!(rec.episode.len(), 25);
        assert_eq!(rec.p_trail.len(), 25);
        assert_eq!(rec.episode.command[0], settings.start_command);
        // N_thre = 10: the first update happens at the 10th tick, one per tick after.
        assert_eq!(rec.pb_iterations.len(), 25 - 9);
        assert!(rec.p_trail[..10].iter().all(|p| p == &vec![0.0, 0.0]));
        assert_ne!(rec.p_trail[24], vec![0.0, 0.0]);
    }
}
