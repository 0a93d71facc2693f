use super::*;
use crate::episode::meta::Status;
use crate::episode::reading::EpisodeFile;
use crate::episode::recover::recover_dir;
use crate::episode::test_util::{self, cdr_string, strict_payloads, write_strings, FullDisk};

fn create(dir: &Path, id: &str, options: RecordOptions) -> Recorder {
    Recorder::create(dir, id, test_util::meta(), options).unwrap()
}

#[test]
fn a_finished_episode_is_a_valid_ros2_mcap_with_its_metadata_and_index_entry() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = create(dir.path(), "ep1", test_util::small_chunks());
    assert!(dir.path().join("ep1.mcap.part").exists());
    assert_eq!(rec.info().status, Status::Recording);
    assert_eq!(
        EpisodeStore::new(dir.path()).get("ep1").unwrap().status,
        Status::Recording
    );
    write_strings(&mut rec, 300);
    let pt = rec
        .add_channel(
            "/point",
            "geometry_msgs/msg/Point",
            "float64 x\nfloat64 y\nfloat64 z",
        )
        .unwrap();
    let mut point = vec![0, 1, 0, 0];
    for v in [1.0f64, 2.0, 3.0] {
        point.extend_from_slice(&v.to_le_bytes());
    }
    rec.write(pt, 5_000, 4_000, &point).unwrap();
    let info = rec.finish(Outcome::Success, "fine").unwrap();
    assert!(!dir.path().join("ep1.mcap.part").exists());
    let path = dir.path().join("ep1.mcap");
    assert_eq!(info.status, Status::Complete);
    assert_eq!(info.message_count, 301);
    assert_eq!(info.size_bytes, fs::metadata(&path).unwrap().len());
    assert_eq!(info.duration_s, Some(4_000e-9));
    assert_eq!(EpisodeStore::new(dir.path()).get("ep1").unwrap(), info);

    // The mcap crate reads it strictly, with the ROS 2 profile and encodings.
    let bytes = fs::read(&path).unwrap();
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(msgs.len(), 301);
    assert_eq!(&*msgs[7].data, &cdr_string("msg 7")[..]);
    assert_eq!(
        (msgs[7].log_time, msgs[7].publish_time, msgs[7].sequence),
        (1_007, 507, 7)
    );
    assert_eq!(msgs[300].channel.topic, "/point");
    assert_eq!(&*msgs[300].data, &point[..]);
    let schema = msgs[0].channel.schema.as_ref().unwrap();
    assert_eq!(
        (schema.name.as_str(), schema.encoding.as_str()),
        (test_util::STRING, "ros2msg")
    );
    assert_eq!(&*schema.data, b"string data");
    assert_eq!(msgs[0].channel.message_encoding, "cdr");
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(summary.chunk_indexes.len() > 3, "small chunks give several");
    assert_eq!(summary.schemas.len(), 2);

    let file = EpisodeFile::open(&path).unwrap();
    assert_eq!(file.profile, "ros2");
    assert_eq!(file.start_record(), Some(&info.start_record()));
    assert_eq!(file.final_record(), Some(&info.final_record()));
}

#[test]
fn syncs_report_what_is_durable_and_come_at_the_interval() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = create(
        dir.path(),
        "ep",
        RecordOptions {
            sync_interval: Duration::ZERO,
            ..RecordOptions::default()
        },
    );
    let ch = rec
        .add_channel("/c", test_util::STRING, test_util::STRING_DEF)
        .unwrap();
    for i in 1..=5u64 {
        let report = rec.write(ch, i, i, &cdr_string("x")).unwrap().unwrap();
        assert_eq!(report.messages, i);
        assert_eq!(report.bytes, fs::metadata(rec.path()).unwrap().len());
    }
    // Nothing new: nothing to sync.
    assert_eq!(rec.sync_if_due().unwrap(), None);
    assert_eq!(rec.sync_stats().count, 5);
    assert!(rec.sync_stats().max >= rec.sync_stats().mean());

    let mut rec = create(dir.path(), "ep2", RecordOptions::default());
    let ch = rec
        .add_channel("/c", test_util::STRING, test_util::STRING_DEF)
        .unwrap();
    assert_eq!(
        rec.write(ch, 1, 1, &cdr_string("x")).unwrap(),
        None,
        "1 s not yet over"
    );
    let report = rec.sync().unwrap();
    assert_eq!(report.messages, 1);
    assert_eq!(rec.last_synced(), report);
    rec.discard().unwrap();
    assert!(!dir.path().join("ep2.mcap.part").exists());
    assert!(EpisodeStore::new(dir.path()).get("ep2").is_err());
}

#[test]
fn ids_are_not_reused_and_topics_keep_their_type() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = create(dir.path(), "ep", RecordOptions::default());
    let e = Recorder::create(
        dir.path(),
        "ep",
        test_util::meta(),
        RecordOptions::default(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("exists already"), "{e}");
    let a = rec
        .add_channel("/a", test_util::STRING, test_util::STRING_DEF)
        .unwrap();
    assert_eq!(
        rec.add_channel("/a", test_util::STRING, test_util::STRING_DEF)
            .unwrap(),
        a
    );
    let b = rec
        .add_channel("/b", test_util::STRING, test_util::STRING_DEF)
        .unwrap();
    assert_ne!(a, b);
    let e = rec
        .add_channel("/a", "std_msgs/msg/Int32", "int32 data")
        .unwrap_err();
    assert!(e.to_string().contains("topic `/a` has schema"), "{e}");
    let e = rec.write(ChannelId(99), 0, 0, b"").unwrap_err();
    assert!(
        matches!(e, RecordError::UnknownChannel { id: 99, .. }),
        "{e}"
    );
    rec.write(a, 1, 1, &cdr_string("a")).unwrap();
    rec.write(b, 2, 2, &cdr_string("b")).unwrap();
    rec.finish(Outcome::Unknown, "").unwrap();
    let bytes = fs::read(dir.path().join("ep.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.schemas.len(), 1, "one schema per type");
    assert_eq!(summary.channels.len(), 2);
    let e = Recorder::create(
        dir.path(),
        "ep",
        test_util::meta(),
        RecordOptions::default(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("exists already"), "{e}");
    let e = Recorder::create(
        dir.path(),
        "../x",
        test_util::meta(),
        RecordOptions::default(),
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("bad episode id"), "{e}");
}

fn full_disk(dir: &Path, id: &str, limit: u64, stuck: bool) -> Recorder<FullDisk> {
    Recorder::create_with_sink(dir, id, test_util::meta(), test_util::small_chunks(), |f| {
        FullDisk::new(f, limit, stuck)
    })
    .unwrap()
}

/// Write until the disk is full; returns the error and how many messages were synced before it.
fn fill(rec: &mut Recorder<FullDisk>) -> (RecordError, u64) {
    let ch = rec
        .add_channel("/chatter", test_util::STRING, test_util::STRING_DEF)
        .unwrap();
    for i in 0..100_000u64 {
        if i % 37 == 0 {
            if let Err(e) = rec.sync() {
                return (e, rec.last_synced().messages);
            }
        }
        if let Err(e) = rec.write(ch, i, i, &cdr_string(&format!("msg {i}"))) {
            return (e, rec.last_synced().messages);
        }
    }
    panic!("the disk never filled up");
}

#[test]
fn a_full_disk_closes_the_file_at_the_last_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    for limit in [20_000u64, 20_003, 31_111, 50_000] {
        let id = format!("full{limit}");
        let mut rec = full_disk(dir.path(), &id, limit, false);
        let (e, synced) = fill(&mut rec);
        let part = dir.path().join(format!("{id}.mcap.part"));
        let path = dir.path().join(format!("{id}.mcap"));
        let text = e.to_string();
        assert!(text.contains(&part.display().to_string()), "{text}");
        assert!(text.contains("No space left on device"), "{text}");
        assert!(text.contains("status truncated"), "{text}");
        let RecordError::WriteFailed {
            salvage: Salvage::Closed {
                messages, bytes, ..
            },
            ..
        } = e
        else {
            panic!("{text}");
        };
        drop(rec);
        assert!(!part.exists());
        assert_eq!(fs::metadata(&path).unwrap().len(), bytes);
        assert!(bytes <= limit);
        let payloads = strict_payloads(&path);
        assert_eq!(payloads.len() as u64, messages);
        assert!(messages >= synced && messages > 0);
        for (i, p) in payloads.iter().enumerate() {
            assert_eq!(p, &cdr_string(&format!("msg {i}")));
        }
        let info = EpisodeStore::new(dir.path()).get(&id).unwrap();
        assert_eq!(
            (info.status, info.message_count),
            (Status::Truncated, messages)
        );
        let file = EpisodeFile::open(&path).unwrap();
        assert!(file.closed && !file.has_summary);
        assert_eq!(file.info().unwrap().status, Status::Truncated);
    }
}

#[test]
fn a_disk_that_refuses_everything_leaves_the_part_for_recovery() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = full_disk(dir.path(), "stuck", 30_000, true);
    let (e, synced) = fill(&mut rec);
    let text = e.to_string();
    assert!(text.contains("kata episodes recover"), "{text}");
    assert!(matches!(
        e,
        RecordError::WriteFailed {
            salvage: Salvage::LeftPart { .. },
            ..
        }
    ));
    assert!(matches!(
        rec.write(ChannelId(1), 0, 0, b""),
        Err(RecordError::Closed { .. })
    ));
    drop(rec);
    let report = recover_dir(dir.path()).unwrap();
    assert_eq!(report.recovered.len(), 1, "{report:?}");
    let payloads = strict_payloads(&dir.path().join("stuck.mcap"));
    assert!(payloads.len() as u64 >= synced && synced > 0);
    for (i, p) in payloads.iter().enumerate() {
        assert_eq!(p, &cdr_string(&format!("msg {i}")));
    }
}

#[test]
fn a_device_with_no_space_at_all_fails_at_create_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let Ok(full) = File::options().write(true).open("/dev/full") else {
        eprintln!("SKIPPED: no /dev/full");
        return;
    };
    let e = Recorder::create_with_sink(
        dir.path(),
        "x",
        test_util::meta(),
        RecordOptions::default(),
        |_| full,
    )
    .err()
    .unwrap();
    let text = e.to_string();
    assert!(
        text.contains("x.mcap.part") && text.contains("No space left"),
        "{text}"
    );
    assert!(!dir.path().join("x.mcap.part").exists());
    assert!(EpisodeStore::new(dir.path()).list().unwrap().is_empty());
}

#[test]
fn a_dropped_recorder_leaves_a_synced_part_that_recovers_whole() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = create(dir.path(), "drop", test_util::small_chunks());
    write_strings(&mut rec, 250);
    drop(rec);
    assert!(dir.path().join("drop.mcap.part").exists());
    let report = recover_dir(dir.path()).unwrap();
    assert_eq!(report.recovered[0].messages, 250);
    assert_eq!(strict_payloads(&dir.path().join("drop.mcap")).len(), 250);
}
