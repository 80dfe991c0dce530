//! The `DROM_HOME` layout: one place for every path and seed the commands share.

use std::path::{Path, PathBuf};

/// The augmentation seed of `drom augment`, `drom train`, `drom plot` and `drom dev`, so
/// that they share one dataset cache.
pub const DATA_SEED: u64 = 7;

/// The name of the checkpoint every command serves unless told otherwise.
pub const DEFAULT_MODEL: &str = "default";

/// The release checkpoint shipped with the code, relative to the project root (where the
/// commands run, as for `skills/` and `robots/`); `DROM_RELEASE_MODEL` names another.
pub const RELEASE_MODEL: &str = "models/diffusion/release";

/// `DROM_HOME` (default `~/.cache/drom`) and what lives under it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Home {
    /// The folder itself.
    pub root: PathBuf,
}

impl Home {
    /// The home `DROM_HOME` names, or the default.
    pub fn from_env() -> Home {
        Home {
            root: drom_dataset::drom_home(),
        }
    }

    /// A home at `root` (tests use a temporary one).
    pub fn at(root: impl Into<PathBuf>) -> Home {
        Home { root: root.into() }
    }

    /// The all-MiniLM-L6-v2 files (`DROM_MINILM_DIR` wins).
    pub fn minilm_dir(&self) -> PathBuf {
        drom_language::default_model_dir(&self.root)
    }

    /// The embedded planner's GGUF file.
    pub fn llm_file(&self) -> PathBuf {
        self.root
            .join("models")
            .join("llm")
            .join(drom_planner::DEFAULT_LLM_FILE)
    }

    /// The diffusion checkpoint called `name`.
    pub fn model_dir(&self, name: &str) -> PathBuf {
        self.root.join("models").join("diffusion").join(name)
    }

    /// This home's own checkpoint: what `drom train` and fine-tunes write.
    pub fn default_model_dir(&self) -> PathBuf {
        self.model_dir(DEFAULT_MODEL)
    }

    /// The checkpoint commands serve: this home's own when it has one, else the release
    /// checkpoint shipped with the code ([`RELEASE_MODEL`]).
    pub fn served_model_dir(&self) -> PathBuf {
        let own = self.default_model_dir();
        if own.join("manifest.json").is_file() {
            return own;
        }
        std::env::var_os("DROM_RELEASE_MODEL")
            .map_or_else(|| PathBuf::from(RELEASE_MODEL), PathBuf::from)
    }

    /// PNG frames of a run called `slug`.
    pub fn frames_dir(&self, slug: &str) -> PathBuf {
        self.root.join("frames").join(slug)
    }

    /// Evaluation outputs (heat maps, reports).
    pub fn eval_dir(&self) -> PathBuf {
        self.root.join("eval")
    }

    /// The folder itself, for the caches that take one (embeddings, datasets).
    pub fn path(&self) -> &Path {
        &self.root
    }
}
