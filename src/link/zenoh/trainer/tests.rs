use super::*;
use crate::link::zenoh::{Role, ZenohOptions};

fn request() -> JobRequestV1 {
    JobRequestV1 {
        format_version: JOB_FORMAT_VERSION,
        station: "bench-a".into(),
        robot: "arm".into(),
        profile_toml: crate::robots::profile("tendon-1dof")
            .map(|p| p.source_toml)
            .unwrap_or_default(),
        profile_origin: "builtin:tendon-1dof".into(),
        episodes_store: "trainjob-bench-a-1".into(),
        episodes: vec![JobEpisodeV1 {
            id: "bench-a-20261220-101010-000".into(),
            sha256: "ab".repeat(32),
        }],
        settings: TrainSettingsV1 {
            epochs: 100,
            seed: 1,
            pb_dim: 2,
            ae_epochs: 0,
        },
        warm: None,
    }
}

#[test]
fn the_job_key_names_what_decides_the_model_not_who_asks() {
    let a = request();
    let mut other_station = a.clone();
    other_station.station = "bench-b".into();
    other_station.episodes_store = "trainjob-bench-b-7".into();
    assert_eq!(a.key(), other_station.key());
    let mut other_seed = a.clone();
    other_seed.settings.seed = 2;
    assert_ne!(a.key(), other_seed.key());
    let mut other_episode = a.clone();
    other_episode.episodes[0].sha256 = "cd".repeat(32);
    assert_ne!(a.key(), other_episode.key());
    let mut warm = a.clone();
    warm.warm = Some(WarmStartV1 {
        weights_base64: "AAAA".into(),
        sidecar_json: "{}".into(),
    });
    assert_ne!(a.key(), warm.key());
}

#[test]
fn only_finished_failed_and_cancelled_jobs_are_over() {
    assert!(!JobState::Queued.is_over());
    assert!(!JobState::Training.is_over());
    assert!(JobState::Finished.is_over());
    assert!(JobState::Failed.is_over());
    assert!(JobState::Cancelled.is_over());
}

fn remote_message(e: RemoteTrainError) -> String {
    match e {
        RemoteTrainError::Remote { message, .. } => message,
        other => panic!("expected the server's refusal, got {other:#}"),
    }
}

#[test]
fn a_server_refuses_what_it_cannot_train_and_says_why() {
    let (server_opts, client_opts) = ZenohOptions::private_pair();
    let dir = tempfile::tempdir().unwrap();
    let server_session = server_opts.open(Role::Robot).unwrap();
    let _server = TrainerServer::start(&server_session, "unit", dir.path()).unwrap();
    let session = client_opts.open(Role::Station).unwrap();
    let client = TrainerClient::new(&session, "unit");
    let episodes = tempfile::tempdir().unwrap();

    let mut newer = request();
    newer.format_version = 2;
    let msg = remote_message(client.submit(&newer, episodes.path()).unwrap_err());
    assert!(msg.contains("format_version 2"), "{msg}");

    let mut bad_profile = request();
    bad_profile.profile_toml = "name = ".into();
    let msg = remote_message(client.submit(&bad_profile, episodes.path()).unwrap_err());
    assert!(msg.contains("builtin:tendon-1dof"), "{msg}");

    let mut no_epochs = request();
    no_epochs.settings.epochs = 0;
    let msg = remote_message(client.submit(&no_epochs, episodes.path()).unwrap_err());
    assert!(msg.contains("settings.epochs"), "{msg}");

    // The station's store has no such episode: nothing is queued.
    let msg = remote_message(client.submit(&request(), episodes.path()).unwrap_err());
    assert!(msg.contains("fetching the episodes"), "{msg}");
    assert!(client.jobs().unwrap().is_empty());

    let msg = remote_message(client.status("9-deadbeef").unwrap_err());
    assert!(msg.contains("no job `9-deadbeef`"), "{msg}");
}

#[test]
fn a_job_request_needs_recorded_episodes() {
    let dir = tempfile::tempdir().unwrap();
    let profile = crate::robots::profile("tendon-1dof").unwrap();
    let settings = request().settings;
    match request_for(&profile, "arm", "bench-a", dir.path(), settings, None) {
        Err(RemoteTrainError::NoEpisodes(d)) => assert_eq!(d, dir.path()),
        other => panic!("expected NoEpisodes, got {other:?}"),
    }
}
