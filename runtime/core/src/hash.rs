//! Content hashes of files and folders, the keys of every cache entry.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::Error;

/// The hex SHA-256 of a folder's content: every file below it (names and bytes), in
/// sorted order, skipping hidden files and editor back-ups, which do not change a skill.
pub fn hash_dir(dir: &Path) -> Result<String, Error> {
    hash_dir_except(dir, &[])
}

/// [`hash_dir`] without the files directly in `dir` named in `skipped`.
pub fn hash_dir_except(dir: &Path, skipped: &[&str]) -> Result<String, Error> {
    let mut files = Vec::new();
    collect_files(dir, &mut files)?;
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
        let bytes = std::fs::read(file).map_err(|e| Error::io(file, "cannot read", e))?;
        hasher.update(relative.to_string_lossy().as_bytes());
        hasher.update([0u8]);
        hasher.update((bytes.len() as u64).to_le_bytes());
        hasher.update(&bytes);
    }
    Ok(hex(&hasher.finalize()))
}

/// The hex SHA-256 of some bytes.
pub fn hash_bytes(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn collect_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), Error> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, "cannot list", e))?;
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, "cannot list", e))?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') || name.ends_with('~') || name.ends_with(".swp") {
            continue;
        }
        if path.is_dir() {
            collect_files(&path, out)?;
        } else {
            out.push(path);
        }
    }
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
}
