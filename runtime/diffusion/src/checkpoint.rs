//! Checkpoints: `model.safetensors` (the weights sampled), `optimizer.bin` (Adam state, for
//! `--resume`), `training.safetensors` (the raw weights `--resume` continues from, where
//! the sampled ones are their moving average), `loss.csv`, and `manifest.json` written
//! last, so a directory with a manifest is always a complete checkpoint. A checkpoint is
//! saved as a new generation of its directory and switched in by one rename
//! ([`drom_core::generations`]).

use std::path::{Path, PathBuf};

use burn::prelude::*;
use burn::store::{ModuleSnapshot, SafetensorsStore};

use drom_core::generations::{Generations, KEPT_GENERATIONS};

use crate::DiffusionError;
use crate::model::TemporalUnet;
use crate::sample::DiffusionModel;
use crate::train::{EpochRecord, ResumeState};

pub use crate::manifest::{CHECKPOINT_FORMAT, CheckpointManifest, ServedBy};

const FORMAT_BURN_CONVOLUTIONS: u32 = 1;

const MANIFEST: &str = "manifest.json";
const WEIGHTS: &str = "model.safetensors";
const TRAINING_WEIGHTS: &str = "training.safetensors";
const OPTIMIZER: &str = "optimizer.bin";
const LOSSES: &str = "loss.csv";
const SERVED: &str = "served";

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

/// Writes a checkpoint: `model` is sampled, `training` (when training kept a moving
/// average apart from its raw weights) is what `--resume` continues from. The networks
/// `manifest.served_by` lists are carried over from the checkpoint now in `dir`.
///
/// Every save is a new generation of `dir` ([`Generations`]): its files are written into
/// a staging folder and switched in by one rename, so a kill at any point leaves the
/// last complete checkpoint, and the [`KEPT_GENERATIONS`] newest stay on disk.
pub fn save(
    dir: &Path,
    model: &TemporalUnet,
    training: Option<&TemporalUnet>,
    optimizer: &[u8],
    history: &[EpochRecord],
    manifest: &CheckpointManifest,
) -> Result<(), DiffusionError> {
    save_generation(dir, model, training, optimizer, history, manifest, None).map(drop)
}

/// [`save`], with the networks that serve some skills (from [`networks_serving`]) written
/// into the new checkpoint and listed in its manifest; returns the manifest written.
pub fn save_serving(
    dir: &Path,
    model: &TemporalUnet,
    training: Option<&TemporalUnet>,
    optimizer: &[u8],
    history: &[EpochRecord],
    manifest: &CheckpointManifest,
    served: &ServedNetworks,
) -> Result<CheckpointManifest, DiffusionError> {
    save_generation(
        dir,
        model,
        training,
        optimizer,
        history,
        manifest,
        Some(served),
    )
}

fn save_generation(
    dir: &Path,
    model: &TemporalUnet,
    training: Option<&TemporalUnet>,
    optimizer: &[u8],
    history: &[EpochRecord],
    manifest: &CheckpointManifest,
    served: Option<&ServedNetworks>,
) -> Result<CheckpointManifest, DiffusionError> {
    let generations = Generations::of(dir);
    // One writer of a checkpoint at a time.
    let staging = generations
        .begin("saving a checkpoint", |holder| {
            eprintln!(
                "waiting for {holder} to finish saving into {}",
                dir.display()
            );
        })
        .map_err(|e| checkpoint_error(dir, e.to_string()))?;
    let new = staging.path.clone();
    let served_by = match served {
        Some(networks) => write_served(&new, networks)?,
        None => {
            for by in &manifest.served_by {
                link_tree(&dir.join(&by.dir), &new.join(&by.dir))?;
            }
            manifest.served_by.clone()
        }
    };
    let weights = weights_bytes(dir, model)?;
    let manifest = CheckpointManifest {
        weights_sha256: Some(drom_core::hash::hash_bytes(&weights)),
        served_by,
        ..manifest.clone()
    };
    write(new.join(WEIGHTS), &weights)?;
    if let Some(raw) = training {
        write(new.join(TRAINING_WEIGHTS), &weights_bytes(dir, raw)?)?;
    }
    write(new.join(OPTIMIZER), optimizer)?;
    write(new.join(LOSSES), loss_csv(history).as_bytes())?;
    let json =
        serde_json::to_vec_pretty(&manifest).map_err(|e| checkpoint_error(dir, e.to_string()))?;
    write(new.join(MANIFEST), &json)?;
    generations
        .publish(staging, KEPT_GENERATIONS)
        .map_err(|e| checkpoint_error(dir, e.to_string()))?;
    Ok(manifest)
}

/// Puts the files under `from` at `to`, hard-linked where the file system allows (a
/// served network is the same bytes in every generation), else copied.
fn link_tree(from: &Path, to: &Path) -> Result<(), DiffusionError> {
    std::fs::create_dir_all(to).map_err(|e| DiffusionError::io(to, e))?;
    let entries = std::fs::read_dir(from).map_err(|e| DiffusionError::io(from, e))?;
    for entry in entries {
        let entry = entry.map_err(|e| DiffusionError::io(from, e))?;
        let (source, target) = (entry.path(), to.join(entry.file_name()));
        let kind = entry
            .file_type()
            .map_err(|e| DiffusionError::io(&source, e))?;
        if kind.is_dir() {
            link_tree(&source, &target)?;
        } else if std::fs::hard_link(&source, &target).is_err() {
            std::fs::copy(&source, &target).map_err(|e| DiffusionError::io(&source, e))?;
        }
    }
    Ok(())
}

fn weights_bytes(dir: &Path, model: &TemporalUnet) -> Result<Vec<u8>, DiffusionError> {
    let mut store = SafetensorsStore::from_bytes(None);
    model
        .save_into(&mut store)
        .map_err(|e| checkpoint_error(dir, format!("serialising the weights: {e:?}")))?;
    store
        .get_bytes()
        .map_err(|e| checkpoint_error(dir, format!("serialising the weights: {e:?}")))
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
    if manifest.format != CHECKPOINT_FORMAT && manifest.format != FORMAT_BURN_CONVOLUTIONS {
        return Err(checkpoint_error(
            &path,
            format!(
                "format {} is neither {CHECKPOINT_FORMAT} nor {FORMAT_BURN_CONVOLUTIONS}; retrain",
                manifest.format
            ),
        ));
    }
    Ok(manifest)
}

/// Format 1's weights with every convolution in format 2's layout. Its 3-D tensors are
/// exactly the convolutions: the upsampling ones (`ups.N.up.weight`, burn's `[C_in,
/// C_out, k]`) become `[k, C_in, C_out]`, the others (`[C_out, C_in, k]`) `[k·C_in, C_out]`.
fn convolutions_from_format_1(bytes: &[u8]) -> Result<Vec<u8>, String> {
    use safetensors::tensor::{Dtype, SafeTensors, TensorView};
    let bad = |e: safetensors::SafeTensorError| format!("reading format-1 weights: {e}");
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(bad)?;
    let tensors = SafeTensors::deserialize(bytes).map_err(bad)?;
    let mut converted: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    let mut kept: Vec<(String, TensorView<'_>)> = Vec::new();
    for (name, view) in tensors.tensors() {
        let &[a, b, k] = view.shape() else {
            kept.push((name, view));
            continue;
        };
        if view.dtype() != Dtype::F32 {
            return Err(format!("`{name}` is {:?}, not f32", view.dtype()));
        }
        let element = |i: usize| &view.data()[4 * i..4 * i + 4];
        // burn's index of the pair (input i, output o); its k taps follow one another.
        let (up, c_in, c_out) = if name.ends_with(".up.weight") {
            (true, a, b) // [C_in, C_out, k]
        } else {
            (false, b, a) // [C_out, C_in, k]
        };
        let burn_index = |i: usize, o: usize| if up { i * c_out + o } else { o * c_in + i };
        let mut data = Vec::with_capacity(view.data().len());
        for j in 0..k {
            for i in 0..c_in {
                for o in 0..c_out {
                    data.extend_from_slice(element(burn_index(i, o) * k + j));
                }
            }
        }
        let shape = if up {
            vec![k, c_in, c_out]
        } else {
            vec![k * c_in, c_out]
        };
        converted.push((name, shape, data));
    }
    let mut views = kept;
    for (name, shape, data) in &converted {
        let view = TensorView::new(Dtype::F32, shape.clone(), data).map_err(bad)?;
        views.push((name.clone(), view));
    }
    safetensors::tensor::serialize(views, header.metadata().clone()).map_err(bad)
}

/// The model and its manifest, on `device`.
pub fn load(
    dir: &Path,
    device: &Device,
) -> Result<(TemporalUnet, CheckpointManifest), DiffusionError> {
    let manifest = read_manifest(dir)?;
    let model = load_weights(dir, WEIGHTS, &manifest, device)?;
    Ok((model, manifest))
}

/// The weights in `dir`'s `file`, which `manifest` describes, on `device`.
fn load_weights(
    dir: &Path,
    file: &str,
    manifest: &CheckpointManifest,
    device: &Device,
) -> Result<TemporalUnet, DiffusionError> {
    manifest.config.validate()?;
    let path = dir.join(file);
    let mut bytes = std::fs::read(&path).map_err(|e| DiffusionError::io(&path, e))?;
    if file == WEIGHTS
        && let Some(expected) = &manifest.weights_sha256
        && drom_core::hash::hash_bytes(&bytes) != *expected
    {
        return Err(checkpoint_error(
            &path,
            format!(
                "its SHA-256 is not the {expected} its manifest.json records: the file is damaged or not this checkpoint's"
            ),
        ));
    }
    if manifest.format == FORMAT_BURN_CONVOLUTIONS {
        bytes = convolutions_from_format_1(&bytes).map_err(|e| checkpoint_error(&path, e))?;
    }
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
    Ok(model)
}

/// The checkpoint in `dir` ready to sample, with the networks that serve some of its
/// skills (see [`CheckpointManifest::served_by`]).
pub fn load_model(dir: &Path, device: &Device) -> Result<DiffusionModel, DiffusionError> {
    let (model, manifest) = load(dir, device)?;
    let mut served = Vec::with_capacity(manifest.served_by.len());
    for by in &manifest.served_by {
        let sub = dir.join(&by.dir);
        let (network, network_manifest) = load(&sub, device)?;
        if !network_manifest.served_by.is_empty() {
            return Err(checkpoint_error(
                &sub,
                "a serving network must be a single network, not serve others itself",
            ));
        }
        if let Some(unknown) = by
            .skills
            .iter()
            .find(|id| !network_manifest.skills.iter().any(|s| &s.id == *id))
        {
            return Err(checkpoint_error(
                &sub,
                format!("listed as serving `{unknown}`, which this network was not trained on"),
            ));
        }
        served.push((
            DiffusionModel::new(network, network_manifest, device.clone()),
            by.skills.clone(),
        ));
    }
    Ok(DiffusionModel::new(model, manifest, device.clone()).with_served(served))
}

/// Networks read from a checkpoint to be stored under another (which may be the same
/// directory, overwritten after): see [`networks_serving`] and [`write_served`].
#[derive(Default)]
pub struct ServedNetworks(Vec<(Vec<u8>, CheckpointManifest, Vec<String>)>);

impl std::fmt::Debug for ServedNetworks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list()
            .entries(self.0.iter().map(|(_, _, skills)| skills))
            .finish()
    }
}

/// The networks of the checkpoint in `from` that serve `skills`: the ones it leaves to
/// networks of its own, and its main network for the rest. Read into memory, so a
/// fine-tune may overwrite `from` itself.
pub fn networks_serving(from: &Path, skills: &[String]) -> Result<ServedNetworks, DiffusionError> {
    let manifest = read_manifest(from)?;
    let mut networks = Vec::new();
    let mut own: Vec<String> = Vec::new();
    for id in skills {
        if !manifest.skills.iter().any(|s| &s.id == id) {
            return Err(checkpoint_error(
                from,
                format!("cannot serve `{id}`: the checkpoint was not trained on it"),
            ));
        }
        if !manifest.served_by.iter().any(|by| by.skills.contains(id)) {
            own.push(id.clone());
        }
    }
    let weights = |dir: &Path| {
        let path = dir.join(WEIGHTS);
        std::fs::read(&path).map_err(|e| DiffusionError::io(&path, e))
    };
    if !own.is_empty() {
        let mut single = manifest.clone();
        single.served_by.clear();
        networks.push((weights(from)?, single, own));
    }
    for by in &manifest.served_by {
        let wanted: Vec<String> = by
            .skills
            .iter()
            .filter(|id| skills.contains(id))
            .cloned()
            .collect();
        if !wanted.is_empty() {
            let sub = from.join(&by.dir);
            networks.push((weights(&sub)?, read_manifest(&sub)?, wanted));
        }
    }
    Ok(ServedNetworks(networks))
}

/// Stores `networks` under the checkpoint directory `dir` and returns what its manifest
/// lists. Each network's directory is named by its weights' hash, so what the manifest
/// in place still lists is never overwritten.
pub fn write_served(
    dir: &Path,
    networks: &ServedNetworks,
) -> Result<Vec<ServedBy>, DiffusionError> {
    let mut listed = Vec::with_capacity(networks.0.len());
    for (weights, manifest, skills) in &networks.0 {
        let hash = drom_core::hash::hash_bytes(weights);
        let relative = format!("{SERVED}/{}", &hash[..16]);
        let sub = dir.join(&relative);
        if read_manifest(&sub).ok().as_ref() != Some(manifest) {
            std::fs::create_dir_all(&sub).map_err(|e| DiffusionError::io(&sub, e))?;
            write(sub.join(WEIGHTS), weights)?;
            let json = serde_json::to_vec_pretty(manifest)
                .map_err(|e| checkpoint_error(&sub, e.to_string()))?;
            write(sub.join(MANIFEST), &json)?;
        }
        listed.push(ServedBy {
            dir: relative,
            skills: skills.clone(),
        });
    }
    Ok(listed)
}

/// Everything `--resume` needs, on `device`.
pub fn load_resume(
    dir: &Path,
    device: &Device,
) -> Result<(ResumeState, CheckpointManifest), DiffusionError> {
    let manifest = read_manifest(dir)?;
    if manifest.format == FORMAT_BURN_CONVOLUTIONS {
        return Err(checkpoint_error(
            dir,
            "its Adam state is format 1, from before the U-Net's convolutions changed layout; \
             continue from its weights with `--init-from` instead of `--resume`",
        ));
    }
    let sampled = load_weights(dir, WEIGHTS, &manifest, device)?;
    let (model, average) = if dir.join(TRAINING_WEIGHTS).exists() {
        let raw = load_weights(dir, TRAINING_WEIGHTS, &manifest, device)?;
        (raw, Some(sampled))
    } else {
        (sampled, None)
    };
    let path = dir.join(OPTIMIZER);
    let optimizer = std::fs::read(&path).map_err(|e| DiffusionError::io(&path, e))?;
    let history = std::fs::read_to_string(dir.join(LOSSES))
        .map(|t| parse_loss_csv(&t))
        .unwrap_or_default();
    Ok((
        ResumeState {
            model,
            average,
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
