//! Where trajectories come from: the served diffusion checkpoint, checked against the
//! registry, as the executor's candidate source and the dry run's trajectory source.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use burn::prelude::Device;
use drom_core::robot::RobotSpec;
use drom_core::skill::Skill;
use drom_core::{Pose, Scene, Trajectory, Waypoint};
use drom_diffusion::{DiffusionModel, RankLimits, SampleOptions, SampleRequest, checkpoint, rank};
use drom_host::executor::CandidateSource;
use drom_language::Encoder;
use drom_script::TrajectorySource;

use crate::{Registry, SessionError};

/// The diffusion model as a script executor's candidate source: each call's objects from
/// the perceived scene, `n` candidates from the current pose, accepted ones best first.
pub fn diffusion_source(registry: &Registry, generator: Generator, n: usize) -> CandidateSource {
    let Registry { robots, skills } = registry.loaded();
    let skills = skills.skills;
    let mut generator = generator;
    // Every call of a run draws its own noise (a run of many requests would otherwise
    // repeat one failure for every request that starts the same way), and the same
    // sequence of calls draws the same noise.
    let mut calls = 0u64;
    Box::new(move |call, scene, start| {
        let seed = calls;
        calls += 1;
        let (skill, robot) = skill_and_robot(&skills, &robots, &call.skill)?;
        let objects: Vec<_> = drom_script::slot_objects(&skill.spec, &call.args, scene)?
            .into_iter()
            .map(|object| object.pose)
            .collect();
        let sampled = generator
            .candidates(skill, robot, &objects, start, n, seed)
            .map_err(|e| e.to_string())?;
        if sampled.accepted.is_empty() {
            return Err(sampled.none_accepted());
        }
        Ok(sampled.accepted)
    })
}

/// The diffusion model as a dry run's trajectory source: the best accepted of `n`
/// candidates for each call, seeded by the call's step.
pub fn trajectory_source(registry: &Registry, generator: Generator, n: usize) -> TrajectorySource {
    let Registry { robots, skills } = registry.loaded();
    let skills = skills.skills;
    let mut generator = generator;
    Box::new(move |call, scene: &Scene, pose: &Pose| {
        let (skill, robot) = skill_and_robot(&skills, &robots, &call.skill)?;
        let objects: Vec<_> = drom_script::slot_objects(&skill.spec, &call.args, scene)?
            .into_iter()
            .map(|object| object.pose)
            .collect();
        let meta = generator
            .model
            .skill(&call.skill)
            .map_err(|e| e.to_string())?;
        let gripper = meta.gripper_pattern.first().map_or(-1.0, |&g| f64::from(g));
        let start = Waypoint::from_pose(pose, gripper);
        let started = Instant::now();
        let sampled = generator
            .candidates(skill, robot, &objects, &start, n, call.step as u64)
            .map_err(|e| e.to_string())?;
        let accepted = sampled.accepted.len();
        let best =
            sampled.accepted.into_iter().next().ok_or_else(|| {
                format!("all {} candidates were rejected", sampled.rejected.len())
            })?;
        let waypoints = best.len();
        let trajectory = Trajectory::new(best).map_err(|e| format!("{e:?}"))?;
        Ok((
            trajectory,
            format!(
                "{waypoints} waypoints, best of {} candidates ({accepted} accepted), {:.0} ms",
                accepted + sampled.rejected.len(),
                started.elapsed().as_secs_f64() * 1e3
            ),
        ))
    })
}

fn skill_and_robot<'a>(
    skills: &'a [Skill],
    robots: &'a drom_core::robot::RobotSet,
    id: &str,
) -> Result<(&'a Skill, &'a RobotSpec), String> {
    let skill = skills
        .iter()
        .find(|s| s.spec.id.0 == id)
        .ok_or_else(|| format!("no skill `{id}`"))?;
    let robot = robots
        .get(&skill.spec.robot)
        .ok_or_else(|| format!("robot `{}` is not loaded", skill.spec.robot))?;
    Ok((skill, robot))
}

/// A call's sampled candidates after ranking.
pub struct Sampled {
    /// Best first.
    pub accepted: Vec<Vec<Waypoint>>,
    /// Why each of the others was refused.
    pub rejected: Vec<String>,
}

impl Sampled {
    /// Why none can be run: every candidate refused by ranking.
    pub fn none_accepted(&self) -> String {
        format!(
            "ranking refused all {} sampled candidates: {}",
            self.rejected.len(),
            self.rejected.join("; ")
        )
    }
}

/// The diffusion model with the encoder that embeds each skill's description once.
pub struct Generator {
    /// The served checkpoint.
    pub model: DiffusionModel,
    /// all-MiniLM-L6-v2.
    pub encoder: Arc<Encoder>,
    embeddings: BTreeMap<String, Vec<f32>>,
    /// Overrides every skill's `sampling.temperature`.
    pub temperature: Option<f64>,
}

impl Generator {
    /// A generator over `model`, each skill at its own sampling temperature.
    pub fn new(model: DiffusionModel, encoder: Arc<Encoder>) -> Generator {
        Generator {
            model,
            encoder,
            embeddings: BTreeMap::new(),
            temperature: None,
        }
    }

    /// Candidates best first: accepted by rank order of consensus, then the rest.
    pub fn candidates(
        &mut self,
        skill: &Skill,
        robot: &RobotSpec,
        objects: &[drom_core::ObjectPose],
        start: &Waypoint,
        n: usize,
        seed: u64,
    ) -> Result<Sampled, SessionError> {
        let id = skill.spec.id.0.clone();
        if !self.embeddings.contains_key(&id) {
            let embedding = self
                .encoder
                .encode(&[skill.spec.description.as_str()])?
                .pop()
                .ok_or_else(|| SessionError::Model("no embedding of the description".into()))?;
            self.embeddings.insert(id.clone(), embedding);
        }
        let meta = self.model.skill(&id)?;
        let limits = RankLimits::for_skill(meta, robot.workspace);
        let options = SampleOptions {
            ddim_steps: None,
            temperature: self.temperature.unwrap_or(skill.spec.sampling.temperature),
        };
        let sampled = self.model.sample_with(
            &SampleRequest {
                skill: &id,
                embedding: &self.embeddings[&id],
                objects,
                start,
                n,
                seed,
            },
            &options,
        )?;
        let ranked = rank(sampled, &limits);
        let mut accepted: Vec<_> = ranked
            .candidates
            .iter()
            .filter(|c| c.rejection.is_none())
            .collect();
        accepted.sort_by(|a, b| {
            a.score
                .unwrap_or(f64::MAX)
                .total_cmp(&b.score.unwrap_or(f64::MAX))
        });
        let rejected = ranked
            .candidates
            .iter()
            .filter_map(|c| c.rejection.as_ref())
            .map(|r| r.to_string())
            .collect();
        Ok(Sampled {
            accepted: accepted.into_iter().map(|c| c.waypoints.clone()).collect(),
            rejected,
        })
    }
}

/// Where a sampled trajectory starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// The robot's home pose.
    Home,
    /// This position, in the home orientation.
    Position([f64; 3]),
    /// This pose.
    Pose(Pose),
}

/// Candidates for one skill, as `drom generate` asks for them.
#[derive(Debug, Clone)]
pub struct GenerateRequest {
    /// The skill.
    pub skill: String,
    /// One pose per object it acts on, in its order.
    pub objects: Vec<drom_core::ObjectPose>,
    /// Where the arm starts; the gripper always starts as in the skill's data (a stack
    /// starts holding the cube).
    pub start: Start,
    /// Condition on this text's embedding instead of the skill's description.
    pub text: Option<String>,
    /// Candidates.
    pub n: usize,
    /// Noise seed.
    pub seed: u64,
    /// DDIM steps (`None`: the checkpoint's).
    pub steps: Option<usize>,
    /// Sampling temperature (`None`: the skill's `sampling.temperature`).
    pub temperature: Option<f64>,
}

/// A [`GenerateRequest`]'s candidates, ranked.
#[derive(Debug, Clone)]
pub struct Generated {
    /// The text the model was conditioned on.
    pub text: String,
    /// DDIM steps taken.
    pub steps: usize,
    /// The candidates with their verdicts, and the best.
    pub ranked: drom_diffusion::Ranked,
    /// Time to sample.
    pub elapsed: std::time::Duration,
}

/// Samples and ranks a skill's candidates with `model`, checked against `registry`.
pub fn generate(
    registry: &Registry,
    model: &DiffusionModel,
    encoder: &Encoder,
    request: &GenerateRequest,
) -> Result<Generated, SessionError> {
    let (skill, robot) = skill_and_robot(&registry.skills.skills, &registry.robots, &request.skill)
        .map_err(SessionError::Model)?;
    let meta = model.skill(&request.skill)?;
    let gripper = meta.gripper_pattern.first().map_or(-1.0, |&g| f64::from(g));
    let home = Waypoint::from_pose(&robot.home, gripper);
    let start = match request.start {
        Start::Home => home,
        Start::Position([x, y, z]) => {
            Waypoint([x, y, z, home.0[3], home.0[4], home.0[5], home.0[6], gripper])
        }
        Start::Pose(pose) => Waypoint::from_pose(&pose, gripper),
    };
    let text = request
        .text
        .clone()
        .unwrap_or_else(|| skill.spec.description.clone());
    let embedding = encoder
        .encode(&[text.as_str()])?
        .pop()
        .ok_or_else(|| SessionError::Model("the encoder returned nothing".into()))?;
    let steps = request
        .steps
        .unwrap_or(model.manifest.config.diffusion.ddim_steps);
    let options = SampleOptions {
        ddim_steps: Some(steps),
        temperature: request
            .temperature
            .unwrap_or(skill.spec.sampling.temperature),
    };
    let started = Instant::now();
    let trajectories = model.sample_with(
        &SampleRequest {
            skill: &request.skill,
            embedding: &embedding,
            objects: &request.objects,
            start: &start,
            n: request.n,
            seed: request.seed,
        },
        &options,
    )?;
    let elapsed = started.elapsed();
    let ranked = rank(trajectories, &RankLimits::for_skill(meta, robot.workspace));
    Ok(Generated {
        text,
        steps,
        ranked,
        elapsed,
    })
}

/// A registry with the checkpoint served for it and the encoder that embeds requests:
/// what every command that samples trajectories starts from.
pub struct Served {
    /// Skills and robots.
    pub registry: Registry,
    /// The checkpoint.
    pub model: DiffusionModel,
    /// all-MiniLM-L6-v2.
    pub encoder: Arc<Encoder>,
    /// Skills whose folders changed since the checkpoint was trained.
    pub changed: Vec<String>,
}

impl Served {
    /// The checkpoint in `dir` on `device`, checked against `registry`'s skills.
    pub fn load(
        registry: Registry,
        dir: &Path,
        device: &Device,
        encoder: Arc<Encoder>,
    ) -> Result<Served, SessionError> {
        let model = checkpoint::load_model(dir, device)?;
        let skills: Vec<(String, String)> = registry
            .skills
            .skills
            .iter()
            .map(|s| (s.spec.id.0.clone(), s.motion_hash.clone()))
            .collect();
        let diff = checkpoint::check_skill_set(&model.manifest, dir, &skills)?;
        Ok(Served {
            registry,
            model,
            encoder,
            changed: diff.changed,
        })
    }

    /// The executor's candidate source: `n` candidates a call.
    pub fn candidate_source(self, n: usize) -> CandidateSource {
        diffusion_source(&self.registry, Generator::new(self.model, self.encoder), n)
    }

    /// The dry run's trajectory source: the best of `n` candidates a call.
    pub fn trajectory_source(self, n: usize) -> TrajectorySource {
        trajectory_source(&self.registry, Generator::new(self.model, self.encoder), n)
    }
}
