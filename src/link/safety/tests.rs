use std::path::Path;

use super::*;
use proptest::prelude::*;

/// Three command channels: rate limited, range only, rate limited and wide.
fn profile() -> RobotProfile {
    let text = r#"
format_version = 1
name = "safety-test"
control_rate_hz = 100.0
pb_dim = 1
state_timeout_s = 0.05
[[signals]]
name = "q"
kind = "joint_angle"
unit = "rad"
role = "state"
min = -10.0
max = 10.0
[[signals]]
name = "a"
kind = "joint_angle"
unit = "rad"
role = "command"
min = -1.0
max = 1.0
max_delta_per_tick = 0.1
[[signals]]
name = "b"
kind = "muscle_length"
unit = "m"
role = "command"
min = 0.2
max = 0.4
[[signals]]
name = "c"
kind = "joint_angle"
unit = "rad"
role = "command"
min = -100.0
max = 100.0
max_delta_per_tick = 5.0
"#;
    RobotProfile::from_toml_str(text, Path::new("test:safety")).unwrap()
}

fn filter() -> SafetyFilter {
    SafetyFilter::new(&profile()).unwrap()
}

const FRESH: Option<f64> = Some(0.01);

#[test]
fn limits_come_from_the_command_signals() {
    let f = filter();
    let names: Vec<_> = f.limits().iter().map(|l| l.name.as_str()).collect();
    assert_eq!(names, ["a", "b", "c"]);
    assert_eq!(f.limits()[0].max_delta_per_tick, Some(0.1));
    assert_eq!(f.limits()[1].max_delta_per_tick, None);
    assert_eq!(f.state_timeout_s(), 0.05);
    assert_eq!(f.counts().channels.len(), 3);
    assert_eq!(f.counts().channels[2].name, "c");
}

#[test]
fn builtin_tendon_profile_builds_a_filter() {
    let p = crate::robots::profile("tendon-1dof").unwrap();
    let mut f = SafetyFilter::new(&p).unwrap();
    let out = f.filter(&[0.3, 0.3, 0.3], Some(0.1)).unwrap();
    assert_eq!(out.command, [0.3, 0.3, 0.3]);
    assert!(out.clamps.is_empty());
}

#[test]
fn a_command_within_limits_passes_unchanged() {
    let mut f = filter();
    let out = f.filter(&[0.5, 0.3, -20.0], FRESH).unwrap();
    assert_eq!(out.command, [0.5, 0.3, -20.0]);
    assert!(out.clamps.is_empty());
    assert_eq!(f.reference(), Some(&[0.5, 0.3, -20.0][..]));
    assert_eq!(f.counts().passed, 1);
}

#[test]
fn without_a_reference_only_the_range_applies() {
    let mut f = filter();
    let out = f.filter(&[5.0, 0.0, -1000.0], FRESH).unwrap();
    assert_eq!(out.command, [1.0, 0.2, -100.0]);
    assert_eq!(out.clamps.len(), 3);
    assert!(out.clamps.iter().all(|c| c.range && !c.rate));
    assert_eq!(
        out.clamps[0],
        Clamp {
            channel: 0,
            requested: 5.0,
            sent: 1.0,
            range: true,
            rate: false
        }
    );
    assert_eq!(f.counts().clamped_range, 1);
    assert_eq!(f.counts().clamped_rate, 0);
    assert!(f.counts().channels.iter().all(|c| c.clamped_range == 1));
}

#[test]
fn the_change_per_tick_is_limited_against_the_last_command_sent() {
    let mut f = filter();
    f.filter(&[0.0, 0.3, 0.0], FRESH).unwrap();
    let out = f.filter(&[0.5, 0.4, 50.0], FRESH).unwrap();
    assert_eq!(out.command, [0.1, 0.4, 5.0], "b has no rate limit");
    assert_eq!(out.clamps.len(), 2);
    assert!(out.clamps.iter().all(|c| c.rate && !c.range));
    // The limit walks from what was sent, not from what was asked.
    let out = f.filter(&[0.5, 0.4, 50.0], FRESH).unwrap();
    assert_eq!(out.command[0], 0.2);
    assert_eq!(out.command[2], 10.0);
    assert_eq!(f.counts().clamped_rate, 2);
    assert_eq!(f.counts().channels[0].clamped_rate, 2);
    assert_eq!(f.counts().channels[1].clamped_rate, 0);
}

#[test]
fn range_and_rate_both_reported_when_both_bite() {
    let mut f = filter();
    f.set_reference(&[0.5, 0.3, 0.0]).unwrap();
    let out = f.filter(&[3.0, 0.3, 0.0], FRESH).unwrap();
    assert!((out.command[0] - 0.6).abs() < 1e-15);
    assert_eq!(out.clamps.len(), 1);
    assert!(out.clamps[0].range && out.clamps[0].rate);
}

#[test]
fn set_reference_sets_the_start_of_the_rate_limit() {
    let mut f = filter();
    f.set_reference(&[-1.0, 0.2, 100.0]).unwrap();
    let out = f.filter(&[1.0, 0.4, -100.0], FRESH).unwrap();
    assert!((out.command[0] - -0.9).abs() < 1e-15);
    assert_eq!(out.command[1], 0.4);
    assert_eq!(out.command[2], 95.0);
    assert_eq!(
        f.set_reference(&[0.0]),
        Err(SafetyError::BadReference(Refusal::Width {
            expected: 3,
            got: 1
        }))
    );
    assert!(matches!(
        f.set_reference(&[0.0, f64::NAN, 0.0]),
        Err(SafetyError::BadReference(Refusal::NonFinite {
            channel: 1,
            ..
        }))
    ));
    f.clear_reference();
    assert_eq!(f.reference(), None);
    assert_eq!(
        f.filter(&[1.0, 0.4, -100.0], FRESH).unwrap().command,
        [1.0, 0.4, -100.0]
    );
}

#[test]
fn a_reference_far_outside_the_range_yields_to_the_range() {
    let mut f = filter();
    f.set_reference(&[3.0, 0.3, 0.0]).unwrap();
    let out = f.filter(&[-1.0, 0.3, 0.0], FRESH).unwrap();
    assert_eq!(out.command[0], 1.0, "the range bound nearest the reference");
    // Close to the range: within both.
    f.set_reference(&[1.05, 0.3, 0.0]).unwrap();
    let out = f.filter(&[0.0, 0.3, 0.0], FRESH).unwrap();
    assert!((out.command[0] - 0.95).abs() < 1e-12);
}

#[test]
fn non_finite_and_wrong_width_commands_are_refused() {
    let mut f = filter();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let err = f.filter(&[0.0, bad, 0.0], FRESH).unwrap_err();
        assert!(
            matches!(err, Refusal::NonFinite { channel: 1, .. }),
            "{err:?}"
        );
    }
    assert_eq!(
        f.filter(&[0.0, 0.3], FRESH),
        Err(Refusal::Width {
            expected: 3,
            got: 2
        })
    );
    assert_eq!(f.reference(), None, "nothing left the filter");
    let c = f.counts();
    assert_eq!((c.refused_non_finite, c.refused_width, c.passed), (3, 1, 0));
}

#[test]
fn stale_or_missing_state_refuses() {
    let mut f = filter();
    for age in [
        None,
        Some(0.051),
        Some(f64::NAN),
        Some(-0.001),
        Some(f64::INFINITY),
    ] {
        let err = f.filter(&[0.0, 0.3, 0.0], age).unwrap_err();
        assert!(matches!(err, Refusal::Stale { .. }), "{age:?}: {err:?}");
    }
    assert_eq!(f.counts().refused_stale, 5);
    assert!(
        f.filter(&[0.0, 0.3, 0.0], Some(0.05)).is_ok(),
        "exactly the timeout is fresh"
    );
    assert!(f.filter(&[0.0, 0.3, 0.0], Some(0.0)).is_ok());
    let msg = f.filter(&[0.0, 0.3, 0.0], None).unwrap_err().to_string();
    assert!(msg.contains("no robot state"), "{msg}");
}

#[test]
fn the_estop_latches_until_reset() {
    let mut f = filter();
    f.filter(&[0.0, 0.3, 0.0], FRESH).unwrap();
    f.estop();
    assert!(f.is_estopped());
    for _ in 0..3 {
        assert_eq!(f.filter(&[0.0, 0.3, 0.0], FRESH), Err(Refusal::EStop));
    }
    // Precedence: a latched e-stop is the reason even for a bad command.
    assert_eq!(f.filter(&[f64::NAN], None), Err(Refusal::EStop));
    f.reset_estop();
    assert!(!f.is_estopped());
    // The reference survives the e-stop: still rate limited.
    let out = f.filter(&[1.0, 0.3, 0.0], FRESH).unwrap();
    assert_eq!(out.command[0], 0.1);
    assert_eq!(f.counts().refused_estop, 4);
    assert_eq!(f.counts().total(), 6);
}

#[test]
fn counts_serialize_for_display() {
    let mut f = filter();
    f.filter(&[5.0, 0.3, 0.0], FRESH).unwrap();
    let json = serde_json::to_value(f.counts()).unwrap();
    assert_eq!(json["passed"], 1);
    assert_eq!(json["clamped_range"], 1);
    assert_eq!(json["channels"][0]["name"], "a");
    assert_eq!(json["channels"][0]["clamped_range"], 1);
}

#[test]
fn profiles_with_unenforceable_limits_are_rejected() {
    let mut p = profile();
    p.signals[1].max_delta_per_tick = Some(f64::NAN);
    assert!(matches!(
        SafetyFilter::new(&p),
        Err(SafetyError::InvalidLimit { ref channel, .. }) if channel == "a"
    ));
    let mut p = profile();
    p.signals[2].min = 1.0;
    assert!(matches!(
        SafetyFilter::new(&p),
        Err(SafetyError::InvalidLimit { .. })
    ));
    let mut p = profile();
    p.state_timeout_s = 0.0;
    assert_eq!(
        SafetyFilter::new(&p).unwrap_err(),
        SafetyError::InvalidTimeout(0.0)
    );
}

// --- properties ------------------------------------------------------------

#[derive(Debug, Clone)]
enum Op {
    Filter(Vec<f64>, Option<f64>),
    EStop,
    Reset,
    SetReference(Vec<f64>),
    ClearReference,
}

/// Values a command producer could emit, sane or not.
fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -2.0f64..2.0,
        2 => -200.0f64..200.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(f64::MAX),
        1 => Just(-f64::MAX),
        1 => any::<f64>(),
    ]
}

fn op() -> impl Strategy<Value = Op> {
    let width = prop_oneof![8 => Just(3usize), 1 => 0usize..6];
    let command = width.prop_flat_map(|n| prop::collection::vec(value(), n));
    let age = prop_oneof![
        6 => (0.0f64..0.06).prop_map(Some),
        1 => Just(None),
        1 => Just(Some(f64::NAN)),
        1 => (-1.0f64..1.0).prop_map(Some),
    ];
    prop_oneof![
        20 => (command.clone(), age).prop_map(|(c, a)| Op::Filter(c, a)),
        1 => Just(Op::EStop),
        2 => Just(Op::Reset),
        1 => command.prop_map(Op::SetReference),
        1 => Just(Op::ClearReference),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn whatever_comes_in_what_leaves_is_safe(ops in prop::collection::vec(op(), 0..80)) {
        let mut f = filter();
        let limits = f.limits().to_vec();
        let timeout = f.state_timeout_s();
        // The model: what the filter must be holding against.
        let mut latched = false;
        let mut reference: Option<Vec<f64>> = None;
        let mut calls = 0u64;
        let mut refused = 0u64;
        for op in ops {
            match op {
                Op::EStop => { f.estop(); latched = true; }
                Op::Reset => { f.reset_estop(); latched = false; }
                Op::ClearReference => { f.clear_reference(); reference = None; }
                Op::SetReference(r) => {
                    let ok = r.len() == 3 && r.iter().all(|v| v.is_finite());
                    prop_assert_eq!(f.set_reference(&r).is_ok(), ok);
                    if ok { reference = Some(r); }
                }
                Op::Filter(cmd, age) => {
                    calls += 1;
                    let fresh = matches!(age, Some(a) if (0.0..=timeout).contains(&a));
                    match f.filter(&cmd, age) {
                        Err(_) => refused += 1,
                        Ok(out) => {
                            prop_assert!(!latched, "left while the e-stop was latched");
                            prop_assert!(fresh, "left with a stale state: {:?}", age);
                            prop_assert_eq!(cmd.len(), 3);
                            prop_assert!(cmd.iter().all(|v| v.is_finite()));
                            prop_assert_eq!(out.command.len(), 3);
                            for (i, (&u, lim)) in out.command.iter().zip(&limits).enumerate() {
                                prop_assert!(u.is_finite());
                                prop_assert!(lim.min <= u && u <= lim.max, "ch {} = {}", i, u);
                                let r = reference.as_ref().map(|r| r[i]);
                                if let (Some(r), Some(d)) = (r, lim.max_delta_per_tick) {
                                    // A reference set outside the range: the range wins.
                                    let reachable = r >= lim.min - d && r <= lim.max + d;
                                    if reachable {
                                        prop_assert!((u - r).abs() <= d * (1.0 + 1e-12) + 1e-12,
                                            "ch {} moved {} -> {} (limit {})", i, r, u, d);
                                    }
                                }
                                // Clear of the rate bound by a margin: at the bound itself
                                // `r - d` and `cmd - r` round differently.
                                let allowed = lim.min <= cmd[i] && cmd[i] <= lim.max
                                    && match (r, lim.max_delta_per_tick) {
                                        (Some(r), Some(d)) => (cmd[i] - r).abs() <= d * (1.0 - 1e-9),
                                        _ => true,
                                    };
                                if allowed {
                                    prop_assert_eq!(u, cmd[i], "ch {} changed though allowed", i);
                                }
                                let clamped = out.clamps.iter().any(|c| c.channel == i);
                                prop_assert_eq!(clamped, u != cmd[i]);
                            }
                            reference = Some(out.command);
                        }
                    }
                }
            }
        }
        let c = f.counts();
        prop_assert_eq!(c.total(), calls);
        prop_assert_eq!(c.refused(), refused);
        prop_assert_eq!(c.passed, calls - refused);
        prop_assert!(c.clamped_range <= c.passed && c.clamped_rate <= c.passed);
        let per_ch_range: u64 = c.channels.iter().map(|ch| ch.clamped_range).sum();
        let per_ch_rate: u64 = c.channels.iter().map(|ch| ch.clamped_rate).sum();
        prop_assert!(c.clamped_range <= per_ch_range && per_ch_range <= 3 * c.clamped_range);
        prop_assert!(c.clamped_rate <= per_ch_rate && per_ch_rate <= 3 * c.clamped_rate);
        prop_assert_eq!(c.channels[1].clamped_rate, 0, "b has no rate limit");
    }
}
