//! Writing files so that a crash leaves the old file or the new one, never half of one,
//! and so that two writers of one folder take turns.

use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::Error;

/// Temporary files written by this process so far: with the pid, a name no other writer
/// (thread or process) uses at the same time.
static TEMPORARIES: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed over the target, and the folder synced so that the rename survives a crash.
/// Creates the folder if needed.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create folder", e))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let serial = TEMPORARIES.fetch_add(1, Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.{}-{serial}.tmp", std::process::id()));
    let written = (|| {
        let mut file =
            std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, "cannot create", e))?;
        file.write_all(bytes)
            .map_err(|e| Error::io(&tmp, "cannot write", e))?;
        file.sync_all()
            .map_err(|e| Error::io(&tmp, "cannot sync", e))?;
        drop(file);
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, "cannot rename into place", e))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written?;
    sync_dir(dir)
}

/// Syncs a folder's entries (a rename into it) to disk. Where folders cannot be opened
/// for that (not Unix), a no-op.
pub fn sync_dir(dir: &Path) -> Result<(), Error> {
    #[cfg(unix)]
    {
        std::fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| Error::io(dir, "cannot sync folder", e))?;
    }
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// The name of the lock file [`FolderLock`] takes in a folder.
pub const LOCK_FILE: &str = ".drom.lock";

/// An advisory lock on a folder, held until dropped: one writer of a cache (a dataset and
/// its manifest, a checkpoint swap) at a time, across threads and processes. The lock
/// file records its holder (pid and what it does) for the message a waiting writer gets.
#[derive(Debug)]
pub struct FolderLock {
    file: std::fs::File,
    path: PathBuf,
}

impl FolderLock {
    /// Takes the lock on `dir`, waiting while another writer holds it; `waiting` is called
    /// once with the holder's description before the wait.
    pub fn acquire(
        dir: &Path,
        doing: &str,
        waiting: impl FnOnce(&str),
    ) -> Result<FolderLock, Error> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "cannot create folder", e))?;
        let path = dir.join(LOCK_FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::io(&path, "cannot open lock file", e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                waiting(if holder.is_empty() {
                    "another writer"
                } else {
                    holder
                });
                file.lock()
                    .map_err(|e| Error::io(&path, "cannot lock", e))?;
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(Error::io(&path, "cannot lock", e));
            }
        }
        let who = format!(
            "pid {} ({doing}{})",
            std::process::id(),
            std::env::args()
                .next()
                .map(|a| format!(", {a}"))
                .unwrap_or_default()
        );
        let recorded = file
            .set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| file.write_all(who.as_bytes()))
            .and_then(|()| file.flush());
        recorded.map_err(|e| Error::io(&path, "cannot write lock file", e))?;
        Ok(FolderLock { file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        let _ = self.file.set_len(0);
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_writing_one_file_never_share_a_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("manifest.json");
        std::thread::scope(|scope| {
            for writer in 0..4u8 {
                let path = &path;
                scope.spawn(move || {
                    for _ in 0..50 {
                        atomic_write(path, &[writer; 4096]).unwrap();
                    }
                });
            }
        });
        let last = std::fs::read(&path).unwrap();
        assert_eq!(last.len(), 4096);
        assert!(
            last.iter().all(|b| *b == last[0]),
            "one writer's bytes, whole"
        );
        let left: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(left.is_empty(), "no temporary left behind");
    }

    #[test]
    fn a_second_writer_waits_for_the_first_and_is_told_who_holds_it() {
        let dir = tempfile::tempdir().unwrap();
        let first = FolderLock::acquire(dir.path(), "writing the dataset", |_| {
            panic!("nobody holds it yet")
        })
        .unwrap();
        let (told, heard) = std::sync::mpsc::channel();
        let path = dir.path().to_path_buf();
        let second = std::thread::spawn(move || {
            let lock = FolderLock::acquire(&path, "training", |holder| {
                told.send(holder.to_string()).unwrap();
            })
            .unwrap();
            drop(lock);
        });
        let holder = heard.recv().unwrap();
        assert!(
            holder.contains(&std::process::id().to_string())
                && holder.contains("writing the dataset"),
            "{holder}"
        );
        assert!(
            !second.is_finished(),
            "it waits while the first holds the lock"
        );
        drop(first);
        second.join().unwrap();
    }
}
