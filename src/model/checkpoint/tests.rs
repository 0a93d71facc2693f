use super::*;

fn sample(adam: bool) -> Checkpoint {
    let config = RnnpbConfig {
        n_state: 2,
        n_command: 1,
        n_pb: 2,
        pre: vec![4],
        lstm: vec![3, 3],
        post: vec![4],
    };
    let params = Params::init_pytorch(&config, 7);
    let n = params.data.len();
    let pb = vec![
        PbEntry {
            episode_id: "ep-0".into(),
            labels: BTreeMap::from([("style".into(), "fast".into())]),
            p: vec![0.25, -0.5],
            ticks: 60,
            reach: Some(0.75),
        },
        PbEntry {
            episode_id: "ep-1".into(),
            labels: BTreeMap::new(),
            p: vec![1.0, 0.125],
            ticks: 0,
            reach: None,
        },
    ];
    let adam = adam.then(|| AdamMoments {
        step: 42,
        m: (0..n).map(|i| i as f32 * 1e-3).collect(),
        v: (0..n).map(|i| i as f32 * 1e-6).collect(),
        pb_m: vec![0.1, 0.2, 0.3, 0.4],
        pb_v: vec![0.01, 0.02, 0.03, 0.04],
    });
    Checkpoint {
        meta: CheckpointMeta {
            format_version: FORMAT_VERSION,
            config,
            profile_name: "tendon-2".into(),
            profile_hash: "abc123".into(),
            normalizer: Normalizer {
                mean: vec![0.5, -1.0, 2.0],
                std: vec![1.5, 0.25, 1e-8],
            },
            pb,
            loss_history: vec![1.0, 0.5, 0.25],
            seed: 9,
            epochs_done: 3,
            epochs_target: 3000,
            wall_s: 1.75,
            input_noise_z: 0.1,
            precision: crate::model::engine::Precision::Bf16,
        },
        params,
        adam,
        vision: None,
    }
}

/// A small autoencoder's part, with Adam's state when `moments`.
fn vision_part(moments: bool) -> VisionPart {
    use crate::model::ae_engine::AeParams;
    use crate::model::autoencoder::AutoencoderConfig;
    let config = AutoencoderConfig {
        image_size: 16,
        image_channels: 3,
        channels: vec![4, 8],
        hidden: 8,
        latent: 3,
    };
    let params = AeParams::init_pytorch(&config, 5);
    let n = params.data.len();
    VisionPart {
        meta: VisionMeta {
            format_version: VISION_FORMAT_VERSION,
            config: (&config).into(),
            seed: 5,
            frames: 40,
            epochs_done: 2,
            epochs_target: 30,
            loss_history: vec![0.08, f64::NAN],
            wall_s: 3.5,
            optimizer: moments.then_some(VisionOptimizer {
                step: 6,
                shuffle_word_pos: 1234,
            }),
        },
        moments: moments.then(|| AeMoments {
            m: (0..n).map(|i| i as f32 * 1e-4).collect(),
            v: (0..n).map(|i| i as f32 * 1e-7).collect(),
        }),
        params,
    }
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn sidecar_path_appends_json() {
    assert_eq!(
        sidecar_path(Path::new("out/model.safetensors")),
        PathBuf::from("out/model.safetensors.json")
    );
}

#[test]
fn save_load_round_trip_with_and_without_adam() {
    let dir = tempfile::tempdir().unwrap();
    for adam in [true, false] {
        let path = dir.path().join(format!("m{adam}.safetensors"));
        let ck = sample(adam);
        ck.save(&path).unwrap();
        let back = Checkpoint::load(&path).unwrap();
        assert_eq!(back, ck);
    }
}

#[test]
fn nan_loss_survives_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let mut ck = sample(false);
    ck.meta.loss_history = vec![1.0, f64::NAN];
    ck.save(&path).unwrap();
    let back = Checkpoint::load(&path).unwrap();
    assert_eq!(back.meta.loss_history[0], 1.0);
    assert!(back.meta.loss_history[1].is_nan());
}

#[test]
fn truncated_weights_are_detected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    sample(true).save(&path).unwrap();
    let bytes = fs::read(&path).unwrap();
    fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let err = Checkpoint::load(&path).unwrap_err();
    assert!(matches!(err, CheckpointError::HashMismatch { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("m.safetensors") && msg.contains("SHA-256"),
        "{msg}"
    );
}

#[test]
fn corrupt_weights_with_matching_hash_give_safetensors_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    sample(false).save(&path).unwrap();
    let garbage = b"not a safetensors file".to_vec();
    fs::write(&path, &garbage).unwrap();
    let side = sidecar_path(&path);
    let mut v: serde_json::Value = serde_json::from_slice(&fs::read(&side).unwrap()).unwrap();
    v["weights_sha256"] = serde_json::Value::String(hex_sha256(&garbage));
    fs::write(&side, serde_json::to_vec(&v).unwrap()).unwrap();
    let err = Checkpoint::load(&path).unwrap_err();
    assert!(matches!(err, CheckpointError::Safetensors { .. }), "{err}");
}

fn tamper(path: &Path, f: impl FnOnce(&mut serde_json::Value)) -> CheckpointError {
    let side = sidecar_path(path);
    let mut v: serde_json::Value = serde_json::from_slice(&fs::read(&side).unwrap()).unwrap();
    f(&mut v);
    fs::write(&side, serde_json::to_vec(&v).unwrap()).unwrap();
    Checkpoint::load(path).unwrap_err()
}

#[test]
fn tampered_sidecar_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let ck = sample(true);

    ck.save(&path).unwrap();
    let err = tamper(&path, |v| v["format_version"] = 2.into());
    assert!(matches!(err, CheckpointError::Version { .. }), "{err}");
    assert!(err.to_string().contains("format_version 2"), "{err}");

    ck.save(&path).unwrap();
    let err = tamper(&path, |v| {
        v.as_object_mut().unwrap().remove("seed");
    });
    assert!(matches!(err, CheckpointError::Json { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("seed") && msg.contains("m.safetensors.json"),
        "{msg}"
    );

    ck.save(&path).unwrap();
    let err = tamper(&path, |v| v["config"]["pre"] = serde_json::json!([5]));
    assert!(matches!(err, CheckpointError::Tensor { .. }), "{err}");
    assert!(err.to_string().contains("pre.0.weight"), "{err}");

    ck.save(&path).unwrap();
    let err = tamper(&path, |v| v["weights_sha256"] = "00".into());
    assert!(matches!(err, CheckpointError::HashMismatch { .. }), "{err}");

    ck.save(&path).unwrap();
    let err = tamper(&path, |v| v["pb"][0]["p"] = serde_json::json!([1.0]));
    assert!(matches!(err, CheckpointError::Invalid { .. }), "{err}");
    assert!(err.to_string().contains("ep-0"), "{err}");

    ck.save(&path).unwrap();
    fs::write(sidecar_path(&path), b"{ not json").unwrap();
    let err = Checkpoint::load(&path).unwrap_err();
    assert!(matches!(err, CheckpointError::Json { .. }), "{err}");
}

#[test]
fn missing_sidecar_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    sample(false).save(&path).unwrap();
    fs::remove_file(sidecar_path(&path)).unwrap();
    let err = Checkpoint::load(&path).unwrap_err();
    assert!(
        matches!(err, CheckpointError::MissingSidecar { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("m.safetensors.json"), "{err}");
}

#[test]
fn save_replaces_existing_checkpoint_and_leaves_no_temp_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let first = sample(true);
    first.save(&path).unwrap();
    let mut second = sample(false);
    second.params = Params::init_pytorch(&second.meta.config, 8);
    second.meta.epochs_done = 10;
    second.save(&path).unwrap();
    assert_eq!(Checkpoint::load(&path).unwrap(), second);
    assert_eq!(
        files_in(dir.path()),
        vec![
            "m.safetensors".to_string(),
            "m.safetensors.json".to_string()
        ]
    );
}

#[test]
fn inconsistent_checkpoint_is_refused_on_save() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let mut ck = sample(true);
    ck.adam.as_mut().unwrap().pb_m.pop();
    let err = ck.save(&path).unwrap_err();
    assert!(err.to_string().contains("adam.pb_m"), "{err}");
    assert!(files_in(dir.path()).is_empty());
}

#[test]
fn a_crash_between_the_two_renames_leaves_a_loadable_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.safetensors");
    let old = sample(true);
    old.save(&path).unwrap();
    let mut new = sample(true);
    new.meta.epochs_done += 7;
    new.params.data[0] += 1.0;
    let other = dir.path().join("next.safetensors");
    new.save(&other).unwrap();
    // The state a kill leaves after the weights were renamed into place and
    // before the sidecar was: new weights, old sidecar, new sidecar pending.
    fs::copy(&other, &path).unwrap();
    fs::copy(sidecar_path(&other), pending_sidecar_path(&path)).unwrap();
    let back = Checkpoint::load(&path).unwrap();
    assert_eq!(back, new);
    // Without the pending sidecar the torn pair is refused, not misread.
    fs::remove_file(pending_sidecar_path(&path)).unwrap();
    assert!(matches!(
        Checkpoint::load(&path),
        Err(CheckpointError::HashMismatch { .. })
    ));
    // A crash before the weights were renamed leaves the old pair, which loads.
    old.save(&path).unwrap();
    fs::copy(sidecar_path(&other), pending_sidecar_path(&path)).unwrap();
    assert_eq!(Checkpoint::load(&path).unwrap(), old);
}

#[test]
fn a_checkpoint_with_vision_round_trips_in_one_file_pair() {
    let dir = tempfile::tempdir().unwrap();
    for moments in [true, false] {
        let path = dir.path().join(format!("v{moments}.safetensors"));
        let mut ck = sample(true);
        ck.vision = Some(vision_part(moments));
        ck.save(&path).unwrap();
        let back = Checkpoint::load(&path).unwrap();
        let (a, b) = (back.vision.as_ref().unwrap(), ck.vision.as_ref().unwrap());
        // NaN != NaN: compare the loss history apart.
        assert_eq!(a.meta.loss_history[0], 0.08);
        assert!(a.meta.loss_history[1].is_nan());
        let strip = |c: &Checkpoint| {
            let mut c = c.clone();
            if let Some(v) = c.vision.as_mut() {
                v.meta.loss_history.clear();
            }
            c
        };
        assert_eq!(strip(&back), strip(&ck));
        assert_eq!(a.params, b.params);
        // The autoencoder's tensors sit beside the RNNPB's, under `vision.`.
        let tensors = candle_core::safetensors::load(&path, &Device::Cpu).unwrap();
        assert!(tensors.contains_key("pre.0.weight"));
        assert!(
            tensors.contains_key("vision.enc.conv0.weight"),
            "{:?}",
            tensors.keys()
        );
        assert_eq!(tensors.contains_key("vision.adam.m"), moments);
        let side: serde_json::Value =
            serde_json::from_slice(&fs::read(sidecar_path(&path)).unwrap()).unwrap();
        assert_eq!(side["vision"]["format_version"], 1);
        assert_eq!(side["vision"]["config"]["latent"], 3);
    }
    assert_eq!(files_in(dir.path()).len(), 4);
}

/// An entry records its episode's length and the farthest its task channels
/// got from the first row; a sidecar written before they were recorded
/// still loads, with neither.
#[test]
fn pb_entries_record_length_and_reach_and_old_ones_load_without() {
    let ep = Episode {
        id: "out-and-home".into(),
        labels: BTreeMap::new(),
        state: vec![vec![0.1], vec![0.6], vec![0.3], vec![0.1]],
        command: vec![vec![0.0]; 4],
    };
    let e = PbEntry::of(&ep, vec![0.5], &[0]);
    assert_eq!((e.ticks, e.episode_id.as_str()), (4, "out-and-home"));
    assert!((e.reach.unwrap() - 0.5).abs() < 1e-12, "{e:?}");
    assert_eq!(PbEntry::of(&ep, vec![0.5], &[]).reach, None);
    let old: PbEntry =
        serde_json::from_str(r#"{"episode_id": "a", "labels": {}, "p": [0.0]}"#).unwrap();
    assert_eq!((old.ticks, old.reach), (0, None));
}

#[test]
fn a_checkpoint_without_vision_keeps_the_old_sidecar_and_loads() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    sample(true).save(&path).unwrap();
    let side: serde_json::Value =
        serde_json::from_slice(&fs::read(sidecar_path(&path)).unwrap()).unwrap();
    // Exactly the fields of format 1 as written before the autoencoder, and
    // the input noise and the precision (added since; older readers ignore them).
    let mut keys: Vec<&str> = side
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "config",
            "epochs_done",
            "epochs_target",
            "format_version",
            "input_noise_z",
            "loss_history",
            "normalizer",
            "optimizer",
            "pb",
            "precision",
            "profile_hash",
            "profile_name",
            "seed",
            "wall_s",
            "weights_sha256"
        ]
    );
    let back = Checkpoint::load(&path).unwrap();
    assert!(back.vision.is_none());
    assert_eq!(back, sample(true));
}

#[test]
fn a_bad_vision_part_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let mut ck = sample(false);
    ck.vision = Some(vision_part(true));

    ck.save(&path).unwrap();
    let err = tamper(&path, |v| v["vision"]["format_version"] = 2.into());
    let msg = err.to_string();
    assert!(
        msg.contains("vision format_version 2") && msg.contains("m.safetensors"),
        "{msg}"
    );

    ck.save(&path).unwrap();
    let err = tamper(&path, |v| v["vision"]["config"]["hidden"] = 9.into());
    assert!(matches!(err, CheckpointError::Invalid { .. }), "{err}");
    assert!(err.to_string().contains("vision.enc.fc0"), "{err}");

    // Moments without the optimizer state that goes with them.
    let mut odd = ck.clone();
    odd.vision.as_mut().unwrap().meta.optimizer = None;
    let err = odd.save(&path).unwrap_err();
    assert!(err.to_string().contains("together"), "{err}");
}
