use super::*;
use crate::episode::test_util;

fn info() -> EpisodeInfo {
    let mut i = EpisodeInfo::starting(
        "20250301-142233-123",
        test_util::meta(),
        ns_to_time(1_740_838_953_123_456_789),
    );
    i.status = Status::Complete;
    i.outcome = Outcome::Success;
    i.notes = "went well; second try".into();
    i.end_time = Some(ns_to_time(1_740_838_963_000_000_000));
    i
}

#[test]
fn final_record_round_trips_and_repeats_the_start_keys() {
    let i = info();
    let start = i.start_record();
    let fin = i.final_record();
    for (k, v) in &start {
        assert_eq!(fin.get(k), Some(v), "{k}");
    }
    assert_eq!(fin["status"], "complete");
    assert_eq!(fin["label.f_style"], "100");
    assert_eq!(start["start_time"], "2025-03-01T14:22:33.123Z");
    let back = EpisodeInfo::from_record(&fin).unwrap();
    assert_eq!(back, i);
    let from_start = EpisodeInfo::from_record(&start).unwrap();
    assert_eq!(from_start.status, Status::Recording);
    assert_eq!(from_start.meta, i.meta);
    assert_eq!(from_start.start_time, i.start_time);
}

#[test]
fn records_of_another_version_or_without_fields_are_refused() {
    let mut m = info().final_record();
    m.insert("format_version".into(), "2".into());
    assert_eq!(
        EpisodeInfo::from_record(&m),
        Err(MetaError::Version("2".into()))
    );
    let mut m = info().final_record();
    m.remove("kind");
    assert_eq!(
        EpisodeInfo::from_record(&m),
        Err(MetaError::Missing("kind"))
    );
    let mut m = info().final_record();
    m.insert("outcome".into(), "meh".into());
    let e = EpisodeInfo::from_record(&m).unwrap_err().to_string();
    assert!(e.contains("outcome `meh`") && e.contains("success"), "{e}");
}

#[test]
fn index_entries_round_trip_through_json() {
    let mut i = info();
    i.duration_s = Some(9.5);
    i.message_count = 12;
    i.size_bytes = 3456;
    let json = serde_json::to_string(&i.to_disk()).unwrap();
    let disk: IndexEntryV1 = serde_json::from_str(&json).unwrap();
    assert_eq!(disk.file, "20250301-142233-123.mcap");
    assert_eq!(EpisodeInfo::from_disk(&disk).unwrap(), i);
    let mut bad = disk.clone();
    bad.status = "lost".into();
    assert!(EpisodeInfo::from_disk(&bad).is_err());
}

#[test]
fn ids_and_labels_are_checked() {
    for ok in ["a", "20250301-142233-123", "demo_1.b"] {
        assert_eq!(validate_id(ok), Ok(()), "{ok}");
    }
    for bad in ["", ".hidden", "a/b", "a b", "ü", &"x".repeat(129)] {
        assert!(validate_id(bad).is_err(), "{bad}");
    }
    assert_eq!(
        parse_label("f_style=1=2"),
        Ok(("f_style".into(), "1=2".into()))
    );
    assert!(parse_label("novalue").is_err());
    assert!(parse_label("=v").is_err());
    assert!(parse_label("k=a\nb").is_err());
}

#[test]
fn ids_from_times_sort_like_the_times() {
    let a = episode_id_at(ns_to_time(1_740_838_953_123_000_000));
    let b = episode_id_at(ns_to_time(1_740_838_953_124_000_000));
    assert_eq!(a, "20250301-142233-123");
    assert!(a < b);
    assert_eq!(validate_id(&a), Ok(()));
}

#[test]
fn new_ids_carry_the_station_so_two_stations_never_collide() {
    let t = ns_to_time(1_740_838_953_123_000_000);
    let a = new_episode_id(EpisodeKind::Demonstration, "lab-a", t);
    let b = new_episode_id(EpisodeKind::Demonstration, "lab-b", t);
    assert_eq!(a, "lab-a-20250301-142233-123");
    assert_ne!(a, b);
    let run = new_episode_id(EpisodeKind::PolicyRun, "lab-a", t);
    assert_eq!(run, "lab-a-play-20250301-142233-123");
    for id in [a, b, run] {
        assert_eq!(validate_id(&id), Ok(()));
    }
}

#[test]
fn a_host_name_becomes_a_valid_station_part() {
    assert_eq!(station_part("Lab-PC.example.org"), "lab-pc");
    assert_eq!(station_part("  robot arm #2 "), "robot-arm--2");
    assert_eq!(station_part("-x-"), "x");
    assert_eq!(station_part(""), "station");
    assert_eq!(station_part("..."), "station");
    assert_eq!(station_part("ünï"), "n");
    assert_eq!(station_part(&"a".repeat(50)).len(), 32);
    assert_eq!(validate_id(&station_part("Wéird Name!")), Ok(()));
    assert_eq!(validate_id(&station_name()), Ok(()));
}
