//! `drom eval sim`: each simulated skill alone at object poses drawn from its ranges,
//! through the executor's own steps (candidates → feasibility → driver), judged by its
//! `success.rhai`. The layout of the paper's Table `tab:results_sim`.

use std::collections::BTreeMap;

use drom_core::robot::RobotSpec;
use drom_core::skill::{PoseRange, Skill};
use drom_core::{ObjectPose, Trajectory};
use drom_dmp::{AugmentOptions, augment_skill};
use drom_host::robot::Robot;
use drom_host::rollout::{RolloutOutcome, SimSkill, first_feasible};
use drom_host::timing::TimingOptions;
use drom_plugin_sdk::Driver;
use drom_script::{FailureCategory, Verdict};
use drom_session::{Generator, Registry, Sampled, SessionError, open_robot, start_pose};
use serde::Serialize;

use crate::EvalError;

/// Where a rollout's trajectory comes from.
pub enum SimSource {
    /// The diffusion model: candidates ranked, the first feasible one executed.
    Diffusion(Box<Generator>),
    /// The DMP rollout augmentation would add to the dataset: replaying these is the
    /// paper's validation of augmented data.
    Dmp,
}

impl SimSource {
    /// `diffusion` or `dmp`.
    pub fn name(&self) -> &'static str {
        match self {
            SimSource::Diffusion(_) => "diffusion",
            SimSource::Dmp => "dmp",
        }
    }
}

/// How [`sim`] draws and runs rollouts.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Rollouts per skill and seed.
    pub rollouts: usize,
    /// Seeds; each draws its own object poses.
    pub seeds: u64,
    /// Every object range widened by this fraction of its width (0.2: 20% wider).
    pub expand: f64,
    /// Candidates sampled per draw (diffusion).
    pub candidates: usize,
    /// Draws per rollout while none is feasible (diffusion), as the executor does.
    pub draws: usize,
}

/// One rollout.
#[derive(Debug, Clone, Serialize)]
pub struct SimRollout {
    /// The skill.
    pub skill: String,
    /// Its seed.
    pub seed: u64,
    /// Its index within the seed.
    pub rollout: usize,
    /// `diffusion` or `dmp`.
    pub source: &'static str,
    /// The range widening.
    pub expand: f64,
    /// Every object, `[x, y, z, yaw_deg]`.
    pub objects: Vec<[f64; 4]>,
    /// The TCP start, `[x, y, z, qx, qy, qz, qw]`.
    pub start: [f64; 7],
    /// Its `success.rhai` passed.
    pub success: bool,
    /// The failure's category, if it failed.
    pub category: Option<&'static str>,
    /// What the check or the feasibility test said.
    pub detail: String,
    /// The largest tracking error of the motion, when one ran.
    pub max_tracking_error_mm: Option<f64>,
}

/// One skill's rates.
#[derive(Debug, Clone)]
pub struct SimRow {
    /// The skill.
    pub skill: String,
    /// Success percentage per seed.
    pub rates: Vec<f64>,
    /// Failures per category over every seed.
    pub categories: BTreeMap<FailureCategory, usize>,
}

impl SimRow {
    /// Mean and (population) standard deviation of the success percentage over seeds.
    pub fn mean_std(&self) -> (f64, f64) {
        let n = self.rates.len().max(1) as f64;
        let mean = self.rates.iter().sum::<f64>() / n;
        let var = self.rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
        (mean, var.sqrt())
    }
}

/// The skills of `registry` with a `simulation:` section, all or those in `only`.
pub fn simulated_skills<'a>(
    registry: &'a Registry,
    only: &[String],
) -> Result<Vec<&'a Skill>, EvalError> {
    let skills: Vec<&Skill> = registry
        .skills
        .skills
        .iter()
        .filter(|s| s.spec.simulation.is_some())
        .filter(|s| only.is_empty() || only.contains(&s.spec.id.0))
        .collect();
    if let Some(wanted) = only
        .iter()
        .find(|w| !skills.iter().any(|s| &s.spec.id.0 == *w))
    {
        return Err(EvalError::Robot(format!(
            "no simulated skill `{wanted}` (skills with a `simulation:` section in skill.yaml)"
        )));
    }
    if skills.is_empty() {
        return Err(EvalError::Robot(
            "no skill has a `simulation:` section".to_string(),
        ));
    }
    Ok(skills)
}

/// Rolls every skill out; `progress` hears of each rollout.
pub fn sim(
    registry: &Registry,
    skills: &[&Skill],
    source: &mut SimSource,
    options: &SimOptions,
    progress: &mut dyn FnMut(&SimRollout),
) -> Result<Vec<SimRow>, EvalError> {
    let mut robots: BTreeMap<String, Robot> = BTreeMap::new();
    let timing = TimingOptions::default();
    let mut table = Vec::new();
    let failed = |e: String| EvalError::Robot(e);
    for skill in skills {
        let sim = SimSkill::new(skill).map_err(|e| failed(e.to_string()))?;
        let spec = registry.robots.get(&skill.spec.robot).ok_or_else(|| {
            failed(format!(
                "{}: robot `{}` not loaded",
                skill.spec.id, skill.spec.robot
            ))
        })?;
        if !robots.contains_key(&spec.id) {
            robots.insert(spec.id.clone(), open_robot(spec)?);
        }
        let Some(robot) = robots.get_mut(&spec.id) else {
            continue;
        };
        let resting_z = sim.resting_z(robot).map_err(|e| failed(e.to_string()))?;
        let mut rates = Vec::new();
        let mut categories: BTreeMap<FailureCategory, usize> = BTreeMap::new();
        for seed in 0..options.seeds {
            let (trajectories, contexts) = conditions(
                skill,
                spec,
                options.rollouts,
                seed,
                options.expand,
                &resting_z,
            )?;
            let mut successes = 0;
            for (index, (dmp, objects)) in trajectories.iter().zip(&contexts).enumerate() {
                let first = *dmp.first();
                let start = start_pose(&first);
                let mut record = SimRollout {
                    skill: skill.spec.id.0.clone(),
                    seed,
                    rollout: index,
                    source: source.name(),
                    expand: options.expand,
                    objects: objects
                        .iter()
                        .map(|o| {
                            [
                                o.position[0],
                                o.position[1],
                                o.position[2],
                                o.yaw_rad.to_degrees(),
                            ]
                        })
                        .collect(),
                    start,
                    success: false,
                    category: None,
                    detail: String::new(),
                    max_tracking_error_mm: None,
                };
                let (ids, before) = match sim.reset(robot, objects, start, first.gripper(), seed) {
                    Ok(setup) => setup,
                    Err(error) => {
                        // A start or pose the simulator cannot set up: no motion is tried.
                        *categories
                            .entry(FailureCategory::UnfeasibleTrajectory)
                            .or_default() += 1;
                        record.category = Some(FailureCategory::UnfeasibleTrajectory.name());
                        record.detail = error.to_string();
                        progress(&record);
                        continue;
                    }
                };
                let joints = robot.driver.state().map(|s| s.joints).unwrap_or_default();
                let draws = match source {
                    SimSource::Diffusion(_) => options.draws.max(1),
                    SimSource::Dmp => 1,
                };
                let mut refusals = Vec::new();
                let mut chosen = None;
                for draw in 0..draws {
                    let sampled = match source {
                        SimSource::Diffusion(generator) => generator.candidates(
                            skill,
                            spec,
                            objects,
                            &first,
                            options.candidates,
                            seed * 100_003 + index as u64 + draw as u64 * 7_919_000,
                        )?,
                        SimSource::Dmp => Sampled {
                            accepted: vec![dmp.waypoints().to_vec()],
                            rejected: Vec::new(),
                        },
                    };
                    let candidates = &sampled.accepted;
                    match first_feasible(
                        robot,
                        candidates.iter().map(Vec::as_slice),
                        &joints,
                        &timing,
                    ) {
                        Ok((trajectory, _)) => {
                            chosen = Some(trajectory);
                            break;
                        }
                        Err(reasons) => refusals.push(if candidates.is_empty() {
                            sampled.none_accepted()
                        } else {
                            reasons
                        }),
                    }
                }
                let outcome = match chosen {
                    Some(trajectory) => sim
                        .run(robot, ids, &before, &trajectory)
                        .map_err(|e| failed(e.to_string()))?,
                    None => RolloutOutcome {
                        verdict: Verdict::Failure {
                            category: FailureCategory::UnfeasibleTrajectory,
                            detail: refusals.join("; "),
                        },
                        report: None,
                        ids,
                    },
                };
                if let Verdict::Failure { category, detail } = &outcome.verdict {
                    *categories.entry(*category).or_default() += 1;
                    record.category = Some(category.name());
                    record.detail = detail.clone();
                } else {
                    successes += 1;
                }
                record.success = outcome.success();
                record.max_tracking_error_mm = outcome
                    .report
                    .as_ref()
                    .map(|r| r.max_tracking_error_m * 1e3);
                progress(&record);
            }
            rates.push(100.0 * successes as f64 / trajectories.len().max(1) as f64);
        }
        table.push(SimRow {
            skill: skill.spec.id.0.clone(),
            rates,
            categories,
        });
    }
    Ok(table)
}

fn widen(range: &mut PoseRange, fraction: f64) {
    let grow = |interval: &mut [f64; 2]| {
        let half = 0.5 * fraction * (interval[1] - interval[0]);
        interval[0] -= half;
        interval[1] += half;
    };
    grow(&mut range.x);
    grow(&mut range.y);
    grow(&mut range.z);
    grow(&mut range.yaw_rad);
}

/// Rollout conditions: object poses, start and the DMP trajectory, from the augmentation
/// with an evaluation seed (never the dataset's). Heights come from the simulator
/// (`resting_z`), not the skill's z ranges.
fn conditions(
    skill: &Skill,
    robot: &RobotSpec,
    rollouts: usize,
    seed: u64,
    expand: f64,
    resting_z: &BTreeMap<String, f64>,
) -> Result<(Vec<Trajectory>, Vec<Vec<ObjectPose>>), EvalError> {
    let mut skill = skill.clone();
    skill.spec.augmentation.count = rollouts;
    let kinds: Vec<String> = skill.spec.objects.iter().map(|o| o.kind.clone()).collect();
    let settle = |range: &mut PoseRange, kind: &str| {
        if let Some(&z) = resting_z.get(kind) {
            range.z = [z, z];
        }
    };
    for (range, kind) in skill.spec.augmentation.ranges.iter_mut().zip(&kinds) {
        if let Some(range) = range {
            widen(range, expand);
            settle(range, kind);
        }
    }
    for demo in &mut skill.demos {
        for (range, kind) in demo.ranges.iter_mut().zip(&kinds) {
            widen(range, expand);
            settle(range, kind);
        }
    }
    let options = AugmentOptions {
        seed: 0x5e_0000 + seed,
        horizon: drom_core::DEFAULT_HORIZON,
    };
    let samples = augment_skill(&skill, &robot.workspace, &options).map_err(|e| {
        EvalError::Session(SessionError::Model(format!(
            "{}: drawing rollout conditions: {e}",
            skill.spec.id
        )))
    })?;
    Ok((samples.trajectories, samples.contexts))
}
