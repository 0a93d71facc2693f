use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;

use super::*;

/// One state and one command channel: a sine and a cosine of amplitude `amp`.
fn episode(id: &str, amp: f64) -> Episode {
    let ticks = 30;
    Episode {
        id: id.to_string(),
        labels: BTreeMap::new(),
        state: (0..ticks)
            .map(|t| vec![amp * (t as f64 * 0.3).sin()])
            .collect(),
        command: (0..ticks)
            .map(|t| vec![amp * (t as f64 * 0.3).cos()])
            .collect(),
    }
}

fn config(epochs: usize) -> TrainConfig {
    TrainConfig {
        epochs,
        seed: 1,
        pb_dim: 2,
        threads: Some(1),
        // Clean inputs: the tests compare loss levels exactly, and with the
        // default noise the warm run below met its target (the
        // checkpoint's best, noisy, loss) within its first 10 epochs.
        input_noise_z: 0.0,
        ..TrainConfig::default()
    }
}

fn trained(episodes: &[Episode], epochs: usize) -> Checkpoint {
    let mut t = Trainer::new(episodes, 1, config(epochs));
    assert!(t.run(&AtomicBool::new(false), |_, _| true));
    t.to_checkpoint(episodes, "test", "hash", &[0], 0.0)
}

fn p_of(ckpt: &Checkpoint, id: &str) -> Vec<f32> {
    let e = ckpt.meta.pb.iter().find(|e| e.episode_id == id).unwrap();
    e.p.iter().map(|&v| v as f32).collect()
}

/// The loss on `episodes` of `params` with the `p_k` of `pb_by_id`.
fn loss_on(
    episodes: &[Episode],
    params: &crate::model::engine::Params,
    pb: Vec<f32>,
    norm: &crate::model::norm::Normalizer,
) -> f64 {
    Trainer::with_state(episodes, params.clone(), pb, norm.clone(), config(1)).loss()
}

fn old_set() -> Vec<Episode> {
    vec![episode("a", 1.0), episode("b", 2.0), episode("c", 3.0)]
}

#[test]
fn new_episodes_get_a_fitted_p_old_ones_keep_theirs_and_the_old_loss_does_not_jump() {
    let old = old_set();
    let ckpt = trained(&old, 300);
    let norm = &ckpt.meta.normalizer;
    let old_pb: Vec<f32> = ["a", "b", "c"]
        .iter()
        .flat_map(|id| p_of(&ckpt, id))
        .collect();
    let before = loss_on(&old, &ckpt.params, old_pb, norm);

    let mut all = old.clone();
    all.push(episode("d", 2.5));
    let mut t = Trainer::warm(&ckpt, "hash", &all, 1, config(300)).unwrap();
    let RunStart::Warm(w) = &t.start else {
        panic!("{:?}", t.start)
    };
    assert_eq!(w.kept, ["a", "b", "c"]);
    assert_eq!(w.added.len(), 1);
    assert_eq!(w.added[0].0, "d");
    assert!(w.dropped.is_empty());
    for (k, id) in ["a", "b", "c"].iter().enumerate() {
        assert_eq!(t.pb_of(k), &p_of(&ckpt, id)[..], "{id} keeps its p_k");
    }
    assert_eq!(t.target_loss, ckpt.meta.best_loss().map(|(l, _)| l));
    assert_eq!(t.config.plateau, Some(Plateau::warm()));
    let fresh_lr = config(300).lr;
    assert_eq!(t.config.lr, fresh_lr * WARM_LR_SCALE);
    assert_eq!(t.adam.lr, fresh_lr * WARM_LR_SCALE, "the joint run's rate");

    // The new p_d predicts d better than the origin and every kept p_k.
    let engine = Engine::new(ckpt.params.clone());
    let mut one = EpisodeSet::new(&engine, std::slice::from_ref(&all[3]), norm, 2);
    let at = |one: &mut EpisodeSet, p: &[f32]| one.loss_and_grad(&engine, p).0;
    let fitted = at(&mut one, t.pb_of(3));
    for (name, p) in [
        ("the origin", vec![0.0, 0.0]),
        ("a", p_of(&ckpt, "a")),
        ("b", p_of(&ckpt, "b")),
        ("c", p_of(&ckpt, "c")),
    ] {
        assert!(fitted <= at(&mut one, &p), "fitted {fitted} vs {name}");
    }

    // Ten warm epochs, then the whole run: the old data's loss stays put.
    let old_loss_now = |t: &Trainer| {
        let pb = t.pb[..3 * 2].to_vec();
        loss_on(&old, &t.engine.params, pb, norm)
    };
    let mut epochs = 0;
    let stopped = !t.run(&AtomicBool::new(false), |_, _| {
        epochs += 1;
        epochs < 10
    });
    assert!(stopped);
    let early = old_loss_now(&t);
    assert!(t.run(&AtomicBool::new(false), |_, _| true));
    let after = old_loss_now(&t);
    eprintln!("old data's loss: {before:.3e} before, {early:.3e} after 10 warm epochs, {after:.3e} at the end ({} epochs)", t.epoch());
    assert!(early < 1.5 * before, "{early} vs {before}");
    assert!(after < 1.5 * before, "{after} vs {before}");
}

#[test]
fn several_new_episodes_fitted_together_each_beat_every_start() {
    let old = old_set();
    let ckpt = trained(&old, 300);
    let norm = &ckpt.meta.normalizer;
    let mut all = old.clone();
    all.push(episode("d", 2.5));
    all.push(episode("e", 1.5));
    let t = Trainer::warm(&ckpt, "hash", &all, 1, config(10)).unwrap();
    let RunStart::Warm(w) = &t.start else {
        panic!("{:?}", t.start)
    };
    let added: Vec<&str> = w.added.iter().map(|(id, _)| id.as_str()).collect();
    assert_eq!(added, ["d", "e"]);
    let engine = Engine::new(ckpt.params.clone());
    for (k, e) in [(3, &all[3]), (4, &all[4])] {
        let mut one = EpisodeSet::new(&engine, std::slice::from_ref(e), norm, 2);
        let fitted = one.loss_and_grad(&engine, t.pb_of(k)).0;
        let mut starts = vec![("the origin".to_string(), vec![0.0f32, 0.0])];
        starts.extend(["a", "b", "c"].map(|id| (id.to_string(), p_of(&ckpt, id))));
        for (name, p) in starts {
            let start = one.loss_and_grad(&engine, &p).0;
            assert!(
                fitted <= start,
                "{}: fitted {fitted} vs {name} {start}",
                e.id
            );
        }
        // The fit moved p: it is not simply the best start.
        assert!(
            ["a", "b", "c"]
                .iter()
                .all(|id| t.pb_of(k) != &p_of(&ckpt, id)[..]),
            "{} kept a start",
            e.id
        );
    }
}

#[test]
fn removed_episodes_lose_their_p_and_the_rest_go_on() {
    let ckpt = trained(&old_set(), 20);
    let kept = vec![episode("a", 1.0), episode("c", 3.0)];
    let t = Trainer::warm(&ckpt, "hash", &kept, 1, config(20)).unwrap();
    let RunStart::Warm(w) = &t.start else {
        panic!("{:?}", t.start)
    };
    assert_eq!(
        (w.kept.clone(), w.dropped.clone()),
        (vec!["a".into(), "c".into()], vec!["b".to_string()])
    );
    assert!(w.added.is_empty());
    assert_eq!(t.pb.len(), 2 * 2);
    assert_eq!(t.pb_of(1), &p_of(&ckpt, "c")[..]);
}

#[test]
fn far_off_data_refits_the_normaliser_and_the_network_predicts_the_same() {
    let ckpt = trained(&old_set(), 100);
    let mut far = old_set();
    far.push(episode("far", 100.0));
    let t = Trainer::warm(&ckpt, "hash", &far, 1, config(5)).unwrap();
    let RunStart::Warm(w) = &t.start else {
        panic!("{:?}", t.start)
    };
    let refit = w.refit.as_ref().expect("a refit");
    assert_eq!(refit.episode, "far");
    assert!(refit.z.abs() > FAR_Z);
    assert_eq!(w.kept, ["a", "b", "c"]);
    assert_ne!(t.normalizer, ckpt.meta.normalizer);
    assert!(t.normalizer.std[0] > 10.0 * ckpt.meta.normalizer.std[0]);
    // In physical units the rewritten network imagines what the checkpoint
    // did, from any start and p.
    let (before, after) = (
        Engine::new(ckpt.params.clone()),
        Engine::new(t.engine.params.clone()),
    );
    for (x0, p) in [
        ([0.5, 1.0], p_of(&ckpt, "b")),
        ([-2.0, 0.3], vec![0.4, -0.2]),
    ] {
        let p: Vec<f64> = p.iter().map(|&v| v as f64).collect();
        let want = crate::model::rollout::rollout(&before, &ckpt.meta.normalizer, &x0, &p, 20);
        let got = crate::model::rollout::rollout(&after, &t.normalizer, &x0, &p, 20);
        for (w, g) in want.iter().flatten().zip(got.iter().flatten()) {
            assert!((w - g).abs() <= 1e-3 * (1.0 + w.abs()), "{w} vs {g}");
        }
    }
    // The target is the old data's loss in the new units.
    let target = t.target_loss.expect("a target");
    assert!(target.is_finite() && target > 0.0);
    // The text says so.
    assert!(
        t.start.to_string().contains("normaliser refitted"),
        "{}",
        t.start
    );
}

#[test]
fn a_run_starts_over_when_the_checkpoint_does_not_fit() {
    let ckpt = trained(&old_set(), 5);
    let wider = TrainConfig {
        pb_dim: 3,
        ..config(5)
    };
    assert!(matches!(
        Trainer::warm(&ckpt, "hash", &old_set(), 1, wider).map(|t| t.start),
        Err(ColdStart::Network { .. })
    ));
    assert!(matches!(
        Trainer::warm(&ckpt, "another", &old_set(), 1, config(5)).map(|t| t.start),
        Err(ColdStart::OtherProfile { .. })
    ));
    let strangers = [episode("x", 1.0), episode("y", 2.0)];
    assert_eq!(
        Trainer::warm(&ckpt, "hash", &strangers, 1, config(5)).map(|t| t.start),
        Err(ColdStart::NothingKept)
    );
}
