//! DDIM sampling (η = 0) with the first waypoint inpainted at every step, then
//! post-processing: unit, sign-continuous quaternions and a gripper snapped to ±1.

use burn::prelude::*;
use drom_core::{ObjectPose, Waypoint};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::DiffusionError;
use crate::config::Prediction;
use crate::data::SkillMeta;
use crate::manifest::CheckpointManifest;
use crate::model::{Conditioning, OBJECT_FEATURES, TemporalUnet, timestep_embedding};
use crate::schedule::NoiseSchedule;

/// x̂₀ is clipped to this box in normalised units: the data spans [−1, 1], the margin lets
/// object poses somewhat outside the training range still be reached.
const X0_CLIP: f32 = 1.5;

/// A trained model with what it needs to sample: schedule, normaliser, skill table.
pub struct DiffusionModel {
    pub model: TemporalUnet,
    pub manifest: CheckpointManifest,
    schedule: NoiseSchedule,
    device: Device,
    /// Networks that serve some skills in this one's place, with those skills: a live
    /// fine-tune leaves the skills it did not learn to the network that knew them.
    served: Vec<(DiffusionModel, Vec<String>)>,
}

/// One skill's candidates in one situation: what [`DiffusionModel::sample`] draws.
#[derive(Debug, Clone, Copy)]
pub struct SampleRequest<'a> {
    /// The skill.
    pub skill: &'a str,
    /// The language embedding it is conditioned on.
    pub embedding: &'a [f32],
    /// One pose per object the skill acts on, in its slot order.
    pub objects: &'a [ObjectPose],
    /// Where every candidate starts, exactly.
    pub start: &'a Waypoint,
    /// Candidates.
    pub n: usize,
    /// Noise seed: same seed, same candidates.
    pub seed: u64,
}

/// How to sample, beyond what the checkpoint fixes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleOptions {
    /// DDIM steps; `None`: the checkpoint's.
    pub ddim_steps: Option<usize>,
    /// Scale of the starting noise. Below 1, deterministic DDIM lands nearer the
    /// conditional mean: less diversity, less spread around the object (a half-trained
    /// model's grasps spread ±4 cm at 1 and ±2 cm at 0.5). 0 gives one trajectory.
    pub temperature: f64,
}

impl Default for SampleOptions {
    fn default() -> SampleOptions {
        SampleOptions {
            ddim_steps: None,
            temperature: 1.0,
        }
    }
}

impl DiffusionModel {
    pub fn new(
        model: TemporalUnet,
        manifest: CheckpointManifest,
        device: Device,
    ) -> DiffusionModel {
        let schedule = NoiseSchedule::new(&manifest.config.diffusion);
        DiffusionModel {
            model,
            manifest,
            schedule,
            device,
            served: Vec::new(),
        }
    }

    /// This model with `served` answering for the skills listed beside each.
    pub fn with_served(mut self, served: Vec<(DiffusionModel, Vec<String>)>) -> DiffusionModel {
        self.served = served;
        self
    }

    /// The network that samples `skill` in this one's place, if any.
    fn serving(&self, skill: &str) -> Option<&DiffusionModel> {
        self.served
            .iter()
            .find(|(_, skills)| skills.iter().any(|s| s == skill))
            .map(|(network, _)| network)
    }

    /// How many networks answer: 1, plus those serving skills in this one's place.
    pub fn networks(&self) -> usize {
        1 + self.served.len()
    }

    pub fn device(&self) -> &Device {
        &self.device
    }

    pub fn skill(&self, id: &str) -> Result<&SkillMeta, DiffusionError> {
        self.manifest
            .skills
            .iter()
            .find(|s| s.id == id)
            .ok_or_else(|| DiffusionError::UnknownSkill {
                skill: id.to_string(),
                known: self
                    .manifest
                    .skills
                    .iter()
                    .map(|s| s.id.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// `n` candidate trajectories for `skill`, conditioned on a language `embedding`, the
    /// skill's `objects` (in the skill's slot order) and starting exactly at `start`, with
    /// the checkpoint's DDIM steps at temperature 1. Same seed, same candidates.
    pub fn sample(
        &self,
        request: &SampleRequest<'_>,
    ) -> Result<Vec<Vec<Waypoint>>, DiffusionError> {
        self.sample_with(request, &SampleOptions::default())
    }

    /// [`sample`](Self::sample) with explicit DDIM steps and temperature.
    pub fn sample_with(
        &self,
        request: &SampleRequest<'_>,
        options: &SampleOptions,
    ) -> Result<Vec<Vec<Waypoint>>, DiffusionError> {
        let SampleRequest {
            skill,
            embedding,
            objects,
            start,
            n,
            seed,
        } = *request;
        if let Some(network) = self.serving(skill) {
            return network.sample_with(request, options);
        }
        let ddim_steps = options
            .ddim_steps
            .unwrap_or(self.manifest.config.diffusion.ddim_steps);
        if !(options.temperature >= 0.0 && options.temperature.is_finite()) {
            return Err(DiffusionError::Request(format!(
                "the sampling temperature must be finite and ≥ 0, not {}",
                options.temperature
            )));
        }
        let meta = self.skill(skill)?;
        let cfg = &self.manifest.config.model;
        let (h, d, k) = (cfg.horizon, cfg.state_dim, cfg.max_objects);
        if n == 0 {
            return Err(DiffusionError::Request("n must be at least 1".into()));
        }
        if embedding.len() != cfg.language_dim {
            return Err(DiffusionError::Request(format!(
                "the language embedding has {} values; the model expects {}",
                embedding.len(),
                cfg.language_dim
            )));
        }
        if objects.len() != meta.objects.len() {
            return Err(DiffusionError::Request(format!(
                "skill `{skill}` acts on {} object(s) ({}), {} given",
                meta.objects.len(),
                meta.objects.join(", "),
                objects.len()
            )));
        }
        if start.0.iter().any(|v| !v.is_finite())
            || objects
                .iter()
                .any(|o| !o.to_array().iter().all(|v| v.is_finite()))
        {
            return Err(DiffusionError::Request(
                "the start pose or an object pose is not finite".into(),
            ));
        }
        let start = &with_learned_sign(start, meta.start_orientation);
        let normalizer = &self.manifest.normalizer;
        let mut start_norm: Vec<f32> = start.0.iter().map(|&v| v as f32).collect();
        normalizer.normalize_waypoints(&mut start_norm);

        let mut object_features = Vec::with_capacity(n * k * OBJECT_FEATURES);
        let mut absent = Vec::with_capacity(n * k);
        for _ in 0..n {
            for slot in 0..k {
                match objects.get(slot) {
                    Some(pose) => {
                        object_features.extend(normalizer.object_pose_features(pose));
                        absent.push(false);
                    }
                    None => {
                        object_features.extend([0.0; OBJECT_FEATURES]);
                        absent.push(true);
                    }
                }
            }
        }
        let device = &self.device;
        let cond = Conditioning {
            language: Tensor::<2>::from_data(
                TensorData::new(embedding.repeat(n), [n, cfg.language_dim]),
                device,
            ),
            objects: Tensor::<3>::from_data(
                TensorData::new(object_features, [n, k, OBJECT_FEATURES]),
                device,
            ),
            object_absent: Tensor::<2, Bool>::from_data(TensorData::new(absent, [n, k]), device),
        };
        let (context, mask) = self.model.context(&cond);

        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let temperature = options.temperature as f32;
        let mut x: Vec<f32> = (0..n * h * d)
            .map(|_| temperature * rng.sample::<f32, _>(StandardNormal))
            .collect();
        inpaint(&mut x, &start_norm, h * d);
        let timesteps = self.schedule.ddim_timesteps(ddim_steps);
        let prediction = self.manifest.config.diffusion.prediction;
        for (i, &t) in timesteps.iter().enumerate() {
            let ab = self.schedule.alphas_cumprod[t];
            let ab_prev = timesteps
                .get(i + 1)
                .map_or(1.0, |&next| self.schedule.alphas_cumprod[next]);
            let input = Tensor::<3>::from_data(TensorData::new(x.clone(), [n, h, d]), device);
            let t_embedding = timestep_embedding(&vec![t; n], cfg.base_channels, device);
            let output = self
                .model
                .forward_with_context(input, t_embedding, context.clone(), mask.clone())
                .into_data()
                .try_to_vec::<f32>()
                .map_err(|e| {
                    DiffusionError::Request(format!("reading the denoiser output: {e:?}"))
                })?;
            let (sa, sb) = (ab.sqrt() as f32, (1.0 - ab).sqrt() as f32);
            let (sa_prev, sb_prev) = (ab_prev.sqrt() as f32, (1.0 - ab_prev).sqrt() as f32);
            for (xi, &out) in x.iter_mut().zip(&output) {
                let x0 = match prediction {
                    Prediction::Epsilon => (*xi - sb * out) / sa,
                    Prediction::V => sa * *xi - sb * out,
                }
                .clamp(-X0_CLIP, X0_CLIP);
                // ε consistent with the clipped x̂₀ keeps the update on the DDIM path.
                let e = if sb > 0.0 { (*xi - sa * x0) / sb } else { out };
                *xi = sa_prev * x0 + sb_prev * e;
            }
            inpaint(&mut x, &start_norm, h * d);
        }
        normalizer.denormalize_waypoints(&mut x);
        Ok(x.chunks_exact(h * d)
            .map(|t| postprocess(t, d, start))
            .collect())
    }
}

/// `start` with its quaternion negated when that puts it on the side of `reference`: a
/// driver may report either sign, and a start of the other sign than the skill's data is,
/// to the model, a start far away, which it answers with a jump.
fn with_learned_sign(start: &Waypoint, reference: Option<[f32; 4]>) -> Waypoint {
    let Some(reference) = reference else {
        return *start;
    };
    let dot: f64 = start.0[3..7]
        .iter()
        .zip(reference)
        .map(|(a, b)| a * f64::from(b))
        .sum();
    let mut aligned = *start;
    if dot < 0.0 {
        aligned.0[3..7].iter_mut().for_each(|v| *v = -*v);
    }
    aligned
}

fn inpaint(x: &mut [f32], start: &[f32], stride: usize) {
    for trajectory in x.chunks_exact_mut(stride) {
        trajectory[..start.len()].copy_from_slice(start);
    }
}

/// Unit quaternions on the start's hemisphere and then sign-continuous, gripper snapped to ±1.
fn postprocess(trajectory: &[f32], d: usize, start: &Waypoint) -> Vec<Waypoint> {
    let mut out = Vec::with_capacity(trajectory.len() / d);
    let mut previous = [start.0[3], start.0[4], start.0[5], start.0[6]];
    for w in trajectory.chunks_exact(d) {
        let mut q = [
            f64::from(w[3]),
            f64::from(w[4]),
            f64::from(w[5]),
            f64::from(w[6]),
        ];
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 1e-9 {
            q.iter_mut().for_each(|v| *v /= norm);
        } else {
            q = previous;
        }
        if q.iter().zip(&previous).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
            q.iter_mut().for_each(|v| *v = -*v);
        }
        previous = q;
        let g = if w[7] > 0.0 { 1.0 } else { -1.0 };
        out.push(Waypoint([
            f64::from(w[0]),
            f64::from(w[1]),
            f64::from(w[2]),
            q[0],
            q[1],
            q[2],
            q[3],
            g,
        ]));
    }
    out
}
