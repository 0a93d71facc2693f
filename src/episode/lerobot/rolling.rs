//! LeRobot's chunked files, shared by the data files and the videos:
//! episodes are appended to the open file, a new file starts once it passes
//! its size limit, and a new chunk directory every `chunk_size` files.

use super::LeRobotError;

/// File `file` of chunk directory `chunk`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) struct FileSlot {
    /// The chunk directory's index.
    pub chunk: u64,
    /// The file's index in its chunk.
    pub file: u64,
}

/// A file that episodes are appended to.
pub(crate) trait EpisodeFile: Sized {
    /// Bytes written to it so far.
    fn bytes(&self) -> u64;
    /// Finish and close it.
    fn close(self) -> Result<(), LeRobotError>;
}

/// The files of one kind, as LeRobot rolls them.
pub(crate) struct RollingFiles<F> {
    slot: FileSlot,
    chunk_size: u64,
    limit_bytes: u64,
    open: Option<F>,
    files: usize,
}

impl<F: EpisodeFile> RollingFiles<F> {
    /// A new file past `limit_bytes`, a new chunk every `chunk_size` files.
    pub(crate) fn new(chunk_size: u64, limit_bytes: u64) -> Self {
        RollingFiles {
            slot: FileSlot::default(),
            chunk_size,
            limit_bytes,
            open: None,
            files: 0,
        }
    }

    /// The open file and where it is; `open` starts one when there is none.
    pub(crate) fn current(
        &mut self,
        open: impl FnOnce(FileSlot) -> Result<F, LeRobotError>,
    ) -> Result<(FileSlot, &mut F), LeRobotError> {
        let file = match self.open.take() {
            Some(f) => f,
            None => {
                let f = open(self.slot)?;
                self.files += 1;
                f
            }
        };
        Ok((self.slot, self.open.insert(file)))
    }

    /// An episode is written: close the file and move on once it is full.
    pub(crate) fn episode_done(&mut self) -> Result<(), LeRobotError> {
        if self
            .open
            .as_ref()
            .is_some_and(|f| f.bytes() >= self.limit_bytes)
        {
            if let Some(f) = self.open.take() {
                f.close()?;
            }
            self.slot.file += 1;
            if self.slot.file == self.chunk_size {
                self.slot.chunk += 1;
                self.slot.file = 0;
            }
        }
        Ok(())
    }

    /// Close the last file; how many files were written.
    pub(crate) fn finish(mut self) -> Result<usize, LeRobotError> {
        if let Some(f) = self.open.take() {
            f.close()?;
        }
        Ok(self.files)
    }
}
