//! Content hashes of files and folders, the keys of every cache entry.

use std::io::Read;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::Error;
use crate::error::Location;

/// Largest file a folder hash reads (a link to `/dev/zero` or a stray video would
/// otherwise be read without end).
pub const MAX_HASHED_FILE_BYTES: u64 = 1 << 30;

/// The hex SHA-256 of a folder's content: every file below it (names and bytes), in
/// sorted order, skipping hidden files and editor back-ups, which do not change a skill.
///
/// Symbolic links are followed (a demo folder shared between skills is hashed as its
/// content), with a guard: a link back to a folder being walked is an error, as is
/// anything below that is not a regular file or folder (a FIFO would block the read
/// forever, a device never end) or a file over [`MAX_HASHED_FILE_BYTES`]. Files are
/// hashed as they are read, not loaded whole.
pub fn hash_dir(dir: &Path) -> Result<String, Error> {
    hash_dir_except(dir, &[])
}

/// [`hash_dir`] without the files directly in `dir` named in `skipped`.
pub fn hash_dir_except(dir: &Path, skipped: &[&str]) -> Result<String, Error> {
    let mut files = Vec::new();
    collect_files(dir, &mut Vec::new(), &mut files)?;
    files.retain(|f| {
        f.parent() != Some(dir)
            || !f
                .file_name()
                .is_some_and(|name| skipped.iter().any(|s| name == *s))
    });
    files.sort();
    let mut hasher = Sha256::new();
    for file in &files {
        let relative = file.strip_prefix(dir).unwrap_or(file);
        let mut reader =
            std::fs::File::open(file).map_err(|e| Error::io(file, "cannot read", e))?;
        let length = reader
            .metadata()
            .map_err(|e| Error::io(file, "cannot read", e))?
            .len();
        hasher.update(relative.to_string_lossy().as_bytes());
        hasher.update([0u8]);
        hasher.update(length.to_le_bytes());
        let mut copied = 0u64;
        let mut buffer = vec![0u8; 64 * 1024];
        let mut limited = (&mut reader).take(length);
        loop {
            let n = limited
                .read(&mut buffer)
                .map_err(|e| Error::io(file, "cannot read", e))?;
            if n == 0 {
                break;
            }
            hasher.update(&buffer[..n]);
            copied += n as u64;
        }
        if copied != length {
            return Err(Error::invalid(
                Location::file(file),
                format!("{length} bytes, as when the hash began"),
                format!("{copied} (the file changed while it was read)"),
            ));
        }
    }
    Ok(hex(&hasher.finalize()))
}

/// The hex SHA-256 of some bytes.
pub fn hash_bytes(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// The regular files below `dir`; `walking` holds the resolved folders being walked.
fn collect_files(
    dir: &Path,
    walking: &mut Vec<PathBuf>,
    out: &mut Vec<PathBuf>,
) -> Result<(), Error> {
    let resolved = dir
        .canonicalize()
        .map_err(|e| Error::io(dir, "cannot resolve", e))?;
    if walking.contains(&resolved) {
        return Err(Error::invalid(
            Location::file(dir),
            "a folder or a link to one outside this folder",
            format!("a link back to {} (a loop)", resolved.display()),
        ));
    }
    walking.push(resolved);
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, "cannot list", e))?;
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, "cannot list", e))?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || name.ends_with('~') || name.ends_with(".swp") {
            continue;
        }
        // Through links: what the name leads to.
        let meta = std::fs::metadata(&path).map_err(|e| Error::io(&path, "cannot read", e))?;
        if meta.is_dir() {
            collect_files(&path, walking, out)?;
        } else if !meta.is_file() {
            return Err(Error::invalid(
                Location::file(&path),
                "a regular file or a folder",
                "a FIFO, socket or device (reading it could block or never end)",
            ));
        } else if meta.len() > MAX_HASHED_FILE_BYTES {
            return Err(Error::invalid(
                Location::file(&path),
                format!("a file of at most {MAX_HASHED_FILE_BYTES} bytes"),
                format!("{} bytes", meta.len()),
            ));
        } else {
            out.push(path);
        }
    }
    walking.pop();
    Ok(())
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_changes_with_content_but_not_with_backups() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.txt"), "one").unwrap();
        let first = hash_dir(dir.path()).unwrap();
        std::fs::write(dir.path().join("a.txt~"), "backup").unwrap();
        assert_eq!(hash_dir(dir.path()).unwrap(), first);
        std::fs::write(dir.path().join("a.txt"), "two").unwrap();
        assert_ne!(hash_dir(dir.path()).unwrap(), first);
    }

    #[test]
    fn a_skipped_file_changes_nothing_but_one_of_its_name_below_does() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("skill.yaml"), "id: x").unwrap();
        std::fs::create_dir(dir.path().join("demos")).unwrap();
        std::fs::write(dir.path().join("demos/notes.txt"), "a").unwrap();
        let skip = ["notes.txt"];
        let first = hash_dir_except(dir.path(), &skip).unwrap();
        std::fs::write(dir.path().join("notes.txt"), "words").unwrap();
        assert_eq!(hash_dir_except(dir.path(), &skip).unwrap(), first);
        assert_ne!(hash_dir(dir.path()).unwrap(), first);
        std::fs::write(dir.path().join("demos/notes.txt"), "b").unwrap();
        assert_ne!(hash_dir_except(dir.path(), &skip).unwrap(), first);
    }

    #[cfg(unix)]
    #[test]
    fn links_are_followed_but_loops_fifos_and_devices_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let skill = dir.path().join("skill");
        let shared = dir.path().join("shared");
        std::fs::create_dir_all(&skill).unwrap();
        std::fs::create_dir_all(&shared).unwrap();
        std::fs::write(shared.join("demo.csv"), "t\n0").unwrap();
        std::os::unix::fs::symlink(&shared, skill.join("demos")).unwrap();
        let linked = hash_dir(&skill).unwrap();
        std::fs::write(shared.join("demo.csv"), "t\n1").unwrap();
        assert_ne!(
            hash_dir(&skill).unwrap(),
            linked,
            "a linked file's content counts"
        );

        std::os::unix::fs::symlink(&skill, shared.join("back")).unwrap();
        let error = hash_dir(&skill).unwrap_err().to_string();
        assert!(error.contains("loop"), "{error}");
        std::fs::remove_file(shared.join("back")).unwrap();

        let fifo = skill.join("notes");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        if made.is_ok_and(|s| s.success()) {
            let error = hash_dir(&skill).unwrap_err().to_string();
            assert!(error.contains("FIFO") && error.contains("notes"), "{error}");
            std::fs::remove_file(&fifo).unwrap();
        }
        std::os::unix::fs::symlink("/dev/zero", skill.join("zero")).unwrap();
        let error = hash_dir(&skill).unwrap_err().to_string();
        assert!(
            error.contains("device") && error.contains("zero"),
            "{error}"
        );
    }

    #[test]
    fn streaming_keeps_the_hash_of_whole_reads() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.txt"), "one").unwrap();
        let mut hasher = Sha256::new();
        hasher.update(b"a.txt");
        hasher.update([0u8]);
        hasher.update(3u64.to_le_bytes());
        hasher.update(b"one");
        assert_eq!(hash_dir(dir.path()).unwrap(), hex(&hasher.finalize()));
    }
}
