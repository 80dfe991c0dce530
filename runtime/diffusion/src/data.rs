//! The training set: the combined DMP dataset, each skill's language embeddings, and what
//! the ranking needs to know about each skill (gripper pattern, step length).

use drom_dataset::{Dataset, Manifest};
use serde::{Deserialize, Serialize};

use crate::DiffusionError;
use crate::model::OBJECT_FEATURES;
use crate::normalize::Normalizer;

/// Language embeddings that stand for one skill: its description and its utterances.
#[derive(Clone, Debug)]
pub struct SkillConditioning {
    pub id: String,
    pub description: Vec<f32>,
    pub utterances: Vec<Vec<f32>>,
}

/// What a checkpoint records about each skill it was trained on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkillMeta {
    pub id: String,
    /// Motion hash of the skill folder the data came from (its wording files left out).
    pub folder_hash: String,
    /// Object slots the skill uses, in context order.
    pub objects: Vec<String>,
    /// Gripper states after collapsing runs (−1 open, 1 closed), the most common in the data.
    pub gripper_pattern: Vec<i8>,
    /// Longest step between consecutive waypoints seen in the data (m).
    pub max_step_m: f32,
    /// The mean first-waypoint quaternion of the data (x, y, z, w), unit: the sign the
    /// model learned starts in. `q` and `−q` are one rotation, but the model reads the
    /// numbers, so a start is given the sign nearest this. Absent in older checkpoints.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_orientation: Option<[f32; 4]>,
}

/// Where a skill's data came from.
#[derive(Clone, Debug)]
pub struct SkillSource {
    pub id: String,
    pub folder_hash: String,
    pub objects: Vec<String>,
}

/// A dataset ready for training: normalised, with the per-sample model inputs precomputed.
pub struct TrainingSet {
    pub horizon: usize,
    pub dim: usize,
    pub max_objects: usize,
    pub n: usize,
    /// `[N, H, dim]`, normalised.
    pub trajectories: Vec<f32>,
    /// `[N, K, OBJECT_FEATURES]`.
    pub objects: Vec<f32>,
    /// `[N, K]`, true where the slot is empty.
    pub object_absent: Vec<bool>,
    pub skill_index: Vec<u32>,
    pub skills: Vec<SkillMeta>,
    pub conditioning: Vec<SkillConditioning>,
    pub normalizer: Normalizer,
    pub skill_set_hash: String,
}

pub const STATE_DIM: usize = 8;

impl TrainingSet {
    /// Pairs `dataset` (with its `manifest`) with one [`SkillConditioning`] per skill, in the
    /// manifest's order. Fails when a skill lacks embeddings or the widths disagree.
    pub fn new(
        dataset: &Dataset,
        manifest: &Manifest,
        conditioning: Vec<SkillConditioning>,
    ) -> Result<TrainingSet, DiffusionError> {
        TrainingSet::with_normalizer(dataset, manifest, conditioning, None)
    }

    /// As [`new`](Self::new), normalised with `normalizer` when one is given: a model
    /// fine-tuned from a checkpoint must see data scaled as it was trained.
    pub fn with_normalizer(
        dataset: &Dataset,
        manifest: &Manifest,
        conditioning: Vec<SkillConditioning>,
        normalizer: Option<Normalizer>,
    ) -> Result<TrainingSet, DiffusionError> {
        let skills = manifest
            .skills
            .iter()
            .map(|s| SkillSource {
                id: s.entry.skill.clone(),
                folder_hash: s.entry.folder_hash.clone(),
                objects: s.entry.objects.clone(),
            })
            .collect();
        TrainingSet::build(
            dataset,
            skills,
            conditioning,
            manifest.skill_set_hash.clone(),
            normalizer,
        )
    }

    /// As [`new`](Self::new) with the skill table given directly.
    pub fn from_parts(
        dataset: &Dataset,
        sources: Vec<SkillSource>,
        conditioning: Vec<SkillConditioning>,
        skill_set_hash: String,
    ) -> Result<TrainingSet, DiffusionError> {
        TrainingSet::build(dataset, sources, conditioning, skill_set_hash, None)
    }

    /// [`TrainingSet::from_parts`] normalised by `normalizer` (a checkpoint's, to
    /// fine-tune it) instead of one fitted to `dataset`.
    pub fn from_parts_normalized(
        dataset: &Dataset,
        sources: Vec<SkillSource>,
        conditioning: Vec<SkillConditioning>,
        skill_set_hash: String,
        normalizer: Normalizer,
    ) -> Result<TrainingSet, DiffusionError> {
        TrainingSet::build(
            dataset,
            sources,
            conditioning,
            skill_set_hash,
            Some(normalizer),
        )
    }

    fn build(
        dataset: &Dataset,
        sources: Vec<SkillSource>,
        conditioning: Vec<SkillConditioning>,
        skill_set_hash: String,
        normalizer: Option<Normalizer>,
    ) -> Result<TrainingSet, DiffusionError> {
        let bad = |m: String| Err(DiffusionError::Dataset(m));
        if dataset.n == 0 {
            return bad("the dataset is empty; run `drom augment` first".into());
        }
        if sources.len() != conditioning.len() {
            return bad(format!(
                "{} skills in the dataset but {} with language embeddings",
                sources.len(),
                conditioning.len()
            ));
        }
        if let Some(i) = dataset
            .skill_index
            .iter()
            .find(|&&i| i as usize >= sources.len())
        {
            return bad(format!(
                "skill index {i} out of range ({} skills)",
                sources.len()
            ));
        }
        if dataset.trajectories.iter().any(|v| !v.is_finite())
            || dataset.context.iter().any(|v| !v.is_finite())
        {
            return bad(
                "the dataset holds a non-finite value; rebuild it with `drom augment`".into(),
            );
        }
        let mut language_dim = None;
        for (skill, cond) in sources.iter().zip(&conditioning) {
            if skill.id != cond.id {
                return bad(format!(
                    "skill order differs: dataset has `{}` where the embeddings have `{}`",
                    skill.id, cond.id
                ));
            }
            for e in std::iter::once(&cond.description).chain(&cond.utterances) {
                if *language_dim.get_or_insert(e.len()) != e.len() {
                    return bad(format!("skill `{}` has embeddings of mixed width", cond.id));
                }
                if e.iter().any(|v| !v.is_finite()) {
                    return bad(format!(
                        "skill `{}` has a non-finite language embedding",
                        cond.id
                    ));
                }
            }
        }
        let (h, k) = (dataset.horizon, dataset.n_objects);
        let normalizer = match normalizer {
            Some(given) if given.dim() == STATE_DIM => given,
            Some(given) => {
                return bad(format!(
                    "the given normalisation is for {}-d waypoints, the data are {STATE_DIM}-d",
                    given.dim()
                ));
            }
            None => Normalizer::fit(
                &dataset.trajectories,
                STATE_DIM,
                &dataset.context,
                &dataset.context_mask,
            ),
        };
        let mut trajectories = dataset.trajectories.clone();
        normalizer.normalize_waypoints(&mut trajectories);
        let mut objects = Vec::with_capacity(dataset.n * k * OBJECT_FEATURES);
        let mut object_absent = Vec::with_capacity(dataset.n * k);
        for (slot, &present) in dataset.context.chunks_exact(4).zip(&dataset.context_mask) {
            if present == 0 {
                objects.extend([0.0; OBJECT_FEATURES]);
            } else {
                objects.extend(normalizer.object_features([slot[0], slot[1], slot[2]], slot[3]));
            }
            object_absent.push(present == 0);
        }
        let skills = sources
            .into_iter()
            .enumerate()
            .map(|(index, s)| SkillMeta {
                gripper_pattern: majority_pattern(dataset, index),
                max_step_m: max_step(dataset, index),
                start_orientation: mean_start_orientation(dataset, index),
                id: s.id,
                folder_hash: s.folder_hash,
                objects: s.objects,
            })
            .collect();
        Ok(TrainingSet {
            horizon: h,
            dim: STATE_DIM,
            max_objects: k,
            n: dataset.n,
            trajectories,
            objects,
            object_absent,
            skill_index: dataset.skill_index.clone(),
            skills,
            conditioning,
            normalizer,
            skill_set_hash,
        })
    }

    pub fn language_dim(&self) -> usize {
        self.conditioning
            .first()
            .map(|c| c.description.len())
            .unwrap_or(0)
    }
}

fn trajectories_of(dataset: &Dataset, skill: usize) -> impl Iterator<Item = &[f32]> {
    let len = dataset.horizon * STATE_DIM;
    dataset
        .trajectories
        .chunks_exact(len)
        .zip(&dataset.skill_index)
        .filter(move |(_, s)| **s as usize == skill)
        .map(|(t, _)| t)
}

fn majority_pattern(dataset: &Dataset, skill: usize) -> Vec<i8> {
    let mut counts: Vec<(Vec<i8>, usize)> = Vec::new();
    for t in trajectories_of(dataset, skill) {
        let pattern =
            drom_core::gripper_pattern(t.chunks_exact(STATE_DIM).map(|w| f64::from(w[7])));
        match counts.iter_mut().find(|(p, _)| *p == pattern) {
            Some((_, c)) => *c += 1,
            None => counts.push((pattern, 1)),
        }
    }
    counts
        .into_iter()
        .max_by_key(|(_, c)| *c)
        .map(|(p, _)| p)
        .unwrap_or_default()
}

/// `None` when the starts' signs cancel out (no consistent convention to follow).
fn mean_start_orientation(dataset: &Dataset, skill: usize) -> Option<[f32; 4]> {
    let mut sum = [0f64; 4];
    let mut count = 0usize;
    for t in trajectories_of(dataset, skill) {
        for (total, &q) in sum.iter_mut().zip(&t[3..7]) {
            *total += f64::from(q);
        }
        count += 1;
    }
    let norm = sum.iter().map(|v| v * v).sum::<f64>().sqrt() / count.max(1) as f64;
    (norm > 0.5).then(|| {
        let length = sum.iter().map(|v| v * v).sum::<f64>().sqrt();
        sum.map(|v| (v / length) as f32)
    })
}

fn max_step(dataset: &Dataset, skill: usize) -> f32 {
    let mut longest = 0f32;
    for t in trajectories_of(dataset, skill) {
        for pair in t.chunks_exact(STATE_DIM).collect::<Vec<_>>().windows(2) {
            let d: f32 = (0..3).map(|i| (pair[1][i] - pair[0][i]).powi(2)).sum();
            longest = longest.max(d.sqrt());
        }
    }
    longest
}
