//! A folder of several files published as one: `dir` is a symbolic link to its newest
//! complete generation under `<dir>.generations/`, and a new generation is switched in by
//! one rename of that link. A reader that opens `dir/…` sees one generation's files,
//! never a mix of two; a writer killed at any point leaves the last published
//! generation in place, and its unfinished `.partial` folder is removed by the next
//! writer.
//!
//! A `dir` that is still a plain folder (written before generations, or by hand) becomes
//! the first generation on the first publish, so nothing in it is lost.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::Error;
use crate::fs::{FolderLock, sync_dir};

/// Generations kept by default: the one in use and the two before it.
pub const KEPT_GENERATIONS: usize = 3;

const PARTIAL: &str = ".partial";

static LINKS: AtomicU64 = AtomicU64::new(0);

/// The generations of one published folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Generations {
    dir: PathBuf,
    root: PathBuf,
}

/// A generation being written, with the writer's lock held until it is published or
/// dropped.
#[derive(Debug)]
pub struct Staging {
    /// The folder to write the generation's files into.
    pub path: PathBuf,
    number: u64,
    _lock: FolderLock,
}

impl Generations {
    /// The generations of `dir`, kept beside it in `<dir>.generations/`.
    pub fn of(dir: &Path) -> Generations {
        Generations {
            dir: dir.to_path_buf(),
            root: sibling(dir, "generations"),
        }
    }

    /// The published generations' folders, oldest first.
    pub fn list(&self) -> Vec<PathBuf> {
        self.numbered(false)
            .into_iter()
            .map(|(_, path)| path)
            .collect()
    }

    /// The generation `dir` points to, if it is a link to one.
    pub fn current(&self) -> Option<PathBuf> {
        target_of(&self.dir).filter(|path| path.is_dir())
    }

    /// Starts the next generation: takes the writer's lock (waiting for another writer,
    /// `waiting` told who), removes generations left unfinished by a killed writer, and
    /// creates an empty folder to write into.
    pub fn begin(&self, doing: &str, waiting: impl FnOnce(&str)) -> Result<Staging, Error> {
        let lock = FolderLock::acquire(&self.root, doing, waiting)?;
        for (_, partial) in self.numbered(true) {
            std::fs::remove_dir_all(&partial)
                .map_err(|e| Error::io(&partial, "cannot remove an unfinished generation", e))?;
        }
        self.repair()?;
        let number = self.numbered(false).last().map_or(1, |(n, _)| n + 1).max(1);
        let path = self.root.join(format!("{number:06}{PARTIAL}"));
        std::fs::create_dir_all(&path).map_err(|e| Error::io(&path, "cannot create", e))?;
        Ok(Staging {
            path,
            number,
            _lock: lock,
        })
    }

    /// Publishes a written generation: syncs it, renames it to its number, points `dir`
    /// at it (and `<dir>.previous` at the one it replaces), and removes all but the
    /// `keep` newest generations. Returns the published folder.
    pub fn publish(&self, staging: Staging, keep: usize) -> Result<PathBuf, Error> {
        sync_tree(&staging.path)?;
        let published = self.root.join(format!("{:06}", staging.number));
        std::fs::rename(&staging.path, &published)
            .map_err(|e| Error::io(&published, "cannot publish", e))?;
        sync_dir(&self.root)?;
        let before = self.current();
        let kept = self.point(&self.dir, &published, Plain::KeepAsGeneration)?;
        if let Some(before) = before.or(kept) {
            let previous = sibling(&self.dir, "previous");
            self.point(&previous, &before, Plain::Remove)?;
        }
        self.prune(keep.max(1), &published)?;
        drop(staging);
        Ok(published)
    }

    /// Points `link` at `target` by one rename of a new link over it. A plain folder at
    /// `link` is first moved in as generation 0 (one published before generations) or
    /// removed (an old backup), as `plain` says; the generation it became is returned.
    fn point(&self, link: &Path, target: &Path, plain: Plain) -> Result<Option<PathBuf>, Error> {
        let parent = link.parent().unwrap_or(Path::new("."));
        let mut kept_as = None;
        if let Ok(meta) = std::fs::symlink_metadata(link)
            && meta.is_dir()
        {
            let empty = std::fs::read_dir(link)
                .map(|mut entries| entries.next().is_none())
                .unwrap_or(false);
            match (empty, plain) {
                (true, _) => {
                    std::fs::remove_dir(link).map_err(|e| Error::io(link, "cannot replace", e))?
                }
                (false, Plain::Remove) => std::fs::remove_dir_all(link)
                    .map_err(|e| Error::io(link, "cannot replace", e))?,
                (false, Plain::KeepAsGeneration) => {
                    let kept = self.root.join(format!("{:06}", 0));
                    if kept.exists() {
                        return Err(Error::io(
                            link,
                            "cannot keep this folder as generation 0 (there is one already; move it away)",
                            std::io::Error::from(std::io::ErrorKind::AlreadyExists),
                        ));
                    }
                    std::fs::rename(link, &kept)
                        .map_err(|e| Error::io(link, "cannot keep as generation 0", e))?;
                    kept_as = Some(kept);
                }
            }
        }
        let relative = relative_to(parent, target);
        let serial = LINKS.fetch_add(1, Ordering::Relaxed);
        let name = link
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let tmp = parent.join(format!(".{name}.{}-{serial}.link", std::process::id()));
        let _ = std::fs::remove_file(&tmp);
        symlink(&relative, &tmp).map_err(|e| Error::io(&tmp, "cannot create link", e))?;
        std::fs::rename(&tmp, link).map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            Error::io(link, "cannot switch", e)
        })?;
        sync_dir(parent)?;
        Ok(kept_as)
    }

    /// After a writer died between moving a plain `dir` in as generation 0 and linking
    /// the new one: `dir` is missing, so it is pointed at the newest generation.
    fn repair(&self) -> Result<(), Error> {
        if std::fs::symlink_metadata(&self.dir).is_ok() {
            return Ok(());
        }
        match self.numbered(false).last() {
            Some((_, newest)) => {
                let newest = newest.clone();
                self.point(&self.dir, &newest, Plain::KeepAsGeneration)
                    .map(|_| ())
            }
            None => Ok(()),
        }
    }

    fn prune(&self, keep: usize, published: &Path) -> Result<(), Error> {
        let all = self.numbered(false);
        let previous = target_of(&sibling(&self.dir, "previous"));
        let excess = all.len().saturating_sub(keep);
        for (_, path) in all.into_iter().take(excess) {
            if path == published || Some(&path) == previous.as_ref() {
                continue;
            }
            std::fs::remove_dir_all(&path)
                .map_err(|e| Error::io(&path, "cannot remove an old generation", e))?;
        }
        Ok(())
    }

    /// Numbered entries of the root, oldest first: published ones, or `.partial` ones.
    fn numbered(&self, partial: bool) -> Vec<(u64, PathBuf)> {
        let Ok(entries) = std::fs::read_dir(&self.root) else {
            return Vec::new();
        };
        let mut out: Vec<(u64, PathBuf)> = entries
            .flatten()
            .filter(|e| e.file_type().is_ok_and(|t| t.is_dir()))
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                let digits = match partial {
                    true => name.strip_suffix(PARTIAL)?.to_owned(),
                    false => name.clone(),
                };
                let number = digits.parse::<u64>().ok()?;
                Some((number, e.path()))
            })
            .collect();
        out.sort();
        out
    }
}

/// What [`Generations::point`] does with a plain folder where the link goes.
#[derive(Debug, Clone, Copy)]
enum Plain {
    KeepAsGeneration,
    Remove,
}

/// Where the symbolic link `link` points, resolved against its folder.
fn target_of(link: &Path) -> Option<PathBuf> {
    let target = std::fs::read_link(link).ok()?;
    Some(link.parent().unwrap_or(Path::new(".")).join(target))
}

/// `dir` with `.suffix` after its name.
fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dir.with_file_name(format!("{name}.{suffix}"))
}

/// `target` relative to `base` where it lies under it (links survive moving the
/// folder that holds both), else as given.
fn relative_to(base: &Path, target: &Path) -> PathBuf {
    target
        .strip_prefix(base)
        .map(Path::to_path_buf)
        .unwrap_or_else(|_| target.to_path_buf())
}

#[cfg(unix)]
fn symlink(target: &Path, link: &Path) -> std::io::Result<()> {
    std::os::unix::fs::symlink(target, link)
}

#[cfg(not(unix))]
fn symlink(_target: &Path, _link: &Path) -> std::io::Result<()> {
    Err(std::io::Error::other(
        "published generations need symbolic links (Unix)",
    ))
}

/// Syncs every file and folder under `dir` (a generation before it is published).
fn sync_tree(dir: &Path) -> Result<(), Error> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, "cannot read", e))?;
    for entry in entries.flatten() {
        let path = entry.path();
        match entry.file_type() {
            Ok(t) if t.is_dir() => sync_tree(&path)?,
            Ok(t) if t.is_file() => {
                std::fs::File::open(&path)
                    .and_then(|f| f.sync_all())
                    .map_err(|e| Error::io(&path, "cannot sync", e))?;
            }
            _ => {}
        }
    }
    sync_dir(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn publish(generations: &Generations, text: &str) -> PathBuf {
        let staging = generations.begin("testing", |_| {}).unwrap();
        std::fs::write(staging.path.join("a.txt"), text).unwrap();
        std::fs::write(staging.path.join("b.txt"), text).unwrap();
        generations.publish(staging, 2).unwrap()
    }

    fn read(dir: &Path) -> (String, String) {
        (
            std::fs::read_to_string(dir.join("a.txt")).unwrap(),
            std::fs::read_to_string(dir.join("b.txt")).unwrap(),
        )
    }

    #[test]
    fn a_published_generation_replaces_the_last_as_one() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("model");
        let generations = Generations::of(&dir);
        publish(&generations, "one");
        assert_eq!(read(&dir), ("one".into(), "one".into()));
        publish(&generations, "two");
        assert_eq!(read(&dir), ("two".into(), "two".into()));
        assert_eq!(read(&root.path().join("model.previous")).0, "one");
        publish(&generations, "three");
        // Two kept: the one in use and the one before.
        assert_eq!(generations.list().len(), 2);
        assert_eq!(read(&dir).0, "three");
        assert_eq!(read(&root.path().join("model.previous")).0, "two");
    }

    #[test]
    fn a_writer_killed_before_publishing_leaves_the_last_generation() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("model");
        let generations = Generations::of(&dir);
        publish(&generations, "kept");
        // A writer that dies mid-write: its staging folder stays, unpublished.
        let staging = generations.begin("testing", |_| {}).unwrap();
        std::fs::write(staging.path.join("a.txt"), "half").unwrap();
        let unfinished = staging.path.clone();
        drop(staging);
        assert_eq!(read(&dir), ("kept".into(), "kept".into()));
        // The next writer clears it away and publishes.
        publish(&generations, "next");
        assert!(!unfinished.exists());
        assert_eq!(read(&dir).0, "next");
    }

    #[test]
    fn a_plain_folder_becomes_the_first_generation() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("model");
        std::fs::create_dir(&dir).unwrap();
        std::fs::write(dir.join("a.txt"), "old").unwrap();
        std::fs::write(dir.join("b.txt"), "old").unwrap();
        let generations = Generations::of(&dir);
        publish(&generations, "new");
        assert_eq!(read(&dir).0, "new");
        assert_eq!(read(&root.path().join("model.previous")).0, "old");
        // A writer that died between moving the plain folder in and linking the new one.
        std::fs::remove_file(&dir).unwrap();
        let staging = generations.begin("testing", |_| {}).unwrap();
        assert_eq!(read(&dir).0, "new");
        drop(staging);
    }
}
