//! Helpers for the episode tests: CDR strings, a recorder with fixed
//! metadata, a disk that fills up.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;

use super::meta::{EpisodeKind, EpisodeMeta};
use super::recording::{RecordOptions, Recorder, Sink};

/// `std_msgs/msg/String` type name.
pub const STRING: &str = "std_msgs/msg/String";
/// Its definition.
pub const STRING_DEF: &str = "string data";

/// CDR (little endian) of a `std_msgs/msg/String`.
pub fn cdr_string(s: &str) -> Vec<u8> {
    let mut v = vec![0, 1, 0, 0];
    v.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
    v.extend_from_slice(s.as_bytes());
    v.push(0);
    v
}

/// Metadata with every field set.
pub fn meta() -> EpisodeMeta {
    EpisodeMeta {
        labels: BTreeMap::from([
            ("f_style".to_string(), "100".to_string()),
            ("task".to_string(), "reach".to_string()),
        ]),
        operator: "ada".into(),
        robot: "tendon-1dof".into(),
        robot_profile: "tendon-1dof".into(),
        robot_profile_hash: "abc123".into(),
        device: "keyboard".into(),
        kind: EpisodeKind::Demonstration,
    }
}

/// Small chunks so that a few messages make several of them.
pub fn small_chunks() -> RecordOptions {
    RecordOptions {
        chunk_size: 2_000,
        ..RecordOptions::default()
    }
}

/// Write `n` messages `msg {i}` on topic `/chatter`, log time `1_000 + i` ns.
pub fn write_strings<S: Sink>(rec: &mut Recorder<S>, n: u64) {
    let ch = rec.add_channel("/chatter", STRING, STRING_DEF).unwrap();
    for i in 0..n {
        rec.write(ch, 1_000 + i, 500 + i, &cdr_string(&format!("msg {i}")))
            .unwrap();
    }
}

/// The payloads of every message in an MCAP file, read strictly by the mcap crate.
pub fn strict_payloads(path: &Path) -> Vec<Vec<u8>> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap().data.into_owned())
        .collect()
}

/// A file on a disk with room for `limit` bytes: writes past it fail with
/// ENOSPC (after writing what fits); cutting the file frees room again. With
/// `stuck`, every write fails after the first failure.
pub struct FullDisk {
    pub file: File,
    pub limit: u64,
    pub stuck: bool,
    pos: u64,
    failed: bool,
}

impl FullDisk {
    pub fn new(file: File, limit: u64, stuck: bool) -> Self {
        Self {
            file,
            limit,
            stuck,
            pos: 0,
            failed: false,
        }
    }
    fn enospc(&mut self) -> io::Error {
        self.failed = true;
        io::Error::from_raw_os_error(28)
    }
}

impl Write for FullDisk {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        if self.stuck && self.failed {
            return Err(self.enospc());
        }
        let room = self.limit.saturating_sub(self.pos) as usize;
        if room == 0 && !buf.is_empty() {
            return Err(self.enospc());
        }
        let n = self.file.write(&buf[..buf.len().min(room)])?;
        self.pos += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl Seek for FullDisk {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        self.pos = self.file.seek(to)?;
        Ok(self.pos)
    }
}

impl Sink for FullDisk {
    fn sync_data(&mut self) -> io::Result<()> {
        if self.stuck && self.failed {
            return Err(self.enospc());
        }
        self.file.sync_data()
    }
    fn set_len(&mut self, len: u64) -> io::Result<()> {
        if self.stuck && self.failed {
            return Err(self.enospc());
        }
        self.file.set_len(len)
    }
}
