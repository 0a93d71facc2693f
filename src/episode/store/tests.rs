use super::*;
use crate::episode::reading::EpisodeFile;
use crate::episode::recording::Recorder;
use crate::episode::test_util::{self, cdr_string, strict_payloads, write_strings};

fn recorded(dir: &Path, id: &str) -> EpisodeInfo {
    let mut rec = Recorder::create(dir, id, test_util::meta(), test_util::small_chunks()).unwrap();
    write_strings(&mut rec, 120);
    rec.finish(Outcome::Unknown, "").unwrap()
}

#[test]
fn relabel_changes_the_index_and_the_file_and_keeps_the_messages() {
    let dir = tempfile::tempdir().unwrap();
    recorded(dir.path(), "a");
    let store = EpisodeStore::new(dir.path());
    let edit = MetaEdit {
        set_labels: BTreeMap::from([
            ("beta".into(), "0.2".into()),
            ("task".into(), "lift".into()),
        ]),
        remove_labels: vec!["f_style".into()],
        outcome: Some(Outcome::Failure),
        notes: Some("dropped it".into()),
    };
    let info = store.relabel("a", &edit).unwrap();
    assert_eq!(
        info.meta.labels,
        BTreeMap::from([
            ("beta".into(), "0.2".into()),
            ("task".into(), "lift".into())
        ])
    );
    assert_eq!(store.get("a").unwrap(), info);
    let path = store.file_path("a");
    let file = EpisodeFile::open(&path).unwrap();
    assert_eq!(file.final_record(), Some(&info.final_record()));
    assert_eq!(file.info().unwrap().outcome, Outcome::Failure);
    assert_eq!(info.size_bytes, file.size_bytes);
    let payloads = strict_payloads(&path);
    assert_eq!(payloads.len(), 120);
    assert_eq!(payloads[119], cdr_string("msg 119"));
    assert!(!store.tmp_path("a").exists());
    let bad = MetaEdit {
        set_labels: BTreeMap::from([("bad key".into(), "v".into())]),
        ..MetaEdit::default()
    };
    assert!(store.relabel("a", &bad).is_err());
    assert!(matches!(
        store.relabel("zz", &edit),
        Err(StoreError::Unknown { .. })
    ));
}

#[test]
fn relabel_refuses_an_episode_being_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let rec = Recorder::create(dir.path(), "live", test_util::meta(), Default::default()).unwrap();
    let e = EpisodeStore::new(dir.path())
        .relabel("live", &MetaEdit::default())
        .unwrap_err();
    assert!(matches!(e, StoreError::Recording { .. }), "{e}");
    rec.discard().unwrap();
}

#[test]
fn remove_deletes_the_file_then_the_entry() {
    let dir = tempfile::tempdir().unwrap();
    recorded(dir.path(), "a");
    recorded(dir.path(), "b");
    let store = EpisodeStore::new(dir.path());
    store.remove("a").unwrap();
    assert!(!store.file_path("a").exists());
    let ids: Vec<_> = store.list().unwrap().into_iter().map(|e| e.id).collect();
    assert_eq!(ids, ["b"]);
    assert!(matches!(store.remove("a"), Err(StoreError::Unknown { .. })));
    // An entry whose file is already gone is removed too.
    fs::remove_file(store.file_path("b")).unwrap();
    store.remove("b").unwrap();
    assert!(store.list().unwrap().is_empty());
}

#[test]
fn a_bad_index_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let store = EpisodeStore::new(dir.path());
    assert!(
        store.list().unwrap().is_empty(),
        "missing index: no episodes"
    );
    fs::write(
        store.index_path(),
        r#"{"format_version": 7, "episodes": []}"#,
    )
    .unwrap();
    let e = store.list().unwrap_err().to_string();
    assert!(
        e.contains("episodes.json") && e.contains("format_version 7"),
        "{e}"
    );
    fs::write(store.index_path(), "{").unwrap();
    let e = store.list().unwrap_err().to_string();
    assert!(
        e.contains("episodes.json") && e.contains("bad episode index"),
        "{e}"
    );
}

#[test]
fn the_index_is_written_atomically_in_order() {
    let dir = tempfile::tempdir().unwrap();
    let b = recorded(dir.path(), "b");
    let a = recorded(dir.path(), "a");
    let store = EpisodeStore::new(dir.path());
    let ids: Vec<_> = store.list().unwrap().into_iter().map(|e| e.id).collect();
    assert_eq!(ids, ["b", "a"], "by start time");
    assert!(b.start_time <= a.start_time);
    let names: Vec<_> = fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(names.is_empty(), "{names:?}");
    let text = fs::read_to_string(store.index_path()).unwrap();
    let disk: IndexFileV1 = serde_json::from_str(&text).unwrap();
    assert_eq!(disk.format_version, FORMAT_VERSION);
    assert_eq!(disk.episodes[1].file, "a.mcap");
}
