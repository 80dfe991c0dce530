use std::io::Write;
use std::path::{Path, PathBuf};

use crate::DatasetError;

/// The cache root: `DROM_HOME`, else the user's cache directory + `drom`, else `.drom`.
pub fn drom_home() -> PathBuf {
    if let Some(home) = std::env::var_os("DROM_HOME").filter(|v| !v.is_empty()) {
        return PathBuf::from(home);
    }
    dirs::cache_dir()
        .map(|d| d.join("drom"))
        .unwrap_or_else(|| PathBuf::from(".drom"))
}

/// Where datasets live.
#[derive(Debug, Clone)]
pub struct Cache {
    root: PathBuf,
}

impl Cache {
    /// A cache rooted at `root` (created on first write).
    pub fn new(root: impl Into<PathBuf>) -> Cache {
        Cache { root: root.into() }
    }

    /// The root.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `datasets/`.
    pub fn datasets_dir(&self) -> PathBuf {
        self.root.join("datasets")
    }

    /// `datasets/skills/`.
    pub fn entries_dir(&self) -> PathBuf {
        self.datasets_dir().join("skills")
    }

    /// The combined dataset file.
    pub fn dataset_path(&self) -> PathBuf {
        self.datasets_dir().join("dataset.safetensors")
    }

    /// The combined dataset's manifest.
    pub fn manifest_path(&self) -> PathBuf {
        self.datasets_dir().join("manifest.json")
    }
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed over the target.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| DatasetError::Io {
        path: dir.to_path_buf(),
        action: "cannot create folder",
        source: e,
    })?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let io = |source, action| DatasetError::Io {
        path: tmp.clone(),
        action,
        source,
    };
    let mut file = std::fs::File::create(&tmp).map_err(|e| io(e, "cannot create"))?;
    file.write_all(bytes).map_err(|e| io(e, "cannot write"))?;
    file.sync_all().map_err(|e| io(e, "cannot sync"))?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(|e| DatasetError::Io {
        path: path.to_path_buf(),
        action: "cannot rename into place",
        source: e,
    })
}
