use super::*;
use crate::episode::meta::Outcome;
use crate::episode::recording::Recorder;
use crate::episode::store::MetaEdit;
use crate::episode::test_util::{self, cdr_string, strict_payloads};

/// Check that `path` holds `msg 0`, `msg 1`, ... and at least `min` of them.
fn assert_prefix(path: &Path, min: u64) -> u64 {
    let payloads = strict_payloads(path);
    for (i, p) in payloads.iter().enumerate() {
        assert_eq!(
            p,
            &cdr_string(&format!("msg {i}")),
            "message {i} of {}",
            path.display()
        );
    }
    assert!(payloads.len() as u64 >= min, "{} < {min}", payloads.len());
    payloads.len() as u64
}

#[test]
fn a_part_cut_at_any_offset_recovers_every_message_synced_before_it() {
    let src = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(
        src.path(),
        "ep",
        test_util::meta(),
        test_util::small_chunks(),
    )
    .unwrap();
    let ch = rec
        .add_channel("/chatter", test_util::STRING, test_util::STRING_DEF)
        .unwrap();
    let mut syncs = vec![rec.last_synced()];
    for i in 0..400u64 {
        rec.write(ch, 1_000 + i, i, &cdr_string(&format!("msg {i}")))
            .unwrap();
        if i % 23 == 22 {
            syncs.push(rec.sync().unwrap());
        }
    }
    syncs.push(rec.sync().unwrap());
    let part = rec.path().to_path_buf();
    let bytes = fs::read(&part).unwrap();
    rec.discard().unwrap();
    assert!(syncs.len() > 10);

    let step = (bytes.len() / 150).max(1);
    let mut cuts: Vec<u64> = (0..bytes.len() as u64).step_by(step).collect();
    for s in &syncs {
        cuts.extend([s.bytes.saturating_sub(1), s.bytes, s.bytes + 1]);
    }
    cuts.push(bytes.len() as u64);
    let mut nothing = 0;
    for cut in cuts {
        let cut = cut.min(bytes.len() as u64);
        let dir = tempfile::tempdir().unwrap();
        let part = dir.path().join("ep.mcap.part");
        fs::write(&part, &bytes[..cut as usize]).unwrap();
        let synced = syncs
            .iter()
            .filter(|s| s.bytes <= cut)
            .map(|s| s.messages)
            .max()
            .unwrap_or(0);
        let report = recover_dir(dir.path()).unwrap();
        if synced == 0 && report.recovered.is_empty() {
            assert_eq!(report.unsalvageable.len(), 1, "cut {cut}: {report:?}");
            assert!(part.exists(), "an unsalvageable part stays");
            nothing += 1;
            continue;
        }
        assert_eq!(report.recovered.len(), 1, "cut {cut}: {report:?}");
        assert!(!part.exists());
        let out = dir.path().join("ep.mcap");
        let n = assert_prefix(&out, synced);
        assert_eq!(report.recovered[0].messages, n);
        let info = EpisodeStore::new(dir.path()).get("ep").unwrap();
        assert_eq!((info.status, info.message_count), (Status::Recovered, n));
        assert_eq!(
            info.meta,
            test_util::meta(),
            "metadata from the start record"
        );
        let file = EpisodeFile::open(&out).unwrap();
        assert_eq!(file.final_record(), Some(&info.final_record()));
    }
    assert!(nothing > 0, "some cuts fall before the first message");
}

#[test]
fn a_part_without_messages_is_reported_and_kept() {
    let dir = tempfile::tempdir().unwrap();
    let rec = Recorder::create(dir.path(), "empty", test_util::meta(), Default::default()).unwrap();
    drop(rec);
    let part = dir.path().join("empty.mcap.part");
    let report = recover_dir(dir.path()).unwrap();
    assert!(report.recovered.is_empty());
    assert_eq!(report.unsalvageable.len(), 1);
    assert_eq!(report.unsalvageable[0].id, "empty");
    assert!(report.unsalvageable[0].reason.contains("no complete chunk"));
    assert!(part.exists());
    assert_eq!(
        EpisodeStore::new(dir.path()).get("empty").unwrap().status,
        Status::Recording
    );
    // Garbage is reported as well.
    fs::write(dir.path().join("junk.mcap.part"), b"not mcap").unwrap();
    let report = recover_dir(dir.path()).unwrap();
    assert_eq!(report.unsalvageable.len(), 2, "{report:?}");
}

#[test]
fn a_live_recording_is_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec =
        Recorder::create(dir.path(), "live", test_util::meta(), Default::default()).unwrap();
    test_util::write_strings(&mut rec, 10);
    rec.sync().unwrap();
    let report = recover_dir(dir.path()).unwrap();
    assert_eq!(report.busy, ["live"]);
    assert!(report.recovered.is_empty() && report.unsalvageable.is_empty());
    let info = rec.finish(Outcome::Success, "").unwrap();
    assert_eq!(EpisodeStore::new(dir.path()).get("live").unwrap(), info);
}

#[test]
fn closed_files_missing_from_the_index_are_added_and_stale_ones_rewritten() {
    let dir = tempfile::tempdir().unwrap();
    for id in ["a", "b"] {
        let mut rec =
            Recorder::create(dir.path(), id, test_util::meta(), test_util::small_chunks()).unwrap();
        test_util::write_strings(&mut rec, 50);
        rec.finish(Outcome::Success, "fine").unwrap();
    }
    let store = EpisodeStore::new(dir.path());
    let before = store.list().unwrap();
    // A crash after the index commit of a relabel: the index has new labels, the file old ones.
    let mut entries = store.list().unwrap();
    let edit = MetaEdit {
        set_labels: BTreeMap::from([("new".into(), "yes".into())]),
        ..MetaEdit::default()
    };
    edit.apply(&mut entries[1]).unwrap();
    store.save_index(&mut entries).unwrap();
    let report = recover_dir(dir.path()).unwrap();
    assert_eq!(report.refreshed, ["b"]);
    let file = EpisodeFile::open(&store.file_path("b")).unwrap();
    assert_eq!(file.info().unwrap().meta.labels["new"], "yes");
    assert_prefix(&store.file_path("b"), 50);
    // A lost index is rebuilt from the files' own metadata.
    fs::remove_file(store.index_path()).unwrap();
    let report = recover_dir(dir.path()).unwrap();
    assert_eq!(report.reindexed, ["a", "b"]);
    assert!(report.refreshed.is_empty(), "{report:?}");
    let after = store.list().unwrap();
    assert_eq!(after[0], before[0]);
    assert_eq!(after[1].meta.labels["new"], "yes");
    // Nothing left to do.
    let report = recover_dir(dir.path()).unwrap();
    assert_eq!(report, RecoverReport::default());
}

#[test]
fn a_part_next_to_its_closed_file_is_removed() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(
        dir.path(),
        "a",
        test_util::meta(),
        test_util::small_chunks(),
    )
    .unwrap();
    test_util::write_strings(&mut rec, 30);
    rec.finish(Outcome::Success, "").unwrap();
    let part = dir.path().join("a.mcap.part");
    fs::write(&part, b"leftover").unwrap();
    fs::write(dir.path().join(".a.mcap.tmp"), b"leftover").unwrap();
    let report = recover_dir(dir.path()).unwrap();
    assert!(!part.exists());
    assert_eq!(report.removed_leftovers.len(), 2);
    assert!(report.unsalvageable.is_empty(), "{report:?}");
    assert_prefix(&dir.path().join("a.mcap"), 30);
}
