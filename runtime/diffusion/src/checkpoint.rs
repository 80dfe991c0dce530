//! Checkpoints: `model.safetensors` (weights), `optimizer.bin` (Adam state, for
//! `--resume`), `loss.csv`, and `manifest.json` written last, so a directory with a
//! manifest is always a complete checkpoint. Every file is written atomically.

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};
use serde::{Deserialize, Serialize};

use crate::DiffusionError;
use crate::config::Config;
use crate::data::SkillMeta;
use crate::model::TemporalUnet;
use crate::normalize::Normalizer;
use crate::train::{EpochRecord, ResumeState, StopReason};

pub const CHECKPOINT_FORMAT: u32 = 1;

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
}

const MANIFEST: &str = "manifest.json";
const WEIGHTS: &str = "model.safetensors";
const OPTIMIZER: &str = "optimizer.bin";
const LOSSES: &str = "loss.csv";

fn write(path: PathBuf, bytes: &[u8]) -> Result<(), DiffusionError> {
    drom_core::fs::atomic_write(&path, bytes).map_err(|e| DiffusionError::Checkpoint {
        path,
        reason: e.to_string(),
    })
}

fn checkpoint_error(path: &Path, reason: impl Into<String>) -> DiffusionError {
    DiffusionError::Checkpoint {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

pub fn save(
    dir: &Path,
    model: &TemporalUnet,
    optimizer: &[u8],
    history: &[EpochRecord],
    manifest: &CheckpointManifest,
) -> Result<(), DiffusionError> {
    std::fs::create_dir_all(dir).map_err(|e| DiffusionError::io(dir, e))?;
    let mut store = SafetensorsStore::from_bytes(None);
    model
        .save_into(&mut store)
        .map_err(|e| checkpoint_error(dir, format!("serialising the weights: {e:?}")))?;
    let weights = store
        .get_bytes()
        .map_err(|e| checkpoint_error(dir, format!("serialising the weights: {e:?}")))?;
    write(dir.join(WEIGHTS), &weights)?;
    write(dir.join(OPTIMIZER), optimizer)?;
    write(dir.join(LOSSES), loss_csv(history).as_bytes())?;
    let json =
        serde_json::to_vec_pretty(manifest).map_err(|e| checkpoint_error(dir, e.to_string()))?;
    write(dir.join(MANIFEST), &json)
}

pub fn loss_csv(history: &[EpochRecord]) -> String {
    let mut out = String::from("epoch,step,train_loss,val_loss,learning_rate,elapsed_s\n");
    for r in history {
        let val = r.val_loss.map(|v| format!("{v:.6}")).unwrap_or_default();
        out.push_str(&format!(
            "{},{},{:.6},{},{:.3e},{:.1}\n",
            r.epoch, r.step, r.train_loss, val, r.learning_rate, r.elapsed_s
        ));
    }
    out
}

fn parse_loss_csv(text: &str) -> Vec<EpochRecord> {
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            Some(EpochRecord {
                epoch: f.first()?.parse().ok()?,
                step: f.get(1)?.parse().ok()?,
                train_loss: f.get(2)?.parse().ok()?,
                val_loss: f.get(3)?.parse().ok(),
                learning_rate: f.get(4)?.parse().ok()?,
                elapsed_s: f.get(5)?.parse().ok()?,
            })
        })
        .collect()
}

pub fn read_manifest(dir: &Path) -> Result<CheckpointManifest, DiffusionError> {
    let path = dir.join(MANIFEST);
    let bytes = std::fs::read(&path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            checkpoint_error(
                dir,
                "no checkpoint here (manifest.json missing); train one with `drom train`",
            )
        } else {
            DiffusionError::io(&path, e)
        }
    })?;
    let manifest: CheckpointManifest =
        serde_json::from_slice(&bytes).map_err(|e| checkpoint_error(&path, e.to_string()))?;
    if manifest.format != CHECKPOINT_FORMAT {
        return Err(checkpoint_error(
            &path,
            format!(
                "format {} is not {CHECKPOINT_FORMAT}; retrain",
                manifest.format
            ),
        ));
    }
    Ok(manifest)
}

/// The model and its manifest, on `device`.
pub fn load(
    dir: &Path,
    device: &Device,
) -> Result<(TemporalUnet, CheckpointManifest), DiffusionError> {
    let manifest = read_manifest(dir)?;
    manifest.config.validate()?;
    let path = dir.join(WEIGHTS);
    let bytes = std::fs::read(&path).map_err(|e| DiffusionError::io(&path, e))?;
    let mut model = TemporalUnet::new(&manifest.config.model, device);
    let mut store = SafetensorsStore::from_bytes(Some(bytes));
    let result = model
        .load_from(&mut store)
        .map_err(|e| checkpoint_error(&path, format!("{e:?}")))?;
    if !result.missing.is_empty() || !result.errors.is_empty() {
        return Err(checkpoint_error(
            &path,
            format!(
                "weights do not match the config: {} missing, {} errors",
                result.missing.len(),
                result.errors.len()
            ),
        ));
    }
    Ok((model, manifest))
}

/// Everything `--resume` needs, on `device`.
pub fn load_resume(
    dir: &Path,
    device: &Device,
) -> Result<(ResumeState, CheckpointManifest), DiffusionError> {
    let (model, manifest) = load(dir, device)?;
    let path = dir.join(OPTIMIZER);
    let optimizer = std::fs::read(&path).map_err(|e| DiffusionError::io(&path, e))?;
    let history = std::fs::read_to_string(dir.join(LOSSES))
        .map(|t| parse_loss_csv(&t))
        .unwrap_or_default();
    Ok((
        ResumeState {
            model,
            optimizer,
            history,
        },
        manifest,
    ))
}

/// What differs between a checkpoint's skills and the registry's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkillSetDiff {
    pub missing_from_model: Vec<String>,
    pub missing_from_registry: Vec<String>,
    /// Skills whose folder changed since training (still usable, but stale).
    pub changed: Vec<String>,
}

/// Refuses a checkpoint whose skills are not the registry's (by id); returns the skills
/// whose folders changed since training so callers can warn.
pub fn check_skill_set(
    manifest: &CheckpointManifest,
    dir: &Path,
    registry: &[(String, String)],
) -> Result<SkillSetDiff, DiffusionError> {
    let mut diff = SkillSetDiff::default();
    for (id, hash) in registry {
        match manifest.skills.iter().find(|s| &s.id == id) {
            None => diff.missing_from_model.push(id.clone()),
            Some(s) if &s.folder_hash != hash => diff.changed.push(id.clone()),
            Some(_) => {}
        }
    }
    for s in &manifest.skills {
        if !registry.iter().any(|(id, _)| id == &s.id) {
            diff.missing_from_registry.push(s.id.clone());
        }
    }
    if !diff.missing_from_model.is_empty() || !diff.missing_from_registry.is_empty() {
        let mut parts = Vec::new();
        if !diff.missing_from_model.is_empty() {
            parts.push(format!(
                "not in the model: {}",
                diff.missing_from_model.join(", ")
            ));
        }
        if !diff.missing_from_registry.is_empty() {
            parts.push(format!(
                "not in the registry: {}",
                diff.missing_from_registry.join(", ")
            ));
        }
        return Err(DiffusionError::SkillSetMismatch {
            path: dir.to_path_buf(),
            detail: parts.join("; "),
        });
    }
    Ok(diff)
}
