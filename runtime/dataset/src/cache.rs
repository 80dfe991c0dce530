use std::path::{Path, PathBuf};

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
