use super::*;
use crate::episode::meta::Outcome;
use crate::episode::recording::{RecordOptions, Recorder};
use crate::episode::test_util::{self, cdr_string, write_strings};

fn recorded(dir: &Path, n: u64) -> PathBuf {
    let mut rec =
        Recorder::create(dir, "ep", test_util::meta(), test_util::small_chunks()).unwrap();
    write_strings(&mut rec, n);
    rec.finish(Outcome::Success, "ok").unwrap();
    dir.join("ep.mcap")
}

#[test]
fn summary_and_full_scan_agree() {
    let dir = tempfile::tempdir().unwrap();
    let path = recorded(dir.path(), 200);
    let fast = EpisodeFile::open(&path).unwrap();
    assert!(fast.has_summary && fast.closed);
    let size = fast.size_bytes;
    let slow = EpisodeFile::from_scan(
        &path,
        size,
        fast.profile.clone(),
        fast.library.clone(),
        true,
    )
    .unwrap();
    assert_eq!(fast.channels, slow.channels);
    assert_eq!(fast.metadata, slow.metadata);
    assert_eq!(fast.message_count, 200);
    assert_eq!(slow.message_count, 200);
    assert_eq!(fast.log_range, Some((1_000, 1_199)));
    assert_eq!(fast.log_range, slow.log_range);
    assert_eq!(fast.chunk_count, slow.chunk_count);
    assert_eq!(fast.channels[0].message_count, 200);
    assert_eq!(fast.channels[0].schema_text, "string data");
    let info = fast.info().unwrap();
    assert_eq!(info.message_count, 200);
    assert_eq!(info.meta, test_util::meta());
}

#[test]
fn messages_come_back_in_order_with_their_bytes_and_times() {
    let dir = tempfile::tempdir().unwrap();
    let path = recorded(dir.path(), 150);
    let file = EpisodeFile::open(&path).unwrap();
    let msgs: Vec<_> = file.messages().unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(msgs.len(), 150);
    for (i, m) in msgs.iter().enumerate() {
        assert_eq!(m.data, cdr_string(&format!("msg {i}")));
        assert_eq!(
            (m.log_time_ns, m.publish_time_ns),
            (1_000 + i as u64, 500 + i as u64)
        );
        assert_eq!(m.sequence, i as u32);
        assert_eq!(m.channel.topic, "/chatter");
        assert_eq!(m.channel.schema_name, test_util::STRING);
    }
    let report = verify(&path).unwrap();
    assert!(report.ok(), "{report:?}");
    assert_eq!(report.per_topic["/chatter"], 150);
}

#[test]
fn a_damaged_chunk_is_found_by_verify_and_by_messages() {
    let dir = tempfile::tempdir().unwrap();
    let path = recorded(dir.path(), 300);
    let mut bytes = fs_read(&path);
    // Flip one byte in the middle of the data section (inside some chunk).
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let c = &summary.chunk_indexes[summary.chunk_indexes.len() / 2];
    let at = (c.chunk_start_offset + c.chunk_length / 2) as usize;
    bytes[at] ^= 0x55;
    std::fs::write(&path, &bytes).unwrap();
    let report = verify(&path).unwrap();
    assert!(!report.ok());
    assert!(report.messages < 300);
    let e = report.error.unwrap();
    assert!(e.contains("after"), "{e}");
    let file = EpisodeFile::open(&path).unwrap();
    let results: Vec<_> = file.messages().unwrap().collect();
    let last = results.last().unwrap().as_ref().unwrap_err().to_string();
    assert!(last.contains(&path.display().to_string()), "{last}");
    assert!(results[..results.len() - 1].iter().all(Result::is_ok));
}

#[test]
fn a_file_that_is_not_mcap_is_named_in_the_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    std::fs::write(&path, b"hello, this is not an mcap file").unwrap();
    let e = EpisodeFile::open(&path).unwrap_err().to_string();
    assert!(e.contains("x.mcap") && e.contains("bad magic"), "{e}");
    let e = EpisodeFile::open(&dir.path().join("none.mcap"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("none.mcap"), "{e}");
}

#[test]
fn a_part_file_reads_up_to_its_last_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let mut rec = Recorder::create(
        dir.path(),
        "p",
        test_util::meta(),
        RecordOptions {
            chunk_size: 1_000,
            ..RecordOptions::default()
        },
    )
    .unwrap();
    write_strings(&mut rec, 100);
    let synced = rec.sync().unwrap().messages;
    let path = rec.path().to_path_buf();
    let file = EpisodeFile::open(&path).unwrap();
    assert!(!file.closed);
    assert_eq!(file.message_count, synced);
    assert_eq!(
        file.info().unwrap().status,
        crate::episode::meta::Status::Recording
    );
    let n = file.messages().unwrap().filter(Result::is_ok).count();
    assert_eq!(n as u64, synced);
    rec.discard().unwrap();
}

fn fs_read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap()
}
