//! The PB gradient against finite differences; min lowers and max raises a term.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::model::engine::Params;
use crate::model::rnnpb::RnnpbConfig;

fn setup(seed: u64) -> (Engine, Normalizer, Channels, Vec<Vec<f64>>) {
    let cfg = RnnpbConfig {
        n_state: 2,
        n_command: 2,
        n_pb: 2,
        pre: vec![16, 12],
        lstm: vec![10, 8],
        post: vec![12, 16],
    };
    // Larger weights than PyTorch's default so p visibly moves the output.
    let mut params = Params::init_pytorch(&cfg, seed);
    for v in &mut params.data {
        *v *= 2.0;
    }
    let engine = Engine::new(params);
    let norm = Normalizer {
        mean: vec![0.5, 20.0, 0.3, 0.3],
        std: vec![1.0, 10.0, 0.01, 0.02],
    };
    // x = (theta, f, l0, l1): state (theta, f), commands are lengths.
    let channels = Channels {
        state: vec![0, 1],
        by_cost: [vec![1], vec![2, 3], vec![0]],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
    let window = (0..12)
        .map(|_| {
            vec![
                rng.random_range(-1.0..1.0),
                rng.random_range(5.0..40.0),
                rng.random_range(0.28..0.32),
                rng.random_range(0.26..0.34),
            ]
        })
        .collect();
    (engine, norm, channels, window)
}

/// The paper's settings with term A and a tension term of alpha 1.
fn tension_with_term_a() -> PbSettings {
    PbSettings::paper(
        true,
        vec![StyleTerm {
            cost: StyleCost::Tension,
            alpha: 1.0,
        }],
    )
}

fn total(objective: &mut PbObjective, engine: &Engine, p: &[f64], settings: &PbSettings) -> f64 {
    let ones = vec![1.0; 1 + settings.style.len()];
    objective.evaluate(engine, p, settings, &ones).0.total
}

#[test]
fn gradient_matches_finite_differences_for_every_term() {
    let (engine, norm, channels, window) = setup(1);
    let p = vec![0.3, -0.2];
    for (term_a, style) in [
        (true, vec![]),
        (
            false,
            vec![StyleTerm {
                cost: StyleCost::Tension,
                alpha: 0.7,
            }],
        ),
        (
            false,
            vec![StyleTerm {
                cost: StyleCost::Lvelocity,
                alpha: -1.3,
            }],
        ),
        (
            false,
            vec![StyleTerm {
                cost: StyleCost::Jvelocity,
                alpha: 2.0,
            }],
        ),
        (
            true,
            vec![
                StyleTerm {
                    cost: StyleCost::Tension,
                    alpha: 0.1,
                },
                StyleTerm {
                    cost: StyleCost::Lvelocity,
                    alpha: 0.3,
                },
            ],
        ),
    ] {
        let mut settings = PbSettings::paper(term_a, style.clone());
        settings.lambda_p = 0.05;
        let mut objective = PbObjective::new(&engine, &norm, channels.clone(), &window);
        let ones = vec![1.0; 1 + style.len()];
        let (_, grad) = objective.evaluate(&engine, &p, &settings, &ones);
        let h = 1e-3;
        for j in 0..p.len() {
            let mut plus = p.clone();
            plus[j] += h;
            let mut minus = p.clone();
            minus[j] -= h;
            let num = (total(&mut objective, &engine, &plus, &settings)
                - total(&mut objective, &engine, &minus, &settings))
                / (2.0 * h);
            let tol = 1e-2 * num.abs().max(grad[j].abs()) + 1e-4;
            assert!(
                (grad[j] - num).abs() <= tol,
                "term_a {term_a} style {style:?} dp{j}: analytic {} vs numeric {num}",
                grad[j]
            );
        }
    }
}

fn term_after(cost: StyleCost, alpha: f64) -> (f64, f64) {
    let (engine, norm, channels, window) = setup(2);
    let mut settings = PbSettings::paper(false, vec![StyleTerm { cost, alpha }]);
    settings.iterations = 20;
    settings.lr = 0.05;
    let its = update_offline(
        &engine,
        &norm,
        &channels,
        &window,
        vec![0.0, 0.0],
        &settings,
        |_| {},
    )
    .iterations;
    let first = its[0].terms.style[0].1;
    let mut objective = PbObjective::new(&engine, &norm, channels, &window);
    let ones = [1.0, 1.0];
    let last = objective
        .evaluate(&engine, &its.last().unwrap().p, &settings, &ones)
        .0
        .style[0]
        .1;
    (first, last)
}

#[test]
fn positive_alpha_lowers_and_negative_alpha_raises_each_cost() {
    for cost in StyleCost::ALL {
        let (before, after) = term_after(cost, 1.0);
        assert!(after < before, "{cost:?} min: {before} -> {after}");
        let (before, after) = term_after(cost, -1.0);
        assert!(after > before, "{cost:?} max: {before} -> {after}");
    }
}

#[test]
fn keep_best_iterate_ends_at_the_lowest_loss_of_a_bouncing_update() {
    let (engine, norm, channels, window) = setup(2);
    // A rate far too high for this loss, so momentum carries `p` back and
    // forth past the minimum and the last iterate is not the best.
    let mut settings = PbSettings::paper(
        true,
        vec![StyleTerm {
            cost: StyleCost::Tension,
            alpha: 1.0,
        }],
    );
    settings.lr = 2.0;
    settings.iterations = 12;
    let run = |s: &PbSettings| {
        update_offline(
            &engine,
            &norm,
            &channels,
            &window,
            vec![0.0, 0.0],
            s,
            |_| {},
        )
    };
    let loss_at = |p: &[f64]| {
        let mut objective = PbObjective::new(&engine, &norm, channels.clone(), &window);
        objective
            .evaluate(&engine, p, &settings, &[1.0, 1.0])
            .0
            .total
    };
    let last = run(&settings);
    let mut best_settings = settings.clone();
    best_settings.keep_best_iterate = true;
    let best = run(&best_settings);
    // The same iterations either way; only where the update ends differs.
    assert_eq!(best.iterations, last.iterations);
    assert_eq!(last.p, last.iterations.last().unwrap().p);
    let lowest_before_a_step = best
        .iterations
        .iter()
        .map(|it| it.terms.total)
        .fold(f64::INFINITY, f64::min);
    let best_loss = loss_at(&best.p);
    assert!(best_loss <= lowest_before_a_step + 1e-12);
    assert!(best_loss <= loss_at(&last.p));
    assert!(
        best_loss < loss_at(&last.p),
        "the test's update should bounce: last {} best {best_loss}",
        loss_at(&last.p)
    );
}

#[test]
fn region_keeps_p_inside_and_scaling_normalises_terms() {
    let (engine, norm, channels, window) = setup(3);
    let region = PbRegion::around(&[vec![0.1, 0.0], vec![-0.1, 0.0]], 1.0).unwrap();
    let mut settings = PbSettings::paper(
        true,
        vec![StyleTerm {
            cost: StyleCost::Tension,
            alpha: -50.0,
        }],
    );
    settings.region = Some(region.clone());
    settings.scale_match = true;
    settings.scale_style = true;
    let its = update_offline(
        &engine,
        &norm,
        &channels,
        &window,
        vec![0.0, 0.0],
        &settings,
        |_| {},
    )
    .iterations;
    for it in &its {
        assert!(region.contains(&it.p, 1e-12));
    }
    // With scaling, the first total is weight-relative: 1 (A) + alpha * 1.
    assert!(
        (its[0].terms.total - (1.0 - 50.0)).abs() < 1e-6,
        "{}",
        its[0].terms.total
    );
}

#[test]
fn online_update_waits_for_the_threshold_then_moves_p() {
    let (engine, norm, channels, window) = setup(4);
    let settings = tension_with_term_a();
    let mut online = OnlinePb::new(vec![0.0, 0.0], settings, channels);
    let mut moved = false;
    for (t, x) in window.iter().cycle().take(25).enumerate() {
        let its = online.tick(&engine, &norm, x.clone());
        if t + 1 < 10 {
            assert!(its.is_empty(), "updated at tick {t} before N_thre");
        } else {
            assert_eq!(its.len(), 1);
            moved |= online.p() != [0.0, 0.0];
        }
        assert!(online.buffered() <= 20);
    }
    assert!(moved);
}

#[test]
fn online_update_holds_p_after_its_update_ticks() {
    let (engine, norm, channels, window) = setup(4);
    let settings = tension_with_term_a();
    let mut online = OnlinePb::new(vec![0.0, 0.0], settings, channels);
    online.update_ticks = Some(14);
    let mut held = Vec::new();
    for (t, x) in window.iter().cycle().take(25).enumerate() {
        let its = online.tick(&engine, &norm, x.clone());
        match t + 1 {
            1..=9 => assert!(its.is_empty()),
            10..=14 => assert_eq!(its.len(), 1, "tick {t}"),
            15 => {
                assert!(its.is_empty());
                held = online.p().to_vec();
            }
            _ => {
                assert!(its.is_empty(), "updated at tick {t}");
                assert_eq!(online.p(), held.as_slice());
            }
        }
    }
    assert_ne!(held, vec![0.0, 0.0]);
}

#[test]
fn near_demos_region_projects_onto_the_nearest_ball() {
    let pks = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![3.0, 0.0]];
    let region = PbRegion::near_demos(&pks, 0.5).unwrap();
    // Nearest-neighbour distances 1, 1, 2: median 1, radius 0.5.
    assert_eq!(
        region,
        PbRegion::NearDemos {
            points: pks.clone(),
            radius: 0.5
        }
    );
    let mut p = vec![2.0, 0.0];
    assert!(!region.contains(&p, 0.0));
    region.project(&mut p);
    assert!((p[0] - 1.5).abs() < 1e-12 && p[1].abs() < 1e-12, "{p:?}");
    let mut inside = vec![0.2, 0.1];
    region.project(&mut inside);
    assert_eq!(inside, vec![0.2, 0.1]);
}

#[test]
fn hull_region_keeps_inside_points_and_projects_outside_ones_onto_the_boundary() {
    let square = vec![
        vec![0.0, 0.0],
        vec![1.0, 0.0],
        vec![1.0, 1.0],
        vec![0.0, 1.0],
        vec![0.5, 0.5],
    ];
    let region = PbRegion::hull(&square, 0.0).unwrap();
    let mut inside = vec![0.3, 0.8];
    region.project(&mut inside);
    assert!(
        (inside[0] - 0.3).abs() < 1e-6 && (inside[1] - 0.8).abs() < 1e-6,
        "{inside:?}"
    );
    let mut right = vec![2.0, 0.4];
    region.project(&mut right);
    assert!(
        (right[0] - 1.0).abs() < 1e-6 && (right[1] - 0.4).abs() < 1e-6,
        "{right:?}"
    );
    let mut corner = vec![-1.0, -2.0];
    region.project(&mut corner);
    assert!(
        corner[0].abs() < 1e-6 && corner[1].abs() < 1e-6,
        "{corner:?}"
    );
    assert!(region.contains(&[0.9, 0.1], 1e-6) && !region.contains(&[1.1, 0.1], 1e-6));
    // A margin inflates about the centroid (0.5, 0.5).
    let big = PbRegion::hull(&square, 0.2).unwrap();
    assert!(big.contains(&[1.09, 0.5], 1e-6) && !big.contains(&[1.11, 0.5], 1e-6));
}

#[test]
fn a_reused_objective_gives_what_a_fresh_one_gives() {
    let (engine, norm, channels, window) = setup(5);
    let settings = PbSettings::paper(
        true,
        vec![StyleTerm {
            cost: StyleCost::Lvelocity,
            alpha: 0.5,
        }],
    );
    let ones = [1.0, 1.0];
    let p = [0.1, -0.3];
    let mut reused = PbObjective::new(&engine, &norm, channels.clone(), &window[..4]);
    for len in [7, 12, 5] {
        reused.set_window(&engine, &norm, &window[..len]);
        let mut fresh = PbObjective::new(&engine, &norm, channels.clone(), &window[..len]);
        assert_eq!(reused.steps(), len);
        assert_eq!(
            reused.evaluate(&engine, &p, &settings, &ones),
            fresh.evaluate(&engine, &p, &settings, &ones),
            "window of {len}"
        );
    }
}

/// An offline update that minimises tension from `p0 = (0.1, 0.1)` with the
/// robust settings, on [`setup`]'s network and window.
fn tension_update() -> (
    Engine,
    Normalizer,
    Channels,
    Vec<Vec<f64>>,
    Vec<f64>,
    PbSettings,
) {
    let (engine, norm, channels, window) = setup(2);
    let style = vec![StyleTerm {
        cost: StyleCost::Tension,
        alpha: 1.0,
    }];
    let settings = PbSettings::robust(false, style, None);
    (engine, norm, channels, window, vec![0.1, 0.1], settings)
}

#[test]
fn an_offline_update_stays_at_its_start_unless_the_gain_is_worth_it() {
    let (engine, norm, channels, window, p0, settings) = tension_update();
    let free = update_offline(
        &engine,
        &norm,
        &channels,
        &window,
        p0.clone(),
        &settings,
        |_| {},
    );
    assert!(!free.kept_start);
    assert_ne!(free.p, p0);
    assert_eq!(free.p, free.iterations.last().unwrap().p);
    assert_eq!(free.iterations.len(), settings.iterations);
    let last = free.iterations.last().unwrap().terms.total;
    let gain = 1.0 - last / free.iterations[0].terms.total;
    assert!(gain > 0.0, "{gain}");
    // Asking for more than it gains keeps p where it started...
    let strict = PbSettings {
        min_gain: Some(gain * 2.0 + 0.5),
        ..settings.clone()
    };
    let kept = update_offline(
        &engine,
        &norm,
        &channels,
        &window,
        p0.clone(),
        &strict,
        |_| {},
    );
    assert!(kept.kept_start);
    assert_eq!(kept.p, p0);
    assert_eq!(kept.iterations, free.iterations);
    // ... and asking for less lets it go.
    let lax = PbSettings {
        min_gain: Some(gain / 10.0),
        ..settings
    };
    let went = update_offline(&engine, &norm, &channels, &window, p0, &lax, |_| {});
    assert!(!went.kept_start);
    assert_eq!(went.p, free.p);
}

#[test]
fn the_reach_guard_keeps_the_start_when_the_end_falls_short() {
    let (engine, norm, channels, window, p0, settings) = tension_update();
    let run =
        |s: &PbSettings| update_offline(&engine, &norm, &channels, &window, p0.clone(), s, |_| {});
    let free = run(&settings);
    let (x0, steps) = (&window[0], window.len() - 1);
    let guard = |min_travel: f64| ReachGuard {
        channels: vec![0],
        min_travel,
        travel: Travel::End,
    };
    let end = guard(0.0).travel_of(&engine, &norm, x0, &free.p, steps);
    assert!(end.is_finite() && end > 0.0, "{end}");
    // A guard the end meets changes nothing.
    let met = run(&PbSettings {
        reach: Some(guard(end)),
        ..settings.clone()
    });
    assert!(!met.reach_fallback);
    assert_eq!(met.p, free.p);
    // One it misses keeps the start; the iterations are the same.
    let missed = run(&PbSettings {
        reach: Some(guard(end * (1.0 + 1e-6))),
        ..settings
    });
    assert!(missed.reach_fallback);
    assert_eq!(missed.iterations, free.iterations);
    assert_eq!(missed.p, p0);
}

#[test]
fn the_reach_guard_of_demonstrations_is_their_shortest_travel_less_the_slack() {
    // A demonstration that goes `out` and comes back to `end`.
    let demo = |id: &str, out: f64, end: f64| crate::episode::Episode {
        id: id.into(),
        labels: Default::default(),
        state: vec![vec![0.2, 5.0], vec![0.2 + out, 6.0], vec![0.2 + end, 7.0]],
        command: vec![vec![0.0]; 3],
    };
    let demos = [demo("far", -0.5, -1.0), demo("near", 0.25, 0.5)];
    let g = ReachGuard::from_demos(&demos, &[0], 0.1, Travel::End).unwrap();
    assert_eq!(g.channels, vec![0]);
    assert!((g.min_travel - 0.45).abs() < 1e-12, "{g:?}");
    assert!(ReachGuard::from_demos(&demos, &[], 0.1, Travel::End).is_none());
    let still = [demo("still", 0.0, 0.0)];
    assert!(ReachGuard::from_demos(&still, &[0], 0.1, Travel::End).is_none());
    assert!(ReachGuard::from_demos(&[], &[0], 0.1, Travel::End).is_none());
    // Out and home again: the end is where it began, the farthest point is
    // the excursion.
    let home = [demo("wide", 0.8, 0.0), demo("narrow", -0.6, 0.1)];
    assert!(ReachGuard::from_demos(&home, &[0], 0.0, Travel::End).is_none());
    let g = ReachGuard::from_demos(&home, &[0], 0.0, Travel::Farthest).unwrap();
    assert!((g.min_travel - 0.6).abs() < 1e-12, "{g:?}");
}

/// The velocity costs are taken in the signals' own units (metres and
/// radians per tick), tension in each muscle's z-score: checked against the
/// network's own rollout, converted to physical values outside the update.
#[test]
fn velocity_costs_are_in_physical_units_and_tension_in_z_scores() {
    let (engine, norm, channels, window) = setup(3);
    let p = vec![0.2, -0.1];
    let style = [
        StyleCost::Lvelocity,
        StyleCost::Jvelocity,
        StyleCost::Tension,
    ]
    .map(|cost| StyleTerm { cost, alpha: 1.0 })
    .to_vec();
    let settings = PbSettings::paper(false, style);
    let mut objective = PbObjective::new(&engine, &norm, channels, &window);
    let terms = objective.evaluate(&engine, &p, &settings, &[1.0; 4]).0;
    let n_pred = window.len() - 1;
    let roll = crate::model::rollout::rollout(&engine, &norm, &window[0], &p, n_pred);
    let roll = &roll;
    let velocity = |chans: &[usize]| {
        (1..n_pred)
            .flat_map(|t| {
                chans
                    .iter()
                    .map(move |&c| (roll[t][c] - roll[t - 1][c]).powi(2))
            })
            .sum::<f64>()
            .sqrt()
    };
    let tension_z = roll
        .iter()
        .map(|x| (x[1] / norm.std[1]).powi(2))
        .sum::<f64>()
        .sqrt();
    let want = [velocity(&[2, 3]), velocity(&[0]), tension_z];
    for ((cost, found), want) in terms.style.iter().zip(want) {
        assert!(
            (found - want).abs() <= 1e-4 * want,
            "{cost:?}: {found} vs {want} from the rollout"
        );
    }
}

/// Term A's value at `p` under `settings` (term A on).
fn match_a(objective: &mut PbObjective, engine: &Engine, p: &[f64], settings: &PbSettings) -> f64 {
    let ones = vec![1.0; 1 + settings.style.len()];
    let (terms, _) = objective.evaluate(engine, p, settings, &ones);
    terms.match_a.unwrap_or(f64::NAN)
}

#[test]
fn term_a_leaves_out_the_styled_state_channels_unless_a_command_is_styled() {
    let (engine, norm, channels, window) = setup(4);
    let p = vec![0.2, -0.4];
    let tension = |alpha| StyleTerm {
        cost: StyleCost::Tension,
        alpha,
    };
    let lvelocity = StyleTerm {
        cost: StyleCost::Lvelocity,
        alpha: 0.3,
    };
    let mut objective = PbObjective::new(&engine, &norm, channels.clone(), &window);
    let settings = |style: Vec<StyleTerm>, unstyled: bool| PbSettings {
        match_unstyled: unstyled,
        ..PbSettings::paper(true, style)
    };
    let every_state = match_a(&mut objective, &engine, &p, &settings(vec![], false));
    let mut joint_only = PbObjective::new(
        &engine,
        &norm,
        Channels {
            state: vec![0],
            ..channels.clone()
        },
        &window,
    );
    let theta = match_a(&mut joint_only, &engine, &p, &settings(vec![], false));
    assert!(
        (every_state - theta).abs() > 1e-3 * every_state,
        "the fixture's tension must count in term A ({every_state} vs {theta})"
    );
    // Tension styled: term A is the joint angle's mismatch alone.
    let narrowed = match_a(
        &mut objective,
        &engine,
        &p,
        &settings(vec![tension(0.5)], true),
    );
    assert!(
        (narrowed - theta).abs() <= 1e-9 * theta,
        "{narrowed} vs {theta}"
    );
    // Off, with alpha 0, or with a styled command: every state channel.
    for (style, unstyled) in [
        (vec![tension(0.5)], false),
        (vec![tension(0.0)], true),
        (vec![tension(0.5), lvelocity], true),
    ] {
        let value = match_a(
            &mut objective,
            &engine,
            &p,
            &settings(style.clone(), unstyled),
        );
        assert!(
            (value - every_state).abs() <= 1e-9 * every_state,
            "{style:?} unstyled {unstyled}: {value} vs {every_state}"
        );
    }
    // The narrowed term's gradient against finite differences.
    let s = settings(vec![tension(0.5)], true);
    let ones = vec![1.0; 2];
    let (_, grad) = objective.evaluate(&engine, &p, &s, &ones);
    let h = 1e-3;
    for j in 0..p.len() {
        let (mut plus, mut minus) = (p.clone(), p.clone());
        plus[j] += h;
        minus[j] -= h;
        let num = (total(&mut objective, &engine, &plus, &s)
            - total(&mut objective, &engine, &minus, &s))
            / (2.0 * h);
        let tol = 1e-2 * num.abs().max(grad[j].abs()) + 1e-4;
        assert!((grad[j] - num).abs() <= tol, "dp{j}: {} vs {num}", grad[j]);
    }
}

/// With a whole task's length, a state cost (tension) is taken over the
/// rollout to that length and a velocity cost stays on the window; a task
/// no longer than the window changes nothing, and the gradient of the
/// longer rollout still matches finite differences.
#[test]
fn the_task_length_lengthens_the_state_costs_rollout_only() {
    let (engine, norm, channels, window) = setup(2);
    let mut objective = PbObjective::new(&engine, &norm, channels, &window);
    let p = vec![0.2, 0.1];
    let term = |cost| PbSettings::paper(false, vec![StyleTerm { cost, alpha: 1.0 }]);
    let ones = [1.0, 1.0];
    let mut style_value = |s: &PbSettings| objective.evaluate(&engine, &p, s, &ones).0.style[0].1;
    let with_task = |s: &PbSettings, task_ticks| PbSettings {
        task_ticks,
        ..s.clone()
    };
    let tension = term(StyleCost::Tension);
    let window_only = style_value(&tension);
    // The window has 12 rows: a task of 12 or fewer ticks is the window.
    assert_eq!(style_value(&with_task(&tension, 12)), window_only);
    assert_eq!(style_value(&with_task(&tension, 5)), window_only);
    // A longer task sums more ticks of squared tension.
    assert!(style_value(&with_task(&tension, 18)) > window_only);
    for cost in [StyleCost::Lvelocity, StyleCost::Jvelocity] {
        let velocity = term(cost);
        let v = style_value(&velocity);
        assert_eq!(style_value(&with_task(&velocity, 18)), v, "{cost:?}");
    }
    let long = with_task(&tension, 18);
    let (_, grad) = objective.evaluate(&engine, &p, &long, &ones);
    let h = 1e-3;
    for j in 0..p.len() {
        let (mut plus, mut minus) = (p.clone(), p.clone());
        plus[j] += h;
        minus[j] -= h;
        let num = (total(&mut objective, &engine, &plus, &long)
            - total(&mut objective, &engine, &minus, &long))
            / (2.0 * h);
        let tol = 1e-2 * num.abs().max(grad[j].abs()) + 1e-4;
        assert!((grad[j] - num).abs() <= tol, "dp{j}: {} vs {num}", grad[j]);
    }
}

/// The online update's reach guard: one that every `p` meets changes
/// nothing, one that none meets refuses every step and `p` stays where it
/// started.
#[test]
fn the_online_reach_guard_refuses_steps_that_fall_short() {
    let (engine, norm, channels, window) = setup(4);
    let settings = tension_with_term_a();
    let run = |reach: Option<ReachGuard>| {
        let settings = PbSettings {
            reach,
            task_ticks: 16,
            ..settings.clone()
        };
        let mut online = OnlinePb::new(vec![0.0, 0.0], settings, channels.clone());
        let mut trail = Vec::new();
        for x in window.iter().cycle().take(20) {
            for it in online.tick(&engine, &norm, x.clone()) {
                assert_eq!(it.p.as_slice(), online.p());
                trail.push(it.p);
            }
        }
        (trail, online.refused_steps)
    };
    let guard = |min_travel: f64| ReachGuard {
        channels: vec![0],
        min_travel,
        travel: Travel::Farthest,
    };
    let (free, none_refused) = run(None);
    assert_eq!(none_refused, 0);
    assert!(free.iter().any(|p| p != &[0.0, 0.0]));
    let (met, refused) = run(Some(guard(0.0)));
    assert_eq!((met, refused), (free.clone(), 0));
    let (held, refused) = run(Some(guard(f64::INFINITY)));
    assert_eq!(refused, free.len());
    assert!(held.iter().all(|p| p == &[0.0, 0.0]), "{held:?}");
}
