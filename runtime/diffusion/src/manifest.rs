//! What `manifest.json` says of a checkpoint: its config, normaliser, skills and losses,
//! and the networks it serves some skills from. Shared by the checkpoint files and the
//! sampler, which keeps the manifest of the model it samples.

use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::data::SkillMeta;
use crate::normalize::Normalizer;
use crate::train::StopReason;

/// Format 2 keeps the U-Net's convolution weights as its products take them (see
/// `channels_last`); format 1 held burn's convolution layouts, and its weights are
/// rewritten when read (its Adam state is not: it cannot be resumed).
pub const CHECKPOINT_FORMAT: u32 = 2;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckpointManifest {
    pub format: u32,
    pub config: Config,
    pub normalizer: Normalizer,
    /// Skills in context order, with what ranking needs to know about each.
    pub skills: Vec<SkillMeta>,
    /// The dataset manifest's hash over every skill folder it was built from.
    pub skill_set_hash: String,
    pub parameters: usize,
    pub epochs: usize,
    pub steps: usize,
    pub stop: StopReason,
    pub final_train_loss: f64,
    pub final_val_loss: Option<f64>,
    pub best_loss: f64,
    pub elapsed_s: f64,
    /// Skills left to the networks this checkpoint was fine-tuned from, each stored as a
    /// checkpoint of its own under this directory; the others are this network's. Empty
    /// when one network serves every skill.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub served_by: Vec<ServedBy>,
    /// SHA-256 of `model.safetensors`, written by `save` and checked on load, so a
    /// corrupt or swapped weights file is refused instead of sampled. Absent in older
    /// checkpoints, which load unchecked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_sha256: Option<String>,
}

/// A network under a checkpoint that serves some of its skills.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ServedBy {
    /// The network's checkpoint directory, relative to the one that lists it.
    pub dir: String,
    pub skills: Vec<String>,
}
