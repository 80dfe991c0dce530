//! The file formats: safetensors tensors and JSON manifests.

use std::collections::BTreeMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use crate::DatasetError;

/// What produced one skill's cache entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EntryManifest {
    /// The skill.
    pub skill: String,
    /// The robot.
    pub robot: String,
    /// The cache key (hash of every input).
    pub key: String,
    /// The skill's motion hash: its folder without the wording files (`Skill::motion_hash`).
    pub folder_hash: String,
    /// Augmentation seed.
    pub seed: u64,
    /// Waypoints per trajectory.
    pub horizon: usize,
    /// [`crate::GENERATOR_VERSION`] at write time.
    pub generator_version: u32,
    /// Trajectories.
    pub n_trajectories: usize,
    /// Trajectories per demo, in demo order.
    pub per_demo: Vec<usize>,
    /// The demos' names.
    pub demos: Vec<String>,
    /// Object slots, in context order.
    pub objects: Vec<String>,
    /// Draws rejected, by reason.
    pub rejected: Rejected,
    /// Seconds the augmentation took (with its replay).
    pub elapsed_s: f64,
    /// Trajectories dropped because their replay in simulation failed, by failure
    /// category; `None` when the skill was not replayed.
    #[serde(default)]
    pub replay_failures: Option<BTreeMap<String, usize>>,
}

/// Draws rejected during augmentation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejected {
    /// Non-finite values.
    pub non_finite: usize,
    /// Bad quaternions.
    pub quaternion: usize,
    /// Outside the workspace.
    pub workspace: usize,
    /// Wrong gripper pattern.
    pub gripper: usize,
}

impl Rejected {
    /// All rejections.
    pub fn total(&self) -> usize {
        self.non_finite + self.quaternion + self.workspace + self.gripper
    }
}

/// One skill in the combined dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestSkill {
    /// Its `skill_index` in the tensors.
    pub index: usize,
    /// The entry it was copied from.
    pub entry: EntryManifest,
    /// Its first row in the tensors.
    pub offset: usize,
}

/// The combined dataset's manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// File format version.
    pub format: u32,
    /// Waypoints per trajectory.
    pub horizon: usize,
    /// Context slots per row (the most any skill has).
    pub max_objects: usize,
    /// Rows.
    pub n_trajectories: usize,
    /// SHA-256 over the skills' ids and folder hashes, in index order.
    pub skill_set_hash: String,
    /// The skills, sorted by id; `index` is their `skill_index`.
    pub skills: Vec<ManifestSkill>,
}

/// A dataset in memory, `f32` as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Rows `N`.
    pub n: usize,
    /// Waypoints per row `H`.
    pub horizon: usize,
    /// Context slots per row `K`.
    pub n_objects: usize,
    /// `[N, H, 8]`, row-major.
    pub trajectories: Vec<f32>,
    /// `[N, K, 4]`: x, y, z, yaw of each object slot.
    pub context: Vec<f32>,
    /// `[N, K]`: 1 where the slot is used.
    pub context_mask: Vec<u8>,
    /// `[N]`.
    pub skill_index: Vec<u32>,
    /// `[N]`.
    pub demo_index: Vec<u32>,
}

impl Dataset {
    /// Serialises to safetensors bytes (no metadata, so equal data gives equal bytes).
    pub fn to_bytes(&self, path: &Path) -> Result<Vec<u8>, DatasetError> {
        let bad = |e: safetensors::SafeTensorError| DatasetError::Format {
            path: path.to_path_buf(),
            problem: e.to_string(),
        };
        let f32_bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let u32_bytes = |v: &[u32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let traj = f32_bytes(&self.trajectories);
        let ctx = f32_bytes(&self.context);
        let skill = u32_bytes(&self.skill_index);
        let demo = u32_bytes(&self.demo_index);
        let views = vec![
            (
                "trajectories",
                TensorView::new(Dtype::F32, vec![self.n, self.horizon, 8], &traj).map_err(bad)?,
            ),
            (
                "context",
                TensorView::new(Dtype::F32, vec![self.n, self.n_objects, 4], &ctx).map_err(bad)?,
            ),
            (
                "context_mask",
                TensorView::new(Dtype::U8, vec![self.n, self.n_objects], &self.context_mask)
                    .map_err(bad)?,
            ),
            (
                "skill_index",
                TensorView::new(Dtype::U32, vec![self.n], &skill).map_err(bad)?,
            ),
            (
                "demo_index",
                TensorView::new(Dtype::U32, vec![self.n], &demo).map_err(bad)?,
            ),
        ];
        safetensors::tensor::serialize(views, None).map_err(bad)
    }
}

/// Reads a dataset file written by [`Dataset::to_bytes`].
pub fn read_dataset(path: &Path) -> Result<Dataset, DatasetError> {
    let bytes = std::fs::read(path).map_err(|e| DatasetError::Io {
        path: path.to_path_buf(),
        action: "cannot read",
        source: e,
    })?;
    let bad = |problem: String| DatasetError::Format {
        path: path.to_path_buf(),
        problem,
    };
    let tensors = SafeTensors::deserialize(&bytes).map_err(|e| bad(e.to_string()))?;
    let get = |name: &str, dtype: Dtype| -> Result<(Vec<usize>, Vec<u8>), DatasetError> {
        let view = tensors
            .tensor(name)
            .map_err(|e| bad(format!("tensor `{name}`: {e}")))?;
        if view.dtype() != dtype {
            return Err(bad(format!(
                "tensor `{name}` is {:?}, expected {dtype:?}",
                view.dtype()
            )));
        }
        Ok((view.shape().to_vec(), view.data().to_vec()))
    };
    let f32s = |b: &[u8]| {
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect::<Vec<f32>>()
    };
    let u32s = |b: &[u8]| {
        b.chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect::<Vec<u32>>()
    };
    let (traj_shape, traj) = get("trajectories", Dtype::F32)?;
    let (ctx_shape, ctx) = get("context", Dtype::F32)?;
    let (_, mask) = get("context_mask", Dtype::U8)?;
    let (_, skill) = get("skill_index", Dtype::U32)?;
    let (_, demo) = get("demo_index", Dtype::U32)?;
    if traj_shape.len() != 3
        || traj_shape[2] != 8
        || ctx_shape.len() != 3
        || ctx_shape[0] != traj_shape[0]
    {
        return Err(bad(format!(
            "unexpected shapes: trajectories {traj_shape:?}, context {ctx_shape:?}"
        )));
    }
    Ok(Dataset {
        n: traj_shape[0],
        horizon: traj_shape[1],
        n_objects: ctx_shape[1],
        trajectories: f32s(&traj),
        context: f32s(&ctx),
        context_mask: mask,
        skill_index: u32s(&skill),
        demo_index: u32s(&demo),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dataset_round_trips_through_safetensors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.safetensors");
        let dataset = Dataset {
            n: 2,
            horizon: 3,
            n_objects: 1,
            trajectories: (0..48).map(|v| v as f32 * 0.5).collect(),
            context: vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8],
            context_mask: vec![1, 0],
            skill_index: vec![0, 4],
            demo_index: vec![1, 2],
        };
        drom_core::fs::atomic_write(&path, &dataset.to_bytes(&path).unwrap()).unwrap();
        assert_eq!(read_dataset(&path).unwrap(), dataset);
        // Nothing but the target is left behind.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_truncated_file_is_a_format_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.safetensors");
        std::fs::write(&path, b"\x10\x00\x00\x00\x00\x00\x00\x00{\"a\":").unwrap();
        let error = read_dataset(&path).unwrap_err().to_string();
        assert!(error.contains("bad.safetensors"), "{error}");
    }
}
